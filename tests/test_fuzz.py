"""Random-action fuzz of the batched env: the invariants hold at every step.

Invariants: no robot crosses a wall or enters a non-walkable node, no two robots of a house share a
node, a reward is paid only when the robot stands in the region of the waypoint it is due (each once,
in order), returns are at most 1 + 0.05 x (waypoints - 1), observations lie inside their space.
"""

from __future__ import annotations

import numpy as np
import pytest

from envs.faces.batched import batched_env
from envs.faces.engine import FINAL_REWARD, INTERMEDIATE_REWARD, max_return
from envs.world.house import DELTAS
from envs.language import Vocabulary

from helpers import fixture_split

DR = np.array([d[0] for d in DELTAS])
DC = np.array([d[1] for d in DELTAS])


def fuzz(split, houses: int, robots: int, steps: int, seed: int = 0, vocabulary=None, check_every: int = 7,
         kernel: str = "auto") -> int:
    """Run random actions on the engine's ``kernel``; assert the invariants; return the number of robot-steps taken."""
    env = batched_env(split, houses=houses, robots=robots, seed=seed, vocabulary=vocabulary)
    e = env.engine
    e.kernel = kernel
    rng = np.random.default_rng(seed + 1)
    # independent region table: [direction, waypoint, house cell] -> bool
    regions = {}
    for di, d in enumerate(e.directions):
        for j, step in enumerate(d.steps):
            regions[di, j] = step.region
    obs, infos = env.reset()
    due = np.zeros(env.num_envs, dtype=np.int64)  # shadow of the next waypoint, kept by this test
    ret = np.zeros(env.num_envs)
    taken = 0
    for t in range(steps):
        before = e.pose.copy()
        slot_house = e.slot_house.copy()
        directions = e.direction.copy()
        active = infos["active"].copy()
        actions = rng.choice(3, size=env.num_envs, p=[0.25, 0.5, 0.25])
        obs, reward, term, trunc, infos = env.step(actions)
        taken += int(active.sum())
        ended = term | trunc
        after = e.pose.copy()
        for b in np.nonzero(ended)[0]:
            after[b] = infos["final_info"]["path"][b][-1]
        # moves: turn in place, or one node along the heading through no wall
        moved = active & ((after[:, 0] != before[:, 0]) | (after[:, 1] != before[:, 1]))
        turned = active & ~moved
        assert ((after[turned, 2] - before[turned, 2]) % 4 != 2).all()
        assert (actions[moved] == 1).all() and (after[moved, 2] == before[moved, 2]).all()
        h = before[moved, 2]
        assert (after[moved, 0] == before[moved, 0] + DR[h]).all() and (after[moved, 1] == before[moved, 1] + DC[h]).all()
        for b in np.nonzero(moved)[0]:
            house = e.houses[slot_house[b // robots]]
            assert not house.blocked[before[b, 0], before[b, 1], before[b, 2]]
        # nobody shares a node (active robots now, per house)
        live = np.nonzero(infos["active"])[0]
        keys = (live // robots) * 10_000 + e.pose[live, 0] * 100 + e.pose[live, 1]
        assert np.unique(keys).size == keys.size
        # rewards: exactly what the shadow waypoint counter predicts
        for b in np.nonzero(active)[0]:
            d = int(directions[b])
            n = len(e.directions[d].steps)
            node = (int(after[b, 0]), int(after[b, 1]))
            expect = 0.0
            while due[b] < n and node in regions[d, int(due[b])]:
                due[b] += 1
                expect += FINAL_REWARD if due[b] == n else INTERMEDIATE_REWARD
            assert abs(reward[b] - expect) < 1e-9, (t, b, reward[b], expect)
            assert bool(term[b]) == (due[b] == n)
            ret[b] += reward[b]
            assert ret[b] <= max_return(n) + 1e-9
            if ended[b]:
                assert abs(infos["final_info"]["return"][b] - ret[b]) < 1e-9
                reached = infos["final_info"]["reached"][b]
                assert sum(r is not None for r in reached) == due[b]
                assert [r for r in reached if r is not None] == sorted(r for r in reached if r is not None)
        assert (reward[~active] == 0).all()
        due[ended] = 0
        ret[ended] = 0.0
        if t % check_every == 0:
            assert env.observation_space.contains(obs)
    return taken


@pytest.mark.parametrize("kernel", ["vector", "scalar", "compiled"])
def test_fuzz_fixture_short(kernel):
    split = fixture_split(step_limit=15)
    vocab = Vocabulary.from_corpus(d.text for d in split.directions.values())
    assert fuzz(split, houses=8, robots=4, steps=600, vocabulary=vocab, kernel=kernel) >= 8 * 4 * 550


@pytest.mark.slow
@pytest.mark.parametrize("kernel", ["vector", "scalar", "compiled"])
def test_fuzz_a_million_robot_steps(kernel):
    """Crowded: 4 robots in a 17-node house, 64 houses, ~4000 steps."""
    split = fixture_split(step_limit=20)
    vocab = Vocabulary.from_corpus(d.text for d in split.directions.values())
    assert fuzz(split, houses=64, robots=4, steps=4000, seed=5, vocabulary=vocab, check_every=50,
                kernel=kernel) >= 1_000_000
