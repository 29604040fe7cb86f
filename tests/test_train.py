"""The DQN trainer: arguments, replay buffer, the fast update, exact resume, and learning (slow)."""

from __future__ import annotations

import copy
import csv
import dataclasses
import re
import shutil
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
import torch

from agents.follownet import FollowNet, LanguageCache, load_checkpoint
from agents.replay import ReplayBuffer
from agents.runs import ResumeRefused, load_training_state
from agents.train import (
    Args,
    evaluate,
    linear_schedule,
    naive_td_update,
    parse_args,
    td_update,
    train,
    training_split,
)
from helpers import fixture_split


def test_args_parse_and_defaults():
    args = parse_args(["--agent", "no-attention", "--total-steps", "1000", "--no-progress"])
    assert args.agent == "no-attention" and args.total_steps == 1000 and args.progress is False
    assert args.learning_rate == pytest.approx(1.70974e-4) and args.gamma == pytest.approx(0.990022)
    assert args.eval_split == "paper-novel-v0" and args.out == "runs/no-attention-paper-train-v0-s0"
    assert Args().total_steps == 2_500_000
    with pytest.raises(ValueError, match="--agent"):
        Args(agent="fancy")
    with pytest.raises(SystemExit):
        parse_args(["--help"])


def test_training_step_limit_is_twice_the_longest_route_within_the_split_limit():
    from envs.world.paths import value_table
    from agents.train import training_step_limit

    split = fixture_split()
    longest = max(value_table(split.house_of(e), split.direction_of(e).waypoints).distance(e.start)
                  for e in split.episodes)
    assert longest == 8  # the fixture's longest shortest route
    assert training_step_limit(dataclasses.replace(split, step_limit=40)) == 16  # twice it, under the split's 40
    assert training_step_limit(split) == split.step_limit == 12  # the split's own limit caps it
    assert training_step_limit(split, 7) == 7


def test_linear_schedule():
    assert linear_schedule(1.0, 0.05, 100, 0) == 1.0
    assert linear_schedule(1.0, 0.05, 100, 50) == pytest.approx(0.525)
    assert linear_schedule(1.0, 0.05, 100, 1000) == 0.05


def _obs(values, tokens=3, width=8):
    """Observations whose every pixel of slot b holds ``values[b]`` (so stored frames are recognisable)."""
    v = np.asarray(values)
    instr = np.zeros((len(v), width), np.int64)
    instr[:, :tokens] = 1 + (v[:, None] % 2)
    return {"semantic": np.broadcast_to(v[:, None, None] % 250, (len(v), 2, 2)).astype(np.uint8),
            "depth": np.broadcast_to(v[:, None, None] / 10, (len(v), 2, 2)).astype(np.float32),
            "instruction": instr}


def test_replay_links_next_observations_and_stores_finals():
    rb = ReplayBuffer(capacity=16, slots=2, image_shape=(2, 2), final_capacity=4)
    slots = np.array([0, 1])
    no = np.zeros(2, bool)
    rec0 = rb.add_observations(slots, _obs([10, 20]), np.array([0, 1]))
    # slot 0 continues, slot 1 is truncated (final obs 21)
    rb.add_outcomes(slots, rec0, np.array([0.5, 0.0]), no, np.array([False, True]), _obs([0, 21]))
    assert list(rb.valid[rec0]) == [False, True]  # slot 0 still waits for its next observation
    rec1 = rb.add_observations(slots, _obs([11, 30]), np.array([2, 0]))
    assert rb.valid[rec0[0]]
    # slot 0 terminates, slot 1 continues; then the boundary cuts slot 1 with obs 31
    rb.add_outcomes(slots, rec1, np.array([1.0, 0.0]), np.array([True, False]), no, _obs([0, 0]))
    rb.close_pending(_obs([40, 31]))
    batch = rb.gather(np.array([rec0[0], rec0[1], rec1[0], rec1[1]]))
    assert batch["semantic"][:, 0, 0].tolist() == [10, 20, 11, 30]
    assert batch["next_semantic"][:, 0, 0].tolist()[:2] == [11, 21]
    assert batch["next_semantic"][3, 0, 0] == 31
    assert batch["terminated"].tolist() == [0.0, 0.0, 1.0, 0.0]
    assert batch["reward"].tolist() == [0.5, 0.0, 1.0, 0.0]
    assert batch["action"].tolist() == [0, 1, 2, 0]
    torch.testing.assert_close(batch["next_depth"][1, 0, 0], torch.tensor(2.1), atol=1e-3, rtol=0)
    # directions: two distinct token rows, indexed back exactly
    rows = batch["tokens"][batch["inverse"]]
    assert rows[:, 0].tolist() == [1, 1, 2, 1]
    assert rb.pending.tolist() == [-1, -1]
    assert set(rb.sample(np.random.default_rng(0), 50).tolist()) <= set(np.nonzero(rb.valid)[0].tolist())


def test_replay_overwritten_final_invalidates_its_owner_and_state_round_trips():
    rb = ReplayBuffer(capacity=8, slots=1, image_shape=(2, 2), final_capacity=2)
    slot = np.array([0])
    recs = []
    for i in range(3):  # three truncated one-step episodes: the third final overwrites the first
        rec = rb.add_observations(slot, _obs([i]), np.array([1]))
        rb.add_outcomes(slot, rec, np.zeros(1), np.zeros(1, bool), np.ones(1, bool), _obs([100 + i]))
        recs.append(int(rec[0]))
    assert rb.valid[recs].tolist() == [False, True, True]
    other = ReplayBuffer(capacity=8, slots=1, image_shape=(2, 2), final_capacity=2)
    other.load_state(rb.state())
    idx = np.array(recs[1:])
    a, b = rb.gather(idx), other.gather(idx)
    for key in a:
        assert torch.equal(a[key], b[key]), key
    assert b["next_semantic"][:, 0, 0].tolist() == [101, 102]


