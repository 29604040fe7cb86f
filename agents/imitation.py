"""Recurrent FollowNet trained by imitation of the oracle (``follownet-il``, ``no-attention-il``).

The network is FollowNet's (Shah et al., Fig. 2: the two conv towers, the word embedding and
bi-GRU, attention over the words) with a memory over time, which the DQN FollowNet lacks:

- ``v_S``, ``v_D``: FollowNet's semantic and depth towers over the current view;
- words -> embedding -> bi-GRU -> outputs ``o_i`` and final states ``[h_F, h_B]``, once per episode;
- attention conditioned on the view *and the memory*: ``e_i = FF_A([v_S, v_D, m_{t-1}], o_i)``,
  ``alpha = softmax(e)`` over the real tokens, ``v_A = sum_i alpha_i o_i``, ``v_L = FF_L(v_A)``; so
  the robot can move its attention along the direction as it completes the steps. The no-attention
  ablation takes ``v_L = FF_L([h_F, h_B])`` at every step, as the paper's baseline does;
- memory: ``m_t = GRUCell([v_S, v_D, v_L, onehot(a_{t-1}), bumped_t], m_{t-1})``, ``m_0 = 0`` at the
  start of every episode; ``a_{t-1}`` is the previous action (none at the first step) and
  ``bumped_t`` says whether that action was a forward that did not move the robot, read from the two
  views alone (:func:`bumped`);
- policy: ``logits = FF_pi([m_t, v_L])`` over (turn left, forward, turn right).

The agent acts greedily. Its policy includes one hand-written rule, on by default and documented
as part of it (``deadlock_rule``, :meth:`RecurrentAgent.rule`): after two bumps since the robot
last moved, a greedy *forward* into a wall becomes the better of the two turns, and one into
another robot backs off or holds by the episode's draw. Robots that face each other in a corridor,
or bump, turn away and turn back in a knot, otherwise push forever; ``deadlock_rule=False`` is the
network alone (``follownet-il-norule``), reported beside it.

Everything the agent reads is in the observations of the agent contract; nothing privileged.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from agents.base import FORWARD, LEFT, RIGHT, episode_rng
from agents.follownet import FollowNet, count_parameters

__all__ = ["IL_AGENTS", "ILConfig", "RecurrentAgent", "RecurrentFollowNet", "bumped", "follownet_il",
           "follownet_il_norule", "load_il_checkpoint", "no_attention_il", "no_attention_il_norule",
           "save_il_checkpoint"]

IL_CHECKPOINT_FORMAT = "follownet-il-checkpoint-v1"
#: The imitation reference agents: name -> whether the network attends over the words.
IL_AGENTS: dict[str, bool] = {"follownet-il": True, "no-attention-il": False}
#: ``a_{t-1}`` one-hot: none (first step), left, forward, right.
PREV_ACTIONS = 4


@dataclass(frozen=True)
class ILConfig:
    """Sizes of a recurrent FollowNet; the towers and the word encoder are FollowNet's."""

    vocab_size: int
    num_classes: int
    attention: bool = True
    image_shape: tuple[int, int] = (32, 32)
    embed_dim: int = 32
    gru_units: int = 32  # d_L, the word GRU (Fig. 2)
    d_s: int = 32
    d_d: int = 32
    attention_hidden: int = 16
    memory: int = 64  # the recurrent state over time
    policy_hidden: int = 64
    max_depth: float = 10.0
    class_channels: int = 3  # the semantic tower's 1x1 layer (FollowNet's 3)
    conv_channels: tuple[int, int] = (8, 16)  # both towers' k4 s2 and k3 s1 layers (FollowNet's 8, 16)
    stages: int = 0  # classes of the auxiliary stage head (waypoints reached, the last class "or more"); 0: none

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (lists for tuples) that ``torch.load(weights_only=True)`` accepts."""
        out = asdict(self)
        out["image_shape"] = list(self.image_shape)
        out["conv_channels"] = list(self.conv_channels)
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ILConfig:
        data = dict(data)
        data["image_shape"] = tuple(data["image_shape"])
        if "conv_channels" in data:  # checkpoints older than the field have FollowNet's
            data["conv_channels"] = tuple(data["conv_channels"])
        return cls(**data)


class RecurrentFollowNet(nn.Module):
    """FollowNet with a memory over time (see the module docstring).

    Two ways to run it, which compute the same numbers:

    - :meth:`forward_sequences` over whole episodes (training: truncated back-propagation through
      time over each episode, many episodes of many houses in one batch);
    - :meth:`encode_words` once per episode, then :meth:`step` once per time step (acting).
    """

    def __init__(self, config: ILConfig) -> None:
        super().__init__()
        self.config = cfg = config
        # The towers, embedding, bi-GRU and FF_L are FollowNet's own modules (and names).
        self.towers = FollowNet(cfg.vocab_size, cfg.num_classes, attention=False, image_shape=cfg.image_shape,
                                embed_dim=cfg.embed_dim, gru_units=cfg.gru_units, d_s=cfg.d_s, d_d=cfg.d_d,
                                max_depth=cfg.max_depth, activation="elu",
                                class_channels=cfg.class_channels, conv_channels=cfg.conv_channels)
        del self.towers.q_net  # the DQN head is not used
        d_l = cfg.gru_units
        if cfg.attention:
            self.att_context = nn.Linear(cfg.d_s + cfg.d_d + cfg.memory, cfg.attention_hidden)
            self.att_token = nn.Linear(2 * d_l, cfg.attention_hidden, bias=False)
            self.att_score = nn.Linear(cfg.attention_hidden, 1)
        self.cell = nn.GRUCell(cfg.d_s + cfg.d_d + d_l + PREV_ACTIONS + 1, cfg.memory)
        self.policy = nn.Sequential(nn.Linear(cfg.memory + d_l, cfg.policy_hidden), nn.ELU(),
                                    nn.Linear(cfg.policy_hidden, 3))
        # training only: the memory's reading of how far along the direction the robot is
        self.stage_head = nn.Linear(cfg.memory, cfg.stages) if cfg.stages else None

    # -- pieces ---------------------------------------------------------------------------------
    def encode_views(self, semantic: torch.Tensor, depth: torch.Tensor) -> torch.Tensor:
        """``[v_S, v_D]`` [N, d_S + d_D] of views [N, H, W]."""
        return torch.cat([self.towers.encode_semantic(semantic), self.towers.encode_depth(depth)], dim=1)

    def encode_words(self, tokens: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """For token rows [U, L]: outputs ``o`` [U, T, 2 d_L], final states ``[h_F, h_B]`` [U, 2 d_L] and
        the real-token mask [U, T] (:meth:`agents.follownet.FollowNet.encode_instruction`)."""
        outputs, final, mask = self.towers.encode_instruction(tokens)
        return outputs, final, mask

    def language(self, views: torch.Tensor, memory: torch.Tensor, words: tuple[torch.Tensor, ...],
                 token_part: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor | None]:
        """``v_L`` [B, d_L] and the attention weights [B, T] (None without attention) for one step."""
        outputs, final, mask = words
        act = self.towers.act
        if not self.config.attention:
            return act(self.towers.lang_fc(final)), None
        hidden = act(self.att_context(torch.cat([views, memory], dim=1)).unsqueeze(1) + token_part)
        scores = self.att_score(hidden).squeeze(2).masked_fill(~mask, float("-inf"))
        alpha = torch.softmax(scores, dim=1)
        v_a = torch.bmm(alpha.unsqueeze(1), outputs).squeeze(1)
        return act(self.towers.lang_fc(v_a)), alpha

    def step(self, views: torch.Tensor, memory: torch.Tensor, words: tuple[torch.Tensor, ...],
             token_part: torch.Tensor | None, prev_action: torch.Tensor, bump: torch.Tensor
             ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """One time step for B robots: ``(logits [B, 3], new memory [B, M], attention [B, T] or None)``.

        ``words`` and ``token_part`` are per robot (already indexed); ``prev_action`` int64 [B] in
        0..3 (0: none, 1 + action otherwise); ``bump`` float [B] (1.0 when the last forward did not move).
        """
        v_l, alpha = self.language(views, memory, words, token_part)
        x = torch.cat([views, v_l, F.one_hot(prev_action, PREV_ACTIONS).to(views.dtype), bump.unsqueeze(1)], dim=1)
        memory = self.cell(x, memory)
        return self.policy(torch.cat([memory, v_l], dim=1)), memory, alpha

    def token_part(self, outputs: torch.Tensor) -> torch.Tensor | None:
        """``att_token(o)`` [U, T, hidden], the attention's per-token half (None without attention)."""
        return self.att_token(outputs) if self.config.attention else None

    # -- whole episodes -------------------------------------------------------------------------
    def forward_sequences(self, views: torch.Tensor, tokens: torch.Tensor, prev_action: torch.Tensor,
                          bump: torch.Tensor, memories: bool = False) -> Any:
        """Logits [E, T, 3] of E episodes padded to T steps (with ``memories``, also the memory after
        each step [E, T, M], as a pair).

        ``views`` [E, T, d_S + d_D] (from :meth:`encode_views`, padding rows arbitrary), ``tokens``
        [E, L] (each episode's direction), ``prev_action`` int64 [E, T], ``bump`` float [E, T]. The
        memory starts at zero for every episode; padded steps come after an episode's last and so never
        reach its real steps.
        """
        unique, inverse = torch.unique(tokens, dim=0, return_inverse=True)
        outputs, final, mask = self.encode_words(unique)
        part = self.token_part(outputs)
        words = (outputs[inverse], final[inverse], mask[inverse])
        part = None if part is None else part[inverse]
        memory = views.new_zeros(views.shape[0], self.config.memory)
        logits, states = [], []
        for t in range(views.shape[1]):
            out, memory, _ = self.step(views[:, t], memory, words, part, prev_action[:, t], bump[:, t])
            logits.append(out)
            states.append(memory)
        if memories:
            return torch.stack(logits, dim=1), torch.stack(states, dim=1)
        return torch.stack(logits, dim=1)


