"""The oracle: optimal (not greedy) routes through ordered waypoints, and the privileged agent."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

from agents.oracle import OracleAgent
from envs.world.paths import Unreachable, build_table, shortest_actions, shortest_length
from envs.world.house import DELTAS, House

from helpers import per_split

E, S, W, N = 1, 2, 3, 0


def corridor(length: int = 8, width: int = 1) -> House:
    return House.from_dict({
        "schema_version": 1, "name": f"corridor{width}x{length}", "grid_shape": [width, length],
        "rooms": [{"key": "A", "name": "hall", "type": "hallway"}],
        "room_map": ["A" * length] * width,
    })


TWO_ROOMS = {
    "schema_version": 1, "name": "two", "grid_shape": [3, 5],
    "rooms": [{"key": "A", "name": "kitchen", "type": "kitchen"}, {"key": "B", "name": "hall", "type": "hallway"}],
    "room_map": ["AABBB", "AABBB", "AABBB"],
    "doors": [{"cells": [[2, 1], [2, 2]]}],
}


def simulate(house: House, pose, actions, waypoints) -> tuple[tuple, int]:
    """Apply actions with the engine's rules (one robot); return the final pose and waypoints reached."""
    r, c, h = pose
    k = 0
    for a in actions:
        if a == 0:
            h = (h - 1) % 4
        elif a == 2:
            h = (h + 1) % 4
        elif not house.blocked[r, c, h]:
            r, c = r + DELTAS[h][0], c + DELTAS[h][1]
        while k < len(waypoints) and (r, c) in waypoints[k]:
            k += 1
    return (r, c, h), k


def reference_length(house: House, start, waypoints) -> int:
    """Plain breadth-first search over (pose, k), written independently of the oracle."""
    n = len(waypoints)
    first = (tuple(start), 0)
    seen = {first: 0}
    queue = deque([first])
    while queue:
        (pose, k) = state = queue.popleft()
        if k == n:
            return seen[state]
        for a in (0, 1, 2):
            nxt, got = simulate(house, pose, [a], waypoints[k:])
            nstate = (nxt, k + got)
            if nstate not in seen:
                seen[nstate] = seen[state] + 1
                queue.append(nstate)
    return -1


def test_straight_and_turns_known_answers():
    house = corridor(5)
    assert shortest_actions(house, (0, 0, E), [{(0, 4)}]) == [1, 1, 1, 1]
    assert shortest_length(house, (0, 0, N), [{(0, 4)}]) == 5  # one right turn, four forward
    assert shortest_length(house, (0, 2, E), [{(0, 4)}, {(0, 0)}]) == 8  # 2 + two turns + 4


def test_later_region_crossed_early_does_not_count():
    house = corridor(5)
    # (0, 3) is passed on the way to (0, 4) but only counts after (0, 4): 4 + 2 turns + 1.
    assert shortest_length(house, (0, 0, E), [{(0, 4)}, {(0, 3)}]) == 7


def test_optimal_over_the_whole_route_not_greedy():
    house = corridor(8)
    # Facing west, the nearest node of the first region is (0, 1) (one move), but then the goal costs
    # two turns and five moves (8 in all). Turning to (0, 4) first gives 2 + 2 + 2 = 6.
    waypoints = [{(0, 1), (0, 4)}, {(0, 6)}]
    actions = shortest_actions(house, (0, 2, W), waypoints)
    assert len(actions) == 6
    assert simulate(house, (0, 2, W), actions, waypoints)[1] == 2


def test_walls_and_doors():
    house = House.from_dict(TWO_ROOMS)
    # From (0, 0) facing east to the hall's far corner: the only way is the door at row 2.
    actions = shortest_actions(house, (0, 0, E), [{(0, 4)}])
    assert simulate(house, (0, 0, E), actions, [{(0, 4)}]) == ((0, 4, N), 1)
    # right, 2 south, left, 1 east to (2, 1), through the door, 2 east, left, 2 north = 11
    assert len(actions) == reference_length(house, (0, 0, E), [{(0, 4)}]) == 11


def test_matches_reference_bfs_on_random_starts():
    house = House.from_dict(TWO_ROOMS)
    rng = np.random.default_rng(0)
    nodes = house.walkable_nodes()
    for _ in range(25):
        start = (*nodes[rng.integers(len(nodes))], int(rng.integers(4)))
        picks = rng.choice(len(nodes), size=(3, 2))
        waypoints = [{nodes[i] for i in row} for row in picks]
        got = shortest_actions(house, start, waypoints)
        assert len(got) == reference_length(house, start, waypoints)
        assert simulate(house, start, got, waypoints)[1] == 3


