"""A batched 2.5-D raycaster: first-person semantic and depth images of a house.

The world is 2.5-D: walls are vertical segments on the grid lines (full height, floor to ceiling),
door lintels are wall pieces spanning ``[DOOR_HEIGHT, CEILING_HEIGHT]`` above each ``"door"`` opening,
and furniture (and robots) are axis-aligned boxes standing on the floor with their own height. Every
horizontal ray is intersected once with all segments and boxes; the height of the hit along each of
the image rows then follows in closed form, so a column's cost is independent of the image height
except for the per-pixel box and lintel tests.

Camera model: a pinhole camera at ``(x, y, camera.z)`` looking horizontally along the heading, square
pixels, the vertical field of view following from the aspect ratio. The ray of pixel (row i, col j) is
``forward + u_j * right + v_i * up`` (forward component 1), so the ray parameter ``t`` at a hit is the
z-depth along the optical axis. Headings use exact integer unit vectors, so a view depends on the
heading only through an exact permutation of axes (no trigonometry, no rounding drift).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from envs.world.catalog import (
    CEILING,
    CEILING_HEIGHT,
    CLASS_ID,
    DOOR_FRAME,
    DOOR_HEIGHT,
    FLOOR,
    ROBOT,
    ROBOT_HEIGHT,
    ROBOT_RADIUS,
    WALL,
)

# Forward unit vectors (x, y) per heading: north = -y, east = +x, south = +y, west = -x.
FORWARD_XY = np.array([(0.0, -1.0), (1.0, 0.0), (0.0, 1.0), (-1.0, 0.0)], dtype=np.float64)
# Right of heading h is the forward vector of heading h + 1.
RIGHT_XY = np.roll(FORWARD_XY, -1, axis=0)

# Slack when testing whether a hit lies on a segment, so rays through the shared end point of two
# merged wall runs (a corner) never leak between them.
_EPS = 1e-9
# Bound on the number of (ray x segment/box x row) elements processed at once, to bound memory.
_CHUNK_ELEMENTS = 1 << 21


@dataclass(frozen=True)
class Camera:
    """A pinhole camera: image size in pixels, horizontal field of view (degrees), height and range (m)."""

    width: int = 32
    height: int = 32
    hfov: float = 90.0
    z: float = 1.0
    max_depth: float = 30.0

    def __post_init__(self) -> None:
        if not all(isinstance(n, numbers.Integral) and n > 0 for n in (self.width, self.height)):
            raise ValueError(f"camera size must be positive integers, got {self.width} x {self.height}")
        if not 0.0 < self.hfov < 180.0:
            raise ValueError(f"camera hfov must be in (0, 180) degrees, got {self.hfov}")
        if not 0.0 < self.z < CEILING_HEIGHT:
            raise ValueError(f"camera z must be between the floor and the ceiling (0, {CEILING_HEIGHT}), got {self.z}")
        if not self.max_depth > 0:
            raise ValueError(f"camera max_depth must be positive, got {self.max_depth}")

    @property
    def tan_half_hfov(self) -> float:
        return math.tan(math.radians(self.hfov) / 2.0)

    def image_plane(self) -> tuple[np.ndarray, np.ndarray]:
        """(u [W], v [H]): right and up offsets of the pixel-centre rays on the plane forward = 1.

        Column 0 is the left edge (u < 0), row 0 the top (v > 0).
        """
        half = self.tan_half_hfov
        u = half * ((2.0 * np.arange(self.width) + 1.0) / self.width - 1.0)
        # Square pixels: the pixel pitch on the image plane is 2 * half / width in both directions.
        pitch = 2.0 * half / self.width
        v = pitch * (self.height / 2.0 - (np.arange(self.height) + 0.5))
        return u, v


def robot_box(x: float, y: float) -> tuple[float, float, float, float, float]:
    """The box ``(x0, y0, x1, y1, height)`` of a robot standing at metric position (x, y)."""
    return (x - ROBOT_RADIUS, y - ROBOT_RADIUS, x + ROBOT_RADIUS, y + ROBOT_RADIUS, ROBOT_HEIGHT)


def house_geometry(house) -> dict[str, np.ndarray]:
    """The render geometry of a house: wall and lintel segments, furniture boxes and their classes."""
    boxes = np.array([(*item.footprint, item.height) for item in house.furniture], dtype=np.float64).reshape(-1, 5)
    classes = np.array([CLASS_ID[item.kind] for item in house.furniture], dtype=np.uint8)
    return {"walls": house.wall_segments, "lintels": house.lintel_segments, "boxes": boxes, "box_classes": classes}


def pose_origins(poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(origins [N, 2] metric (x, y), headings [N]) of integer poses (row, col, heading)."""
    poses = np.asarray(poses)
    if poses.ndim != 2 or poses.shape[1] != 3:
        raise ValueError(f"poses must be an int array [N, 3] of (row, col, heading), got shape {poses.shape}")
    origins = np.stack([poses[:, 1] + 0.5, poses[:, 0] + 0.5], axis=1).astype(np.float64)
    return origins, poses[:, 2].astype(np.int64) % 4