def _filled_buffer_with_repeated_views():
    """Two robots walking 40 steps through 5 views, with truncations (finals) and a terminal."""
    rb = ReplayBuffer(capacity=64, slots=2, image_shape=(2, 2), final_capacity=8)
    slots = np.array([0, 1])
    for t in range(40):
        rec = rb.add_observations(slots, _obs([t % 5, (t + 2) % 5]), np.array([t % 3, (t + 1) % 3]))
        trunc = np.array([t % 7 == 6, t % 11 == 10])
        term = np.array([False, t == 25])
        rb.add_outcomes(slots, rec, np.array([0.05 * (t % 2), 0.0]), term, trunc & ~term, _obs([3, 4]))
    rb.close_pending(_obs([1, 2]))
    return rb


def test_replay_state_stores_each_distinct_view_once_and_restores_every_array():
    rb = _filled_buffer_with_repeated_views()
    state = rb.state()
    assert not {"semantic", "depth", "f_semantic", "f_depth"} & set(state)
    # 64 records and 8 final entries (all written, the rings wrapped), 5 distinct views: those of the walk
    assert len(state["views_semantic"]) == 5
    pairs = {(int(s[0, 0]), float(d[0, 0])) for s, d in zip(state["views_semantic"], state["views_depth"])}
    assert pairs == {(v, float(np.float16(v / 10))) for v in range(5)}
    other = ReplayBuffer(capacity=64, slots=2, image_shape=(2, 2), final_capacity=8)
    other.load_state(state)
    for name in ReplayBuffer.ARRAYS:
        assert np.array_equal(getattr(rb, name), getattr(other, name)), name
    assert (other.pos, other.size, other.f_pos) == (rb.pos, rb.size, rb.f_pos)
    idx = np.nonzero(rb.valid)[0]
    a, b = rb.gather(idx, 0.99, 3), other.gather(idx, 0.99, 3)
    for key in a:
        assert torch.equal(a[key], b[key]), key


def test_replay_state_of_a_partly_filled_buffer_keeps_the_never_written_rows():
    rb = ReplayBuffer(capacity=64, slots=2, image_shape=(2, 2), final_capacity=8)
    slots = np.array([0, 1])
    for t in range(3):
        rec = rb.add_observations(slots, _obs([7 + t, 9]), np.array([1, 2]))
        rb.add_outcomes(slots, rec, np.zeros(2), np.zeros(2, bool), np.array([False, t == 1]), _obs([5, 6]))
    state = rb.state()
    # in order of first appearance: the records' views 7, 9, 8, the zeros of the records never
    # written, then robot 1's final view 6
    assert [int(v[0, 0]) for v in state["views_semantic"]] == [7, 9, 8, 0, 6]
    other = ReplayBuffer(capacity=64, slots=2, image_shape=(2, 2), final_capacity=8)
    other.semantic[:] = 1  # stale content must be overwritten, zeros included
    other.load_state(state)
    for name in ReplayBuffer.ARRAYS:
        assert np.array_equal(getattr(rb, name), getattr(other, name)), name
    assert (other.pos, other.size, other.f_pos) == (rb.pos, rb.size, rb.f_pos) == (6, 6, 1)


def test_replay_loads_the_older_files_with_every_records_images_and_refuses_bad_view_indices():
    rb = _filled_buffer_with_repeated_views()
    old = {name: getattr(rb, name) for name in ReplayBuffer.ARRAYS}
    old.update(counters=np.asarray([rb.pos, rb.size, rb.f_pos], np.int64), tokens=np.stack(rb.tokens))
    other = ReplayBuffer(capacity=64, slots=2, image_shape=(2, 2), final_capacity=8)
    other.load_state(old)
    for name in ReplayBuffer.ARRAYS:
        assert np.array_equal(getattr(rb, name), getattr(other, name)), name
    state = rb.state()
    state["f_view"] = state["f_view"].copy()
    state["f_view"][0] = len(state["views_semantic"])
    with pytest.raises(ValueError, match="'f_view' indexes views outside 0..4"):
        other.load_state(state)
    state = rb.state()
    state["view"] = state["view"][:-1]
    with pytest.raises(ValueError, match="'view' must be 64 integers"):
        other.load_state(state)


def test_n_step_returns_follow_the_robot_and_stop_at_episode_ends():
    rb = ReplayBuffer(capacity=32, slots=2, image_shape=(2, 2), final_capacity=4)
    slots = np.array([0, 1])
    no = np.zeros(2, bool)
    # slot 0: rewards 0, .05, 0, 1 then terminated; slot 1: rewards .05, 0 then truncated (final obs 99)
    plan = [((0.0, 0.05), (False, False), (False, False)), ((0.05, 0.0), (False, False), (False, True)),
            ((0.0, 0.0), (False, False), (False, False)), ((1.0, 0.0), (True, False), (False, False))]
    recs = []
    for t, (reward, term, trunc) in enumerate(plan):
        rec = rb.add_observations(slots, _obs([10 + t, 20 + t]), np.zeros(2, np.int64))
        rb.add_outcomes(slots, rec, np.array(reward), np.array(term), np.array(trunc), _obs([0, 99]))
        recs.append(rec)
    s0 = [int(r[0]) for r in recs]
    s1 = [int(r[1]) for r in recs]
    g = 0.5
    ret, disc, boot, final = rb.returns(np.array([s0[0], s0[2], s0[3], s1[0]]), g, 3)
    np.testing.assert_allclose(ret, [0 + g * 0.05 + g * g * 0, 0 + g * 1.0, 1.0, 0.05 + g * 0.0])
    np.testing.assert_allclose(disc, [g**3, 0.0, 0.0, g**2])
    assert boot[0] == s0[3] and final[0] == -1 and final[3] >= 0
    batch = rb.gather(np.array([s0[0], s1[0]]), g, 3)
    assert batch["next_semantic"][:, 0, 0].tolist() == [13, 99]
    # one step: plain rewards and gamma (1 - terminated)
    batch = rb.gather(np.array([s0[0], s0[3]]), g, 1)
    assert batch["reward"].tolist() == [0.0, 1.0] and batch["discount"].tolist() == [g, 0.0]
    assert batch["next_semantic"][0, 0, 0] == 11
    # slot 1's second episode is still open: its first record stops at the record still pending
    open_ = rb.add_observations(slots, _obs([50, 60]), np.zeros(2, np.int64))
    rb.add_outcomes(slots, open_, np.array([0.0, 0.05]), no, no, _obs([0, 0]))
    ret, disc, boot, final = rb.returns(np.array([s1[2]]), g, 5)
    np.testing.assert_allclose(ret, [0.0 + g * 0.0])
    assert disc[0] == g**2 and boot[0] == int(open_[1]) and final[0] == -1