# -- bumps from the views alone ------------------------------------------------------------------
def bumped(prev_semantic: np.ndarray, prev_depth: np.ndarray, semantic: np.ndarray, depth: np.ndarray,
           last_action: np.ndarray, robot_class: int | None = None) -> np.ndarray:
    """Whether each robot's last action was a forward that did not move it, from its views alone.

    Arrays are batched [B, H, W] (``last_action`` [B], -1 for none). The static views are a pure
    function of the pose, so a bump leaves every pixel that shows no robot in either view exactly as
    it was; a move of one node changes some (a wall ahead comes 1 m nearer, a door frame passes by).
    Other robots change only their own pixels and what they uncover, which are left out. A forward
    along a corridor whose end lies beyond the camera's range can look like a bump: the views alone
    cannot tell them apart.
    """
    from envs.world.catalog import ROBOT

    robot = ROBOT if robot_class is None else robot_class
    forward = np.asarray(last_action) == FORWARD
    out = np.zeros(forward.shape, dtype=bool)
    if not forward.any():
        return out
    idx = np.flatnonzero(forward)
    s0, s1 = prev_semantic[idx], semantic[idx]
    changed = (s0 != robot) & (s1 != robot) & ((s0 != s1) | (prev_depth[idx] != depth[idx]))
    out[idx] = ~changed.reshape(idx.size, -1).any(1)
    return out