def render_views(house, poses, camera: Camera = Camera(), instances: bool = False):
    """Render first-person views of ``house`` from integer poses ``[N, 3]`` (row, col, heading).

    Returns ``(semantic uint8 [N, H, W], depth float32 [N, H, W])``, plus ``int16 [N, H, W]`` furniture
    indices (-1 where no furniture is seen) when ``instances`` is true. Depth is the z-depth along the
    optical axis in metres, clipped to ``camera.max_depth``.
    """
    origins, headings = pose_origins(poses)
    geo = house_geometry(house)
    semantic, depth, index = raycast(
        origins, headings, camera, geo["walls"], geo["lintels"], geo["boxes"], geo["box_classes"]
    )
    return (semantic, depth, index) if instances else (semantic, depth)


def raycast(
    origins: np.ndarray,
    headings: np.ndarray,
    camera: Camera,
    walls: np.ndarray,
    lintels: np.ndarray,
    boxes: np.ndarray,
    box_classes: np.ndarray,
    *,
    floor_and_ceiling: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Raycast views from metric ``origins [N, 2]`` and headings ``[N]`` against explicit geometry.

    ``walls [S, 4]`` and ``lintels [D, 4]`` are axis-aligned segments ``(x0, y0, x1, y1)``; ``boxes
    [B, 5]`` are ``(x0, y0, x1, y1, height)`` with classes ``box_classes [B]``. Returns ``(semantic
    uint8, depth float32, box index int16)``, each ``[N, H, W]``. Without ``floor_and_ceiling`` a ray
    that hits nothing gets depth ``inf`` (used for robot sprites); otherwise depth is clipped to
    ``camera.max_depth``.
    """
    origins = np.asarray(origins, dtype=np.float64).reshape(-1, 2)
    headings = np.asarray(headings, dtype=np.int64).reshape(-1) % 4
    n = origins.shape[0]
    h_px, w_px = camera.height, camera.width
    u, v = camera.image_plane()
    walls = np.asarray(walls, dtype=np.float64).reshape(-1, 4)
    lintels = np.asarray(lintels, dtype=np.float64).reshape(-1, 4)
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
    box_classes = np.asarray(box_classes, dtype=np.uint8).reshape(-1)
    if box_classes.shape[0] != boxes.shape[0]:
        raise ValueError(f"box_classes has {box_classes.shape[0]} entries for {boxes.shape[0]} boxes")

    # Floor / ceiling distance depends on the row only.
    z0 = camera.z
    with np.errstate(divide="ignore"):
        t_rows = np.where(v < 0, -z0 / v, np.where(v > 0, (CEILING_HEIGHT - z0) / v, np.inf))
    row_class = np.where(v < 0, FLOOR, CEILING).astype(np.uint8)

    semantic = np.empty((n, h_px, w_px), dtype=np.uint8)
    depth = np.empty((n, h_px, w_px), dtype=np.float32)
    index = np.empty((n, h_px, w_px), dtype=np.int16)
    per_pose = w_px * max(1, walls.shape[0], h_px * max(1, lintels.shape[0], boxes.shape[0]))
    step = max(1, _CHUNK_ELEMENTS // per_pose)
    for start in range(0, n, step):
        stop = min(n, start + step)
        sem, dep, idx = _raycast_chunk(
            origins[start:stop], headings[start:stop], u, v, z0, t_rows, row_class, walls, lintels, boxes, box_classes,
            floor_and_ceiling,
        )
        semantic[start:stop] = sem
        depth[start:stop] = np.minimum(dep, camera.max_depth) if floor_and_ceiling else dep
        index[start:stop] = idx
    return semantic, depth, index


def _segment_hits(ox, oy, dx, dy, segments: np.ndarray) -> np.ndarray:
    """Ray parameter of the hit of each column ray with each axis-aligned segment ([C, S]; inf = miss)."""
    if segments.shape[0] == 0:
        return np.full((ox.shape[0], 0), np.inf)
    x0, y0, x1, y1 = (segments[:, k][None, :] for k in range(4))
    vertical = x0 == x1  # otherwise horizontal (y0 == y1)
    # For a vertical segment solve along x, for a horizontal one along y.
    plane = np.where(vertical, x0, y0)
    o_a = np.where(vertical, ox, oy)
    d_a = np.where(vertical, dx, dy)
    o_b = np.where(vertical, oy, ox)
    d_b = np.where(vertical, dy, dx)
    lo = np.where(vertical, np.minimum(y0, y1), np.minimum(x0, x1))
    hi = np.where(vertical, np.maximum(y0, y1), np.maximum(x0, x1))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (plane - o_a) / d_a
        along = o_b + t * d_b
    ok = (t > _EPS) & (along >= lo - _EPS) & (along <= hi + _EPS)
    return np.where(ok, t, np.inf)


def _raycast_chunk(
    origins, headings, u, v, z0, t_rows, row_class, walls, lintels, boxes, box_classes, floor_and_ceiling
):
    n = origins.shape[0]
    h_px, w_px = v.shape[0], u.shape[0]
    fwd = FORWARD_XY[headings]  # [n, 2]
    right = RIGHT_XY[headings]
    # Column rays, flattened to C = n * W.
    dx = (fwd[:, None, 0] + u[None, :] * right[:, None, 0]).reshape(-1, 1)
    dy = (fwd[:, None, 1] + u[None, :] * right[:, None, 1]).reshape(-1, 1)
    ox = np.repeat(origins[:, 0], w_px)[:, None]
    oy = np.repeat(origins[:, 1], w_px)[:, None]
    c = ox.shape[0]

    # Full-height walls: nearest hit per column.
    t_wall = _segment_hits(ox, oy, dx, dy, walls)
    t_wall = t_wall.min(axis=1) if t_wall.shape[1] else np.full(c, np.inf)

    # Start with floor / ceiling (or nothing), then the wall, then anything nearer.
    if floor_and_ceiling:
        best_t = np.broadcast_to(t_rows[None, :], (c, h_px)).copy()
        best_cls = np.broadcast_to(row_class[None, :], (c, h_px)).copy()
    else:
        best_t = np.full((c, h_px), np.inf)
        best_cls = np.zeros((c, h_px), dtype=np.uint8)
    best_idx = np.full((c, h_px), -1, dtype=np.int16)
    # A full-height wall is hit by every row whose floor/ceiling hit lies beyond it.
    wall_hit = t_wall[:, None] < best_t
    if not floor_and_ceiling:  # sprites: walls only count within [0, CEILING_HEIGHT]
        z_w = z0 + v[None, :] * t_wall[:, None]
        wall_hit &= (z_w >= 0) & (z_w <= CEILING_HEIGHT)
    best_t = np.where(wall_hit, t_wall[:, None], best_t)
    best_cls = np.where(wall_hit, np.uint8(WALL), best_cls)

    # Door lintels: thin wall pieces between DOOR_HEIGHT and the ceiling, only in front of the wall.
    if lintels.shape[0]:
        t_lin = _segment_hits(ox, oy, dx, dy, lintels)
        t_lin = np.where(t_lin < t_wall[:, None], t_lin, np.inf)
        cols = np.nonzero(np.isfinite(t_lin).any(axis=1))[0]
        if cols.size:
            tl = t_lin[cols][:, None, :]  # [c', 1, D]
            z = z0 + v[None, :, None] * tl
            tl = np.where((z >= DOOR_HEIGHT) & (z <= CEILING_HEIGHT), tl, np.inf).min(axis=2)  # [c', H]
            sub_t = best_t[cols]
            hit = tl < sub_t
            best_t[cols] = np.where(hit, tl, sub_t)
            best_cls[cols] = np.where(hit, np.uint8(DOOR_FRAME), best_cls[cols])

    # Boxes: slab test in the plane, then side face (entry height within the box) or top face.
    if boxes.shape[0]:
        bx0, by0, bx1, by1, bh = (boxes[:, k][None, :] for k in range(5))
        with np.errstate(divide="ignore", invalid="ignore"):
            tx0 = (bx0 - ox) / dx
            tx1 = (bx1 - ox) / dx
            ty0 = (by0 - oy) / dy
            ty1 = (by1 - oy) / dy
        # fmin / fmax ignore the NaN of 0 / 0 (a ray exactly along a box edge line).
        t_in = np.fmax(np.fmin(tx0, tx1), np.fmin(ty0, ty1))
        t_out = np.fmin(np.fmax(tx0, tx1), np.fmax(ty0, ty1))
        # The camera inside a box (t_in <= 0) sees nothing of it; boxes behind the wall are hidden.
        hit2d = (t_in < t_out) & (t_in > _EPS) & (t_in < t_wall[:, None])
        cols = np.nonzero(hit2d.any(axis=1))[0]
        used = np.nonzero(hit2d.any(axis=0))[0]
        if cols.size:
            hit2d = hit2d[np.ix_(cols, used)][:, None, :]  # [c', 1, B']
            ti = t_in[np.ix_(cols, used)][:, None, :]
            to = t_out[np.ix_(cols, used)][:, None, :]
            hgt = bh[:, used][:, None, :]
            vv = v[None, :, None]
            z_in = z0 + vv * ti
            z_out = z0 + vv * to
            side = hit2d & (z_in >= 0.0) & (z_in <= hgt)
            top = hit2d & (z_in > hgt) & (z_out < hgt)
            with np.errstate(divide="ignore", invalid="ignore"):
                t_top = (hgt - z0) / vv
            tb = np.where(side, ti, np.where(top, t_top, np.inf))  # [c', H, B']
            k = np.argmin(tb, axis=2)  # [c', H]
            tk = np.take_along_axis(tb, k[:, :, None], axis=2)[:, :, 0]
            sub_t = best_t[cols]
            hit = tk < sub_t
            best_t[cols] = np.where(hit, tk, sub_t)
            best_cls[cols] = np.where(hit, box_classes[used][k], best_cls[cols])
            best_idx[cols] = np.where(hit, used[k].astype(np.int16), best_idx[cols])

    # [C, H] -> [n, H, W]
    def image(a):
        return a.reshape(n, w_px, h_px).transpose(0, 2, 1)

    return image(best_cls), image(best_t).astype(np.float32), image(best_idx)


def render_robot_sprite(camera: Camera, forward: float, lateral: float) -> tuple[np.ndarray, np.ndarray]:
    """(mask bool [H, W], depth float32 [H, W], inf where empty) of a lone robot ``forward`` m ahead and
    ``lateral`` m to the right of the camera."""
    box = np.array([robot_box(lateral, -forward)], dtype=np.float64)
    _, depth, idx = raycast(np.zeros((1, 2)), np.zeros(1, dtype=np.int64), camera, np.zeros((0, 4)), np.zeros((0, 4)),
                            box, np.array([ROBOT], dtype=np.uint8), floor_and_ceiling=False)
    return idx[0] == 0, depth[0]