def _random_batch(vocab=30, seed=0):
    g = torch.Generator().manual_seed(seed)
    tokens = torch.zeros(3, 16, dtype=torch.long)
    for r, n in enumerate((4, 9, 16)):
        tokens[r, :n] = torch.randint(1, vocab, (n,), generator=g)
    return {
        "semantic": torch.randint(0, 29, (8, 32, 32), generator=g, dtype=torch.uint8),
        "depth": torch.rand(8, 32, 32, generator=g) * 5,
        "next_semantic": torch.randint(0, 29, (8, 32, 32), generator=g, dtype=torch.uint8),
        "next_depth": torch.rand(8, 32, 32, generator=g) * 5,
        "tokens": tokens, "token_ids": torch.tensor([4, 0, 7]) + 8 * seed,  # distinct rows, distinct ids
        "inverse": torch.tensor([0, 1, 2, 0, 1, 2, 2, 2]),
        "action": torch.randint(0, 3, (8,), generator=g),
        "reward": torch.rand(8, generator=g),
        "terminated": (torch.rand(8, generator=g) < 0.3).float(),
    }


def _online_target_twin(seed, attention):
    """An online net, a target that differs from it, an identical twin of the online net, and an Adam
    optimiser for each of the two learners."""
    torch.manual_seed(seed)
    online = FollowNet(30, 29, attention=attention)
    target = copy.deepcopy(online)
    with torch.no_grad():
        for p in target.parameters():
            p.add_(0.05 * torch.randn_like(p))
    twin = copy.deepcopy(online)
    return (online, target, twin, torch.optim.Adam(online.parameters(), lr=1e-3),
            torch.optim.Adam(twin.parameters(), lr=1e-3))


def _assert_every_tower_learnt(model, before):
    """A weight of each tower (language both ways, both image towers, the Q heads) differs from ``before``."""
    state = model.state_dict()
    for name in ("gru.weight_hh_l0", "gru.weight_ih_l0_reverse", "embedding.weight", "sem_conv2.weight",
                 "depth_conv1.weight", "q_net.0.weight", "q_net.4.weight"):
        assert not torch.equal(state[name], before[name]), name


def test_td_target_by_hand():
    """The TD target both updates share, on numbers worked by hand: a terminal transition keeps only
    its reward, Double DQN evaluates the target net's Q at the online net's argmax, and the n-step
    batch's own ``discount`` (gamma ** n, 0 past a terminal) replaces gamma."""
    from agents.train import td_target

    batch = {"reward": torch.tensor([1.0, 0.5]), "terminated": torch.tensor([1.0, 0.0])}
    q_next = torch.tensor([[1.0, 3.0, 2.0], [4.0, 0.0, 5.0]])
    chooser = torch.tensor([[0.0, 0.0, 9.0], [9.0, 0.0, 0.0]])  # the online net prefers actions 2 and 0
    torch.testing.assert_close(td_target(batch, q_next, 0.9, None), torch.tensor([1.0, 0.5 + 0.9 * 5.0]))
    torch.testing.assert_close(td_target(batch, q_next, 0.9, chooser), torch.tensor([1.0, 0.5 + 0.9 * 4.0]))
    n_step = dict(batch, discount=torch.tensor([0.81, 0.0]))
    torch.testing.assert_close(td_target(n_step, q_next, 0.9, None), torch.tensor([1.0 + 0.81 * 3.0, 0.5]))


@pytest.mark.parametrize("attention,double_q,compiled", [(True, False, True), (False, False, True), (True, True, True),
                                                          (True, True, False)])
def test_fast_update_equals_naive_update(attention, double_q, compiled):
    online, target, twin, opt_a, opt_b = _online_target_twin(0, attention)
    before, target_before = copy.deepcopy(online.state_dict()), copy.deepcopy(target.state_dict())
    cache = LanguageCache()
    for step in range(3):
        batch = _random_batch(seed=step)
        loss_a, q_a = td_update(online, target, opt_a, batch, 0.99, 10.0, cache, double_q, compiled)
        loss_b, q_b = naive_td_update(twin, target, opt_b, batch, 0.99, 10.0, double_q)
        assert loss_a == pytest.approx(loss_b, rel=1e-5, abs=1e-7)
        assert q_a == pytest.approx(q_b, rel=1e-5, abs=1e-7)
    for (name, a), b in zip(online.state_dict().items(), twin.state_dict().values()):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-6, msg=name)
    # Both learners moved (the agreement is not that of two no-ops) and the target net did not.
    _assert_every_tower_learnt(online, before)
    for name, value in target.state_dict().items():
        assert torch.equal(value, target_before[name]), name


