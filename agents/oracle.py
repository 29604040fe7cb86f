"""The privileged oracle: shortest action sequences that visit a direction's waypoints in order.

The search is over states ``(k, row, col, heading)`` where ``k`` is the number of waypoints already
reached. Every action (0 turn left, 1 forward, 2 turn right) costs 1; forward is blocked by
``house.blocked`` (and, when re-planning among other robots, by the nodes they hold). After every
action the robot's node is checked against the waypoints in order, exactly as the engine pays them:
while ``k < n`` and the node lies in region ``k``, ``k`` grows. A later region crossed early does not
count. The start pose is *not* checked (``count_start=False``): a waypoint counts after a step. The
shipped splits never start an episode inside its first waypoint, so the engine's choice there does
not matter for them.

The answer is optimal over the whole route (not greedy per waypoint): the value table
``V[k, r, c, h]`` (fewest actions from that state to the goal) is computed by vectorised Bellman
sweeps over the layered state space, which is a breadth-first search run backwards from the goal.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from envs.house import DELTAS, House

Node = tuple[int, int]
Pose = tuple[int, int, int]
LEFT, FORWARD, RIGHT = 0, 1, 2
INF = np.int32(1 << 30)


class Unreachable(ValueError):
    """No action sequence reaches the goal from the given pose."""


@dataclass(frozen=True, eq=False)
class ValueTable:
    """Fewest actions to the goal from every state ``(k, r, c, h)`` of one house and waypoint list.

    ``values`` is int32 [n + 1, rows, cols, 4] (``INF`` where the goal cannot be reached);
    ``advance`` int16 [n + 1, rows, cols] gives the layer after standing on a node in layer k;
    ``successor`` int64 [3, S] the flat successor state of each action (S = values.size).
    """

    house: House
    waypoints: tuple[frozenset[Node], ...]
    values: np.ndarray
    advance: np.ndarray
    successor: np.ndarray
    occupied: frozenset[Node] = frozenset()

    @property
    def n(self) -> int:
        return len(self.waypoints)

    def state(self, pose: Sequence[int], k: int) -> int:
        """Flat index of state ``(k, pose)``."""
        rows, cols = self.house.grid_shape
        r, c, h = (int(v) for v in pose)
        return ((k * rows + r) * cols + c) * 4 + h

    def decode(self, state: int) -> tuple[int, Pose]:
        rows, cols = self.house.grid_shape
        state, h = divmod(int(state), 4)
        state, c = divmod(state, cols)
        k, r = divmod(state, rows)
        return k, (r, c, h)

    def distance(self, pose: Sequence[int], k: int = 0) -> int:
        """Fewest actions from ``pose`` with ``k`` waypoints reached; ``-1`` if impossible."""
        value = int(self.values.reshape(-1)[self.state(pose, k)])
        return -1 if value >= INF else value

    def best_action(self, pose: Sequence[int], k: int = 0) -> int:
        """An optimal action (forward preferred on ties, then left, then right); ``Unreachable`` if none."""
        flat = self.values.reshape(-1)
        s = self.state(pose, k)
        if flat[s] >= INF:
            raise Unreachable(f"goal of the waypoints is unreachable from pose {tuple(pose)} (k={k}) in house {self.house.name!r}")
        for action in (FORWARD, LEFT, RIGHT):
            if flat[self.successor[action, s]] == flat[s] - 1:
                return action
        raise AssertionError("value table is inconsistent")  # pragma: no cover

    def actions(self, pose: Sequence[int], k: int = 0) -> list[int]:
        """An optimal action sequence from ``(pose, k)`` to the goal (empty if already there)."""
        out: list[int] = []
        s = self.state(pose, k)
        flat = self.values.reshape(-1)
        if flat[s] >= INF:
            raise Unreachable(f"goal of the waypoints is unreachable from pose {tuple(pose)} (k={k}) in house {self.house.name!r}")
        while flat[s] > 0:
            k_now, pose_now = self.decode(s)
            action = self.best_action(pose_now, k_now)
            out.append(action)
            s = int(self.successor[action, s])
        return out

    def step(self, pose: Sequence[int], k: int, action: int) -> tuple[Pose, int]:
        """The state after ``action`` (no other robots moving): ``(pose, k)``."""
        k2, pose2 = self.decode(int(self.successor[action, self.state(pose, k)]))
        return pose2, k2


def _regions(house: House, waypoints: Iterable[Iterable[Sequence[int]]]) -> tuple[frozenset[Node], ...]:
    regions = tuple(frozenset((int(n[0]), int(n[1])) for n in region) for region in waypoints)
    if not regions:
        raise ValueError("waypoints is empty: a direction has at least one step")
    for i, region in enumerate(regions):
        if not region:
            raise ValueError(f"waypoint {i} has an empty region")
        outside = [n for n in region if not house.in_bounds(n)]
        if outside:
            raise ValueError(f"waypoint {i} has nodes outside house {house.name!r} ({house.grid_shape}): {sorted(outside)[:5]}")
    return regions


def build_table(house: House, waypoints: Iterable[Iterable[Sequence[int]]],
                occupied: Iterable[Sequence[int]] = ()) -> ValueTable:
    """The value table of ``waypoints`` in ``house``; nodes in ``occupied`` cannot be entered."""
    regions = _regions(house, waypoints)
    blocked_nodes = frozenset((int(n[0]), int(n[1])) for n in occupied)
    return _build(house, regions, blocked_nodes)


@lru_cache(maxsize=512)
def _cached_table(house: House, regions: tuple[frozenset[Node], ...]) -> ValueTable:
    return _build(house, regions, frozenset())


def value_table(house: House, waypoints: Iterable[Iterable[Sequence[int]]]) -> ValueTable:
    """Cached :func:`build_table` without other robots (houses hash by identity)."""
    return _cached_table(house, _regions(house, waypoints))


def _build(house: House, regions: tuple[frozenset[Node], ...], occupied: frozenset[Node]) -> ValueTable:
    rows, cols = house.grid_shape
    n = len(regions)
    inside = np.zeros((n, rows, cols), dtype=bool)
    for k, region in enumerate(regions):
        for node in region:
            inside[k][node] = True
    advance = np.empty((n + 1, rows, cols), dtype=np.int16)
    advance[n] = n
    for k in range(n - 1, -1, -1):
        # Standing in region k with k reached completes it, and maybe the following ones at once.
        advance[k] = np.where(inside[k], advance[k + 1], k)

    blocked = np.array(house.blocked, dtype=bool, copy=True)
    if occupied:
        free = np.ones((rows, cols), dtype=bool)
        for node in occupied:
            if house.in_bounds(node):
                free[node] = False
        blocked[1:, :, 0] |= ~free[:-1, :]
        blocked[:, :-1, 1] |= ~free[:, 1:]
        blocked[:-1, :, 2] |= ~free[1:, :]
        blocked[:, 1:, 3] |= ~free[:, :-1]

    k_idx, r_idx, c_idx, h_idx = np.meshgrid(np.arange(n + 1), np.arange(rows), np.arange(cols), np.arange(4), indexing="ij")
    dr = np.array([d[0] for d in DELTAS])[h_idx]
    dc = np.array([d[1] for d in DELTAS])[h_idx]
    can = ~blocked[r_idx, c_idx, h_idx]
    r2 = np.where(can, r_idx + dr, r_idx)
    c2 = np.where(can, c_idx + dc, c_idx)

    def flat(k: np.ndarray, r: np.ndarray, c: np.ndarray, h: np.ndarray) -> np.ndarray:
        return (((k * rows + r) * cols + c) * 4 + h).reshape(-1)

    successor = np.stack([
        flat(advance[k_idx, r_idx, c_idx], r_idx, c_idx, (h_idx - 1) % 4),
        flat(advance[k_idx, r2, c2], r2, c2, h_idx),
        flat(advance[k_idx, r_idx, c_idx], r_idx, c_idx, (h_idx + 1) % 4),
    ]).astype(np.int64)
    # The goal layer costs nothing; the rest relax until nothing changes (at most |S| sweeps, in
    # practice the longest shortest path).
    values = np.full((n + 1) * rows * cols * 4, INF, dtype=np.int32)
    goal = slice(n * rows * cols * 4, None)
    values[goal] = 0
    while True:
        candidate = np.minimum(np.minimum(values[successor[0]], values[successor[1]]), values[successor[2]]) + 1
        candidate = np.minimum(candidate, INF)
        candidate[goal] = 0
        improved = candidate < values
        if not improved.any():
            break
        values = np.minimum(values, candidate)
    values = values.reshape(n + 1, rows, cols, 4)
    values.setflags(write=False)
    return ValueTable(house, regions, values, advance, successor, occupied)


def shortest_actions(house: House, start_pose: Sequence[int], waypoints: Iterable[Iterable[Sequence[int]]]) -> list[int]:
    """An optimal action list from ``start_pose`` that reaches every waypoint region in order.

    Raises :class:`Unreachable` (a ``ValueError``) naming the pose when the goal cannot be reached.
    """
    return value_table(house, waypoints).actions(start_pose, 0)


def shortest_length(house: House, start_pose: Sequence[int], waypoints: Iterable[Iterable[Sequence[int]]]) -> int:
    """Length of :func:`shortest_actions` (the ``shortest`` field of episode records, SPL's L*).

    Raises :class:`Unreachable` when the goal cannot be reached.
    """
    table = value_table(house, waypoints)
    length = table.distance(start_pose, 0)
    if length < 0:
        raise Unreachable(f"goal of the waypoints is unreachable from pose {tuple(start_pose)} in house {house.name!r}")
    return length


def privileged_info(split: Any, episode: Any) -> dict[str, Any]:
    """The extra info keys an evaluator passes to a privileged agent for one episode of a split."""
    return {
        "house": split.house_of(episode),
        "start": tuple(int(v) for v in episode.start),
        "waypoints": split.direction_of(episode).waypoints,
    }


@dataclass
class _Robot:
    group: str
    table: ValueTable
    pose: Pose
    k: int = 0
    last: tuple[int, int] | None = None  # (k before the last action, the action) until its pose is observed


@dataclass
class OracleAgent:
    """A privileged agent that follows the waypoints by shortest paths.

    What the evaluator must pass (and nothing else is read):

    * ``privileged = True`` tells the evaluator to add three keys to each robot's info at
      :meth:`reset` (see :func:`privileged_info`): ``"house"`` (the :class:`envs.house.House`),
      ``"start"`` (its start pose ``(row, col, heading)``) and ``"waypoints"`` (the direction's
      waypoint regions, a sequence of iterables of ``(row, col)``, i.e. ``Direction.waypoints``).
      Optionally ``"house_slot"``: robots with the same slot share a house; without it the slot is
      the robot id's prefix before ``/`` (``"h3/robot_1"`` -> ``"h3"``).
    * After every environment step (and, optionally, after reset) the evaluator calls
      :meth:`observe_privileged` with the current pose of *every* robot that is in an episode
      (robots absent from the mapping are taken to have left their house). Robots of one house are
      then treated as obstacles: when another robot stands on the oracle's planned path, it
      re-plans with their nodes blocked (falling back to the free plan if that is impossible).
    * Without :meth:`observe_privileged` the oracle dead-reckons its pose from its own actions and
      the house's walls. That is exact for a robot alone in its house, and wrong once a robot bumps
      into another robot.

    :meth:`act` returns an action for every robot id in ``observations``; the observations
    themselves are not read.
    """

    privileged: bool = field(default=True, init=False)
    name: str = "oracle"
    replans: int = field(default=0, init=False)
    _robots: dict[str, _Robot] = field(default_factory=dict, init=False, repr=False)
    _others: dict[str, dict[str, Node]] = field(default_factory=dict, init=False, repr=False)

    def reset(self, infos: Mapping[str, Mapping[str, Any]]) -> None:
        """Begin episodes for the robots in ``infos`` (each info holds house, start, waypoints)."""
        for robot_id, info in infos.items():
            missing = [key for key in ("house", "start", "waypoints") if key not in info]
            if missing:
                raise KeyError(f"OracleAgent.reset: info of robot {robot_id!r} lacks privileged keys {missing}; "
                               "the evaluator must add them for agents with privileged = True")
            group = str(info.get("house_slot", robot_id.split("/")[0]))
            table = value_table(info["house"], info["waypoints"])
            start = tuple(int(v) for v in info["start"])
            self._robots[robot_id] = _Robot(group, table, start)  # type: ignore[arg-type]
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
        actions: dict[str, int] = {}
        for robot_id in observations:
            robot = self._robots.get(robot_id)
            if robot is None:
                raise KeyError(f"OracleAgent.act: robot {robot_id!r} was never reset (or has left)")
            action = self._choose(robot_id, robot)
            actions[robot_id] = action
            robot.last = (robot.k, action)
            robot.pose, robot.k = robot.table.step(robot.pose, robot.k, action)
        return actions

    def _choose(self, robot_id: str, robot: _Robot) -> int:
        table = robot.table
        if table.values[robot.k][robot.pose] == 0:
            return LEFT  # already at the goal (the engine ends the episode; any action is fine)
        others = {node for rid, node in self._others.get(robot.group, {}).items() if rid != robot_id}
        if not others or not self._path_hits(table, robot.pose, robot.k, others):
            return table.best_action(robot.pose, robot.k)
        self.replans += 1
        detour = _build(table.house, table.waypoints, frozenset(others))
        if detour.values[robot.k][robot.pose] < INF:
            return detour.best_action(robot.pose, robot.k)
        return table.best_action(robot.pose, robot.k)

    @staticmethod
    def _path_hits(table: ValueTable, pose: Pose, k: int, others: set[Node]) -> bool:
        for action in table.actions(pose, k):
            pose, k = table.step(pose, k, action)
            if pose[:2] in others:
                return True
        return False
