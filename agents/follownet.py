"""FollowNet (Shah et al., Fig. 2) and its no-attention baseline, as torch modules and as agents.

The network maps one robot's observation -- a semantic image, a depth image and the direction's token
ids -- to three action values (turn left, forward, turn right):

- semantic ids -> one-hot (``num_classes`` channels) -> conv 3 ch k1 s1 -> conv 8 ch k4 s2 ->
  conv 16 ch k3 s1 -> fully connected -> ``v_S``;
- depth (divided by ``max_depth``) -> conv 8 ch k4 s2 -> conv 16 ch k3 s1 -> fully connected -> ``v_D``
  (the channel counts are :class:`ModelConfig`'s ``class_channels`` and ``conv_channels``, the
  paper's by default);
- token ids -> word embeddings -> one-layer bidirectional GRU (32 units, zero initial state) ->
  outputs ``o_i`` and final states ``h_F``, ``h_B`` (packed, so padding changes neither);
- attention: ``v_C = [v_S, v_D, h_B, h_F]``, ``e_i = FF_A(v_C, o_i)`` (16 hidden units),
  ``alpha = softmax(e)`` over the real tokens, ``v_A = (1/k) sum_i alpha_i o_i``, ``v_L = FF_L(v_A)``;
  the baseline takes ``v_L = FF_L([h_F, h_B])`` instead;
- ``Q = FF_Q([v_S, v_D, v_L])`` with hidden layers of 16 and 8 units.

Two exact shortcuts keep it fast without changing what it computes:

- a 1x1 convolution of a one-hot image is a lookup of the class id's column of the kernel, so the
  first semantic layer is evaluated as an embedding lookup (``naive=True`` materialises the one-hot);
- a batch holds few distinct directions, so each distinct token row is encoded once and indexed back.
"""

from __future__ import annotations

import hashlib
import os
import sys
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F
from torch.nn.utils.rnn import pack_padded_sequence, pad_packed_sequence

try:
    import fcntl
except ImportError:  # no flock (Windows): the extension build relies on torch's own lock file
    fcntl = None

from agents.base import REFERENCE_AGENTS, episode_rng

CHECKPOINT_DIR = Path(__file__).resolve().parent / "checkpoints"
#: Exploration of the reference agents when evaluated (the DQN evaluation protocol).
EVAL_EPSILON = 0.05
CHECKPOINT_FORMAT = "follownet-checkpoint-v1"


@dataclass(frozen=True)
class ModelConfig:
    """Sizes of a FollowNet network; the defaults are the paper's where it states them."""

    vocab_size: int
    num_classes: int
    attention: bool = True
    image_shape: tuple[int, int] = (32, 32)
    embed_dim: int = 32  # word embedding size (not stated in the paper)
    gru_units: int = 32  # d_L: the GRU state size (Fig. 2: 32)
    d_s: int = 32  # length of v_S (not stated)
    d_d: int = 32  # length of v_D (not stated)
    attention_hidden: int = 16  # FF_A's hidden units (Fig. 2: 16)
    q_hidden: tuple[int, int] = (16, 8)  # FF_Q's hidden layers (Fig. 2: 16 and 8)
    max_depth: float = 10.0  # depth is divided by this (the camera's clipping distance)
    class_channels: int = 3  # channels of the semantic tower's 1x1 layer over the class ids (Fig. 2: 3)
    conv_channels: tuple[int, int] = (8, 16)  # channels of each tower's k4 s2 and k3 s1 layers (Fig. 2: 8, 16)
    # The paper does not name its nonlinearity. With layers this narrow (3 and 8 channels, 8 hidden
    # units) ReLU units die during DQN training: the ReLU runs kept ~6 of v_S's 32 units alive and
    # some lost all 8 of FF_Q's last hidden layer, leaving one constant action. ELU cannot die.
    activation: str = "elu"

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (lists for tuples) that ``torch.load(weights_only=True)`` accepts."""
        out = asdict(self)
        out["image_shape"] = list(self.image_shape)
        out["q_hidden"] = list(self.q_hidden)
        out["conv_channels"] = list(self.conv_channels)
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ModelConfig:
        """Inverse of :meth:`to_dict`."""
        data = dict(data)
        data["image_shape"] = tuple(data["image_shape"])
        data["q_hidden"] = tuple(data["q_hidden"])
        if "conv_channels" in data:
            data["conv_channels"] = tuple(data["conv_channels"])
        data.setdefault("activation", "relu")  # checkpoints written before the field existed
        return cls(**data)


def _conv_out(size: int, kernel: int, stride: int) -> int:
    return (size - kernel) // stride + 1


class _ClassLookup(torch.autograd.Function):
    """``table[ids]`` as an NCHW image: ``table [C, K]``, ``ids [B, H, W]`` -> ``[B, K, H, W]``
    (channels_last memory). Its backward sums the gradient per class with one ``bincount``, far
    cheaper on CPU than the embedding or ``index_add_`` backward over every pixel."""

    @staticmethod
    def forward(ctx, table: torch.Tensor, ids: torch.Tensor) -> torch.Tensor:
        rows, width = table.shape
        flat = ids.reshape(-1)
        ctx.save_for_backward(flat)
        ctx.rows, ctx.width = rows, width
        return table.index_select(0, flat).view(*ids.shape, width).permute(0, 3, 1, 2)

    @staticmethod
    def backward(ctx, grad: torch.Tensor):
        (flat,) = ctx.saved_tensors
        rows, width = ctx.rows, ctx.width
        per_pixel = grad.permute(0, 2, 3, 1).reshape(-1, width)  # [B*H*W, K], pixel order of ``flat``
        bins = (flat.unsqueeze(1) * width + torch.arange(width, device=flat.device)).reshape(-1)
        summed = torch.bincount(bins, weights=per_pixel.reshape(-1), minlength=rows * width)
        return summed.view(rows, width).to(grad.dtype), None


_EXTENSION_SOURCE = r"""
// Per-step loops of FollowNet's stacked GRU (agents/follownet.py), compiled on first use.
// Layout: direction-major, [T, D, U, .] with D independent GRUs (each its own hidden weights), so a
// step's hidden projection is one batched matmul over the D small blocks (1/D of the work of one
// block-diagonal matmul, and on CPU much faster at these sizes). Gate columns r | z | n, H each.
// Forward: one baddbmm and five vectorised ATen element-wise calls per step, gates kept for the
// backward. Backward: one fused pass over the gates and one baddbmm per step.
#include <vector>

