"""The engine's rules on the hand-made fixture house (see conftest.py for its map).

Map (3 x 6): room A is columns 0-3, room B columns 4-5, a door joins (1, 3) and (1, 4), a lamp makes
(2, 0) unwalkable. Headings: 0 north, 1 east, 2 south, 3 west. Actions: 0 left, 1 forward, 2 right.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest

from envs.world.catalog import ROBOT
from envs.faces.engine import Engine, check_action, check_action_array, max_return
from envs.language import Vocabulary
from envs.world.views import view_table

from helpers import fixture_split

L, F, R = 0, 1, 2


KERNEL = "auto"


@pytest.fixture(autouse=True, params=["vector", "scalar"])
def kernel(request, monkeypatch):
    """Every rule test of this module runs on both kernels (make_engine's default)."""
    monkeypatch.setattr(sys.modules[__name__], "KERNEL", request.param)
    return request.param


def make_engine(slots: int = 1, robots: int = 4, step_limit: int = 12, sprites="default", kernel=None) -> Engine:
    split = fixture_split(step_limit=step_limit)
    vocab = Vocabulary.from_corpus(d.text for d in split.directions.values())
    return Engine.from_split(split, slots, robots, vocabulary=vocab, sprites=sprites,
                             kernel=KERNEL if kernel is None else kernel)


def place(engine: Engine, poses, direction: str = "d0", slot: int = 0) -> None:
    """Start robots 0..len(poses)-1 of ``slot`` at ``poses``, all following ``direction``."""
    n = len(poses)
    robots = slot * engine.robots + np.arange(n)
    d = engine.direction_index[direction]
    engine.start(robots, np.full(n, d), np.asarray(poses), np.arange(n))


def act(engine: Engine, actions) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    full = np.zeros(engine.num_robots, dtype=np.int64)
    full[: len(actions)] = actions
    return engine.step(full)


def nodes(engine: Engine, n: int) -> list[tuple[int, int]]:
    return [tuple(int(x) for x in engine.pose[b, :2]) for b in range(n)]


def test_turns_and_bumps_into_walls_and_furniture():
    e = make_engine()
    place(e, [(0, 3, 1), (0, 0, 0), (1, 0, 2), (1, 2, 1)])
    # east wall between rooms, north boundary, south into the lamp, and a free move
    act(e, [F, F, F, F])
    assert nodes(e, 4) == [(0, 3), (0, 0), (1, 0), (1, 3)]
    assert e.bumps[:4].tolist() == [1, 1, 1, 0]
    act(e, [L, R, L, R])
    assert e.pose[:4, 2].tolist() == [0, 1, 1, 2]
    assert e.bumps[:4].tolist() == [1, 1, 1, 0]


def test_door_lets_a_robot_through():
    e = make_engine()
    place(e, [(1, 3, 1)])
    act(e, [F])
    assert nodes(e, 1) == [(1, 4)]


def test_two_robots_claiming_one_node_are_both_refused():
    e = make_engine()
    place(e, [(0, 1, 1), (0, 3, 3)])  # both aim at (0, 2)
    act(e, [F, F])
    assert nodes(e, 2) == [(0, 1), (0, 3)]
    assert e.bumps[:2].tolist() == [1, 1]


def test_swap_is_refused():
    e = make_engine()
    place(e, [(0, 1, 1), (0, 2, 3)])
    act(e, [F, F])
    assert nodes(e, 2) == [(0, 1), (0, 2)]
    assert e.bumps[:2].tolist() == [1, 1]


def test_move_into_a_node_whose_holder_stays_is_refused():
    e = make_engine()
    place(e, [(0, 1, 1), (0, 2, 0)])  # robot 1 turns instead of leaving
    act(e, [F, L])
    assert nodes(e, 2) == [(0, 1), (0, 2)]
    assert e.bumps[:2].tolist() == [1, 0]


def test_chain_moves_when_its_head_moves():
    e = make_engine()
    place(e, [(1, 0, 1), (1, 1, 1), (1, 2, 1)])
    act(e, [F, F, F])
    assert nodes(e, 3) == [(1, 1), (1, 2), (1, 3)]
    assert e.bumps[:3].tolist() == [0, 0, 0]


def test_chain_stops_when_its_head_is_blocked():
    e = make_engine()
    place(e, [(0, 1, 1), (0, 2, 1), (0, 3, 1)])  # the head faces the wall between the rooms
    act(e, [F, F, F])
    assert nodes(e, 3) == [(0, 1), (0, 2), (0, 3)]
    assert e.bumps[:3].tolist() == [1, 1, 1]


def test_rotating_cycle_is_refused():
    e = make_engine()
    # a 2 x 2 block turning clockwise: every robot moves into the next one's node
    place(e, [(0, 0, 1), (0, 1, 2), (1, 1, 3), (1, 0, 0)])
    act(e, [F, F, F, F])
    assert nodes(e, 4) == [(0, 0), (0, 1), (1, 1), (1, 0)]
    assert e.bumps[:4].tolist() == [1, 1, 1, 1]


def test_outcome_does_not_depend_on_robot_order():
    """Random crowded configurations: permuting which slot holds which robot changes nothing."""
    rng = np.random.default_rng(0)
    free = [(r, c) for r in range(3) for c in range(6) if (r, c) != (2, 0)]
    n = 6
    e = make_engine(robots=n, sprites=None)
    for trial in range(300):
        cells = rng.choice(len(free), size=n, replace=False)
        poses = [(*free[i], int(rng.integers(4))) for i in cells]
        actions = rng.choice([L, F, R], size=n, p=[0.1, 0.8, 0.1])
        results = []
        for perm in (np.arange(n), rng.permutation(n), rng.permutation(n)):
            e.stop(np.arange(n))
            place(e, [poses[p] for p in perm])
            act(e, actions[perm])
            out = np.empty((n, 4), dtype=np.int64)
            out[perm, :3] = e.pose[:n]
            out[perm, 3] = e.bumps[:n]
            results.append(out)
        assert (results[0] == results[1]).all() and (results[0] == results[2]).all(), (trial, poses, actions)
        occupied = {tuple(p[:2]) for p in results[0]}
        assert len(occupied) == n  # nobody shares a node


def test_rewards_paid_once_in_order_and_termination():
    e = make_engine()
    place(e, [(1, 0, 1)], direction="d0")  # waypoints (1, 3), then (1, 4), then {(1, 5), (0, 5)}
    rewards = []
    for a in [F, F, F]:
        r, term, trunc = act(e, [a])
        rewards.append(float(r[0]))
    assert rewards == [0.0, 0.0, 0.05]
    # step back out and in again: the first waypoint is not paid twice
    for a in [L, L, F, L, L, F]:
        r, term, trunc = act(e, [a])
        assert r[0] == 0.0 and not term[0]
    r, term, _ = act(e, [F])
    assert r[0] == pytest.approx(0.05) and not term[0]
    r, term, trunc = act(e, [F])
    assert r[0] == pytest.approx(1.0) and term[0] and not trunc[0]
    assert not e.active[0]
    stats = e.stats(0)
    assert stats.reached == [3, 10, 11]
    assert stats.ret == pytest.approx(max_return(3)) == pytest.approx(1.1)
    assert stats.outcome == "full" and stats.steps == 11 and stats.bumps == 0
    assert stats.path[0] == [1, 0, 1] and stats.path[-1] == [1, 5, 1] and len(stats.path) == 12


def test_a_later_waypoint_does_not_count_before_the_earlier_ones():
    e = make_engine()
    place(e, [(0, 3, 2)], direction="d2")  # waypoints (2, 2) then (0, 2)
    got = [float(act(e, [a])[0][0]) for a in [R, F]]  # now at (0, 2): the goal, but too early
    assert got == [0.0, 0.0]
    got = [float(act(e, [a])[0][0]) for a in [L, F, F]]  # down to (2, 2): first waypoint
    assert got == [0.0, 0.0, 0.05]
    got = [float(act(e, [a])[0][0]) for a in [L, L, F]]
    assert got == [0.0, 0.0, 0.0]
    r, term, _ = act(e, [F])
    assert r[0] == pytest.approx(1.0) and term[0]
    assert e.stats(0).ret == pytest.approx(1.05)


def test_truncation_at_the_step_limit():
    e = make_engine(step_limit=5)
    place(e, [(1, 1, 0)], direction="d1")
    for t in range(1, 6):
        r, term, trunc = act(e, [L])
        assert not term[0] and trunc[0] == (t == 5)
    assert not e.active[0]
    s = e.stats(0)
    assert s.steps == 5 and s.truncated and not s.terminated and s.outcome == "none" and s.reached == [None]
    r, term, trunc = act(e, [L])  # an ended robot is ignored
    assert not trunc[0] and e.stats(0).steps == 5


def test_finished_robot_leaves_the_house():
    e = make_engine()
    place(e, [(0, 1, 0), (1, 0, 0)], direction="d1")  # goal (0, 0)
    act(e, [L, F])  # robot 0 faces west; robot 1 would enter (0, 0)
    r, term, _ = act(e, [F, L])
    assert term[0] and nodes(e, 1) == [(0, 0)]
    assert e.holder(0, (0, 0)) == -1  # it left
    act(e, [0, R])  # robot 1 faces north again
    act(e, [0, F])
    assert nodes(e, 2)[1] == (0, 0)


def test_observations_views_blank_and_robots_drawn():
    e = make_engine()
    table = view_table(e.houses[0])
    place(e, [(1, 0, 1), (1, 2, 3)])
    obs = e.observe()
    # robot 0 looks east at robot 1, two nodes ahead: the robot class appears over the static view
    assert (obs["semantic"][0] == ROBOT).any()
    assert not (table.semantic[1, 0, 1] == ROBOT).any()
    changed = obs["semantic"][0] != table.semantic[1, 0, 1]
    assert (obs["depth"][0][changed] < table.depth[1, 0, 1][changed]).all()
    assert (obs["semantic"][1] == ROBOT).any()
    # idle slots are blank
    assert (obs["semantic"][2:] == 0).all() and (obs["depth"][2:] == 0).all() and (obs["instruction"][2:] == 0).all()
    assert (obs["instruction"][0] == e.vocabulary.encode(e.directions[0].text)).all()
    assert (obs["instruction"][0] > 0).sum() == 15  # "walk to the door . go into the hall . stop at the end ."
    # robot 1 turns away (north): it sees the plain view
    act(e, [R, R])
    obs = e.observe()
    assert (obs["semantic"][1] == table.semantic[1, 2, 0]).all()
    act(e, [L, 0])  # robot 0 faces east again, robot 1 west again
    assert (e.observe()["semantic"][0] == ROBOT).any()
    # a robot that left is drawn nowhere; its final view is still available
    e.stop(np.array([1]))
    obs = e.observe()
    assert (obs["semantic"][0] == table.semantic[1, 0, 1]).all()
    final = e.observe(np.array([1]), include_inactive=True)
    plain = final["semantic"][0] != ROBOT
    assert (final["semantic"][0][plain] == table.semantic[1, 2, 3][plain]).all() and not plain.all()  # robot 0 is in sight


def test_solo_house_is_unaffected_by_other_houses():
    """The same robot, episode and actions in slot 0 of a 1-slot engine and slot 37 of a 64-slot one."""
    rng = np.random.default_rng(3)
    alone = make_engine(slots=1, robots=3)
    crowd = make_engine(slots=64, robots=3)
    place(alone, [(1, 0, 1)], direction="d0")
    place(crowd, [(1, 0, 1)], direction="d0", slot=37)
    # every other slot is full of robots doing random things
    for k in range(64):
        if k != 37:
            place(crowd, [(1, 0, 1), (0, 2, 2), (2, 4, 0)], direction="d0", slot=k)
    me = 37 * 3
    for t in range(12):
        a = int(rng.integers(3))
        acts = rng.integers(0, 3, size=crowd.num_robots)
        acts[me] = a
        acts[me + 1: me + 3] = 0
        r1, t1, u1 = alone.step(np.array([a, 0, 0]))
        r2, t2, u2 = crowd.step(acts)
        assert (r1[0], t1[0], u1[0]) == (r2[me], t2[me], u2[me])
        assert (alone.pose[0] == crowd.pose[me]).all()
        o1, o2 = alone.observe(), crowd.observe()
        for key in o1:
            assert (o1[key][0] == o2[key][me]).all(), key


@pytest.mark.parametrize("value", [3, -1, 1.5, float("nan"), True, "1", None, [1, 2], np.array([0, 1])])
def test_check_action_rejects_bad_values(value):
    with pytest.raises(ValueError, match="robot_2") as error:
        check_action("robot_2", value)
    assert repr(value)[:10] in str(error.value) or "shape" in str(error.value)


def test_check_action_accepts_integral_values():
    assert [check_action("r", v) for v in (0, np.int32(1), 2.0, np.float32(1.0), np.array(2))] == [0, 1, 2, 1, 2]


def test_check_action_array_names_the_slot():
    names = ["h0/robot_0", "h0/robot_1", "h0/robot_2"]
    with pytest.raises(ValueError, match=r"h0/robot_1.*got 7"):
        check_action_array(np.array([0, 7, 1]), 3, names=names)
    with pytest.raises(ValueError, match=r"h0/robot_2.*nan"):
        check_action_array(np.array([0, 1, np.nan]), 3, names=names)
    # inactive slots are not checked
    assert check_action_array(np.array([0, 7, 1]), 3, active=np.array([True, False, True])).tolist() == [0, 0, 1]
    with pytest.raises(ValueError, match="shape"):
        check_action_array(np.array([0, 1]), 3)


def test_start_refuses_taken_or_unwalkable_nodes():
    e = make_engine()
    place(e, [(1, 1, 0)])
    with pytest.raises(ValueError, match="held by another robot"):
        e.start(np.array([1]), np.array([1]), np.array([[1, 1, 2]]))
    with pytest.raises(ValueError, match="not walkable"):
        e.start(np.array([1]), np.array([1]), np.array([[2, 0, 2]]))
    with pytest.raises(ValueError, match="still in an episode"):
        e.start(np.array([0]), np.array([1]), np.array([[0, 0, 2]]))


def test_fast_compositing_equals_the_reference_composite_robots():
    """The engine's culled, sparse compositing draws exactly what views.composite_robots draws."""
    from envs.world.generate import generate_house
    from envs.world.views import composite_robots, robot_sprites

    from envs.language.directions import Direction, Step

    rng = np.random.default_rng(0)
    house = generate_house(np.random.default_rng(5), rows=12, cols=10, name="fuzz-house")
    free = [tuple(n) for n in np.argwhere(house.walkable)]
    d = Direction("dz", house.name, (Step("go.", frozenset({free[0]})),), start_region=((*free[0], 0),))
    n = 6
    e = Engine([house], [d], slots=2, robots=n, step_limit=50, encode=lambda _: np.zeros(64, np.int64))
    table = view_table(house)
    sprites = robot_sprites()
    for trial in range(40):
        e.stop(np.arange(e.num_robots))
        for k in range(2):
            cells = rng.choice(len(free), size=n, replace=False)
            poses = np.asarray([(*free[i], int(rng.integers(4))) for i in cells])
            e.start(k * n + np.arange(n), np.zeros(n, np.int64), poses)
        e.stop(np.nonzero(rng.random(e.num_robots) < 0.2)[0])
        got = e.observe()
        live = np.nonzero(e.active)[0]
        sem = np.zeros_like(got["semantic"])
        dep = np.zeros_like(got["depth"])
        p = e.pose[live]
        sem[live], dep[live] = table.semantic[p[:, 0], p[:, 1], p[:, 2]], table.depth[p[:, 0], p[:, 1], p[:, 2]]
        pairs = [(v, o) for v in live for o in live if v != o and v // n == o // n]
        v, o = np.asarray(pairs).T
        composite_robots(sem, dep, e.pose[v], e.pose[o, :2], sprites, view_index=v)
        assert (got["semantic"] == sem).all() and (got["depth"] == dep).all(), trial
        sub = np.asarray([live[0], live[-1]])
        part = e.observe(sub)
        assert (part["semantic"] == sem[sub]).all() and (part["depth"] == dep[sub]).all()
    assert (sem == ROBOT).any()  # robots were in sight


def test_kernel_is_checked_and_switchable():
    with pytest.raises(ValueError, match="kernel must be one of"):
        make_engine(kernel="fast")
    e = make_engine(kernel="auto")
    assert e.kernel == "auto" and e._scalar_step  # 4 robots: the scalar kernel steps
    assert not make_engine(slots=3, kernel="auto")._scalar_step  # 12 robots: the vectorised one
    e.kernel = "vector"
    assert not e._scalar_step
    with pytest.raises(ValueError, match="kernel must be one of"):
        e.kernel = None