@pytest.mark.parametrize("attention", [True, False])
@pytest.mark.parametrize("double_q", [True, False])
@pytest.mark.parametrize("cached", [True, False])
@pytest.mark.parametrize("compiled", [True, False])
def test_two_branch_update_gives_the_serial_numbers_bit_for_bit(attention, double_q, cached, compiled):
    online, target, twin, opt_a, opt_b = _online_target_twin(1, attention)
    before = copy.deepcopy(online.state_dict())
    caches = (LanguageCache(), LanguageCache()) if cached else (None, None)
    with ThreadPoolExecutor(1) as side:
        for step in range(4):
            batch = _random_batch(seed=step)
            serial = td_update(online, target, opt_a, batch, 0.99, 10.0, caches[0], double_q, compiled)
            branched = td_update(twin, target, opt_b, batch, 0.99, 10.0, caches[1], double_q, compiled, side=side)
            assert serial == branched
    for (name, a), b in zip(online.state_dict().items(), twin.state_dict().values()):
        assert torch.equal(a, b), name
    # Every tower learnt, the side thread's (language) as much as this one's (images).
    _assert_every_tower_learnt(twin, before)


def test_two_branch_update_reports_an_error_of_either_branch_and_stays_usable():
    online = FollowNet(30, 29)
    target = copy.deepcopy(online)
    opt = torch.optim.Adam(online.parameters())
    with ThreadPoolExecutor(1) as side:
        bad_tokens = dict(_random_batch(seed=0), tokens=_random_batch(seed=0)["tokens"].float())
        with pytest.raises(RuntimeError, match="indices"):  # the side branch's embedding lookup
            td_update(online, target, opt, bad_tokens, 0.99, 10.0, side=side)
        bad_depth = dict(_random_batch(seed=0), depth=torch.rand(8, 31, 32))
        # this thread's depth tower: its flattened size is wrong
        with pytest.raises(RuntimeError, match="mat1 and mat2 shapes cannot be multiplied"):
            td_update(online, target, opt, bad_depth, 0.99, 10.0, side=side)
        loss, _ = td_update(online, target, opt, _random_batch(seed=1), 0.99, 10.0, side=side)
        assert np.isfinite(loss)


def _tiny_args(tmp_path, **over):
    base = dict(agent="follownet", split="fixture-v0", eval_split="fixture-v0", seed=3, total_steps=1200,
                houses=2, robots=3, buffer_size=600, learning_starts=200, train_frequency=4,
                target_network_frequency=150, eval_every=400, eval_episodes=6, eval_houses=2, log_every=200,
                checkpoint_every=600, out=str(tmp_path / "run"), progress=False, tensorboard=False,
                batch_size=16, exploration_fraction=0.2)
    base.update(over)
    return Args(**base)


def _csv_rows(path):
    with open(path) as fh:
        return [(r["env_step"], r["updates"], r["key"], r["value"]) for r in csv.DictReader(fh)]


def test_resume_continues_exactly(tmp_path):
    split = fixture_split()
    straight = train(_tiny_args(tmp_path / "a"), split=split, eval_split=split)
    train(_tiny_args(tmp_path / "b"), split=split, eval_split=split, stop_at=600)  # "killed" after a checkpoint
    # ... and resumed on two cores: the two-branch update gives the same numbers.
    resumed = train(_tiny_args(tmp_path / "b", threads=2), split=split, eval_split=split)
    assert straight["env_steps"] == resumed["env_steps"] >= 1200
    assert straight["updates"] == resumed["updates"] > 200
    for (name, a), b in zip(straight["online"].state_dict().items(), resumed["online"].state_dict().values()):
        assert torch.equal(a, b), name
    rows_a = _csv_rows(tmp_path / "a" / "run" / "metrics.csv")
    rows_b = _csv_rows(tmp_path / "b" / "run" / "metrics.csv")
    speed = ("charts/SPS", "charts/updates_per_second")
    assert [r for r in rows_a if r[2] not in speed] == [r for r in rows_b if r[2] not in speed]
    keys = {r[2] for r in rows_a}
    assert {"charts/episodic_return", "losses/td_loss", "charts/SPS", "eval/full_success"} <= keys
    model, data = load_checkpoint(tmp_path / "a" / "run" / "model.pt")
    assert data["metadata"]["env_steps"] == straight["env_steps"] and data["metadata"]["agent"] == "follownet"
    raw = torch.load(tmp_path / "a" / "run" / "state.pt", weights_only=True)
    assert raw["env_step"] == straight["env_steps"]
    with np.load(tmp_path / "b" / "run" / "replay.npz") as replay:  # what the resumed run read back
        assert len(replay["views_semantic"]) < len(replay["view"]) == 600


def test_resume_refuses_a_replay_from_another_checkpoint(tmp_path):
    split = fixture_split()
    train(_tiny_args(tmp_path / "a"), split=split, eval_split=split, stop_at=600)
    run = tmp_path / "a" / "run"
    with np.load(run / "replay.npz") as data:
        arrays = {name: data[name] for name in data.files}
    assert int(arrays["env_step"]) == torch.load(run / "state.pt", weights_only=True)["env_step"]
    arrays["env_step"] = np.int64(int(arrays["env_step"]) + 30)  # as if killed between the two renames
    with open(run / "replay.npz", "wb") as fh:
        np.savez(fh, **arrays)
    with pytest.raises(ValueError, match="replay of env step .* stopped while checkpointing"):
        train(_tiny_args(tmp_path / "a"), split=split, eval_split=split)


def _one_step_split():
    """One-step directions in the small fixture house: "go to the corner." from 22 start poses.

    (gen-steps1-v0 is too big for a few-minute test: 8 generated houses, 48 directions, 200-step
    episodes; at 6,000 env steps the greedy policy is still below random there.)
    """
    from envs.tasks.episodes import Episode

    split = fixture_split(step_limit=20)
    house = next(iter(split.houses.values()))
    starts = [(r, c, h) for r in range(3) for c in range(3) for h in range(4) if (r, c) not in ((0, 0), (2, 0))]
    episodes = tuple(Episode(i, house.name, "d1", s) for i, s in enumerate(starts))
    return dataclasses.replace(split, name="fixture-steps1", directions={"d1": split.directions["d1"]},
                               episodes=episodes)