std::vector<torch::Tensor> gru_forward(torch::Tensor gi, torch::Tensor w_hh_t, torch::Tensor b_hh) {
  // gi [T, D, U, 3H] input projections (with b_ih); w_hh_t [D, H, 3H]; b_hh [D, 1, 3H].
  const int64_t T = gi.size(0), D = gi.size(1), U = gi.size(2), H = gi.size(3) / 3;
  auto opts = gi.options();
  auto states = torch::zeros({T + 1, D, U, H}, opts);
  auto gh = torch::empty({T, D, U, 3 * H}, opts);
  auto rz = torch::empty({T, D, U, 2 * H}, opts);
  auto n = torch::empty({T, D, U, H}, opts);
  auto tmp_rz = torch::empty({D, U, 2 * H}, opts);
  auto tmp = torch::empty({D, U, H}, opts);
  for (int64_t t = 0; t < T; ++t) {
    auto ght = gh[t];
    auto git = gi[t];
    at::baddbmm_out(ght, b_hh, states[t], w_hh_t);
    at::add_out(tmp_rz, git.narrow(2, 0, 2 * H), ght.narrow(2, 0, 2 * H));
    auto rzt = rz[t];
    at::sigmoid_out(rzt, tmp_rz);
    at::addcmul_out(tmp, git.narrow(2, 2 * H, H), rzt.narrow(2, 0, H), ght.narrow(2, 2 * H, H));
    auto nt = n[t];
    at::tanh_out(nt, tmp);
    at::sub_out(tmp, states[t], nt);
    auto next = states[t + 1];
    at::addcmul_out(next, nt, rzt.narrow(2, H, H), tmp);  // (1 - z) n + z h
  }
  return {states, gh, rz, n};
}

// Returns d_gh [T, D, U, 3H] (gradient of the hidden projections) and g_n [T, D, U, H] (gradient of
// the input projection's n part, which differs from d_gh's: it is not multiplied by r).
std::vector<torch::Tensor> gru_backward(torch::Tensor grad_out, torch::Tensor states, torch::Tensor gh,
                                        torch::Tensor rz, torch::Tensor n, torch::Tensor w_hh) {
  // grad_out [T, D, U, H] (contiguous); w_hh [D, 3H, H].
  const int64_t T = grad_out.size(0), D = grad_out.size(1), U = grad_out.size(2), H = grad_out.size(3);
  const int64_t R = D * U;  // rows of one step
  auto opts = grad_out.options();
  auto d_gh = torch::empty({T, D, U, 3 * H}, opts);
  auto g_n = torch::empty({T, D, U, H}, opts);
  auto dh = grad_out[T - 1].clone();
  auto carry = torch::empty({D, U, H}, opts);
  const float* GO = grad_out.data_ptr<float>();
  const float* S = states.data_ptr<float>();
  const float* GH = gh.data_ptr<float>();
  const float* RZ = rz.data_ptr<float>();
  const float* N = n.data_ptr<float>();
  float* DGH = d_gh.data_ptr<float>();
  float* GN = g_n.data_ptr<float>();
  float* DH_ = dh.data_ptr<float>();
  float* CA = carry.data_ptr<float>();
  for (int64_t t = T - 1; t >= 0; --t) {
    const float* hp = S + t * R * H;
    const float* ght = GH + t * R * 3 * H;
    const float* rzt = RZ + t * R * 2 * H;
    const float* nt = N + t * R * H;
    float* dght = DGH + t * R * 3 * H;
    float* gnt = GN + t * R * H;
    const float* go = t > 0 ? GO + (t - 1) * R * H : nullptr;
    for (int64_t row = 0; row < R; ++row) {
      for (int64_t j = 0; j < H; ++j) {
        const float g = DH_[row * H + j];
        const float r = rzt[row * 2 * H + j], z = rzt[row * 2 * H + H + j], nn = nt[row * H + j];
        const float ghn = ght[row * 3 * H + 2 * H + j];
        const float a_n = g * (1.0f - z) * (1.0f - nn * nn);
        dght[row * 3 * H + j] = a_n * ghn * r * (1.0f - r);
        dght[row * 3 * H + H + j] = g * (hp[row * H + j] - nn) * z * (1.0f - z);
        dght[row * 3 * H + 2 * H + j] = a_n * r;
        gnt[row * H + j] = a_n;
        if (go) CA[row * H + j] = g * z + go[row * H + j];
      }
    }
    if (t > 0) at::baddbmm_out(dh, carry, d_gh[t], w_hh);  // dL/dh_{t-1}
  }
  return {d_gh, g_n};
}

