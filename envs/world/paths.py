"""Shortest paths on the grid: action sequences that visit a direction's waypoints in order.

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

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import cached_property, lru_cache
from typing import Any

import numpy as np

from envs.world.house import DELTAS, House

__all__ = ["INF", "Unreachable", "ValueTable", "build_table", "route_lengths", "shortest_actions", "shortest_length",
           "value_table"]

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
    ``successor`` int32 [3, S] the flat successor state of each action (S = values.size; int32 halves
    the table that the cache of :func:`value_table` holds for every direction labelled).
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

    @cached_property
    def _shape(self) -> tuple[int, int]:
        return self.house.grid_shape

    def state(self, pose: Sequence[int], k: int) -> int:
        """Flat index of state ``(k, pose)``."""
        rows, cols = self._shape
        return ((k * rows + int(pose[0])) * cols + int(pose[1])) * 4 + int(pose[2])

    def decode(self, state: int) -> tuple[int, Pose]:
        rows, cols = self._shape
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
            raise Unreachable(f"goal of the waypoints is unreachable from pose {tuple(pose)} (k={k}) "
                              f"in house {self.house.name!r}")
        for action in (FORWARD, LEFT, RIGHT):
            if flat[self.successor[action, s]] == flat[s] - 1:
                return action
        raise AssertionError("value table is inconsistent")  # pragma: no cover

    def best_actions(self, poses: np.ndarray, ks: np.ndarray) -> np.ndarray:
        """:meth:`best_action` of many states at once: int64 [N] for ``poses`` [N, 3] and ``ks`` [N]
        (the same ties: forward, then left, then right; left at the goal, as :class:`OracleAgent`
        does); ``Unreachable`` naming the first state from which the goal cannot be reached."""
        poses = np.asarray(poses, dtype=np.int64).reshape(-1, 3)
        ks = np.asarray(ks, dtype=np.int64).reshape(-1)
        rows, cols = self._shape
        states = ((ks * rows + poses[:, 0]) * cols + poses[:, 1]) * 4 + poses[:, 2]
        flat = self.values.reshape(-1)
        now = flat[states]
        if (now >= INF).any():
            i = int(np.argmax(now >= INF))
            raise Unreachable(f"goal of the waypoints is unreachable from pose {tuple(poses[i].tolist())} "
                              f"(k={int(ks[i])}) in house {self.house.name!r}")
        out = np.full(states.size, RIGHT, dtype=np.int64)
        for action in (LEFT, FORWARD):  # later assignments win: forward over left over right
            out[flat[self.successor[action, states]] == now - 1] = action
        out[now == 0] = LEFT
        return out

    def actions(self, pose: Sequence[int], k: int = 0) -> list[int]:
        """An optimal action sequence from ``(pose, k)`` to the goal (empty if already there)."""
        out: list[int] = []
        s = self.state(pose, k)
        flat = self.values.reshape(-1)
        if flat[s] >= INF:
            raise Unreachable(f"goal of the waypoints is unreachable from pose {tuple(pose)} (k={k}) "
                              f"in house {self.house.name!r}")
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
            raise ValueError(f"waypoint {i} has nodes outside house {house.name!r} ({house.grid_shape}): "
                             f"{sorted(outside)[:5]}")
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

    k_idx, r_idx, c_idx, h_idx = np.meshgrid(np.arange(n + 1), np.arange(rows), np.arange(cols), np.arange(4),
                                             indexing="ij")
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
    ]).astype(np.int32)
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


def shortest_actions(house: House, start_pose: Sequence[int],
                     waypoints: Iterable[Iterable[Sequence[int]]]) -> list[int]:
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


def route_lengths(split: Any) -> list[int]:
    """The oracle's shortest length (actions) of each of ``split``'s episodes, alone in its house;
    -1 where the goal cannot be reached."""
    return [value_table(split.house_of(e), split.direction_of(e).waypoints).distance(e.start) for e in split.episodes]