@pytest.mark.slow
def test_training_on_one_step_directions_beats_random(tmp_path):
    from envs.faces.batched import batched_env

    split = _one_step_split()
    # Test-sized DQN: every env step trains, a larger step size and a shorter horizon, so that a few
    # thousand steps suffice (the paper's settings need far more).
    args = _tiny_args(tmp_path, split=split.name, eval_split=split.name, total_steps=2500, houses=4, robots=3,
                      buffer_size=20_000, learning_starts=1000, train_frequency=1, learning_rate=1e-3, gamma=0.9,
                      target_network_frequency=200, eval_every=2500, eval_episodes=60, eval_houses=4,
                      checkpoint_every=10**9, exploration_fraction=0.5, batch_size=32, threads=1)
    result = train(args, split=split, eval_split=split)

    class Random(torch.nn.Module):  # the same evaluation, uniformly random actions
        def __init__(self):
            super().__init__()
            self.rng = np.random.default_rng(0)

        def forward(self, semantic, *rest, **kw):
            return torch.from_numpy(self.rng.random((semantic.shape[0], 3)))

    from agents.train import eval_subset

    env = batched_env(eval_subset(split, 60, seed=0), houses=4, robots=split.robots, seed=0, mode="eval")
    random_success = evaluate(Random(), env)["eval/full_success"]
    # The 28 episodes (7 start nodes x 4 headings): random play finishes 6, the greedy policy trained
    # for 2,500 steps (1,500 updates) 26, as after 5,000 steps (measured 2026-12-18).
    trained = result["eval/full_success"]
    assert trained >= random_success + 0.3 and trained >= 2.5 * random_success, (trained, random_success)


@pytest.mark.slow
def test_bench_train_prints_its_figures_for_two_cores(capsys):
    from agents import bench_train

    assert bench_train.main(["--threads", "2", "--houses", "2", "--robots", "2", "--updates", "25",
                             "--loop-steps", "2400"]) == 0
    out = capsys.readouterr().out
    assert "env steps/s" in out and "updates/s" in out
    assert "two branches" in out and "projected 2.5M-step run" in out
    assert "where one optimised update goes" in out and "Adam step" in out and "online language tower" in out
    # the projection scaled to the target's machine by the naive update timed in the same run
    projected = float(re.search(r"projected 2.5M-step run: ([0-9.]+) h", out).group(1))
    naive_ms = float(re.search(r"naive ([0-9.]+) ms, optimised", out).group(1))
    scaled = float(re.search(r"scaled to the issue's machine .*?: ([0-9.]+) h \(target 2 h", out).group(1))
    assert scaled == pytest.approx(projected * bench_train.ISSUE_NAIVE_SECONDS * 1e3 / naive_ms, rel=0.02, abs=0.01)


def test_prefixes_flag_trains_on_the_directions_and_their_prefixes(tmp_path, monkeypatch):
    import agents.train as trainer
    from envs.tasks.splits import with_prefixes

    split = fixture_split()
    assert parse_args(["--prefixes"]).prefixes and not parse_args([]).prefixes
    made = []
    real = trainer.batched_env
    monkeypatch.setattr(trainer, "batched_env", lambda s, **kw: made.append((s, kw["mode"])) or real(s, **kw))
    result = train(_tiny_args(tmp_path, total_steps=600, prefixes=True), split=split, eval_split=split)
    trained = [s for s, mode in made if mode == "train"]
    assert [s.name for s in trained] == ["fixture-v0+prefixes"] and len(trained[0].directions) == 6
    assert [s.name for s, mode in made if mode == "eval"] == ["fixture-v0"]  # held out: the directions alone
    _, data = load_checkpoint(tmp_path / "run" / "model.pt")
    assert data["metadata"]["args"]["prefixes"] is True and result["env_steps"] >= 600
    texts = {d.text for d in with_prefixes(split).directions.values()} - {d.text for d in split.directions.values()}
    assert texts == {"walk to the door.", "walk to the door. go into the hall.", "turn around."}


def test_resuming_with_other_options_says_so_and_refuses_another_experiment(tmp_path, capsys):
    split = fixture_split()
    train(_tiny_args(tmp_path, total_steps=600), split=split, eval_split=split)
    capsys.readouterr()
    with pytest.raises(ValueError, match=r"was trained with --seed 3 \(this run: --seed 4\): resuming it with other"):
        train(_tiny_args(tmp_path, total_steps=1200, seed=4), split=split, eval_split=split)
    with pytest.raises(ValueError, match=r"--no-prefixes \(this run: --prefixes\)"):
        train(_tiny_args(tmp_path, total_steps=1200, prefixes=True), split=split, eval_split=split)
    # What the saved state was built with (replay shape, update schedule, optimiser) cannot change either.
    with pytest.raises(ValueError, match=r"--buffer-size 600 \(this run: --buffer-size 1200\), --learning-rate "
                                         r"0.000170974 \(this run: --learning-rate 0.01\), --train-frequency 4 "):
        train(_tiny_args(tmp_path, total_steps=1200, buffer_size=1200, learning_rate=0.01, train_frequency=1),
              split=split, eval_split=split)
    result = train(_tiny_args(tmp_path, total_steps=1200, exploration_fraction=0.75, threads=2), split=split,
                   eval_split=split)
    assert result["env_steps"] >= 1200
    err = capsys.readouterr().err
    assert "at env step 600 with changed options: total_steps: 600 -> 1200; exploration_fraction: 0.2 -> 0.75" in err
    assert "(epsilon at this step: 0.050 -> 0.367)" in err
    assert "threads" not in err  # how a run executes is not a change of the experiment