// Bound by hand so that both loops release the GIL: the trainer runs the language branch of an
// update on a second thread while the image encoders run on the first (agents/train.py).
PYBIND11_MODULE(TORCH_EXTENSION_NAME, m) {
  m.def("gru_forward", &gru_forward, "GRU forward loop", py::call_guard<py::gil_scoped_release>());
  m.def("gru_backward", &gru_backward, "GRU backward loop", py::call_guard<py::gil_scoped_release>());
}
"""
_extension_module: Any = None
EXTENSION_NAME = "follownet_gru_v3"


def extension_build_directory() -> Path:
    """Where the compiled GRU loops are built: under ``$TORCH_EXTENSIONS_DIR``, else torch's default
    root (``~/.cache/torch_extensions``, or under ``$XDG_CACHE_HOME``), one folder per torch version
    and Python environment, so that two virtualenvs never share (and rebuild over) one build."""
    from torch.utils.cpp_extension import get_default_build_root

    root = Path(os.environ.get("TORCH_EXTENSIONS_DIR") or get_default_build_root())
    env = hashlib.sha1(os.path.realpath(sys.prefix).encode()).hexdigest()[:10]
    return root / f"{EXTENSION_NAME}-torch{torch.__version__}-{env}"


def _build_extension(build_dir: Path) -> Any:
    """Build (or load the up-to-date build of) the extension in ``build_dir``.

    torch guards a build with a plain ``lock`` file that a process killed mid-build leaves behind,
    after which every later build waits on it forever. Here the build holds an ``flock`` instead,
    which the kernel releases when its holder dies; whoever holds it is the only builder of this
    folder, so a ``lock`` file it finds is stale and is removed."""
    from torch.utils.cpp_extension import load_inline

    build_dir.mkdir(parents=True, exist_ok=True)
    with open(build_dir / "build.flock", "w") as guard:
        if fcntl is not None:
            fcntl.flock(guard, fcntl.LOCK_EX)
            (build_dir / "lock").unlink(missing_ok=True)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return load_inline(name=EXTENSION_NAME, cpp_sources=_EXTENSION_SOURCE, extra_cflags=["-O3"],
                               build_directory=str(build_dir), verbose=False)


def _extension() -> Any:
    """The compiled per-step GRU loops (built on first use with ``torch.utils.cpp_extension`` and
    cached for the process), or None when no compiler or ninja is available; the pure-torch loops
    below compute the same numbers (to float rounding)."""
    global _extension_module
    if _extension_module is None:
        _extension_module = False
        try:
            _extension_module = _build_extension(extension_build_directory())
        except Exception:  # no compiler / ninja, or an unwritable cache: fall back to the torch loops
            _extension_module = False
    return _extension_module or None


def _gru_forward_loop(gi: torch.Tensor, w_hh_t: torch.Tensor, b_hh: torch.Tensor) -> torch.Tensor:
    """States [T + 1, D, U, H] of the stacked recurrence from the input projections ``gi [T, D, U, 3H]``."""
    t_len, d, u, three_h = gi.shape
    hs = three_h // 3
    h = torch.zeros(d, u, hs, dtype=gi.dtype)
    states = [h]
    for t in range(t_len):
        gh = torch.baddbmm(b_hh, h, w_hh_t)
        rz = torch.sigmoid(gi[t, :, :, : 2 * hs] + gh[:, :, : 2 * hs])
        n = torch.tanh(torch.addcmul(gi[t, :, :, 2 * hs :], rz[:, :, :hs], gh[:, :, 2 * hs :]))
        h = torch.addcmul(n, rz[:, :, hs:], h - n)  # (1 - z) n + z h
        states.append(h)
    return torch.stack(states)


def _gru_backward_loop(grad_out: torch.Tensor, coef: torch.Tensor, z: torch.Tensor, w_hh: torch.Tensor) -> torch.Tensor:
    """Total gradient [T, D, U, H] of every state, given the direct gradients ``grad_out`` [T, D, U, H]."""
    t_len, d, u, hs = grad_out.shape
    dh = grad_out[t_len - 1]
    grads = [dh]
    for i in range(t_len - 1):
        t = t_len - 1 - i
        dgh = (dh.unsqueeze(2) * coef[t].view(d, u, 3, hs)).view(d, u, 3 * hs)
        dh = torch.baddbmm(dh * z[t], dgh, w_hh) + grad_out[t - 1]
        grads.append(dh)
    grads.reverse()
    return torch.stack(grads)


try:  # TorchScript runs these small per-step loops with less overhead; plain Python works the same
    _gru_forward_loop = torch.jit.script(_gru_forward_loop)
    _gru_backward_loop = torch.jit.script(_gru_backward_loop)
except Exception:  # pragma: no cover - scripting unavailable
    pass


class _StackedGRU(torch.autograd.Function):
    """``D`` independent one-layer GRUs (PyTorch's gate equations) advanced together as one recurrence.

    ``x [D, T, U, E]`` (time-major), ``w_ih [D, 3H, E]``, ``b_ih [D, 3H]``, ``w_hh [D, 3H, H]`` and
    ``b_hh [D, 3H]`` -> states ``[T, U, D, H]`` from a zero initial state. One step is one batched
    matmul over the ``D`` hidden weights and a few element-wise ops for all ``D`` directions. The
    backward pass's loop over time carries just the state gradient (autograd through a per-step loop
    costs several times more on CPU). Every sequence runs all ``T`` steps: callers read each one's
    states only up to its length.
    """

    @staticmethod
    def forward(ctx, x, w_ih, b_ih, w_hh, b_hh, compiled: bool = False):
        d, t_len, u, e = x.shape
        gi = torch.baddbmm(b_ih.unsqueeze(1), x.reshape(d, t_len * u, e), w_ih.transpose(1, 2))
        gi = gi.view(d, t_len, u, -1).transpose(0, 1).contiguous()  # [T, D, U, 3H]
        w_hh_t = w_hh.transpose(1, 2).contiguous()  # [D, H, 3H]
        bias = b_hh.unsqueeze(1).contiguous()  # [D, 1, 3H]
        ext = _extension() if compiled and x.dtype == torch.float32 else None
        ctx.ext = ext is not None
        if ext is not None:
            states, gh, rz, n = ext.gru_forward(gi, w_hh_t, bias)
            ctx.save_for_backward(x, w_ih, w_hh, states, gh, rz, n)
        else:
            states = _gru_forward_loop(gi, w_hh_t, bias)
            ctx.save_for_backward(x, w_ih, w_hh, bias, w_hh_t, gi, states)
        return states[1:].transpose(1, 2)  # [T, U, D, H]

    @staticmethod
    def backward(ctx, grad_out):
        grad_out = grad_out.transpose(1, 2).contiguous()  # [T, D, U, H]
        if ctx.ext:
            x, w_ih, w_hh, states, gh, rz, n = ctx.saved_tensors
            d_gh, g_n = _extension().gru_backward(grad_out, states, gh, rz, n, w_hh.contiguous())
            return (*_StackedGRU._weight_grads(x, w_ih, states[:-1], d_gh, g_n), None)
        x, w_ih, w_hh, bias, w_hh_t, gi, states = ctx.saved_tensors
        t_len, d, u, hs = grad_out.shape
        prev = states[:-1]  # [T, D, U, H]
        gh = torch.matmul(prev, w_hh_t) + bias  # every step's hidden projection at once
        rz = torch.sigmoid(gi[..., : 2 * hs] + gh[..., : 2 * hs])
        r, z = rz[..., :hs], rz[..., hs:]
        gh_n = gh[..., 2 * hs :]
        n = torch.tanh(torch.addcmul(gi[..., 2 * hs :], r, gh_n))
        # With g = dL/dh_t: d a_n = g (1 - z)(1 - n^2); d a_r = d a_n gh_n r (1 - r);
        # d a_z = g (h_prev - n) z (1 - z); d gh = [d a_r, d a_z, d a_n r]; dL/dh_prev = g z + d gh W_hh.
        a_n = (1 - z) * (1 - n * n)
        coef = torch.cat([a_n * gh_n * r * (1 - r), (prev - n) * z * (1 - z), a_n * r], dim=3)
        g = _gru_backward_loop(grad_out, coef, z.contiguous(), w_hh.contiguous())
        d_gh = (g.unsqueeze(3) * coef.view(t_len, d, u, 3, hs)).view(t_len, d, u, 3 * hs)
        return (*_StackedGRU._weight_grads(x, w_ih, prev, d_gh, g * a_n), None)

    @staticmethod
    def _weight_grads(x, w_ih, prev, d_gh, g_n):
        """Gradients of (x, w_ih, b_ih, w_hh, b_hh) from the hidden-projection gradients ``d_gh``
        [T, D, U, 3H] and the input projection's n-gate gradient ``g_n`` [T, D, U, H]."""
        d, t_len, u, e = x.shape
        hs = g_n.shape[3]
        flat_gh = d_gh.transpose(0, 1).reshape(d, t_len * u, 3 * hs)  # [D, T*U, 3H]
        flat_prev = prev.transpose(0, 1).reshape(d, t_len * u, hs)
        g_w_hh = torch.bmm(flat_gh.transpose(1, 2), flat_prev)  # [D, 3H, H]
        g_b_hh = flat_gh.sum(1)
        gi_d = torch.cat([d_gh[..., : 2 * hs], g_n], dim=3).transpose(0, 1).reshape(d, t_len * u, 3 * hs)
        g_w_ih = torch.bmm(gi_d.transpose(1, 2), x.reshape(d, t_len * u, e))
        g_b_ih = gi_d.sum(1)
        g_x = torch.bmm(gi_d, w_ih).view(d, t_len, u, e)
        return g_x, g_w_ih, g_b_ih, g_w_hh, g_b_hh


