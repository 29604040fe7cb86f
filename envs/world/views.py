"""Cached static views per (house, node, heading), robot compositing and visibility queries.

Static views never change during an episode, so every (walkable node, heading) pose of a house is
rendered once into contiguous arrays indexed ``[row, col, heading]``; the engine gathers from them.
Other robots are drawn on top from precomputed sprites: a robot's image depends only on where it
stands relative to the viewer (forward / lateral grid offset), so one sprite per offset serves every
viewer, and a per-pixel depth test against the static depth makes walls and furniture occlude it.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass, field

import numpy as np

from envs.world.catalog import ROBOT, ROBOT_RADIUS
from envs.world.house import DELTAS, House
from envs.world.render import Camera, render_robot_sprite, render_views

_DELTAS = np.asarray(DELTAS, dtype=np.int64)  # [4, (dr, dc)]


@dataclass(frozen=True, eq=False)
class ViewTable:
    """All static views of one house: ``semantic`` uint8 and ``depth`` float32 ``[rows, cols, 4, H, W]``.

    Non-walkable nodes hold zeros. ``furniture_pixels`` int32 ``[rows, cols, 4, F]`` counts the pixels
    of each furniture piece in each view (for :func:`visible_furniture`). The arrays are read-only:
    copy before drawing on them.
    """

    semantic: np.ndarray
    depth: np.ndarray
    camera: Camera
    house_name: str
    furniture_pixels: np.ndarray = field(repr=False)

    @property
    def nbytes(self) -> int:
        """Memory held by the table's arrays, in bytes."""
        return int(self.semantic.nbytes + self.depth.nbytes + self.furniture_pixels.nbytes)

    def lookup(self, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fresh (writable) copies ``(semantic [N, H, W], depth [N, H, W])`` of the views of ``poses [N, 3]``."""
        poses = np.asarray(poses, dtype=np.int64).reshape(-1, 3)
        r, c, h = poses[:, 0], poses[:, 1], poses[:, 2] % 4
        return self.semantic[r, c, h], self.depth[r, c, h]


# Memo: House (by identity; House is hashable by identity and weak-referenceable) -> {camera: table}.
# Weak keys let a house and its views be collected together.
_TABLES: weakref.WeakKeyDictionary[House, dict[Camera, ViewTable]] = weakref.WeakKeyDictionary()


def all_poses(house: House) -> np.ndarray:
    """int64 [M, 3]: every (walkable node, heading) pose, row-major then heading."""
    nodes = np.argwhere(house.walkable)
    return np.concatenate(
        [np.repeat(nodes, 4, axis=0), np.tile(np.arange(4), len(nodes))[:, None]], axis=1
    ).astype(np.int64)


def view_table(house: House, camera: Camera = Camera()) -> ViewTable:
    """The static views of every walkable pose of ``house``, rendered once and memoised per (house, camera)."""
    per_house = _TABLES.setdefault(house, {})
    table = per_house.get(camera)
    if table is None:
        table = build_view_table(house, camera)
        per_house[camera] = table
    return table


def cached_view_table(house: House, camera: Camera = Camera()) -> ViewTable | None:
    """The memoised table of (house, camera) if one was built, else None (never renders)."""
    return _TABLES.get(house, {}).get(camera)


def build_view_table(house: House, camera: Camera) -> ViewTable:
    """Render the static views of every walkable pose of ``house`` (uncached: :func:`view_table` memoises it)."""
    rows, cols = house.grid_shape
    shape = (rows, cols, 4, camera.height, camera.width)
    semantic = np.zeros(shape, dtype=np.uint8)
    depth = np.zeros(shape, dtype=np.float32)
    n_furn = len(house.furniture)
    counts = np.zeros((rows, cols, 4, n_furn), dtype=np.int32)
    poses = all_poses(house)
    if len(poses):
        sem, dep, idx = render_views(house, poses, camera, instances=True)
        r, c, h = poses[:, 0], poses[:, 1], poses[:, 2]
        semantic[r, c, h] = sem
        depth[r, c, h] = dep
        counts[r, c, h] = _instance_counts(idx, n_furn)
    for array in (semantic, depth, counts):
        array.setflags(write=False)
    return ViewTable(semantic, depth, camera, house.name, counts)


def _instance_counts(index: np.ndarray, n_furn: int) -> np.ndarray:
    """int32 [N, F]: pixels of each furniture index in each instance image [N, H, W]."""
    n = index.shape[0]
    flat = index.reshape(n, -1).astype(np.int64)
    keys = (np.arange(n)[:, None] * (n_furn + 1) + flat + 1).ravel()  # -1 maps to slot 0
    counts = np.bincount(keys, minlength=n * (n_furn + 1)).reshape(n, n_furn + 1)
    return counts[:, 1:].astype(np.int32)


def visible_furniture(house: House, poses, camera: Camera = Camera(), min_pixels: int = 1) -> list[set[int]]:
    """For each pose ``(row, col, heading)``, the indices of the furniture seen in at least ``min_pixels`` pixels.

    Uses the memoised view table when one exists for (house, camera); otherwise renders just these
    poses (the result is identical either way).
    """
    poses = np.asarray(poses, dtype=np.int64).reshape(-1, 3)
    if min_pixels < 1:
        raise ValueError(f"min_pixels must be at least 1, got {min_pixels}")
    n_furn = len(house.furniture)
    if len(poses) == 0 or n_furn == 0:
        return [set() for _ in range(len(poses))]
    table = cached_view_table(house, camera)
    counts = np.zeros((len(poses), n_furn), dtype=np.int32)
    if table is not None:
        walk = house.walkable[poses[:, 0], poses[:, 1]]
        w = np.nonzero(walk)[0]
        counts[w] = table.furniture_pixels[poses[w, 0], poses[w, 1], poses[w, 2] % 4]
        todo = np.nonzero(~walk)[0]
    else:
        todo = np.arange(len(poses))
    if todo.size:
        _, _, idx = render_views(house, poses[todo], camera, instances=True)
        counts[todo] = _instance_counts(idx, n_furn)
    return [set(np.nonzero(row >= min_pixels)[0].tolist()) for row in counts]


class RobotSprites:
    """Images of a robot standing at each grid offset relative to a viewer.

    Offset ``(f, l)``: ``f`` nodes forward (0 <= f <= reach) and ``l`` nodes to the right (negative:
    left, |l| <= reach). ``mask`` bool and ``depth`` float32 (inf where empty) are
    ``[reach + 1, 2 * reach + 1, H, W]``, indexed ``[f, l + reach]``; ``visible`` bool ``[reach + 1,
    2 * reach + 1]`` says whether the sprite has any pixel. Robots behind the viewer (f < 0) lie wholly
    behind the image plane (the robot's half-size is below 1 m) and are never visible for hfov < 180;
    f == 0 (beside the viewer) is visible only at very wide fields of view and is included.
    The default reach covers everything within ``camera.max_depth``.
    """

    def __init__(self, camera: Camera = Camera(), reach: int | None = None) -> None:
        if reach is None:
            reach = int(math.ceil(camera.max_depth + ROBOT_RADIUS))
        if reach < 1:
            raise ValueError(f"reach must be at least 1, got {reach}")
        self.camera = camera
        self.reach = int(reach)
        n_f, n_l = self.reach + 1, 2 * self.reach + 1
        shape = (n_f, n_l, camera.height, camera.width)
        self.mask = np.zeros(shape, dtype=bool)
        self.depth = np.full(shape, np.inf, dtype=np.float32)
        half = camera.tan_half_hfov
        for f in range(n_f):
            for li in range(n_l):
                lateral = li - self.reach
                # Skip offsets clearly outside the horizontal field of view (cheap pre-test; the
                # render decides exactly for the rest).
                if abs(lateral) - ROBOT_RADIUS > (f + ROBOT_RADIUS) * half + 1e-9:
                    continue
                if f + ROBOT_RADIUS <= 0:
                    continue
                m, d = render_robot_sprite(camera, float(f), float(lateral))
                self.mask[f, li] = m
                self.depth[f, li] = np.where(m, d, np.inf)
        self.visible = self.mask.any(axis=(2, 3))
        for array in (self.mask, self.depth, self.visible):
            array.setflags(write=False)

    @property
    def nbytes(self) -> int:
        return int(self.mask.nbytes + self.depth.nbytes)

    def offsets(self, viewer_poses: np.ndarray, other_nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(forward [P], lateral [P]) grid offsets of ``other_nodes [P, 2]`` seen from ``viewer_poses [P, 3]``."""
        viewer_poses = np.asarray(viewer_poses, dtype=np.int64).reshape(-1, 3)
        other_nodes = np.asarray(other_nodes, dtype=np.int64).reshape(-1, 2)
        d = other_nodes - viewer_poses[:, :2]
        h = viewer_poses[:, 2] % 4
        fwd = _DELTAS[h]
        right = _DELTAS[(h + 1) % 4]
        return (d * fwd).sum(axis=1), (d * right).sum(axis=1)


_SPRITES: dict[tuple[Camera, int | None], RobotSprites] = {}


def robot_sprites(camera: Camera = Camera(), reach: int | None = None) -> RobotSprites:
    """Memoised :class:`RobotSprites` per (camera, reach)."""
    key = (camera, reach)
    if key not in _SPRITES:
        _SPRITES[key] = RobotSprites(camera, reach)
    return _SPRITES[key]


def composite_robots(
    semantic: np.ndarray,
    depth: np.ndarray,
    viewer_poses: np.ndarray,
    other_nodes: np.ndarray,
    sprites: RobotSprites,
    view_index: np.ndarray | None = None,
) -> int:
    """Draw other robots onto views in place, where the robot is nearer than what the view shows.

    Pair ``p`` draws a robot standing at ``other_nodes[p]`` (row, col) onto view ``view_index[p]``
    (default ``p``) of ``semantic`` uint8 / ``depth`` float32 ``[V, H, W]``, seen from
    ``viewer_poses[p]``. Several pairs may share a view (a robot seeing several others). Offsets out of
    the sprites' reach or behind the viewer are skipped. Returns the number of pairs drawn (visible
    sprites; occlusion may still hide them).
    """
    viewer_poses = np.asarray(viewer_poses, dtype=np.int64).reshape(-1, 3)
    other_nodes = np.asarray(other_nodes, dtype=np.int64).reshape(-1, 2)
    if viewer_poses.shape[0] != other_nodes.shape[0]:
        raise ValueError(f"viewer_poses has {viewer_poses.shape[0]} rows but other_nodes has {other_nodes.shape[0]}")
    if view_index is None:
        views = np.arange(viewer_poses.shape[0])
    else:
        views = np.asarray(view_index, dtype=np.int64).reshape(-1)
    if views.shape[0] != viewer_poses.shape[0]:
        raise ValueError(f"view_index has {views.shape[0]} entries for {viewer_poses.shape[0]} pairs")
    f, l = sprites.offsets(viewer_poses, other_nodes)
    reach = sprites.reach
    ok = (f >= 0) & (f <= reach) & (np.abs(l) <= reach)
    fi, li = np.where(ok, f, 0), np.where(ok, l + reach, 0)
    ok &= sprites.visible[fi, li]
    sel = np.nonzero(ok)[0]
    if sel.size == 0:
        return 0
    fi, li, vi = fi[sel], li[sel], views[sel]
    # Pairs sharing a view are drawn in successive rounds so that each fancy-indexed write touches
    # every view at most once; within a round the writes are independent.
    order = np.argsort(vi, kind="stable")
    fi, li, vi = fi[order], li[order], vi[order]
    first = np.r_[True, vi[1:] != vi[:-1]]
    group_start = np.maximum.accumulate(np.where(first, np.arange(vi.size), 0))
    rank = np.arange(vi.size) - group_start
    for k in range(int(rank.max()) + 1):
        m = rank == k
        v_k = vi[m]
        sd = sprites.depth[fi[m], li[m]]  # [P', H, W]
        cur = depth[v_k]
        nearer = sd < cur
        depth[v_k] = np.where(nearer, sd, cur)
        semantic[v_k] = np.where(nearer, np.uint8(ROBOT), semantic[v_k])
    return int(sel.size)
