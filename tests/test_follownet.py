"""FollowNet and the no-attention baseline: shapes, attention, exact shortcuts, checkpoints, agent."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
import torch
from torch.nn import functional as F

from agents.follownet import (
    FollowNet,
    FollowNetAgent,
    ModelConfig,
    count_parameters,
    dqn_q_values,
    encode_instructions,
    load_checkpoint,
    save_checkpoint,
)

VOCAB, CLASSES, B, L = 40, 29, 12, 64


def _batch(seed: int = 0, rows: int = 4):
    """B observations sharing ``rows`` distinct directions of different lengths (left-aligned)."""
    g = torch.Generator().manual_seed(seed)
    semantic = torch.randint(0, CLASSES, (B, 32, 32), generator=g, dtype=torch.uint8)
    depth = torch.rand(B, 32, 32, generator=g) * 10
    table = torch.zeros(rows, L, dtype=torch.long)
    for r in range(rows):
        n = 3 + 5 * r
        table[r, :n] = torch.randint(1, VOCAB, (n,), generator=g)
    inverse = torch.arange(B) % rows
    return semantic, depth, table[inverse], table, inverse


def _model(attention: bool = True, seed: int = 0) -> FollowNet:
    torch.manual_seed(seed)
    return FollowNet(VOCAB, CLASSES, attention=attention)


@pytest.mark.parametrize("attention", [True, False])
def test_output_shapes_and_parameter_count(attention):
    model = _model(attention)
    semantic, depth, instruction, _, _ = _batch()
    q, alpha = model(semantic, depth, instruction, return_attention=True)
    assert q.shape == (B, 3) and q.dtype == torch.float32
    if attention:
        assert alpha.shape == (B, L)
        assert model.last_attention.shape == (B, L)
    else:
        assert alpha is None and model.last_attention is None
    # Two 2704 -> 32 fully connected layers dominate: 16 x 13 x 13 features after the convolutions.
    assert model.sem_fc.in_features == 16 * 13 * 13
    assert 150_000 < count_parameters(model) < 250_000


def test_attention_sums_to_one_over_real_tokens_and_is_zero_on_padding():
    model = _model()
    semantic, depth, instruction, _, _ = _batch()
    _, alpha = model(semantic, depth, instruction, return_attention=True)
    real = instruction != 0
    torch.testing.assert_close(alpha.sum(1), torch.ones(B))
    assert torch.all(alpha[~real] == 0)
    assert torch.all(alpha[real] > 0)


@pytest.mark.parametrize("attention", [True, False])
def test_padding_does_not_change_q(attention):
    model = _model(attention)
    semantic, depth, instruction, _, _ = _batch()
    q = model(semantic, depth, instruction)
    longest = int((instruction != 0).sum(1).max())
    shorter = instruction[:, :longest]  # less padding
    longer = F.pad(instruction, (0, 30))  # more padding
    torch.testing.assert_close(model(semantic, depth, shorter), q, rtol=0, atol=1e-6)
    torch.testing.assert_close(model(semantic, depth, longer), q, rtol=0, atol=1e-6)
    # A row's values do not depend on which other (longer or shorter) rows share its batch.
    alone = model(semantic[:1], depth[:1], instruction[:1])
    torch.testing.assert_close(alone, q[:1], rtol=0, atol=1e-6)
    # The reference nn.GRU on packed sequences agrees too.
    torch.testing.assert_close(model(semantic, depth, longer, naive=True), q, rtol=0, atol=1e-6)


def test_padding_matters_when_it_is_a_word():
    """Guard against a mask that ignores everything: changing a real token changes Q."""
    model = _model()
    semantic, depth, instruction, _, _ = _batch()
    changed = instruction.clone()
    changed[:, 0] = torch.where(changed[:, 0] == 5, 6, 5)
    assert not torch.allclose(model(semantic, depth, changed), model(semantic, depth, instruction))


def test_embedding_lookup_equals_one_hot_conv_exactly():
    model = _model()
    semantic, _, _, _, _ = _batch()
    ids = semantic.long()
    onehot = F.one_hot(ids, CLASSES).permute(0, 3, 1, 2).float()
    reference = model.sem_conv1(onehot)
    table = (model.sem_conv1.weight[:, :, 0, 0].t() + model.sem_conv1.bias).contiguous()
    lookup = F.embedding(ids, table).permute(0, 3, 1, 2)
    assert torch.equal(lookup, reference)
    torch.testing.assert_close(
        model.encode_semantic(semantic), model.encode_semantic(semantic, naive=True), rtol=0, atol=1e-6
    )


def test_the_towers_channel_counts_are_options_with_the_papers_as_default():
    paper = _model()
    assert [m.out_channels for m in (paper.sem_conv1, paper.sem_conv2, paper.sem_conv3)] == [3, 8, 16]
    assert [m.out_channels for m in (paper.depth_conv1, paper.depth_conv2)] == [8, 16]
    torch.manual_seed(0)
    wide = FollowNet(VOCAB, CLASSES, class_channels=7, conv_channels=(10, 12))
    assert [m.out_channels for m in (wide.sem_conv1, wide.sem_conv2, wide.sem_conv3)] == [7, 10, 12]
    assert [m.out_channels for m in (wide.depth_conv1, wide.depth_conv2)] == [10, 12]
    semantic, depth, instruction, _, _ = _batch()
    assert wide(semantic, depth, instruction).shape == (B, 3)
    # the class lookup stays the one-hot convolution at any width
    torch.testing.assert_close(wide.encode_semantic(semantic), wide.encode_semantic(semantic, naive=True),
                               rtol=0, atol=1e-6)
    assert ModelConfig.from_dict(wide.config.to_dict()) == wide.config
    old = paper.config.to_dict()
    del old["class_channels"], old["conv_channels"]  # a checkpoint older than the fields
    assert ModelConfig.from_dict(old) == paper.config
    with pytest.raises(ValueError, match="conv_channels must be positive"):
        FollowNet(VOCAB, CLASSES, conv_channels=(0, 16))


@pytest.mark.parametrize("attention", [True, False])
def test_unique_encoding_equals_per_row_encoding_values_and_gradients(attention):
    model = _model(attention)
    semantic, depth, instruction, _, _ = _batch(rows=3)
    q_fast = model(semantic, depth, instruction)
    grads = torch.autograd.grad(q_fast.square().sum(), list(model.parameters()), allow_unused=True)
    q_naive = model(semantic, depth, instruction, naive=True)
    grads_naive = torch.autograd.grad(q_naive.square().sum(), list(model.parameters()), allow_unused=True)
    torch.testing.assert_close(q_fast, q_naive, rtol=0, atol=1e-6)
    for (name, _), g, g_ref in zip(model.named_parameters(), grads, grads_naive):
        assert (g is None) == (g_ref is None), name
        if g is not None:
            torch.testing.assert_close(g, g_ref, rtol=1e-4, atol=1e-6, msg=name)


def test_stacked_gru_matches_torch_gru_outputs_and_final_states():
    model = _model()
    _, _, _, table, _ = _batch(rows=4)
    outputs, final, mask = encode_instructions([model], table)[0]
    ref_out, ref_final, ref_mask = model.encode_instruction(table)
    assert torch.equal(mask, ref_mask)
    torch.testing.assert_close(outputs, ref_out, rtol=0, atol=1e-6)
    torch.testing.assert_close(final, ref_final, rtol=0, atol=1e-6)


def test_fused_online_target_values_equal_separate_calls():
    online, target = _model(seed=0), _model(seed=1)
    semantic, depth, instruction, table, inverse = _batch()
    next_semantic, next_depth, _, _, _ = _batch(seed=5)
    batch = dict(
        semantic=semantic, depth=depth, next_semantic=next_semantic, next_depth=next_depth,
        tokens=table, inverse=inverse,
    )
    q, q_next = dqn_q_values(online, target, batch)
    torch.testing.assert_close(q, online(semantic, depth, instruction), rtol=0, atol=1e-6)
    torch.testing.assert_close(q_next, target(next_semantic, next_depth, instruction), rtol=0, atol=1e-6)
    assert q.requires_grad and not q_next.requires_grad
    q.sum().backward()
    assert all(p.grad is None for p in target.parameters())
    assert online.sem_fc.weight.grad is not None and online.gru.weight_hh_l0.grad is not None


def test_empty_instruction_row_is_finite():
    model = _model()
    semantic, depth, instruction, _, _ = _batch()
    instruction[0] = 0  # an idle slot's blank observation
    q, alpha = model(semantic, depth, instruction, return_attention=True)
    assert torch.isfinite(q).all() and torch.isfinite(alpha).all()


@pytest.mark.parametrize("attention", [True, False])
def test_checkpoint_round_trip_gives_identical_q(tmp_path, attention):
    model = _model(attention)
    vocabulary = ["<pad>", "<unk>"] + [f"w{i}" for i in range(VOCAB - 2)]
    path = tmp_path / "model.pt"
    save_checkpoint(path, model, vocabulary, {"env_steps": 123, "split": "toy"})
    raw = torch.load(path, weights_only=True)
    assert raw["vocabulary"] == vocabulary and raw["metadata"]["env_steps"] == 123
    loaded, data = load_checkpoint(path)
    semantic, depth, instruction, _, _ = _batch()
    assert torch.equal(loaded(semantic, depth, instruction), model(semantic, depth, instruction))
    assert loaded.config == model.config
    assert path.stat().st_size < 1_000_000


def test_a_checkpoint_save_killed_midway_leaves_the_previous_file(tmp_path, monkeypatch):
    model = _model()
    vocabulary = ["<pad>", "<unk>"] + [f"w{i}" for i in range(VOCAB - 2)]
    path = tmp_path / "model.pt"
    save_checkpoint(path, model, vocabulary, {"env_steps": 1})

    def dies_midway(obj, f):
        Path(f).write_bytes(b"half a checkpoint")
        raise KeyboardInterrupt

    monkeypatch.setattr(torch, "save", dies_midway)
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(path, model, vocabulary, {"env_steps": 2})
    monkeypatch.undo()
    assert torch.load(path, weights_only=True)["metadata"]["env_steps"] == 1


def test_checkpoint_vocabulary_must_match(tmp_path):
    with pytest.raises(ValueError, match="vocabulary"):
        save_checkpoint(tmp_path / "x.pt", _model(), ["<pad>", "<unk>"])


def test_agent_acts_greedily_for_every_robot(tmp_path):
    model = _model()
    vocabulary = ["<pad>", "<unk>"] + [f"w{i}" for i in range(VOCAB - 2)]
    save_checkpoint(tmp_path / "m.pt", model, vocabulary)
    agent = FollowNetAgent(tmp_path / "m.pt", epsilon=0.0)
    semantic, depth, instruction, _, _ = _batch()
    ids = [f"h{i // 4}/robot_{i % 4}" for i in range(B)]
    obs = {
        r: {"semantic": semantic[i].numpy(), "depth": depth[i].numpy(), "instruction": instruction[i].numpy()}
        for i, r in enumerate(ids)
    }
    agent.reset({r: {"direction": "x"} for r in ids})
    actions = agent.act(obs)
    expected = model(semantic, depth, instruction).argmax(1).tolist()
    assert actions == {r: expected[i] for i, r in enumerate(ids)}
    assert all(type(a) is int for a in actions.values())
    assert set(agent.last_attention) == set(ids)
    np.testing.assert_allclose(agent.last_attention[ids[0]].sum(), 1.0, rtol=1e-5)
    # Later steps reuse the round's cached direction encodings: same actions, same attention.
    _, alpha = model(semantic, depth, instruction, return_attention=True)
    some = ids[::-2]
    again = agent.act({r: obs[r] for r in some})
    assert again == {r: actions[r] for r in some}
    for r in some:
        np.testing.assert_allclose(agent.last_attention[r], alpha[ids.index(r)].detach().numpy(), rtol=1e-5, atol=1e-6)
    assert agent.act({}) == {}


def test_agent_explores_with_epsilon_from_per_episode_generators(tmp_path):
    model = _model()
    vocabulary = ["<pad>", "<unk>"] + [f"w{i}" for i in range(VOCAB - 2)]
    save_checkpoint(tmp_path / "m.pt", model, vocabulary)
    semantic, depth, instruction, _, _ = _batch()
    greedy = model(semantic, depth, instruction).argmax(1).tolist()
    obs = [{"semantic": semantic[i].numpy(), "depth": depth[i].numpy(), "instruction": instruction[i].numpy()}
           for i in range(B)]

    def play(agent, order, steps=40):
        """Actions per episode over ``steps`` steps, robots presented in ``order`` (robot i plays episode i)."""
        agent.reset({f"r{i}": {"episode_id": i} for i in order})
        out = {i: [] for i in order}
        for _ in range(steps):
            acts = agent.act({f"r{i}": obs[i] for i in order})
            for i in order:
                out[i].append(acts[f"r{i}"])
        return out

    default = play(FollowNetAgent(tmp_path / "m.pt"), range(B))
    assert FollowNetAgent(tmp_path / "m.pt").epsilon == 0.05
    moves = np.array([default[i] for i in range(B)])
    off_greedy = (moves != np.array(greedy)[:, None]).mean()
    assert 0.005 < off_greedy < 0.1  # about epsilon * 2/3 of the actions differ from the greedy ones
    # The draws depend on (seed, episode) only: another batching order gives the same actions.
    assert play(FollowNetAgent(tmp_path / "m.pt"), list(range(B))[::-1]) == default
    assert play(FollowNetAgent(tmp_path / "m.pt", seed=1), range(B)) != default
    uniform = np.array(list(play(FollowNetAgent(tmp_path / "m.pt", epsilon=1.0), range(B)).values()))
    assert set(np.unique(uniform)) == {0, 1, 2}
    with pytest.raises(ValueError, match="epsilon"):
        FollowNetAgent(tmp_path / "m.pt", epsilon=1.5)


def test_deepcopy_target_is_independent():
    online = _model()
    target = copy.deepcopy(online)
    with torch.no_grad():
        online.sem_fc.weight.add_(1.0)
    assert not torch.equal(online.sem_fc.weight, target.sem_fc.weight)


@pytest.mark.parametrize("d", [1, 2, 4])  # one direction, a bidirectional GRU, online + target
def test_compiled_and_torch_gru_loops_agree(d):
    from agents.follownet import _StackedGRU, _extension

    if _extension() is None:
        pytest.skip("no C++ toolchain: only the torch loops are used")
    g = torch.Generator().manual_seed(3)
    t_len, u, e, h = 11, 5, 7, 6
    inputs = [torch.randn(d, t_len, u, e, generator=g), 0.3 * torch.randn(d, 3 * h, e, generator=g),
              0.1 * torch.randn(d, 3 * h, generator=g), 0.3 * torch.randn(d, 3 * h, h, generator=g),
              0.1 * torch.randn(d, 3 * h, generator=g)]
    weight = torch.randn(t_len, u, d, h, generator=g)
    results = []
    for compiled in (False, True):
        leaves = [t.clone().requires_grad_(True) for t in inputs]
        out = _StackedGRU.apply(*leaves, compiled)
        (out * weight).sum().backward()
        results.append((out.detach(), [t.grad for t in leaves]))
    torch.testing.assert_close(results[0][0], results[1][0], rtol=0, atol=1e-6)
    for a, b in zip(results[0][1], results[1][1]):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-5)


def test_a_stale_build_lock_left_by_a_killed_build_does_not_hang_the_next():
    """torch's build lock outlives a process killed mid-build, and torch takes it even to load an
    up-to-date build: without the flock guard, every later process would wait on it forever."""
    import subprocess
    import sys

    fcntl = pytest.importorskip("fcntl")
    from agents.follownet import _extension, extension_build_directory

    if _extension() is None:
        pytest.skip("no C++ toolchain: only the torch loops are used")
    build_dir = extension_build_directory()
    stale = build_dir / "lock"
    with open(build_dir / "build.flock", "w") as guard:  # as a builder would: no one else is in the folder
        fcntl.flock(guard, fcntl.LOCK_EX)
        stale.write_text("")  # what a build killed mid-way leaves
    code = "from agents.follownet import _extension; assert _extension() is not None, 'no extension'"
    try:
        subprocess.run([sys.executable, "-c", code], timeout=120, check=True)  # a load, no build
        assert not stale.exists()
    finally:
        stale.unlink(missing_ok=True)


def test_a_checkpoint_with_another_vocabulary_is_refused(tmp_path):
    from agents.follownet import FollowNet, FollowNetAgent, save_checkpoint
    from envs.world.catalog import NUM_CLASSES
    from envs.language import load_vocabulary

    tokens = list(load_vocabulary().tokens)[:-1] + ["zebra"]
    save_checkpoint(tmp_path / "odd.pt", FollowNet(len(tokens), NUM_CLASSES), tokens)
    with pytest.raises(ValueError, match="odd.pt: its vocabulary .* is not the shipped one"):
        FollowNetAgent(tmp_path / "odd.pt", shipped_vocabulary=True)
    assert FollowNetAgent(tmp_path / "odd.pt").vocabulary == tokens  # a user's own vocabulary, unchecked