def _gru_weights(gru: nn.GRU, detach: bool) -> list[torch.Tensor]:
    """[w_ih, w_hh, b_ih, b_hh] of a bidirectional ``gru``, each stacked [2, ...] (forward, backward)."""
    names = ("weight_ih_l0", "weight_hh_l0", "bias_ih_l0", "bias_hh_l0")
    out = []
    for name in names:
        pair = torch.stack([getattr(gru, name), getattr(gru, name + "_reverse")])
        out.append(pair.detach() if detach else pair)
    return out


def encode_instructions(
    models: list[FollowNet], tokens: torch.Tensor, grad: list[bool] | None = None, compiled: bool = True
) -> list[tuple[torch.Tensor, torch.Tensor, torch.Tensor]]:
    """:meth:`FollowNet.encode_instruction` of the same token rows for several models at once.

    All models' forward and backward GRUs run as one stacked recurrence (the backward direction reads
    each row's real tokens reversed). ``grad[m]`` False detaches model ``m``'s weights (a DQN target).
    ``compiled=False`` keeps the torch loops even where the compiled ones would serve (training).
    """
    grad = grad if grad is not None else [True] * len(models)
    mask = tokens != 0
    lengths = mask.sum(1).clamp(min=1)
    longest = int(lengths.max())
    tokens = tokens[:, :longest]
    mask = mask[:, :longest].clone()
    mask[:, 0] |= lengths == 1
    positions = torch.arange(longest, device=tokens.device).expand(tokens.shape[0], longest)
    last = (lengths - 1).unsqueeze(1)
    reverse = torch.where(positions <= last, last - positions, positions)  # flips each row's real part
    # Time-major token ids of both directions (the backward one reads each row's words reversed),
    # contiguous so that the embedding gather is fast: [2, T, U].
    both = torch.stack([tokens, tokens.gather(1, reverse)]).transpose(1, 2).contiguous()
    xs, w_ih, b_ih, w_hh, b_hh = [], [], [], [], []
    for model, g in zip(models, grad):
        emb_weight = model.embedding.weight if g else model.embedding.weight.detach()
        xs.append(F.embedding(both, emb_weight, padding_idx=0))  # [2, T, U, E]
        for slot, w in zip((w_ih, w_hh, b_ih, b_hh), _gru_weights(model.gru, detach=not g)):
            slot.append(w)
    x = xs[0] if len(xs) == 1 else torch.cat(xs)
    # The compiled loops serve training (where the backward pass dominates); inference keeps the
    # torch loops, so evaluating a shipped agent never waits for a compiler.
    compiled = compiled and torch.is_grad_enabled() and any(grad)
    hidden = _StackedGRU.apply(x, torch.cat(w_ih), torch.cat(b_ih), torch.cat(w_hh), torch.cat(b_hh), compiled)
    hidden = hidden.permute(1, 0, 2, 3)  # [U, T, D, H]
    results = []
    gather_last = last.view(-1, 1, 1).expand(-1, 1, hidden.shape[3])
    keep = mask.unsqueeze(2).to(hidden.dtype)
    for m in range(len(models)):
        fwd, bwd = hidden[:, :, 2 * m], hidden[:, :, 2 * m + 1]
        h_f = fwd.gather(1, gather_last).squeeze(1)
        h_b = bwd.gather(1, gather_last).squeeze(1)
        back = bwd.gather(1, reverse.unsqueeze(2).expand(-1, -1, bwd.shape[2]))
        outputs = torch.cat([fwd, back], dim=2) * keep
        results.append((outputs, torch.cat([h_f, h_b], dim=1), mask))
    return results