# -- checkpoints ---------------------------------------------------------------------------------
def save_il_checkpoint(path: str | Path, model: RecurrentFollowNet, vocabulary: list[str],
                       metadata: dict[str, Any] | None = None) -> None:
    """Write ``model`` (config, weights, vocabulary, metadata) loadable with ``weights_only=True``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = {"format": IL_CHECKPOINT_FORMAT, "config": model.config.to_dict(),
            "state_dict": {k: v.detach().clone() for k, v in model.state_dict().items()},
            "vocabulary": list(vocabulary), "metadata": dict(metadata or {})}
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(data, tmp)
    tmp.replace(path)


def load_il_checkpoint(path: str | Path) -> tuple[RecurrentFollowNet, dict[str, Any]]:
    """The model at ``path`` (eval mode) and the checkpoint dict."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no imitation checkpoint at {path}")
    data = torch.load(path, map_location="cpu", weights_only=True)
    if data.get("format") != IL_CHECKPOINT_FORMAT:
        raise ValueError(f"{path} is not a recurrent FollowNet checkpoint (format {data.get('format')!r}, "
                         f"expected {IL_CHECKPOINT_FORMAT!r})")
    model = RecurrentFollowNet(ILConfig.from_dict(data["config"]))
    model.load_state_dict(data["state_dict"])
    model.eval()
    return model, data