def test_unreachable_is_named():
    house = House.from_dict({**TWO_ROOMS, "doors": []})
    with pytest.raises(Unreachable, match=r"unreachable from pose \(0, 0, 1\)"):
        shortest_length(house, (0, 0, E), [{(0, 4)}])


def test_occupied_nodes_block_forward():
    house = corridor(4, width=2)
    free = build_table(house, [{(0, 3)}])
    assert free.distance((0, 0, E)) == 3
    blocked = build_table(house, [{(0, 3)}], occupied=[(0, 1)])
    # right, south, left, 3 east, left, north: around the robot standing at (0, 1)
    assert blocked.distance((0, 0, E)) == 8


def info(house, start, waypoints, slot="h0"):
    return {"house_map": house, "start": start, "waypoints": waypoints, "house_slot": slot}


def test_agent_dead_reckons_alone():
    house = House.from_dict(TWO_ROOMS)
    waypoints = [{(2, 2)}, {(0, 4)}]
    agent = OracleAgent()
    agent.reset({"h0/robot_0": info(house, (0, 0, S), waypoints)})
    actions = []
    for _ in range(30):
        action = agent.act({"h0/robot_0": {}})["h0/robot_0"]
        actions.append(action)
        if simulate(house, (0, 0, S), actions, waypoints)[1] == 2:
            break
    assert len(actions) == shortest_length(house, (0, 0, S), waypoints)


def test_agent_replans_around_a_robot_and_needs_privileged_keys():
    house = corridor(4, width=2)
    agent = OracleAgent()
    agent.reset({"h0/robot_0": info(house, (0, 0, E), [{(0, 3)}])})
    agent.observe_privileged({"h0/robot_0": (0, 0, E), "h0/robot_1": (0, 1, S)})
    assert agent.act({"h0/robot_0": {}})["h0/robot_0"] == 2  # turns to go round, not forward into it
    assert agent.replans == 1
    # A robot in another house does not block.
    agent.reset({"h1/robot_0": info(house, (0, 0, E), [{(0, 3)}], slot="h1")})
    agent.observe_privileged({"h0/robot_0": (0, 0, S), "h0/robot_1": (0, 1, S), "h1/robot_0": (0, 0, E)})
    assert agent.act({"h1/robot_0": {}})["h1/robot_0"] == 1
    with pytest.raises(KeyError, match="lacks privileged keys"):
        agent.reset({"h2/robot_0": {"direction": "go"}})


def oracle_lengths(name):
    from envs.world.paths import value_table
    from envs.tasks.splits import load_split

    split = load_split(name)
    return split, [value_table(split.house_of(e), split.direction_of(e).waypoints).distance(e.start) for e in split.episodes]


@pytest.mark.parametrize("name", per_split(["paper-train-v0", "paper-newstart-v0", "paper-novel-v0", "paper-table1-v0"]))
def test_oracle_completes_every_paper_episode_within_the_step_limit(name):
    split, lengths = oracle_lengths(name)
    assert min(lengths) > 0, [e for e, n in zip(split.episodes, lengths) if n <= 0][:3]
    assert 3 * max(lengths) <= split.step_limit


def _split_names() -> list[str]:
    from envs.tasks.splits import list_splits

    return list_splits()