ACTIVATIONS = {"relu": F.relu, "elu": F.elu}


class _Activation(nn.Module):
    """An activation function as a module (for ``nn.Sequential``), holding no parameters."""

    def __init__(self, fn: Any) -> None:
        super().__init__()
        self.fn = fn

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fn(x)


class FollowNet(nn.Module):
    """The FollowNet Q-network (``attention=True``) or the no-attention baseline (``attention=False``).

    ``forward(semantic uint8/int [B,H,W], depth float [B,H,W], instruction int64 [B,L]) -> Q [B,3]``.
    Token id 0 is padding. After each forward pass ``last_attention`` holds the attention weights
    ``[B, L]`` (zero on padding; ``None`` for the baseline).
    """

    def __init__(
        self,
        vocab_size: int,
        num_classes: int,
        attention: bool = True,
        image_shape: tuple[int, int] = (32, 32),
        **sizes: Any,
    ) -> None:
        super().__init__()
        self.config = ModelConfig(
            vocab_size=vocab_size, num_classes=num_classes, attention=attention, image_shape=tuple(image_shape), **sizes
        )
        cfg = self.config
        if cfg.activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {sorted(ACTIVATIONS)}, got {cfg.activation!r}")
        self.act = ACTIVATIONS[cfg.activation]
        if vocab_size < 2:
            raise ValueError(f"vocab_size must be at least 2 (padding plus one word), got {vocab_size}")
        height, width = cfg.image_shape
        h2, w2 = _conv_out(height, 4, 2), _conv_out(width, 4, 2)
        h3, w3 = _conv_out(h2, 3, 1), _conv_out(w2, 3, 1)
        if h3 < 1 or w3 < 1:
            raise ValueError(f"image_shape {cfg.image_shape} is too small for the convolutions (needs >= 7 x 7)")
        c0, (c1, c2) = cfg.class_channels, cfg.conv_channels
        if min(c0, c1, c2) < 1:
            raise ValueError(f"class_channels and conv_channels must be positive, got {c0} and {cfg.conv_channels}")
        flat = c2 * h3 * w3
        # Semantic tower. sem_conv1 is a real Conv2d (its weights are those of the 1x1 conv over the
        # one-hot image) but is evaluated as an embedding lookup unless ``naive`` is asked for.
        self.sem_conv1 = nn.Conv2d(num_classes, c0, kernel_size=1, stride=1)
        self.sem_conv2 = nn.Conv2d(c0, c1, kernel_size=4, stride=2)
        self.sem_conv3 = nn.Conv2d(c1, c2, kernel_size=3, stride=1)
        self.sem_fc = nn.Linear(flat, cfg.d_s)
        # Depth tower.
        self.depth_conv1 = nn.Conv2d(1, c1, kernel_size=4, stride=2)
        self.depth_conv2 = nn.Conv2d(c1, c2, kernel_size=3, stride=1)
        self.depth_fc = nn.Linear(flat, cfg.d_d)
        # Language.
        self.embedding = nn.Embedding(vocab_size, cfg.embed_dim, padding_idx=0)
        self.gru = nn.GRU(cfg.embed_dim, cfg.gru_units, num_layers=1, batch_first=True, bidirectional=True)
        d_l = cfg.gru_units
        if attention:
            # FF_A([v_C, o_i]) = w2 . act(W_c v_C + W_o o_i + b) + b2: the v_C part is computed once
            # per row and the o_i part once per distinct direction (a split of the same linear map).
            self.att_context = nn.Linear(cfg.d_s + cfg.d_d + 2 * d_l, cfg.attention_hidden)
            self.att_token = nn.Linear(2 * d_l, cfg.attention_hidden, bias=False)
            self.att_score = nn.Linear(cfg.attention_hidden, 1)
        self.lang_fc = nn.Linear(2 * d_l, d_l)  # FF_L: from v_A (attention) or [h_F, h_B] (baseline)
        q1, q2 = cfg.q_hidden
        self.q_net = nn.Sequential(
            nn.Linear(cfg.d_s + cfg.d_d + d_l, q1), _Activation(self.act), nn.Linear(q1, q2), _Activation(self.act),
            nn.Linear(q2, 3)
        )
        self.last_attention: torch.Tensor | None = None

    # -- pieces -------------------------------------------------------------------------------
    def encode_semantic(self, semantic: torch.Tensor, naive: bool = False) -> torch.Tensor:
        """``v_S`` [B, d_S] from class ids [B, H, W]."""
        ids = semantic.long()
        if naive:
            onehot = F.one_hot(ids, self.config.num_classes).permute(0, 3, 1, 2).float()
            x = self.sem_conv1(onehot)
        else:
            # conv1x1(one_hot(id))[o] = W[o, id] + b[o]: a row lookup of (W^T + b), exactly; and
            # act(table[id]) = act(table)[id], so the activation is applied to the 29 x class_channels table.
            table = self.act(self.sem_conv1.weight[:, :, 0, 0].t() + self.sem_conv1.bias).contiguous()
            x = _ClassLookup.apply(table, ids)
        if naive:
            x = self.act(x)
        x = self.act(self.sem_conv2(x))
        x = self.act(self.sem_conv3(x))
        return self.act(self.sem_fc(x.flatten(1)))

    def encode_depth(self, depth: torch.Tensor) -> torch.Tensor:
        """``v_D`` [B, d_D] from metric depth [B, H, W]."""
        x = (depth.float() / self.config.max_depth).unsqueeze(1)
        x = self.act(self.depth_conv1(x))
        x = self.act(self.depth_conv2(x))
        return self.act(self.depth_fc(x.flatten(1)))

    def encode_instruction(self, tokens: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """GRU outputs ``o`` [U, T, 2 d_L], final states ``[h_F, h_B]`` [U, 2 d_L] and the real-token mask
        [U, T] for token rows [U, L] (0 = padding), with ``nn.GRU`` on packed sequences; ``T`` is the
        longest real length.

        Tokens are taken to be left-aligned (padding after the words); an all-padding row is read as
        one padding token so that it still has a well-defined encoding.
        """
        mask = tokens != 0
        lengths = mask.sum(1).clamp(min=1)
        longest = int(lengths.max())
        tokens = tokens[:, :longest]
        mask = mask[:, :longest].clone()
        mask[:, 0] |= lengths == 1  # an empty row attends to its one (padding) token
        packed = pack_padded_sequence(self.embedding(tokens), lengths.cpu(), batch_first=True, enforce_sorted=False)
        out, h_n = self.gru(packed)
        out, _ = pad_packed_sequence(out, batch_first=True, total_length=longest)
        final = torch.cat([h_n[0], h_n[1]], dim=1)  # h_n[0]: forward (h_F), h_n[1]: backward (h_B)
        return out, final, mask

    def head(
        self,
        v_s: torch.Tensor,
        v_d: torch.Tensor,
        language: tuple[torch.Tensor, torch.Tensor, torch.Tensor],
        inverse: torch.Tensor | None,
        length: int,
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Q [B, 3] and attention [B, length] (or None) from the image codes and the language encoding
        of the distinct rows (``inverse[b]`` is row ``b``'s distinct row; None: one row each)."""
        outputs, final, mask = language
        if inverse is not None:
            final, mask = final[inverse], mask[inverse]
        if not self.config.attention:
            v_l = self.act(self.lang_fc(final))
            return self.q_net(torch.cat([v_s, v_d, v_l], dim=1)), None
        d_l = self.config.gru_units
        v_c = torch.cat([v_s, v_d, final[:, d_l:], final[:, :d_l]], dim=1)  # [v_S, v_D, h_B, h_F]
        token_part = self.att_token(outputs)  # once per distinct row
        if inverse is not None:
            outputs, token_part = outputs[inverse], token_part[inverse]
        hidden = self.act(self.att_context(v_c).unsqueeze(1) + token_part)
        scores = self.att_score(hidden).squeeze(2).masked_fill(~mask, float("-inf"))
        alpha = torch.softmax(scores, dim=1)
        k = mask.sum(1, keepdim=True).to(alpha.dtype)
        v_a = torch.bmm(alpha.unsqueeze(1), outputs).squeeze(1) / k  # (1/k) sum_i alpha_i o_i
        v_l = self.act(self.lang_fc(v_a))
        q = self.q_net(torch.cat([v_s, v_d, v_l], dim=1))
        return q, F.pad(alpha, (0, length - alpha.shape[1]))

    # -- forward ------------------------------------------------------------------------------
    def forward(
        self,
        semantic: torch.Tensor,
        depth: torch.Tensor,
        instruction: torch.Tensor,
        return_attention: bool = False,
        naive: bool = False,
    ) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor | None]:
        """Action values [B, 3] (and the attention weights [B, L] when ``return_attention``).

        ``naive=True`` runs the textbook computation (one-hot image, ``nn.GRU`` on every row's
        direction separately); it gives the same numbers and exists to test and time the shortcuts.
        """
        if semantic.dim() != 3 or depth.shape != semantic.shape or instruction.dim() != 2:
            raise ValueError(
                f"expected semantic [B,H,W], depth [B,H,W], instruction [B,L]; got {tuple(semantic.shape)}, "
                f"{tuple(depth.shape)}, {tuple(instruction.shape)}"
            )
        v_s = self.encode_semantic(semantic, naive=naive)
        v_d = self.encode_depth(depth)
        if naive:
            language, inverse = self.encode_instruction(instruction), None
        else:
            unique, inverse = torch.unique(instruction, dim=0, return_inverse=True)
            language = encode_instructions([self], unique)[0]
        q, alpha = self.head(v_s, v_d, language, inverse, instruction.shape[1])
        self.last_attention = None if alpha is None else alpha.detach()
        if return_attention:
            return q, alpha
        return q


def dqn_q_values(
    online: FollowNet,
    target: FollowNet,
    batch: dict[str, torch.Tensor],
) -> tuple[torch.Tensor, torch.Tensor]:
    """``online(obs)`` [B, 3] (with gradients) and ``target(next_obs)`` [B, 3] (without) for a DQN update.

    ``batch`` holds ``semantic, depth, next_semantic, next_depth`` [B, H, W], ``tokens`` [U, L] (the
    distinct directions) and ``inverse`` [B] (each transition's row of ``tokens``). An observation and
    its successor always carry the same direction (one episode), so both networks encode the same
    ``U`` rows, in one stacked GRU recurrence. Numerically this is ``online(...)``, ``target(...)``.
    """
    tokens, inverse = batch["tokens"], batch["inverse"]
    lang_online, lang_target = encode_instructions([online, target], tokens, grad=[True, False])
    length = tokens.shape[1]
    q, _ = online.head(
        online.encode_semantic(batch["semantic"]), online.encode_depth(batch["depth"]), lang_online, inverse, length
    )
    with torch.no_grad():
        v_s = target.encode_semantic(batch["next_semantic"])
        v_d = target.encode_depth(batch["next_depth"])
        q_next, _ = target.head(v_s, v_d, tuple(t.detach() for t in lang_target), inverse, length)
    return q, q_next


class LanguageCache:
    """A fixed network's encoding of each distinct direction (row id -> GRU outputs, final states).

    Valid while the network's weights do not change: the trainer keeps one for the target network
    (cleared at each target copy), the agent one per round (cleared at ``reset``).
    """

    def __init__(self) -> None:
        self.outputs: torch.Tensor | None = None
        self.final: torch.Tensor | None = None
        self.known = torch.zeros(0, dtype=torch.bool)

    def clear(self) -> None:
        self.known[:] = False

    def get(self, model: FollowNet, tokens: torch.Tensor, token_ids: torch.Tensor):
        """(outputs [U, T, 2H], final [U, 2H], mask [U, T]) of ``tokens`` (rows ``token_ids``)."""
        mask = tokens != 0
        lengths = mask.sum(1).clamp(min=1)
        longest = int(lengths.max())
        mask = mask[:, :longest].clone()
        mask[:, 0] |= lengths == 1
        need = int(token_ids.max()) + 1
        if self.outputs is not None and self.outputs.shape[1] != tokens.shape[1]:
            self.outputs = None  # another padded width: start afresh
            self.known = torch.zeros(0, dtype=torch.bool)
        if self.outputs is None or need > self.known.numel():
            size = max(need, 2 * self.known.numel(), 64)
            width = 2 * model.config.gru_units
            outputs = torch.zeros(size, tokens.shape[1], width)
            final = torch.zeros(size, width)
            known = torch.zeros(size, dtype=torch.bool)
            if self.outputs is not None:
                n = self.known.numel()
                outputs[:n], final[:n], known[:n] = self.outputs, self.final, self.known
            self.outputs, self.final, self.known = outputs, final, known
        missing = ~self.known[token_ids]
        if missing.any():
            rows = token_ids[missing]
            with torch.no_grad():
                out, fin, _ = encode_instructions([model], tokens[missing], grad=[False])[0]
            self.outputs[rows] = 0.0
            self.outputs[rows, : out.shape[1]] = out
            self.final[rows] = fin
            self.known[rows] = True
        return self.outputs[token_ids, :longest], self.final[token_ids], mask


def count_parameters(model: nn.Module) -> int:
    """Number of trainable scalars in ``model``."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)


# -- checkpoints ------------------------------------------------------------------------------
def make_checkpoint(
    model: FollowNet, vocabulary: list[str], metadata: dict[str, Any] | None = None
) -> dict[str, Any]:
    """A checkpoint dict (tensors, dicts, lists, str, int, float only) for :func:`save_checkpoint`."""
    if len(vocabulary) != model.config.vocab_size:
        raise ValueError(f"vocabulary has {len(vocabulary)} tokens but the model expects {model.config.vocab_size}")
    return {
        "format": CHECKPOINT_FORMAT,
        "config": model.config.to_dict(),
        "state_dict": {k: v.detach().clone().contiguous() for k, v in model.state_dict().items()},
        "vocabulary": list(vocabulary),
        "metadata": dict(metadata or {}),
    }


def save_checkpoint(path: str | Path, model: FollowNet, vocabulary: list[str], metadata: dict | None = None) -> None:
    """Write a small, pickle-free checkpoint of ``model`` (loadable with ``weights_only=True``),
    atomically: a run killed mid-write leaves the previous file, never a truncated one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(make_checkpoint(model, vocabulary, metadata), tmp)
    os.replace(tmp, path)


def load_checkpoint(path: str | Path) -> tuple[FollowNet, dict[str, Any]]:
    """The model stored at ``path`` (in eval mode) and the checkpoint dict (vocabulary, metadata...)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no FollowNet checkpoint at {path}")
    data = torch.load(path, map_location="cpu", weights_only=True)
    if data.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{path} is not a FollowNet checkpoint (format {data.get('format')!r})")
    cfg = ModelConfig.from_dict(data["config"])
    sizes = {k: v for k, v in asdict(cfg).items() if k not in ("vocab_size", "num_classes", "attention", "image_shape")}
    model = FollowNet(cfg.vocab_size, cfg.num_classes, cfg.attention, cfg.image_shape, **sizes)
    model.load_state_dict(data["state_dict"])
    model.eval()
    return model, data


# -- agent --------------------------------------------------------------------------------------
def _reference_name(attention: bool) -> str:
    """``follownet`` or ``no-attention``."""
    return next(name for name, attends in REFERENCE_AGENTS.items() if attends == bool(attention))


def checkpoint_file(agent: str, family: str, seed: int) -> str:
    """File name (in :data:`CHECKPOINT_DIR`) of a per-seed reference checkpoint:
    ``<agent>-<family>-s<seed>.pt`` (families: results/experiments.json)."""
    return f"{agent}-{family}-s{int(seed)}.pt"


def shipped_checkpoint(agent: str) -> str:
    """File name (in :data:`CHECKPOINT_DIR`) of the registered reference agent ``agent``: its
    full-budget paper-train-v0 run of training seed 0 (benchmark.reference's ``paper`` family)."""
    return checkpoint_file(agent, "paper", 0)


class FollowNetAgent:
    """FollowNet (or baseline) policy implementing the agent contract (``reset`` / ``act``).

    Epsilon-greedy on the network's Q-values with ``epsilon`` = 0.05 by default, the DQN evaluation
    protocol (Mnih et al. 2015): a memoryless greedy policy repeats itself wherever two places look
    alike (turning in place or pushing into a wall until the step limit), and the occasional random
    action breaks such loops. ``epsilon=0`` is the greedy policy. The random draws come from a
    generator per episode seeded by ``(seed, episode)``, so logs are byte-identical for one seed
    however the robots are batched.

    All robots of one ``act`` call go through one forward pass. ``checkpoint`` is a path; without it
    the shipped checkpoint for ``attention`` is loaded. Observations must carry token ids from the
    vocabulary the checkpoint was trained with; ``shipped_vocabulary=True`` (the registered agents)
    checks that it is the shipped one, which the registered splits' envs encode with.
    """

    def __init__(self, checkpoint: str | Path | None = None, attention: bool = True, model: FollowNet | None = None,
                 shipped_vocabulary: bool = False, epsilon: float = EVAL_EPSILON, seed: int = 0):
        if not 0.0 <= float(epsilon) <= 1.0:
            raise ValueError(f"epsilon must be in [0, 1], got {epsilon!r}")
        self.epsilon, self.seed = float(epsilon), int(seed)
        self._rngs: dict[str, np.random.Generator] = {}
        if model is None:
            if checkpoint is None:
                checkpoint = CHECKPOINT_DIR / shipped_checkpoint(_reference_name(attention))
            model, data = load_checkpoint(checkpoint)
            self.vocabulary: list[str] | None = data["vocabulary"]
            from envs.language import load_vocabulary

            if shipped_vocabulary and tuple(self.vocabulary) != tuple(load_vocabulary().tokens):
                # The env encodes directions with the shipped vocabulary; other token ids would be noise.
                raise ValueError(f"checkpoint {checkpoint}: its vocabulary ({len(self.vocabulary)} tokens) is not "
                                 f"the shipped one (envs/data/vocab.txt, {len(load_vocabulary())} tokens)")
            self.metadata: dict[str, Any] = data.get("metadata", {})
        else:
            self.vocabulary, self.metadata = None, {}
        self.model = model.eval()
        self.name = _reference_name(self.model.config.attention)
        self.last_attention: dict[str, np.ndarray] = {}
        self._language = LanguageCache()  # each direction is encoded once per round
        self._row_ids: dict[bytes, int] = {}

    def reset(self, infos: dict[str, dict]) -> None:
        """Seed each starting robot's exploration generator from ``(seed, info["episode_id"])`` and forget
        the cached direction encodings (the policy itself is memoryless: each step sees the whole
        direction). Clearing per round keeps the cache small and right even if the wrapped model's
        weights change between rounds."""
        self._language = LanguageCache()
        self._row_ids = {}
        for robot_id, info in infos.items():
            self._rngs[robot_id] = episode_rng(self.seed, info, robot_id)

    def act(self, observations: dict[str, dict[str, np.ndarray]]) -> dict[str, int]:
        """Epsilon-greedy actions for every robot in ``observations``; attention weights go to
        ``last_attention``."""
        if not observations:
            return {}
        ids = list(observations)
        semantic = torch.from_numpy(np.stack([observations[r]["semantic"] for r in ids]))
        depth = torch.from_numpy(np.stack([observations[r]["depth"] for r in ids]).astype(np.float32, copy=False))
        rows = np.stack([observations[r]["instruction"] for r in ids]).astype(np.int64)
        row_ids = np.array([self._row_ids.setdefault(row.tobytes(), len(self._row_ids)) for row in rows])
        unique_ids, first, inverse = np.unique(row_ids, return_index=True, return_inverse=True)
        with torch.inference_mode():
            language = self._language.get(self.model, torch.from_numpy(rows[first]), torch.from_numpy(unique_ids))
            q, alpha = self.model.head(self.model.encode_semantic(semantic), self.model.encode_depth(depth), language,
                                       torch.from_numpy(inverse.reshape(-1)), rows.shape[1])
        actions = q.argmax(1).tolist()
        if self.epsilon > 0.0:
            for i, robot_id in enumerate(ids):
                rng = self._rngs.get(robot_id)
                if rng is None:  # act without reset (outside the evaluator)
                    rng = self._rngs[robot_id] = episode_rng(self.seed, {}, robot_id)
                if rng.random() < self.epsilon:
                    actions[i] = int(rng.integers(0, 3))
        self.last_attention = {} if alpha is None else {r: alpha[i].numpy().copy() for i, r in enumerate(ids)}
        return {r: int(a) for r, a in zip(ids, actions)}


def load_follownet(checkpoint: str | Path | None = None, seed: int = 0, epsilon: float = EVAL_EPSILON) -> FollowNetAgent:
    """The shipped FollowNet agent (agents/checkpoints/follownet-paper-s0.pt unless ``checkpoint`` is given)."""
    return FollowNetAgent(checkpoint, attention=True, shipped_vocabulary=True, epsilon=epsilon, seed=seed)


def load_no_attention(checkpoint: str | Path | None = None, seed: int = 0,
                      epsilon: float = EVAL_EPSILON) -> FollowNetAgent:
    """The shipped no-attention baseline (agents/checkpoints/no-attention-paper-s0.pt unless ``checkpoint``)."""
    return FollowNetAgent(checkpoint, attention=False, shipped_vocabulary=True, epsilon=epsilon, seed=seed)


# Registry entry points: ``agents.follownet:follownet`` and ``agents.follownet:no_attention``.
follownet = load_follownet
no_attention = load_no_attention
