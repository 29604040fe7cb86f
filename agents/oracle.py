"""The privileged oracle: the shortest route through a direction's waypoints, among companions.

:class:`OracleAgent` reads the waypoints and the house (privileged keys; see :func:`privileged_info`)
and follows the value table of :mod:`envs.world.paths` (fewest actions from every state to the goal).
Among other robots it plans in space and time (:func:`space_time_plan`), giving way by priority
(see :class:`OracleAgent`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np

from envs.world.house import DELTAS, House
from envs.world.paths import ValueTable, value_table

Node = tuple[int, int]
Pose = tuple[int, int, int]
LEFT, FORWARD, RIGHT = 0, 1, 2


def privileged_info(split: Any, episode: Any) -> dict[str, Any]:
    """The extra info keys an evaluator passes to a privileged agent for one episode of a split."""
    return {
        "house_map": split.house_of(episode),  # "house" stays the house's name, as for every agent
        "start": tuple(int(v) for v in episode.start),
        "waypoints": split.direction_of(episode).waypoints,
    }


def space_time_plan(table: ValueTable, pose: Sequence[int], k: int, reserved: Sequence[frozenset[Node]],
                    forbidden: Sequence[frozenset[tuple[Node, Node]]], horizon: int) -> list[int] | None:
    """Fewest actions to the goal that keep off nodes other robots will hold, or ``None``.

    ``reserved[t]`` are the nodes taken by other robots at time ``t`` (t = 0 is now; times past the
    end of the list are free); ``forbidden[t]`` are moves ``(from, to)`` not allowed between times
    ``t`` and ``t + 1`` (the reverse of another robot's move: a swap, which the engine refuses).
    Waiting is done by turning. A breadth-first search over ``(time, k, pose)`` up to ``horizon`` steps.
    """
    rows, cols = table.house.grid_shape
    n = table.n
    plane = rows * cols * 4
    start = table.state(pose, k)
    layers: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # (states, parent states, actions)
    frontier = np.array([start], dtype=np.int64)
    node_of = _node_of_state(rows, cols, n)  # state -> r * cols + c
    taken = np.zeros(rows * cols, dtype=bool)  # the nodes reserved at t + 1, as a lookup table
    for t in range(horizon):
        nxt_parts, par_parts, act_parts = [], [], []
        res = reserved[t + 1] if t + 1 < len(reserved) else frozenset()
        res_keys = [r * cols + c for r, c in res]
        taken[res_keys] = True
        bad = forbidden[t] if t < len(forbidden) else frozenset()
        for action in (FORWARD, LEFT, RIGHT):
            nxt = table.successor[action, frontier]
            ok = None
            if res_keys:
                ok = ~taken[node_of[nxt]]
            if bad and action == FORWARD:  # a handful of moves: compared one by one
                here, there = node_of[frontier], node_of[nxt]
                ok = np.ones(nxt.size, dtype=bool) if ok is None else ok
                for a, b in bad:
                    ok &= (here != a[0] * cols + a[1]) | (there != b[0] * cols + b[1])
            if ok is None:
                nxt_parts.append(nxt)
                par_parts.append(frontier)
                act_parts.append(np.full(nxt.size, action, dtype=np.int8))
            else:
                nxt_parts.append(nxt[ok])
                par_parts.append(frontier[ok])
                act_parts.append(np.full(int(np.count_nonzero(ok)), action, dtype=np.int8))
        taken[res_keys] = False
        nxt = np.concatenate(nxt_parts)
        if nxt.size == 0:
            return None
        # np.unique(nxt, return_index=True) without its overhead: sorted states, each with the index
        # of its first occurrence (a stable sort keeps equal states in their order).
        order = np.argsort(nxt, kind="stable")
        ordered = nxt[order]
        keep = np.empty(ordered.size, dtype=bool)
        keep[0] = True
        np.not_equal(ordered[1:], ordered[:-1], out=keep[1:])
        states, first = ordered[keep], order[keep]
        parents = np.concatenate(par_parts)[first]
        actions = np.concatenate(act_parts)[first]
        layers.append((states, parents, actions))
        if states[-1] >= n * plane:  # sorted, and the goal layer k = n holds the largest states
            state = int(states[np.searchsorted(states, n * plane)])
            out: list[int] = []
            for states_t, parents_t, actions_t in reversed(layers):
                i = int(np.searchsorted(states_t, state))
                out.append(int(actions_t[i]))
                state = int(parents_t[i])
            return out[::-1]
        frontier = states
    return None


@lru_cache(maxsize=64)
def _node_of_state(rows: int, cols: int, n: int) -> np.ndarray:
    """``(state % plane) // 4`` for every flat state of a table with ``n`` waypoints: its node's index."""
    nodes = (np.arange((n + 1) * rows * cols * 4, dtype=np.int64) % (rows * cols * 4)) // 4
    nodes.flags.writeable = False
    return nodes


def rollout(table: ValueTable, pose: Pose, k: int, actions: Sequence[int]) -> list[Node]:
    """Nodes held after each action (index 0 = now); the list ends when the goal is reached."""
    nodes = [pose[:2]]
    for action in actions:
        pose, k = table.step(pose, k, action)
        nodes.append(pose[:2])
    return nodes  # type: ignore[return-value]


def _conflict(paths: Sequence[list[Node]], static: set[Node]) -> bool:
    """Whether planned node sequences meet (same node at one time, or a swap), or hit a static robot."""
    for i, path in enumerate(paths):
        if static & set(path[1:]):
            return True
        for j in range(i + 1, len(paths)):
            other = paths[j]
            for t in range(1, min(len(path), len(other))):
                if path[t] == other[t] or (path[t] == other[t - 1] and path[t - 1] == other[t]):
                    return True
    return False


@dataclass
class _Robot:
    group: str
    table: ValueTable
    pose: Pose
    order: int
    k: int = 0
    last: tuple[int, int] | None = None  # (k before the last action, the action) until its pose is observed


@dataclass
class OracleAgent:
    """A privileged agent that follows the waypoints by shortest paths, and gives way to other robots.

    What the evaluator must pass (and nothing else is read):

    * ``privileged = True`` tells the evaluator to add three keys to each robot's info at
      :meth:`reset` (see :func:`privileged_info`): ``"house_map"`` (the :class:`envs.world.house.House`),
      ``"start"`` (its start pose ``(row, col, heading)``) and ``"waypoints"`` (the direction's
      waypoint regions, a sequence of iterables of ``(row, col)``, i.e. ``Direction.waypoints``).
      Optionally ``"house_slot"``: robots with the same slot share a house; without it the slot is
      the robot id's prefix before ``/`` (``"h3/robot_1"`` -> ``"h3"``).
    * After every environment step (and, optionally, after reset) the evaluator calls
      :meth:`observe_privileged` with the current pose of *every* robot that is in an episode
      (robots absent from the mapping are taken to have left their house).
    * Without :meth:`observe_privileged` the oracle dead-reckons its pose from its own actions and
      the house's walls. That is exact for a robot alone in its house, and wrong once a robot bumps
      into another robot.

    Among other robots: each robot's free shortest plan is used unless the plans of the robots of
    one house (all acting in one :meth:`act` call) meet within ``window`` steps or cross a robot
    that is not the oracle's. Then the robots plan one after the other, by priority (earlier reset
    first, then robot id), each by a space-time search that keeps off the nodes the robots before it
    will hold and never asks for a swap (:func:`space_time_plan`); a robot that finds no such plan
    takes its free action, but turns instead of claiming a node a robot before it will take.
    :meth:`act` returns an action for every robot id in ``observations``; the observations
    themselves are not read.
    """

    privileged: bool = field(default=True, init=False)
    name: str = "oracle"
    window: int = 30
    slack: int = 40
    replans: int = field(default=0, init=False)
    _robots: dict[str, _Robot] = field(default_factory=dict, init=False, repr=False)
    _others: dict[str, dict[str, Node]] = field(default_factory=dict, init=False, repr=False)
    _counter: int = field(default=0, init=False, repr=False)

    def reset(self, infos: Mapping[str, Mapping[str, Any]]) -> None:
        """Begin episodes for the robots in ``infos`` (each info holds house_map, start, waypoints)."""
        for robot_id, info in infos.items():
            missing = [key for key in ("house_map", "start", "waypoints") if key not in info]
            if missing:
                raise KeyError(f"OracleAgent.reset: info of robot {robot_id!r} lacks privileged keys {missing}; "
                               "the evaluator must add them for agents with privileged = True")
            group = str(info.get("house_slot", robot_id.split("/")[0]))
            table = value_table(info["house_map"], info["waypoints"])
            start = tuple(int(v) for v in info["start"])
            self._counter += 1
            self._robots[robot_id] = _Robot(group, table, start, self._counter)  # type: ignore[arg-type]
            self._others.setdefault(group, {})[robot_id] = start[:2]  # type: ignore[assignment]

    def observe_privileged(self, poses: Mapping[str, Sequence[int]]) -> None:
        """Current poses of all robots in episodes, by robot id (see the class docstring)."""
        self._others = {}
        for robot_id, pose in poses.items():
            pose_t = (int(pose[0]), int(pose[1]), int(pose[2]))
            robot = self._robots.get(robot_id)
            group = robot.group if robot else robot_id.split("/")[0]
            self._others.setdefault(group, {})[robot_id] = pose_t[:2]
            if robot is not None:
                if robot.last is not None:
                    k_before, _ = robot.last
                    robot.k = int(robot.table.advance[k_before, pose_t[0], pose_t[1]])
                    robot.last = None
                robot.pose = pose_t
        for robot_id in [rid for rid in self._robots if rid not in poses]:
            del self._robots[robot_id]

    def act(self, observations: Mapping[str, Any]) -> dict[str, int]:
        """One action per robot id in ``observations``."""
        groups: dict[str, list[str]] = {}
        for robot_id in observations:
            robot = self._robots.get(robot_id)
            if robot is None:
                raise KeyError(f"OracleAgent.act: robot {robot_id!r} was never reset (or has left)")
            groups.setdefault(robot.group, []).append(robot_id)
        actions: dict[str, int] = {}
        for group, members in groups.items():
            actions.update(self._act_group(group, members))
        for robot_id in observations:
            robot = self._robots[robot_id]
            robot.last = (robot.k, actions[robot_id])
            robot.pose, robot.k = robot.table.step(robot.pose, robot.k, actions[robot_id])
        return {robot_id: actions[robot_id] for robot_id in observations}

    def _act_group(self, group: str, members: list[str]) -> dict[str, int]:
        members = sorted(members, key=lambda rid: (self._robots[rid].order, rid))
        static = {node for rid, node in self._others.get(group, {}).items() if rid not in self._robots}
        # Robots of this agent in the house that do not act now stand still, as far as we know.
        static |= {self._robots[rid].pose[:2] for rid in self._others.get(group, {})
                   if rid in self._robots and rid not in members}
        plans = {}
        for rid in members:
            robot = self._robots[rid]
            if robot.table.values[robot.k][robot.pose] == 0:
                plans[rid] = [LEFT]  # already at the goal (the engine ends the episode; any action will do)
            else:
                plans[rid] = robot.table.actions(robot.pose, robot.k)
        if len(members) == 1 and not static:
            return {members[0]: plans[members[0]][0]}
        paths = [rollout(self._robots[rid].table, self._robots[rid].pose, self._robots[rid].k,
                         plans[rid][: self.window]) for rid in members]
        if not _conflict(paths, static):
            return {rid: plans[rid][0] for rid in members}
        self.replans += 1
        # Plan by priority; a robot that finds no plan goes first in the next try (a higher robot
        # may have boxed it in). Keep the first order in which every robot has a plan, else the best.
        order = list(members)
        best: tuple[int, dict[str, int]] | None = None
        for _ in range(len(members)):
            out, failed = self._plan_in_order(order, plans, static)
            if best is None or len(failed) < best[0]:
                best = (len(failed), out)
            if not failed:
                break
            order = [failed[0]] + [rid for rid in order if rid != failed[0]]
        assert best is not None
        return best[1]

    def _plan_in_order(self, order: list[str], plans: Mapping[str, list[int]],
                       static: set[Node]) -> tuple[dict[str, int], list[str]]:
        reserved: list[set[Node]] = [set()]
        forbidden: list[set[tuple[Node, Node]]] = []
        out: dict[str, int] = {}
        failed: list[str] = []
        for index, rid in enumerate(order):
            robot = self._robots[rid]
            horizon = len(plans[rid]) + self.slack
            res = [set(r) | static for r in reserved] + [set(static) for _ in range(horizon + 1 - len(reserved))]
            # Robots not planned yet cannot leave their nodes at once: keep those nodes free until
            # each could have moved off (1 step if facing a free node, 2 after a turn, 3 behind).
            for later in order[index + 1:]:
                other = self._robots[later]
                for t in range(1, min(_vacate_time(other.table.house, other.pose, static), len(res))):
                    res[t].add(other.pose[:2])
            frozen = [frozenset(r) for r in res]
            plan = space_time_plan(robot.table, robot.pose, robot.k, frozen, [frozenset(f) for f in forbidden], horizon)
            if plan is None:
                failed.append(rid)
                action = plans[rid][0]
                nxt = robot.table.step(robot.pose, robot.k, action)[0][:2]
                swap = bool(forbidden) and (robot.pose[:2], nxt) in forbidden[0]
                if nxt != robot.pose[:2] and (nxt in frozen[1] or swap):
                    action = LEFT  # do not claim a node another robot takes: that would stop both
                plan = [action]
                path = [robot.pose[:2]] * (horizon + 1)  # assume it stays: the others go round it
            else:
                path = rollout(robot.table, robot.pose, robot.k, plan)
            out[rid] = plan[0]
            while len(reserved) < len(path):
                reserved.append(set())
            while len(forbidden) < len(path) - 1:
                forbidden.append(set())
            for t, node in enumerate(path):
                reserved[t].add(node)
                if t + 1 < len(path) and path[t + 1] != node:
                    forbidden[t].add((path[t + 1], node))
        return out, failed


def _vacate_time(house: House, pose: Pose, occupied: set[Node]) -> int:
    """Fewest actions a robot needs to leave its node (1, 2 or 3; 10**6 when it cannot)."""
    r, c, h = pose
    for cost, heading in ((1, h), (2, (h + 1) % 4), (2, (h - 1) % 4), (3, (h + 2) % 4)):
        if not house.blocked[r, c, heading]:
            dr, dc = DELTAS[heading]
            if (r + dr, c + dc) not in occupied:
                return cost
    return 10**6