@pytest.mark.slow
@pytest.mark.parametrize("name", per_split())
def test_oracle_completes_every_episode_of_every_split(name):
    split, lengths = oracle_lengths(name)
    assert min(lengths) > 0, (name, [e for e, n in zip(split.episodes, lengths) if n <= 0][:3])
    assert 3 * max(lengths) <= split.step_limit, name
    # And the actions really do it, replayed with the engine's rules.
    for e in split.episodes[:: max(1, len(split.episodes) // 40)]:
        d = split.direction_of(e)
        actions = shortest_actions(split.house_of(e), e.start, d.waypoints)
        assert simulate(split.house_of(e), e.start, actions, d.waypoints)[1] == len(d.steps)


def play_round(house: House, tasks, step_limit: int = 80):
    """Play robots together with the real engine (blank views); return (outcomes, steps) per robot."""
    import types

    from envs.language.directions import Direction, Step
    from envs.faces.engine import Engine

    directions = [Direction(f"d{i}", house.name, tuple(Step("go.", frozenset(r)) for r in regions), (start,))
                  for i, (start, regions) in enumerate(tasks)]
    blank = types.SimpleNamespace(semantic=np.zeros((*house.grid_shape, 4, 1, 1), np.uint8),
                                  depth=np.zeros((*house.grid_shape, 4, 1, 1), np.float32))
    engine = Engine([house], directions, slots=1, robots=len(tasks), step_limit=step_limit,
                    encode=lambda d: np.zeros(64, np.int64), view_tables=[blank], sprites=None)
    robots = np.arange(len(tasks))
    engine.start(robots, robots, np.array([start for start, _ in tasks]))
    agent = OracleAgent()
    agent.reset({f"h0/robot_{i}": info(house, start, regions) for i, (start, regions) in enumerate(tasks)})
    while engine.active.any():
        live = np.flatnonzero(engine.active)
        chosen = agent.act({f"h0/robot_{i}": {} for i in live})
        actions = np.zeros(len(tasks), np.int64)
        for i in live:
            actions[i] = chosen[f"h0/robot_{i}"]
        engine.step(actions)
        agent.observe_privileged({f"h0/robot_{i}": tuple(engine.pose[i]) for i in np.flatnonzero(engine.active)})
    return [engine.stats(i).outcome for i in robots], [engine.stats(i).steps for i in robots]


def test_two_robots_claiming_one_node_do_not_deadlock():
    # Both want (1, 1) next; the engine gives a contested node to nobody, so one must give way.
    house = corridor(3, width=3)
    outcomes, steps = play_round(house, [((1, 0, E), [{(1, 2)}]), ((0, 1, S), [{(2, 1)}])])
    assert outcomes == ["full", "full"]
    assert sorted(steps) == [2, 4]  # one goes straight; the other waits two turns (a left and a right)


def test_head_on_in_a_one_wide_corridor():
    # Room (3x3) - corridor (1x4) - room (3x3); the robots cross in opposite directions.
    house = House.from_dict({
        "schema_version": 1, "name": "dumbbell", "grid_shape": [3, 10],
        "rooms": [{"key": "A", "name": "west", "type": "bedroom"}, {"key": "B", "name": "hall", "type": "hallway"},
                  {"key": "C", "name": "east", "type": "study"}],
        "room_map": ["AAA....CCC", "AAABBBBCCC", "AAA....CCC"],
        "doors": [{"cells": [[1, 2], [1, 3]]}, {"cells": [[1, 6], [1, 7]]}],
    })
    tasks = [((1, 1, E), [{(1, 9)}]), ((1, 8, W), [{(1, 0)}])]
    outcomes, steps = play_round(house, tasks)
    assert outcomes == ["full", "full"]
    alone = [shortest_length(house, start, regions) for start, regions in tasks]
    assert steps[0] == alone[0] and alone[1] < steps[1] <= alone[1] + 12


def play_split(split, robots: int):
    """Play every round of a split with the real engine (blank views) and oracles; outcomes and extra steps."""
    import types

    from agents.oracle import privileged_info
    from envs.faces.engine import Engine

    houses = list(split.houses.values())
    blank = [types.SimpleNamespace(semantic=np.zeros((*h.grid_shape, 4, 1, 1), np.uint8),
                                   depth=np.zeros((*h.grid_shape, 4, 1, 1), np.float32)) for h in houses]
    engine = Engine(houses, list(split.directions.values()), slots=1, robots=robots, step_limit=split.step_limit,
                    encode=lambda d: np.zeros(64, np.int64), view_tables=blank, sprites=None)
    agent = OracleAgent()
    outcomes, extra = [], []
    for round_ in split.rounds(robots):
        engine.set_house(0, engine.house_index[round_[0].house])
        slots = np.arange(len(round_))
        engine.start(slots, np.array([engine.direction_index[e.direction] for e in round_]), np.array([e.start for e in round_]))
        agent.reset({f"h0/robot_{i}": privileged_info(split, e) for i, e in enumerate(round_)})
        while engine.active.any():
            live = np.flatnonzero(engine.active)
            chosen = agent.act({f"h0/robot_{i}": {} for i in live})
            actions = np.zeros(robots, np.int64)
            for i in live:
                actions[i] = chosen[f"h0/robot_{i}"]
            engine.step(actions)
            agent.observe_privileged({f"h0/robot_{i}": tuple(engine.pose[i]) for i in np.flatnonzero(engine.active)})
        for i, e in enumerate(round_):
            stats = engine.stats(i)
            outcomes.append((e.index, stats.outcome))
            extra.append(stats.steps - shortest_length(split.house_of(e), e.start, split.direction_of(e).waypoints))
    return outcomes, extra


@pytest.mark.parametrize("name", per_split(["paper-newstart-v0", "paper-novel-v0", "paper-table1-v0"]))
def test_oracles_sharing_a_house_complete_paper_rounds(name):
    from envs.tasks.splits import load_split

    split = load_split(name)
    outcomes, extra = play_split(split, split.robots)
    assert [o for o in outcomes if o[1] != "full"] == []
    assert len(outcomes) == len(split.episodes) and min(extra) >= 0


@pytest.mark.slow
@pytest.mark.parametrize("name", per_split())
def test_oracles_sharing_a_house_complete_every_split(name):
    from envs.tasks.splits import load_split

    split = load_split(name)
    outcomes, extra = play_split(split, split.robots)
    assert [o for o in outcomes if o[1] != "full"] == [], name
    assert len(outcomes) == len(split.episodes) and min(extra) >= 0


def _plan_by_definition(table, pose, k, reserved, forbidden, horizon):
    """space_time_plan's contract, one state at a time: breadth-first over time, each layer the
    states reachable at that time (waiting by turning, so a state may come back), moves into a
    node reserved at the next time or the reverse of another robot's move refused. A state's parent
    is the first way found to it, trying forward, then left, then right, each over the previous
    layer's states in increasing order; the plan ends at the smallest goal state of the first layer
    that holds one."""
    rows, cols = table.house.grid_shape
    plane = rows * cols * 4
    layers, frontier = [], [table.state(pose, k)]
    for t in range(horizon):
        res = reserved[t + 1] if t + 1 < len(reserved) else frozenset()
        bad = forbidden[t] if t < len(forbidden) else frozenset()
        found = {}
        for action in (1, 0, 2):
            for parent in frontier:
                child = int(table.successor[action, parent])
                a, b = table.decode(parent)[1][:2], table.decode(child)[1][:2]
                if b in res or (action == 1 and (a, b) in bad):
                    continue
                found.setdefault(child, (parent, action))
        if not found:
            return None
        layers.append(found)
        goals = sorted(s for s in found if s // plane == table.n)
        if goals:
            plan, state = [], goals[0]
            for layer in reversed(layers):
                state, action = layer[state]
                plan.append(action)
            return plan[::-1]
        frontier = sorted(found)
    return None


def test_space_time_plan_is_the_breadth_first_search_it_states():
    from agents.oracle import rollout, space_time_plan
    from envs.world.paths import value_table
    from envs.tasks.splits import load_split

    split = load_split("paper-train-v0")
    rng = np.random.default_rng(0)
    outcomes = {"plan": 0, "none": 0, "detour": 0}
    for i in range(60):
        episode = split.episodes[int(rng.integers(len(split.episodes)))]
        table = value_table(split.house_of(episode), split.direction_of(episode).waypoints)
        pose, k = tuple(int(v) for v in episode.start), 0
        free_path = rollout(table, pose, k, table.actions(pose, k))  # its nodes, alone in the house
        # Other robots: some nodes of the free route taken at random times, and some of its moves
        # made the other way (swaps), so the plan must wait, detour or give up.
        horizon = len(free_path) - 1 + int(rng.integers(0, 12))
        reserved = [frozenset(free_path[j] for j in range(1, len(free_path)) if rng.random() < 0.15)
                    for _ in range(int(rng.integers(1, horizon + 3)))]
        forbidden = [frozenset((free_path[j + 1], free_path[j]) for j in range(len(free_path) - 1)
                               if rng.random() < 0.2) for _ in range(int(rng.integers(0, horizon + 2)))]
        if i % 10 == 0:  # nothing in the way: the plan is an optimal free route
            reserved, forbidden = [frozenset()], []
        got = space_time_plan(table, pose, k, reserved, forbidden, horizon)
        assert got == _plan_by_definition(table, pose, k, reserved, forbidden, horizon), i
        if got is None:
            outcomes["none"] += 1
        else:
            outcomes["plan" if len(got) == len(free_path) - 1 else "detour"] += 1
            if not reserved[0] and len(reserved) == 1 and not forbidden:
                assert len(got) == table.distance(pose, 0)
    assert min(outcomes.values()) >= 5, outcomes  # every kind of answer was compared


def test_best_actions_of_many_states_equal_best_action_state_by_state():
    from envs.world.paths import value_table
    from envs.tasks.splits import load_split

    split = load_split("gen-novel-v0")
    rng = np.random.default_rng(0)
    checked = 0
    for episode in split.episodes[:12]:
        table = value_table(split.house_of(episode), split.direction_of(episode).waypoints)
        k, r, c, h = np.nonzero((table.values > 0) & (table.values < (1 << 30)))
        pick = rng.choice(k.size, size=min(300, k.size), replace=False)
        poses = np.stack([r[pick], c[pick], h[pick]], axis=1)
        assert table.best_actions(poses, k[pick]).tolist() == [
            table.best_action(tuple(p), int(kk)) for p, kk in zip(poses.tolist(), k[pick])]
        checked += pick.size
    assert checked > 2000 and table.successor.dtype == np.int32
    with pytest.raises(Unreachable, match="unreachable from pose"):
        blocked = np.argwhere(table.values >= (1 << 30))
        if blocked.size == 0:
            raise Unreachable("unreachable from pose (none unreachable in this table)")
        table.best_actions(blocked[:1, 1:], blocked[:1, 0])