def test_resuming_compares_what_the_default_sizes_resolve_to(tmp_path, capsys):
    from agents.train import training_step_limit

    split = fixture_split(robots=3)
    train(_tiny_args(tmp_path, total_steps=600, houses=0, robots=0, step_limit=0), split=split, eval_split=split)
    capsys.readouterr()
    # 0 means "the default": robots 3 (the split's), houses round(32 / 3) = 11, twice the longest route.
    limit = training_step_limit(split)
    result = train(_tiny_args(tmp_path, total_steps=1200, houses=11, robots=3, step_limit=limit), split=split,
                   eval_split=split)
    assert result["env_steps"] >= 1200
    err = capsys.readouterr().err
    assert "total_steps: 600 -> 1200" in err and "robots" not in err and "houses" not in err and "step_limit" not in err
    # The state now holds 11 / 3 / limit; 0 still means those on this split (and the state then holds 0s).
    train(_tiny_args(tmp_path, total_steps=1800, houses=0, robots=0, step_limit=0), split=split, eval_split=split)
    with pytest.raises(ValueError, match=r"--houses 0 \(= 11\) \(this run: --houses 0 \(= 16\)\), --robots 0 "
                                         r"\(= 3\) \(this run: --robots 2\)"):
        train(_tiny_args(tmp_path, total_steps=2400, houses=0, robots=2, step_limit=0), split=split, eval_split=split)
    with pytest.raises(ValueError, match=rf"--step-limit 0 \(= {limit}\) \(this run: --step-limit {limit + 1}\)"):
        train(_tiny_args(tmp_path, total_steps=2400, houses=0, robots=0, step_limit=limit + 1), split=split,
              eval_split=split)


def test_a_fresh_run_over_an_old_folder_starts_a_fresh_log(tmp_path):
    split = fixture_split()
    train(_tiny_args(tmp_path, total_steps=600), split=split, eval_split=split)
    first = (tmp_path / "run" / "metrics.csv").read_text()
    train(_tiny_args(tmp_path, total_steps=600, resume=False), split=split, eval_split=split)
    again = (tmp_path / "run" / "metrics.csv").read_text()
    assert again.count("env_step,updates") == 1 and len(again.splitlines()) == len(first.splitlines())


def test_training_split_augments_and_keeps_the_splits_own_step_limit():
    from envs.tasks.splits import load_split

    split = load_split("paper-train-v0")
    args = Args(generated=4, prefixes=True, progress=False)
    assert args.out == "runs/follownet-paper-train-v0+generated4+prefixes-s0"
    assert Args(prefixes=True).out == "runs/follownet-paper-train-v0+prefixes-s0"
    trained = training_split(args, split)
    assert trained.name == "paper-train-v0+generated4+prefixes" and trained.step_limit == 66
    assert {k for k in trained.directions if k.startswith("gen/") and ":" not in k} == {
        f"gen/{h}/{i:03d}" for h in ("paper-house1", "paper-house2") for i in range(4)}
    assert any(k.startswith("gen/") and ":" in k for k in trained.directions)  # prefixes of generated ones
    from envs.world.paths import route_lengths

    assert max(route_lengths(trained)) <= max(route_lengths(split)) == 33  # within the split's own routes
    assert training_split(Args(), split).episodes == split.episodes
    with pytest.raises(ValueError, match="--generated must be >= 0"):
        Args(generated=-1)


def test_resume_refuses_when_the_same_options_now_give_other_episodes(tmp_path):
    split = fixture_split()
    train(_tiny_args(tmp_path, total_steps=600), split=split, eval_split=split)
    state = torch.load(tmp_path / "run" / "state.pt", weights_only=True)
    _, data = load_checkpoint(tmp_path / "run" / "model.pt")
    assert data["metadata"]["train_split"] == "fixture-v0" and data["metadata"]["train_split_digest"] == (
        state["train_split_digest"])
    state["train_split_digest"] = "0" * 64  # as if the generator or the registered splits had changed
    torch.save(state, tmp_path / "run" / "state.pt")
    with pytest.raises(ValueError, match="trained on 'fixture-v0' with digest 0000000000000000, but the same options"):
        train(_tiny_args(tmp_path, total_steps=1200), split=split, eval_split=split)


def test_every_carried_unfinished_run_is_a_consistent_resumable_checkpoint():
    """results/training/unfinished/<run>/ holds matching state, replay, model and log; its README row
    gives the env step, and flags that the trainer accepts for resuming that state."""
    import re
    import shlex
    from pathlib import Path

    from agents.train import check_resumed_args, parse_args

    folder = Path(__file__).resolve().parents[1] / "results" / "training" / "unfinished"
    runs = sorted(p for p in folder.glob("*") if p.is_dir())
    table = (folder / "README.md").read_text()
    listed = re.findall(r"^\| ([\w.-]+-s\d+) \|", table, re.MULTILINE)
    assert sorted(listed) == [run.name for run in runs], "README rows and carried folders differ"
    for run in runs:
        state = torch.load(run / "state.pt", weights_only=True)
        step = int(state["env_step"])
        row = re.search(rf"^\| {re.escape(run.name)} \| ([\d,]+) of ([\d,]+) \| `(.*)` \|$", table, re.MULTILINE)
        assert row and int(row[1].replace(",", "")) == step, run.name
        args = parse_args(shlex.split(row[3]) + ["--out", str(run)])
        assert int(row[2].replace(",", "")) == args.total_steps
        check_resumed_args(state["args"], args, run / "state.pt", step)  # raises where a resume would refuse
        with np.load(run / "replay.npz") as data:
            assert int(data["env_step"]) == step and "views_semantic" in data.files, run.name
            replay = ReplayBuffer(args.buffer_size, len(data["pending"]), data["views_semantic"].shape[1:],
                                  len(data["f_view"]))
            replay.load_state(data)
        assert replay.valid.any()
        model = torch.load(run / "model.pt", weights_only=True)
        assert model["metadata"]["env_steps"] == step, run.name
        for name, value in state["online"].items():
            assert torch.equal(model["state_dict"][name], value), (run.name, name)
        assert (run / "metrics.csv").stat().st_size == int(state["csv_bytes"]), run.name