def is_il_checkpoint(path: str | Path) -> bool:
    """Whether ``path`` holds a checkpoint of :func:`save_il_checkpoint` (not an ``agents.train`` one)."""
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception:  # noqa: BLE001  (not a torch file: the caller's own loader says what is wrong)
        return False
    return isinstance(data, dict) and data.get("format") == IL_CHECKPOINT_FORMAT


def il_checkpoint_file(agent: str, seed: int) -> str:
    """``<agent>-s<seed>.pt`` in :data:`agents.follownet.CHECKPOINT_DIR` (``follownet-il-s0.pt``)."""
    return f"{agent}-s{int(seed)}.pt"


# -- the agent -----------------------------------------------------------------------------------
class RecurrentAgent:
    """A recurrent FollowNet policy implementing the agent contract; greedy, deterministic.

    Per robot it keeps the memory, the encoded direction, the previous action and view (for
    :func:`bumped`), the count of bumps since it last moved and a generator seeded by the episode
    (:func:`agents.base.episode_rng`); :meth:`reset` clears them for the robots whose episode
    begins. All robots of one :meth:`act` call go through one batched step. With ``deadlock_rule``
    (default) the network's greedy action passes through :meth:`rule`, which is part of the
    registered agents' policy: after two bumps since the robot last moved a forward into a wall
    becomes the better turn, and one into another robot (two robots facing each other in a
    corridor) backs off or holds by a draw. ``last_attention`` holds each robot's attention weights
    of the last step (attention models).
    """

    #: The deadlock rule's chance of backing off when blocked by a robot, and its longest retreat (nodes).
    BACK_OFF = 0.5
    RETREAT = 3
    #: Count the bumps since the robot last moved (True: the registered rule), or in a row (False: a
    #: turn starts the count again; the ablation of docs/results.md). See :meth:`rule`.
    SINCE_MOVE = True
    #: The views' rule of thumb for "the next node is free": metres of depth straight ahead.
    FREE_DEPTH = 1.2

    def __init__(self, checkpoint: str | Path | None = None, model: RecurrentFollowNet | None = None,
                 deadlock_rule: bool = True, name: str | None = None, shipped_vocabulary: bool = False,
                 seed: int = 0) -> None:
        if model is None:
            if checkpoint is None:
                raise ValueError("RecurrentAgent needs a checkpoint path or a model")
            model, data = load_il_checkpoint(checkpoint)
            self.vocabulary: list[str] | None = data["vocabulary"]
            self.metadata: dict[str, Any] = data.get("metadata", {})
            if shipped_vocabulary:
                from envs.language import load_vocabulary

                if tuple(self.vocabulary) != tuple(load_vocabulary().tokens):
                    raise ValueError(f"checkpoint {checkpoint}: its vocabulary ({len(self.vocabulary)} tokens) is not "
                                     "the shipped one (envs/data/vocab.txt)")
        else:
            self.vocabulary, self.metadata = None, {}
        self.model = model.eval()
        self.deadlock_rule = bool(deadlock_rule)
        self.seed = int(seed)  # the draws' seed outside the evaluator (which gives each episode its own)
        base = "follownet-il" if self.model.config.attention else "no-attention-il"
        self.name = name or (base if self.deadlock_rule else f"{base}-norule")
        self._state: dict[str, dict[str, Any]] = {}
        self.last_attention: dict[str, np.ndarray] = {}

    @staticmethod
    def _fresh() -> dict[str, Any]:
        """A robot's state at its episode's start: no memory or words yet (set at its first act), no
        previous action, view or bumps."""
        return {"memory": None, "words": None, "prev": -1, "bumps": 0, "bumped": False, "view": None, "rng": None,
                "retreat": None}

    def reset(self, infos: dict[str, dict]) -> None:
        """Start a fresh memory for every robot in ``infos`` (its direction is read at its first act)."""
        for robot_id, info in infos.items():
            self._state[robot_id] = self._fresh()
            self._state[robot_id]["rng"] = episode_rng(self.seed, info, robot_id)

    def act(self, observations: dict[str, dict[str, np.ndarray]]) -> dict[str, int]:
        """One greedy action per robot in ``observations``."""
        if not observations:
            return {}
        ids = list(observations)
        for robot_id in ids:
            if robot_id not in self._state:  # act without reset (outside the evaluator): a fresh episode
                self.reset({robot_id: {}})
        states = [self._state[r] for r in ids]
        semantic = np.stack([observations[r]["semantic"] for r in ids])
        depth = np.stack([observations[r]["depth"] for r in ids]).astype(np.float32, copy=False)
        # The network sees depth rounded to float16, as the training data stores it; bumps compare
        # the views as the env gives them.
        net_depth = depth.astype(np.float16).astype(np.float32)
        prev = np.array([s["prev"] for s in states], dtype=np.int64)
        bump = np.zeros(len(ids), dtype=bool)
        seen = [i for i, s in enumerate(states) if s["view"] is not None]
        if seen:
            prev_sem = np.stack([states[i]["view"][0] for i in seen])
            prev_dep = np.stack([states[i]["view"][1] for i in seen])
            bump[seen] = bumped(prev_sem, prev_dep, semantic[seen], depth[seen], prev[seen])
        cfg = self.model.config
        with torch.inference_mode():
            fresh = [i for i, s in enumerate(states) if s["words"] is None]
            if fresh:
                rows = torch.from_numpy(np.stack([observations[ids[i]]["instruction"] for i in fresh]).astype(np.int64))
                outputs, final, mask = self.model.encode_words(rows)
                part = self.model.token_part(outputs)
                for j, i in enumerate(fresh):
                    length = int(mask[j].sum())
                    states[i]["words"] = (outputs[j, :length], final[j], None if part is None else part[j, :length])
                    states[i]["memory"] = torch.zeros(cfg.memory)
            longest = max(s["words"][0].shape[0] for s in states)
            outputs = torch.zeros(len(ids), longest, 2 * cfg.gru_units)
            mask = torch.zeros(len(ids), longest, dtype=torch.bool)
            part = torch.zeros(len(ids), longest, cfg.attention_hidden) if cfg.attention else None
            for i, s in enumerate(states):
                o, _, p = s["words"]
                outputs[i, : o.shape[0]] = o
                mask[i, : o.shape[0]] = True
                if part is not None:
                    part[i, : p.shape[0]] = p
            final = torch.stack([s["words"][1] for s in states])
            memory = torch.stack([s["memory"] for s in states])
            views = self.model.encode_views(torch.from_numpy(semantic), torch.from_numpy(net_depth))
            previous, bumps = torch.from_numpy(prev + 1), torch.from_numpy(bump.astype(np.float32))
            logits, memory, alpha = self.model.step(views, memory, (outputs, final, mask), part, previous, bumps)
        logits_np = logits.numpy()
        actions = logits_np.argmax(1)
        if self.deadlock_rule:
            robot_ahead, free_ahead = self.ahead(semantic, depth)
        out: dict[str, int] = {}
        for i, (robot_id, s) in enumerate(zip(ids, states)):
            if bump[i]:
                s["bumps"] += 1
            elif s["prev"] == FORWARD or not self.SINCE_MOVE:
                s["bumps"] = 0
            s["bumped"] = bool(bump[i])
            action = int(actions[i])
            if self.deadlock_rule:
                action = self.rule(s, logits_np[i], action, bool(robot_ahead[i]), bool(free_ahead[i]))
            s["memory"] = memory[i].clone()
            s["prev"] = action
            s["view"] = (semantic[i].copy(), depth[i].copy())
            out[robot_id] = action
        self.last_attention = {} if alpha is None else {r: alpha[i].numpy().copy() for i, r in enumerate(ids)}
        return out


    @classmethod
    def ahead(cls, semantic: np.ndarray, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per robot of the batch [B, H, W]: whether another robot is in sight straight ahead (its
        pixels in the four middle columns, at any distance), and whether the next node is free (the
        middle of the depth image beyond :data:`FREE_DEPTH`, and no robot in sight ahead)."""
        from envs.world.catalog import ROBOT

        _, h, w = semantic.shape
        mid = slice(w // 2 - 2, w // 2 + 2)
        robot = (semantic[:, :, mid] == ROBOT).reshape(len(semantic), -1).any(1)
        free = depth[:, h // 2 - 2: h // 2 + 2, mid].reshape(len(depth), -1).min(1) > cls.FREE_DEPTH
        return robot, free & ~robot

    def rule(self, state: dict[str, Any], logits: np.ndarray, action: int, robot_ahead: bool = False,
             free_ahead: bool = True) -> int:
        """The deadlock rule, part of the registered agents' policy (``-norule``: the network alone).

        - ``state["bumps"]`` counts the bumps since the robot last moved (:attr:`SINCE_MOVE`; a turn
          keeps the count), which catches the loops where robots in a knot bump, turn away and turn
          back, never bumping twice in a row. With ``SINCE_MOVE = False`` (the ablation) it counts
          them in a row: a turn starts it again.
        - After two, a forward into a wall or furniture becomes the turn with the larger logit.
        - A forward towards a node that looks free stands unless the robot bumped at the step before
          with the node still free ahead (another robot claims it at the same steps): then it waits
          (the better turn) with chance :data:`BACK_OFF`, by a draw. (With the count in a row such a
          forward becomes the turn, as into a wall.)
        - A forward into another robot after two bumps draws from the episode's generator:
          with chance :data:`BACK_OFF` the robot backs off (it turns the better way until the next
          node is free, at most three turns, then moves forward 1 to :data:`RETREAT` nodes, drawn),
          else it holds (the forward stands: it waits, facing the other robot). Two robots that
          block each other in a corridor behave alike, so only a draw can tell which one leaves.
        """
        retreat = state.get("retreat")
        if retreat is not None:
            if not free_ahead:
                if retreat["turns"] >= 3:  # boxed in: back to the network
                    state["retreat"] = None
                    return action
                retreat["turns"] += 1
                return retreat["turn"]
            retreat["steps"] -= 1
            if retreat["steps"] <= 0:
                state["retreat"] = None
            return FORWARD
        if action != FORWARD or state["bumps"] < 2:
            return action
        turn = LEFT if logits[LEFT] >= logits[RIGHT] else RIGHT
        rng = state["rng"]  # the episode's, set by reset (act resets a robot it has not seen)
        if not robot_ahead:
            if not self.SINCE_MOVE or not free_ahead:
                return turn
            if not state["bumped"]:  # turned towards a free node: try it
                return action
            # bumped with the node ahead free: another robot claims it each time; a draw says who waits
            return turn if rng.random() < self.BACK_OFF else action
        if rng.random() < self.BACK_OFF:
            state["retreat"] = {"turn": turn, "turns": 1, "steps": int(rng.integers(1, self.RETREAT + 1))}
            return turn
        return FORWARD


def _shipped(agent: str, seed: int) -> Path:
    from agents import follownet  # read when called: tests point CHECKPOINT_DIR elsewhere

    return Path(follownet.CHECKPOINT_DIR) / il_checkpoint_file(agent, seed)


def follownet_il(checkpoint: str | Path | None = None, seed: int = 0) -> RecurrentAgent:
    """The shipped ``follownet-il`` (agents/checkpoints/follownet-il-s0.pt unless ``checkpoint``)."""
    return RecurrentAgent(checkpoint or _shipped("follownet-il", 0), shipped_vocabulary=True)


def no_attention_il(checkpoint: str | Path | None = None, seed: int = 0) -> RecurrentAgent:
    """The shipped ``no-attention-il`` (agents/checkpoints/no-attention-il-s0.pt unless ``checkpoint``)."""
    return RecurrentAgent(checkpoint or _shipped("no-attention-il", 0), shipped_vocabulary=True)


def follownet_il_norule(checkpoint: str | Path | None = None, seed: int = 0) -> RecurrentAgent:
    """``follownet-il`` without the deadlock rule: the network alone."""
    return RecurrentAgent(checkpoint or _shipped("follownet-il", 0), deadlock_rule=False, shipped_vocabulary=True)


def no_attention_il_norule(checkpoint: str | Path | None = None, seed: int = 0) -> RecurrentAgent:
    """``no-attention-il`` without the deadlock rule."""
    return RecurrentAgent(checkpoint or _shipped("no-attention-il", 0), deadlock_rule=False, shipped_vocabulary=True)


def describe(model: RecurrentFollowNet) -> str:
    """One line: the variant and its parameter count."""
    kind = "attention" if model.config.attention else "no-attention"
    return f"recurrent FollowNet ({kind}, memory {model.config.memory}): {count_parameters(model):,} parameters"