@pytest.mark.parametrize("argv, message", [
    (["--agent", "follownt"], "--agent must be one of ['follownet', 'no-attention'], got 'follownt'"),
    (["--split", "nosuch"], "--split: unknown split 'nosuch'"),
    (["--eval-split", "nosuch-either"], "--eval-split: unknown split 'nosuch-either'"),
    (["--batch-size", "0"], "--batch-size must be positive, got 0"),
])
def test_train_command_refuses_bad_arguments_in_one_line_before_creating_out(argv, message, tmp_path, capsys,
                                                                            monkeypatch):
    import agents.train as trainer

    monkeypatch.setattr(trainer, "train", lambda *a, **k: pytest.fail("trained despite bad arguments"))
    out = tmp_path / "run"
    assert trainer.main([*argv, "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err and len(err.strip().splitlines()) == 1
    assert "Traceback" not in err and not out.exists()


def _saved_state(out, **over):
    from agents.train import STATE_FORMAT

    args = Args(out=str(out), **over)
    out.mkdir(parents=True)
    whole = {"online": {}, "target": {}, "optimizer": {}, "rng": {}, "torch_rng": torch.get_rng_state(),
             "updates": 0, "stats": {}, "csv_bytes": 0}  # the keys the loader asks for; never restored here
    torch.save({"format": STATE_FORMAT, "env_step": 600, "args": dataclasses.asdict(args), **whole}, out / "state.pt")
    return (out / "state.pt").read_bytes()


def test_train_command_refuses_a_resume_with_other_options_in_one_line(tmp_path, capsys, monkeypatch):
    import agents.train as trainer

    calls = []
    monkeypatch.setattr(trainer, "train", lambda args: calls.append(args) or {"env_steps": 0, "updates": 0,
                                                                              "wall_time": 0.0})
    out = tmp_path / "run"
    saved = _saved_state(out)
    assert trainer.main(["--out", str(out), "--learning-rate", "1e-3", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "was trained with --learning-rate 0.000170974 (this run: --learning-rate 0.001)" in err
    assert sorted(p.name for p in out.iterdir()) == ["state.pt"] and (out / "state.pt").read_bytes() == saved
    assert not calls
    # The same options (the default sizes resolved as the state's) and resumable changes go on to train.
    assert trainer.main(["--out", str(out), "--total-steps", "3000000", "--no-progress"]) == 0
    assert len(calls) == 1 and calls[0].total_steps == 3_000_000
    assert trainer.main(["--out", str(out), "--learning-rate", "1e-3", "--no-resume", "--no-progress"]) == 0
    torch.save({"format": "something-else"}, out / "state.pt")
    assert trainer.main(["--out", str(out), "--no-progress"]) == 2
    assert "is not a training state (format 'something-else')" in capsys.readouterr().err


@pytest.fixture(scope="module")
def saved_run(tmp_path_factory):
    """A tiny run stopped at its checkpoint (state.pt, replay.npz, model.pt, metrics.csv), trained once."""
    base = tmp_path_factory.mktemp("saved")
    train(_tiny_args(base, total_steps=600), split=fixture_split(), eval_split=fixture_split())
    return base / "run"


@pytest.fixture
def fixture_registered(monkeypatch):
    """The command line finds ``fixture-v0`` as if it were a registered split."""
    import envs.tasks.splits

    split, registered = fixture_split(), envs.tasks.splits.load_split
    monkeypatch.setattr(envs.tasks.splits, "load_split", lambda name: split if name == split.name else registered(name))


def _tiny_argv(tmp_path, **over):
    """The flags of ``_tiny_args(tmp_path, **over)``: the same run, as the command line is given it."""
    args, argv = _tiny_args(tmp_path, **over), []
    for f in dataclasses.fields(Args):
        flag, value = "--" + f.name.replace("_", "-"), getattr(args, f.name)
        argv += [flag if value else "--no-" + flag[2:]] if isinstance(value, bool) else [flag, str(value)]
    return argv


def _files(folder):
    return {str(p.relative_to(folder)): p.read_bytes() if p.is_file() else None for p in folder.rglob("*")}


def _tamper_digest(run):
    state = torch.load(run / "state.pt", weights_only=True)
    state["train_split_digest"] = "0" * 64  # as if the generator or the registered splits had changed
    torch.save(state, run / "state.pt")


def _tamper_replay_step(run):
    with np.load(run / "replay.npz") as data:
        arrays = {name: data[name] for name in data.files}
    arrays["env_step"] = np.int64(int(arrays["env_step"]) + 30)  # as if killed between the two renames
    with open(run / "replay.npz", "wb") as fh:
        np.savez(fh, **arrays)


def _tamper_state(change):
    def tamper(run):
        state = torch.load(run / "state.pt", weights_only=True)
        change(state)
        torch.save(state, run / "state.pt")
    return tamper


def _tamper_replay(change):
    def tamper(run):
        with np.load(run / "replay.npz") as data:
            arrays = {name: data[name] for name in data.files}
        change(arrays)
        with open(run / "replay.npz", "wb") as fh:
            np.savez(fh, **arrays)
    return tamper


def _shrink_first_weight(state):
    name = next(iter(state["online"]))
    state["online"][name] = state["online"][name][:1]


@pytest.mark.parametrize("tamper, message", [
    (_tamper_digest, "state.pt was trained on 'fixture-v0' with digest 0000000000000000, but the same options now give"),
    (_tamper_replay_step, "replay.npz holds the replay of env step 630 but {run}/state.pt is at env step 600"),
    (lambda run: (run / "replay.npz").unlink(), "state.pt has no {run}/replay.npz beside it"),
    (lambda run: (run / "replay.npz").write_bytes((run / "replay.npz").read_bytes()[:100]),  # a torn copy
     "replay.npz is not a replay buffer (numpy cannot read it: BadZipFile"),
    (_tamper_state(_shrink_first_weight), "state.pt does not fit this run's networks or random state (RuntimeError: "
     "Error(s) in loading state_dict for FollowNet: size mismatch for"),
    (_tamper_state(lambda state: state.update(rng={"bit_generator": "MT19937"})),
     "state.pt does not fit this run's networks or random state (ValueError: state must be for a PCG64 RNG)"),
    (_tamper_replay(lambda arrays: [arrays.pop("valid"), arrays.pop("counters")]),
     "replay.npz does not fit this run's replay buffer (ValueError: replay arrays missing: 'valid', 'counters')"),
    (_tamper_replay(lambda arrays: arrays.update(reward=arrays["reward"][:-1])),
     "replay.npz does not fit this run's replay buffer (ValueError: replay array 'reward' has shape"),
    (_tamper_replay(lambda arrays: arrays.update(counters=arrays["counters"][:2])),
     "replay.npz does not fit this run's replay buffer (ValueError: replay array 'counters' must be 3 integers"),
], ids=["digest", "replay-step", "no-replay", "torn-replay", "weight-shape", "rng", "replay-arrays-missing",
        "replay-shape", "replay-counters"])
def test_train_command_refuses_a_resume_found_wrong_only_by_train_in_one_line_touching_nothing(
        tamper, message, saved_run, fixture_registered, tmp_path, capsys):
    """The refusals that need the training split built (its digest) or the replay read come from
    train(); the command line still prints them as one error line, and nothing in --out changes."""
    from agents.train import main

    run = tmp_path / "run"
    shutil.copytree(saved_run, run)
    tamper(run)
    before = _files(run)
    # --total-steps 1200 resumes the 600-step run for longer: its note about the change is not printed either
    assert main(_tiny_argv(tmp_path)) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert message.format(run=run) in err
    assert _files(run) == before
    with pytest.raises(ResumeRefused, match=re.escape(message.format(run=run))):  # from Python: the same refusal
        train(_tiny_args(tmp_path), split=fixture_split(), eval_split=fixture_split())
    assert _files(run) == before


@pytest.mark.parametrize("content, found", [
    (b"not a checkpoint", "torch.load cannot read it: UnpicklingError: Weights only load failed)"),
    (b"", "torch.load cannot read it: EOFError)"),
    (b"junk", "torch.load cannot read it: struct.error: unpack requires a buffer of 4 bytes)"),
    ([1, 2], "it holds a list)"),
    ({"format": "something-else"}, "format 'something-else')"),
], ids=["garbage", "empty", "short", "list", "other-format"])
def test_one_loader_refuses_what_is_not_a_training_state_for_train_and_the_command_line(content, found, tmp_path,
                                                                                        capsys, monkeypatch):
    import agents.train as trainer

    run = tmp_path / "run"
    run.mkdir()
    if isinstance(content, bytes):
        (run / "state.pt").write_bytes(content)
    else:
        torch.save(content, run / "state.pt")
    before = _files(run)
    refusal = f"{run / 'state.pt'} is not a training state ({found}"
    with pytest.raises(ValueError, match=re.escape(refusal)):  # train() without the command line
        train(_tiny_args(tmp_path), split=fixture_split(), eval_split=fixture_split())
    with monkeypatch.context() as patched:
        patched.setattr(trainer, "train", lambda *a, **k: pytest.fail("trained over a file that is no state"))
        assert trainer.main(["--out", str(run), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert f"error: --out {run}: {refusal}; pass another --out, or --no-resume to start afresh over it" in err
    assert _files(run) == before
    with pytest.raises(ResumeRefused, match=re.escape(refusal)):  # both come from the one loader
        load_training_state(run / "state.pt", trainer.STATE_FORMAT, trainer.STATE_KEYS)


@pytest.mark.parametrize("change, found", [
    (lambda state: [state.pop("optimizer"), state.pop("csv_bytes")], "'optimizer' (missing), 'csv_bytes' (missing)"),
    (lambda state: state.update(env_step="600", updates=True), "'env_step' (str, not int), 'updates' (bool, not int)"),
], ids=["missing", "wrong-type"])
def test_a_state_missing_what_train_restores_is_refused_by_the_loader_naming_it(change, found, saved_run, tmp_path,
                                                                                 capsys):
    import agents.train as trainer

    run = tmp_path / "run"
    shutil.copytree(saved_run, run)
    _tamper_state(change)(run)
    before = _files(run)
    refusal = f"{run / 'state.pt'} is not a whole training state: {found}; restore it from the run's last checkpoint"
    with pytest.raises(ResumeRefused, match=re.escape(refusal)):
        train(_tiny_args(tmp_path), split=fixture_split(), eval_split=fixture_split())
    assert trainer.main(["--out", str(run), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: --out {run}: {refusal}") and len(err.strip().splitlines()) == 1
    assert _files(run) == before


def test_train_command_keeps_the_traceback_of_an_error_while_training(tmp_path, monkeypatch):
    import agents.train as trainer

    def broken(args):
        raise ValueError("something broke inside the loop")

    monkeypatch.setattr(trainer, "train", broken)
    with pytest.raises(ValueError, match="something broke inside the loop"):
        trainer.main(["--out", str(tmp_path / "run"), "--no-progress"])


def test_train_help_shows_the_defaults(capsys):
    from agents.train import main

    with pytest.raises(SystemExit) as exited:
        main(["--help"])
    assert exited.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "(default: 2500000)" in text and "(default: paper-train-v0)" in text
    assert "(default: --no-prefixes)" in text and "(default: --resume)" in text and "(default: )" not in text
