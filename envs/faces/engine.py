"""The rules of the world: K house slots x N robots, no API glue.

Every face of the benchmark (``envs.faces.parallel``, ``envs.faces.single``, ``envs.faces.batched``) drives one
:class:`Engine`; the engine knows houses, directions, poses and views, never Gymnasium or PettingZoo.

Layout. Robot ``b = k * N + i`` is robot ``i`` of house slot ``k``. Each slot holds one house (an index
into ``engine.houses``) that may change between rounds. Per-robot state is a set of flat arrays of
length ``B = K * N``; a robot is *active* while it plays an episode. A robot whose episode ended is
inactive: it has left the house (it no longer blocks nor appears in views) but its last pose and
episode statistics stay readable until the slot starts a new episode.

Views. The static view tables of all houses are flattened into one table of every walkable pose
(plus one blank view for idle slots), so a single ``np.take`` gathers all robots' views. Other robots
are drawn in only for the (viewer, other) pairs whose offset has a visible sprite
(:class:`envs.world.views.RobotSprites`); walls and furniture occlude them by a per-pixel depth test.

Rules (one call to :meth:`Engine.step`, all active robots simultaneously):

1. Action ``0`` turns left (``h - 1 mod 4``), ``2`` turns right (``h + 1 mod 4``), ``1`` moves one node
   forward. Turns always succeed.
2. A forward move is *refused* (the robot stays and one bump is counted) when
   a. a wall stands on the edge or the target node is not walkable (``House.blocked``), or
   b. the target is claimed by two or more robots this step (a contested node goes to nobody), or
   c. the target is held by a robot that does not leave it this step. A robot leaves iff its own
      move succeeds, so moves are resolved as a least fixed point: a move into a free node succeeds;
      a move into a held node succeeds iff the holder's move succeeds. Chains (A follows B follows a
      robot moving into a free node) therefore all move; swaps (A <-> B) and any closed cycle of
      moves are refused, since none of their holders can leave first.
   Every test is a set operation over all robots at once, so the outcome does not depend on the
   order robots are listed in.
3. After moving, a robot's next waypoint ``j`` counts when it stands in the region of step ``j``
   (all earlier ones being reached); several may count in one step if regions overlap. Reward
   ``+0.05`` per intermediate waypoint, ``+1.0`` for the final one; each is paid once, in order. The
   start pose is checked after the robot's first action, like every other pose.
4. The episode terminates when the final waypoint counts, and is truncated when the robot has taken
   ``step_limit`` actions without terminating. Either way the robot leaves the house.

Kernels. The rules are carried out by one of three kernels that give the same states, rewards and
views bit for bit (``tests/test_kernels.py`` drives them with the same actions and compares every
array; the fuzz test checks the rules above on each): a vectorised one, whose every test is a set
operation over all robots at once; a scalar one in plain Python, for the few robots of the
PettingZoo and Gymnasium faces, where numpy's cost per call outweighs the work; and a compiled one
(:mod:`envs.faces.compiled`: the scalar kernel's loops in C, house by house, and the views drawn in
one loop over the robots instead of thirty numpy passes over all of them), built on first use where
a C compiler is found. ``kernel="auto"`` (the default) steps with the scalar kernel when the engine
has at most :data:`SCALAR_MAX` robots and observes with it when at most that many views are asked
for; otherwise it uses the compiled kernel when it could be built (and the engine has more than
SCALAR_MAX robots: a small one never builds or loads it) and the vectorised one if not.
``"vector"``, ``"scalar"`` and ``"compiled"`` force one (``"compiled"`` is refused, with the reason,
where it cannot be built).

Statistics per robot: return, steps, bumps, step number at which each waypoint counted (-1 when not
reached), the path of poses (start included) and the outcome (``"full"``: all waypoints,
``"partial"``: some, ``"none"``).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from envs.faces import compiled
from envs.language.directions import Direction
from envs.world.catalog import NUM_CLASSES, ROBOT
from envs.world.house import DELTAS, House

LEFT, FORWARD, RIGHT = 0, 1, 2
NUM_ACTIONS = 3
INTERMEDIATE_REWARD = 0.05
FINAL_REWARD = 1.0
OUTCOMES = ("none", "partial", "full")
KERNELS = ("auto", "vector", "scalar", "compiled")
#: ``kernel="auto"``: engines of at most this many robots step, and observations of at most this many
#: robots are drawn, by the scalar kernel (see the module docstring).
SCALAR_MAX = 8

_DR = np.asarray([d[0] for d in DELTAS], dtype=np.int64)
_DC = np.asarray([d[1] for d in DELTAS], dtype=np.int64)


def max_return(waypoints: int) -> float:
    """The largest return a direction with ``waypoints`` steps can pay: 1 + 0.05 x (waypoints - 1)."""
    return FINAL_REWARD + INTERMEDIATE_REWARD * (waypoints - 1)


def outcome_of(reached: int, waypoints: int) -> str:
    """``"full"`` when every waypoint was reached, ``"partial"`` when some were, ``"none"`` otherwise."""
    return "full" if reached >= waypoints else ("partial" if reached > 0 else "none")


def check_action(robot: str, value: Any) -> int:
    """The action ``value`` of ``robot`` as an int in {0, 1, 2}; ``ValueError`` naming both otherwise.

    Accepted: Python or numpy integers, 0-d / one-element integer arrays, and floats with an integral
    value (``1.0``). Rejected: bools, NaN, non-integral floats, anything else, and values outside
    {0, 1, 2}.
    """
    original = value
    if isinstance(value, np.ndarray):
        if value.size != 1:
            raise ValueError(f"action of {robot} must be one number in {{0, 1, 2}}, got an array of shape {value.shape}")
        value = value.reshape(()).item() if value.dtype != object else value.reshape(-1)[0]
    elif isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool) or value is None:
        raise ValueError(f"action of {robot} must be an integer in {{0, 1, 2}}, got {original!r}")
    if isinstance(value, float):
        if math.isnan(value) or not value.is_integer():
            raise ValueError(f"action of {robot} must be an integer in {{0, 1, 2}}, got {original!r}")
        value = int(value)
    if not isinstance(value, int):
        raise ValueError(f"action of {robot} must be an integer in {{0, 1, 2}}, got {type(original).__name__} {original!r}")
    if not 0 <= value < NUM_ACTIONS:
        raise ValueError(f"action of {robot} must be 0 (left), 1 (forward) or 2 (right), got {original!r}")
    return value


def check_action_array(actions: Any, expected: int, active: np.ndarray | None = None,
                       names: Sequence[str] | None = None) -> np.ndarray:
    """int64 [expected] actions from an array-like; ``ValueError`` naming the first bad robot and value.

    Only entries where ``active`` is True are checked (inactive slots are ignored by the engine).
    """
    array = np.asarray(actions)
    if array.shape != (expected,):
        raise ValueError(f"actions must have shape ({expected},), got {array.shape}")
    mask = np.ones(expected, dtype=bool) if active is None else np.asarray(active, dtype=bool)
    if array.dtype == np.bool_ or array.dtype == object or not np.issubdtype(array.dtype, np.number):
        bad = np.nonzero(mask)[0]
        if bad.size:
            b = int(bad[0])
            name = names[b] if names is not None else f"slot {b}"
            value = array[b].item() if isinstance(array[b], np.generic) else array[b]
            raise ValueError(f"action of {name} must be an integer in {{0, 1, 2}}, got {value!r} (dtype {array.dtype})")
        return np.zeros(expected, dtype=np.int64)
    if np.issubdtype(array.dtype, np.floating):
        ok = np.isfinite(array) & (array == np.round(array))
    else:
        ok = np.ones(expected, dtype=bool)
    ok &= (array >= 0) & (array < NUM_ACTIONS)
    bad = np.nonzero(mask & ~ok)[0]
    if bad.size:
        b = int(bad[0])
        name = names[b] if names is not None else f"slot {b}"
        raise ValueError(f"action of {name} must be 0 (left), 1 (forward) or 2 (right), got {array[b].item()!r}")
    out = np.where(mask, array, 0)
    return out.astype(np.int64, copy=False)


@dataclass(frozen=True)
class EpisodeStats:
    """What one robot did in one episode."""

    episode: int
    direction: str
    start: tuple[int, int, int]
    waypoints: int
    ret: float
    steps: int
    bumps: int
    reached: list[int | None]
    path: list[list[int]]
    terminated: bool
    truncated: bool

    @property
    def outcome(self) -> str:
        return outcome_of(sum(r is not None for r in self.reached), self.waypoints)


class Engine:
    """State and rules of ``slots`` houses with ``robots`` robots each; see the module docstring.

    ``houses``: every house any slot may hold (slot houses are indices into it). ``directions``: every
    direction an episode may follow (episodes name one by index). ``encode(direction) -> int64 [L]``
    gives the instruction tokens; each direction is encoded once, at construction.
    ``view_tables``: one table per house with ``semantic`` uint8 / ``depth`` float32
    ``[rows, cols, 4, H, W]`` (default: :func:`envs.world.views.view_table`); ``sprites``: a
    :class:`envs.world.views.RobotSprites`, or ``None`` to draw no robots.
    """

    def __init__(
        self,
        houses: Sequence[House],
        directions: Sequence[Direction],
        slots: int,
        robots: int,
        step_limit: int,
        encode: Callable[[Direction], np.ndarray],
        view_tables: Sequence[Any] | None = None,
        sprites: Any = "default",
        camera: Any = None,
        kernel: str = "auto",
    ) -> None:
        if slots < 1 or robots < 1:
            raise ValueError(f"need at least one house slot and one robot, got slots={slots}, robots={robots}")
        if step_limit < 1:
            raise ValueError(f"step_limit must be at least 1, got {step_limit}")
        self.houses: tuple[House, ...] = tuple(houses)
        self.directions: tuple[Direction, ...] = tuple(directions)
        self.slots, self.robots, self.step_limit = int(slots), int(robots), int(step_limit)
        self.num_robots = B = self.slots * self.robots
        self.kernel = kernel
        house_index = {house.name: i for i, house in enumerate(self.houses)}
        if len(house_index) != len(self.houses):
            raise ValueError(f"house names are not unique: {[h.name for h in self.houses]}")
        for d in self.directions:
            if d.house not in house_index:
                raise ValueError(f"direction {d.id!r} is in house {d.house!r}, which the engine was not given")
        if view_tables is None or sprites == "default":
            from envs.world.render import Camera
            from envs.world.views import robot_sprites, view_table

            camera = Camera() if camera is None else camera
            if view_tables is None:
                view_tables = [view_table(house, camera) for house in self.houses]
            if sprites == "default":
                sprites = robot_sprites(camera)
        self.sprites = sprites
        self.camera = camera

        # --- per-house static tables, flattened: pose key = pose_offset[h] + (r * cols + c) * 4 + heading
        shapes = [house.grid_shape for house in self.houses]
        self._cols = np.asarray([s[1] for s in shapes], dtype=np.int64)
        cells = np.asarray([s[0] * s[1] for s in shapes], dtype=np.int64)
        self._cell_offset = np.concatenate([[0], np.cumsum(cells)[:-1]]).astype(np.int64)
        self._pose_offset = self._cell_offset * 4
        self._max_cells = int(cells.max())
        self._blocked = np.concatenate([h.blocked.reshape(-1) for h in self.houses])
        self._walkable = np.concatenate([h.walkable.reshape(-1) for h in self.houses])
        # Compact view table: only walkable poses, then one blank view (index V) for idle robots.
        view_of_pose = np.full(self._blocked.size, -1, dtype=np.int64)
        sem_parts, dep_parts = [], []
        count = 0
        H = W = None
        for h, (house, table) in enumerate(zip(self.houses, view_tables)):
            sem = np.asarray(table.semantic)
            dep = np.asarray(table.depth)
            rows, cols = house.grid_shape
            if sem.shape[:3] != (rows, cols, 4) or dep.shape != sem.shape:
                raise ValueError(f"view table of house {house.name!r} has shape {sem.shape}, expected ({rows}, {cols}, 4, H, W)")
            H, W = sem.shape[3], sem.shape[4]
            walk = np.repeat(house.walkable.reshape(-1), 4)
            n = int(walk.sum())
            view_of_pose[self._pose_offset[h] + np.nonzero(walk)[0]] = count + np.arange(n)
            sem_parts.append(sem.reshape(-1, H, W)[walk])
            dep_parts.append(dep.reshape(-1, H, W)[walk])
            count += n
        self.height, self.width = int(H), int(W)
        self.blank_view = count
        self._semantic_table = np.ascontiguousarray(np.concatenate(sem_parts + [np.zeros((1, H, W), np.uint8)]))
        self._depth_table = np.ascontiguousarray(np.concatenate(dep_parts + [np.zeros((1, H, W), np.float32)]).astype(np.float32))
        self._view_of_pose = view_of_pose
        self.max_depth = float(self._depth_table.max()) if self._depth_table.size else 0.0
        if self.sprites is not None:
            self._build_sprite_tables()

        # --- directions: waypoint region masks over each house's cells, flattened
        self.num_waypoints = np.asarray([len(d.steps) for d in self.directions], dtype=np.int64)
        wmax = int(self.num_waypoints.max()) if len(self.directions) else 1
        self._dir_house = np.asarray([house_index[d.house] for d in self.directions], dtype=np.int64)
        masks = []
        self._wp_offset = np.zeros((max(len(self.directions), 1), wmax), dtype=np.int64)
        total = 0
        for i, d in enumerate(self.directions):
            house = self.houses[self._dir_house[i]]
            rows, cols = house.grid_shape
            for j, step in enumerate(d.steps):
                mask = np.zeros(rows * cols, dtype=bool)
                for (r, c) in step.region:
                    if 0 <= r < rows and 0 <= c < cols:
                        mask[r * cols + c] = True
                masks.append(mask)
                self._wp_offset[i, j] = total
                total += rows * cols
        self._wp_flat = np.concatenate(masks) if masks else np.zeros(1, dtype=bool)
        tokens = [np.asarray(encode(d), dtype=np.int64) for d in self.directions]
        self.max_tokens = int(tokens[0].shape[0]) if tokens else 0
        self._tokens = np.stack(tokens) if tokens else np.zeros((1, 0), np.int64)

        # --- per-robot state
        self.active = np.zeros(B, dtype=bool)
        self.slot_house = np.zeros(self.slots, dtype=np.int64)
        self.pose = np.zeros((B, 3), dtype=np.int64)  # row, col, heading
        self.direction = np.full(B, -1, dtype=np.int64)
        self.episode = np.full(B, -1, dtype=np.int64)
        self.next_waypoint = np.zeros(B, dtype=np.int64)
        self.steps = np.zeros(B, dtype=np.int64)
        self.bumps = np.zeros(B, dtype=np.int64)
        self.ret = np.zeros(B, dtype=np.float64)
        self.terminated = np.zeros(B, dtype=bool)
        self.truncated = np.zeros(B, dtype=bool)
        self.reached = np.full((B, wmax), -1, dtype=np.int64)
        self.path = np.zeros((B, self.step_limit + 1, 3), dtype=np.int16)
        self.start_pose = np.zeros((B, 3), dtype=np.int64)
        self._slot_of = np.repeat(np.arange(self.slots), self.robots)
        # occupancy: robot index holding key = slot * max_cells + cell, or -1
        self._occ = np.full(self.slots * self._max_cells, -1, dtype=np.int64)
        self._claim = np.full(self.slots * self._max_cells, -1, dtype=np.int64)
        self._contested = np.zeros(self.slots * self._max_cells, dtype=bool)
        self._moved = np.zeros(B, dtype=bool)
        self._compiled_scratch = np.zeros(6 * self.robots, dtype=np.int64)
        self._reward = np.zeros(B, dtype=np.float64)
        # the robots of each robot's house: others[b] = [k * N, ..., k * N + N - 1]
        self._all = np.arange(B)
        self._others = (self._slot_of * self.robots)[:, None] + np.arange(self.robots)[None, :]
        # the scalar kernel's copies of the static tables as Python values (one element read of a
        # numpy array costs as much as a small Python loop step)
        self._cols_py = self._cols.tolist()
        self._pose_offset_py = self._pose_offset.tolist()
        self._nw_py = self.num_waypoints.tolist()
        self._wp_offset_py = self._wp_offset.tolist()
        self._dr_py, self._dc_py = _DR.tolist(), _DC.tolist()

    def _build_sprite_tables(self) -> None:
        """Sparse sprites (pixel lists), the sprite of each grid offset and heading, and per-view range
        maxima of the column depths, for fast compositing.

        A robot is drawn only where it is nearer than the view; a sprite whose nearest point lies
        beyond the farthest static depth over the span of columns it touches is wholly occluded
        (walls are full height) and is skipped before any pixel is touched.
        """
        sp = self.sprites
        n_f, n_l = sp.mask.shape[:2]
        H, W = self.height, self.width
        if sp.mask.shape[2:] != (H, W):
            raise ValueError(f"sprites are {sp.mask.shape[2:]} pixels but views are {(H, W)}")
        masks = np.asarray(sp.mask).reshape(n_f * n_l, H * W)
        depths = np.asarray(sp.depth, dtype=np.float32).reshape(n_f * n_l, H * W)
        self._sp_len = masks.sum(axis=1).astype(np.int64)
        self._sp_start = np.concatenate([[0], np.cumsum(self._sp_len)[:-1]]).astype(np.int64)
        s_idx, pix = np.nonzero(masks)
        self._sp_pix = pix.astype(np.int64)
        self._sp_dep = depths[s_idx, pix]
        self._sp_cols = np.asarray(sp.mask).reshape(n_f * n_l, H, W).any(axis=1)  # [S, W]
        with np.errstate(invalid="ignore"):
            self._sp_near = np.where(self._sp_len > 0, np.where(masks, depths, np.inf).min(axis=1), np.inf).astype(np.float32)
        self._sp_nl = n_l
        # the occlusion cull's range maxima: _colmax[v, k, c] is the farthest static depth of view v in
        # columns c .. c + 2**k - 1 (a sparse table), so the farthest depth over a sprite's columns
        # (a contiguous run c0 .. c1) is the larger of two look-ups
        level = self._depth_table.max(axis=1)  # [V + 1, W]
        levels = [level]
        while (1 << len(levels)) <= W:
            half = 1 << (len(levels) - 1)
            level = level.copy()
            level[:, :W - half] = np.maximum(level[:, :W - half], level[:, half:])
            levels.append(level)
        self._colmax = np.ascontiguousarray(np.stack(levels, axis=1))  # [V + 1, levels, W]
        cols = self._sp_cols
        c0 = np.where(cols.any(axis=1), cols.argmax(axis=1), 0)
        c1 = np.where(cols.any(axis=1), W - 1 - cols[:, ::-1].argmax(axis=1), 0)
        k = np.floor(np.log2(c1 - c0 + 1)).astype(np.int64)
        # flat offsets into one view's [levels, W] block of the two look-ups (an empty sprite has
        # near = inf and is never kept, whatever they read)
        self._sp_far_a = k * W + c0
        self._sp_far_b = k * W + c1 - (1 << k) + 1
        self._colmax_flat = self._colmax.reshape(-1)
        self._colmax_stride = len(levels) * W
        # _sprite_at[(h * span + d_r) * span + d_c + key0]: the sprite of a robot (d_r, d_c) nodes from a
        # viewer heading h (|d_r|, |d_c| <= reach), or -1 when it is behind, out of reach or invisible
        reach = sp.reach
        span = 2 * reach + 1
        d_r, d_c = np.meshgrid(np.arange(-reach, reach + 1), np.arange(-reach, reach + 1), indexing="ij")
        table = np.full((4, span, span), -1, dtype=np.int32)
        for h in range(4):
            f = d_r * _DR[h] + d_c * _DC[h]
            lat = d_r * _DR[(h + 1) & 3] + d_c * _DC[(h + 1) & 3]
            inside = (f >= 0) & (f <= reach) & (np.abs(lat) <= reach)
            fi, li = np.where(inside, f, 0), np.where(inside, lat + reach, 0)
            table[h] = np.where(inside & np.asarray(sp.visible)[fi, li], fi * n_l + li, -1)
        self._sprite_at = table.reshape(-1)
        self._sprite_span = span
        self._sprite_key0 = reach * span + reach
        self._arange_n = np.arange(self.robots)[None, :]

    def _composite(self, out: dict[str, np.ndarray], vidx: np.ndarray, row: np.ndarray, sprite: np.ndarray) -> None:
        """Draw sprite ``sprite[p]`` onto output row ``row[p]`` (static view ``vidx[row[p]]``), depth-tested."""
        base = vidx[row] * self._colmax_stride
        far = np.maximum(self._colmax_flat[base + self._sp_far_a[sprite]], self._colmax_flat[base + self._sp_far_b[sprite]])
        keep = far > self._sp_near[sprite]  # else wholly behind the static view: nothing to draw
        if not keep.any():
            return
        row, sprite = row[keep], sprite[keep]
        hw = self.height * self.width
        depth = out["depth"].reshape(-1)
        semantic = out["semantic"].reshape(-1)
        # Every sprite pixel is ROBOT, so drawing the pairs one after the other (nearer than what is
        # there, then written) leaves, per pixel, the least of the static depth and the sprites'
        # depths, and ROBOT wherever a sprite is nearer than the static view: order-free, one pass.
        lens = self._sp_len[sprite]
        total = int(lens.sum())
        if total == 0:
            return
        ends = np.cumsum(lens)
        elem = np.arange(total) - np.repeat(ends - lens - self._sp_start[sprite], lens)
        target = np.repeat(row * hw, lens) + self._sp_pix[elem]
        d = self._sp_dep[elem]
        nearer = d < depth[target]
        target = target[nearer]
        np.minimum.at(depth, target, d[nearer])
        semantic[target] = ROBOT

    @property
    def kernel(self) -> str:
        """Which kernel carries out the rules: ``"auto"``, ``"vector"``, ``"scalar"`` or ``"compiled"`` (module docstring);
        settable at any time, since all give the same results."""
        return self._kernel

    @kernel.setter
    def kernel(self, value: str) -> None:
        if value not in KERNELS:
            raise ValueError(f"kernel must be one of {KERNELS}, got {value!r}")
        if value == "compiled" and compiled.library() is None:
            raise ValueError(f"kernel='compiled': the compiled kernel is unavailable ({compiled.unavailable_reason()}); "
                             "use 'auto' or 'vector'")
        self._kernel = value
        self._scalar_step = value == "scalar" or (value == "auto" and self.num_robots <= SCALAR_MAX)
        # an engine of a few robots never needs the compiled kernel: do not build or load it
        available = self.num_robots > SCALAR_MAX and compiled.library() is not None
        self._compiled_step = value == "compiled" or (value == "auto" and not self._scalar_step and available)
        self._compiled_draw = value == "compiled" or (value == "auto" and available)

    @classmethod
    def from_split(cls, split: Any, slots: int, robots: int, step_limit: int | None = None,
                   camera: Any = None, vocabulary: Any = None, sprites: Any = "default",
                   kernel: str = "auto") -> Engine:
        """An engine over every house and direction of ``split`` (houses and directions in split order).

        ``engine.house_index[name]`` / ``engine.direction_index[id]`` map names to indices.
        ``vocabulary`` defaults to the shipped one (:func:`envs.language.load_vocabulary`).
        """
        vocab = default_vocabulary(split) if vocabulary is None else vocabulary
        houses = list(split.houses.values())
        directions = list(split.directions.values())
        engine = cls(houses, directions, slots, robots, split.step_limit if step_limit is None else step_limit,
                     encode=lambda d: vocab.encode(d.text, name=d.id), sprites=sprites, camera=camera,
                     kernel=kernel)
        engine.vocabulary = vocab
        return engine

    @functools.cached_property
    def house_index(self) -> dict[str, int]:
        """House name -> index into ``houses``."""
        return {house.name: i for i, house in enumerate(self.houses)}

    @functools.cached_property
    def direction_index(self) -> dict[str, int]:
        """Direction id -> index into ``directions``."""
        return {d.id: i for i, d in enumerate(self.directions)}

    # ------------------------------------------------------------------------------- helpers
    def _cell_key(self, b: np.ndarray, rows_cols: np.ndarray | None = None) -> np.ndarray:
        """Occupancy keys of robots ``b`` at their current (or given [.., 2]) nodes."""
        rc = self.pose[b, :2] if rows_cols is None else rows_cols
        cols = self._cols[self.slot_house[self._slot_of[b]]]
        return self._slot_of[b] * self._max_cells + rc[:, 0] * cols + rc[:, 1]

    def _pose_key(self, b: np.ndarray) -> np.ndarray:
        h = self.slot_house[self._slot_of[b]]
        p = self.pose[b]
        return self._pose_offset[h] + (p[:, 0] * self._cols[h] + p[:, 1]) * 4 + p[:, 2]

    def house_of(self, b: int) -> House:
        """The house robot ``b`` is (or was last) in."""
        return self.houses[int(self.slot_house[b // self.robots])]

    def holder(self, slot: int, node: tuple[int, int]) -> int:
        """Index of the active robot standing on ``node`` of ``slot``, or -1."""
        house = self.houses[int(self.slot_house[slot])]
        return int(self._occ[slot * self._max_cells + node[0] * house.grid_shape[1] + node[1]])

    def slot_idle(self, slot: int) -> bool:
        """Whether no robot of ``slot`` is active."""
        return not self.active[slot * self.robots:(slot + 1) * self.robots].any()

    # ------------------------------------------------------------------------------- episodes
    def set_house(self, slot: int, house: int) -> None:
        """Put house ``house`` into ``slot``; the slot must be idle. Its robots' finished episodes are
        forgotten (their last poses were in the old house): until a robot starts again it observes blank."""
        if not self.slot_idle(slot):
            raise ValueError(f"slot {slot} still has active robots; it cannot change house")
        if not 0 <= house < len(self.houses):
            raise ValueError(f"house index {house} is out of range (engine has {len(self.houses)} houses)")
        self.slot_house[slot] = house
        self.direction[slot * self.robots:(slot + 1) * self.robots] = -1

    def start(self, robots: np.ndarray, directions: np.ndarray, starts: np.ndarray, episodes: np.ndarray | None = None) -> None:
        """Begin episodes: robot ``robots[m]`` follows direction ``directions[m]`` from pose ``starts[m]``.

        The robots must be inactive, their slot must hold the direction's house, and start nodes must
        be walkable and free (not held by an active robot nor by another robot starting now).
        """
        robots = np.asarray(robots, dtype=np.int64).reshape(-1)
        directions = np.asarray(directions, dtype=np.int64).reshape(-1)
        starts = np.asarray(starts, dtype=np.int64).reshape(-1, 3)
        episodes = np.full(robots.size, -1, np.int64) if episodes is None else np.asarray(episodes, np.int64).reshape(-1)
        if not (robots.size == directions.size == starts.shape[0] == episodes.size):
            raise ValueError("start: robots, directions, starts and episodes must have the same length")
        if robots.size == 0:
            return
        B, D = self.num_robots, len(self.directions)
        if robots.min() < 0 or robots.max() >= B:
            raise ValueError(f"start: robot slots must be in 0..{B - 1}, got {robots.tolist()}")
        if directions.min() < 0 or directions.max() >= D:
            raise ValueError(f"start: directions must be in 0..{D - 1}, got {directions.tolist()}")
        if self.active[robots].any():
            b = int(robots[self.active[robots]][0])
            raise ValueError(f"robot slot {b} is still in an episode; it cannot start another")
        if np.unique(robots).size != robots.size:
            raise ValueError(f"start: robot slots repeat: {robots.tolist()}")
        slot_h = self.slot_house[self._slot_of[robots]]
        wrong = self._dir_house[directions] != slot_h
        if wrong.any():
            m = int(np.nonzero(wrong)[0][0])
            raise ValueError(f"direction {self.directions[directions[m]].id!r} is not in the house of robot slot {int(robots[m])} "
                             f"({self.houses[slot_h[m]].name!r})")
        rows = np.asarray([self.houses[h].grid_shape[0] for h in slot_h])
        inside = (starts[:, 0] >= 0) & (starts[:, 0] < rows) & (starts[:, 1] >= 0) & (starts[:, 1] < self._cols[slot_h])
        if not inside.all():
            m = int(np.nonzero(~inside)[0][0])
            raise ValueError(f"start pose {starts[m].tolist()} of robot slot {int(robots[m])} is outside its house")
        keys = self._cell_key(robots, starts[:, :2])
        walk = self._walkable[self._cell_offset[slot_h] + starts[:, 0] * self._cols[slot_h] + starts[:, 1]]
        if not walk.all():
            m = int(np.nonzero(~walk)[0][0])
            raise ValueError(f"start pose {starts[m].tolist()} of robot slot {int(robots[m])} is not walkable")
        taken = self._occ[keys] >= 0
        if taken.any() or np.unique(keys).size != keys.size:
            m = int(np.nonzero(taken)[0][0]) if taken.any() else 0
            raise ValueError(f"start node {starts[m, :2].tolist()} of robot slot {int(robots[m])} is held by another robot")
        self.pose[robots] = starts
        self.pose[robots, 2] %= 4
        self.start_pose[robots] = self.pose[robots]
        self.direction[robots] = directions
        self.episode[robots] = episodes
        self.next_waypoint[robots] = 0
        self.steps[robots] = 0
        self.bumps[robots] = 0
        self.ret[robots] = 0.0
        self.terminated[robots] = False
        self.truncated[robots] = False
        self.reached[robots] = -1
        self.path[robots, 0] = self.pose[robots]
        self.active[robots] = True
        self._occ[keys] = robots

    def stop(self, robots: np.ndarray) -> None:
        """Take robots out of their episodes (they leave the house) without terminating them."""
        robots = np.asarray(robots, dtype=np.int64).reshape(-1)
        if robots.size and (robots.min() < 0 or robots.max() >= self.num_robots):
            raise ValueError(f"stop: robot slots must be in 0..{self.num_robots - 1}, got {robots.tolist()}")
        robots = robots[self.active[robots]]
        self._occ[self._cell_key(robots)] = -1
        self.active[robots] = False

    def free_start(self, slot: int, node: tuple[int, int]) -> bool:
        """Whether ``node`` of ``slot`` is free for a robot to start on."""
        return self.holder(slot, node) < 0

    def start_keys(self, robots: np.ndarray, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(occupancy keys, free bool) of ``nodes [M, 2]`` in the slots of ``robots [M]``.

        Two entries of one slot with the same node share a key; callers starting several robots at
        once must keep one per key.
        """
        keys = self._cell_key(np.asarray(robots, dtype=np.int64), np.asarray(nodes, dtype=np.int64))
        return keys, self._occ[keys] < 0

    # ------------------------------------------------------------------------------- step
    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Apply int actions [B] (already validated; inactive robots' entries are ignored).

        Returns ``(reward float64 [B], terminated bool [B], truncated bool [B])`` for this transition;
        entries of robots that were inactive before the step are 0 / False. Robots whose episode ended
        become inactive.
        """
        act = np.asarray(actions)
        if self._scalar_step:
            return self._step_scalar(act)
        if self._compiled_step:
            result = compiled.step(self, act, FORWARD, FINAL_REWARD, INTERMEDIATE_REWARD, _DR, _DC)
            if result is not None:  # None: not built here (an engine unpickled where no compiler is)
                return result
        live = np.nonzero(self.active)[0]
        reward = self._reward
        reward[:] = 0.0
        term = np.zeros(self.num_robots, dtype=bool)
        trunc = np.zeros(self.num_robots, dtype=bool)
        if live.size == 0:
            return reward.copy(), term, trunc
        a = act[live]
        pose = self.pose
        # turns
        turn = a != FORWARD
        if turn.any():
            tb = live[turn]
            pose[tb, 2] = (pose[tb, 2] + (a[turn] - 1)) & 3
        fwd = live[~turn]
        if fwd.size:
            self._move(fwd)
        # bookkeeping, waypoints, rewards
        self.steps[live] += 1
        self.path[live, self.steps[live]] = pose[live]
        h = self.slot_house[self._slot_of[live]]
        cell = pose[live, 0] * self._cols[h] + pose[live, 1]
        d = self.direction[live]
        nw = self.num_waypoints[d]
        todo = np.arange(live.size)
        while todo.size:
            j = self.next_waypoint[live[todo]]
            hit = self._wp_flat[self._wp_offset[d[todo], j] + cell[todo]]
            todo = todo[hit]
            if todo.size == 0:
                break
            b = live[todo]
            j = j[hit]
            final = j + 1 >= nw[todo]
            reward[b] += np.where(final, FINAL_REWARD, INTERMEDIATE_REWARD)
            self.reached[b, j] = self.steps[b]
            self.next_waypoint[b] = j + 1
            todo = todo[~final]
        self.ret[live] += reward[live]
        done_t = self.next_waypoint[live] >= nw
        done_tr = ~done_t & (self.steps[live] >= self.step_limit)
        term[live] = done_t
        trunc[live] = done_tr
        self.terminated[live] = done_t
        self.truncated[live] = done_tr
        ended = live[done_t | done_tr]
        if ended.size:
            self._occ[self._cell_key(ended)] = -1
            self.active[ended] = False
        return reward.copy(), term, trunc

    def _move(self, fwd: np.ndarray) -> None:
        """Resolve the forward moves of robots ``fwd`` (see rule 2 of the module docstring)."""
        pose = self.pose
        blocked = self._blocked[self._pose_key(fwd)]
        self.bumps[fwd[blocked]] += 1
        movers = fwd[~blocked]
        if movers.size == 0:
            return
        hd = pose[movers, 2]
        target = np.stack([pose[movers, 0] + _DR[hd], pose[movers, 1] + _DC[hd]], axis=1)
        tkey = self._cell_key(movers, target)
        # contested targets: whichever claim the scatter kept, every other claimant marks the key
        claim = self._claim
        claim[tkey] = movers
        lost = claim[tkey] != movers
        self._contested[tkey[lost]] = True
        ok_claim = ~self._contested[tkey]
        self._contested[tkey[lost]] = False
        claim[tkey] = -1
        holder = self._occ[tkey]
        free = holder < 0
        safe_holder = np.where(free, 0, holder)
        moved = self._moved
        ok = ok_claim & free
        while True:
            moved[movers[ok]] = True
            new_ok = ok_claim & (free | moved[safe_holder])
            if (new_ok == ok).all():
                break
            ok = new_ok
        moved[movers] = False
        go = movers[ok]
        self.bumps[movers[~ok]] += 1
        if go.size:
            self._occ[self._cell_key(go)] = -1
            pose[go, :2] = target[ok]
            self._occ[tkey[ok]] = go

    # ------------------------------------------------------------------------------- observe
    def observe(self, robots: np.ndarray | None = None, include_inactive: bool = False,
                out: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
        """Observations of ``robots`` (default: all B): ``semantic`` uint8 [M, H, W], ``depth`` float32
        [M, H, W], ``instruction`` int64 [M, L].

        Inactive robots get a blank observation (zeros) unless ``include_inactive``, in which case the
        view from their last pose is given (the final observation of an episode). Only active robots
        are drawn into views.
        """
        if robots is None:
            b = self._all
            full = True
        else:
            b = np.asarray(robots, dtype=np.int64).reshape(-1)
            full = False
        m = b.size
        if self._kernel == "scalar" or (self._kernel == "auto" and m <= SCALAR_MAX):
            return self._observe_scalar(b.tolist(), include_inactive, out)
        if out is None:
            out = {
                "semantic": np.empty((m, self.height, self.width), dtype=np.uint8),
                "depth": np.empty((m, self.height, self.width), dtype=np.float32),
                "instruction": np.empty((m, self.max_tokens), dtype=np.int64),
            }
        if self._compiled_draw:
            B = self.num_robots
            if not full and b.size and (b.min() < -B or b.max() >= B):
                bad = int(b.min()) if b.min() < -B else int(b.max())
                raise IndexError(f"index {bad} is out of bounds for axis 0 with size {B}")
            rows = b if full else np.where(b < 0, b + B, b)
            if compiled.observe(self, rows, include_inactive, out):
                return out
        # include_inactive: robots that played an episode (never-started slots stay blank)
        seen = (self.direction[b] >= 0) if include_inactive else self.active[b]
        vidx = np.full(m, self.blank_view, dtype=np.int64)
        vidx[seen] = self._view_of_pose[self._pose_key(b[seen])]
        # mode="clip": with out= and the default mode="raise", numpy buffers the whole gather (3x slower)
        np.take(self._semantic_table, vidx, axis=0, out=out["semantic"], mode="clip")
        np.take(self._depth_table, vidx, axis=0, out=out["depth"], mode="clip")
        instr = out["instruction"]
        np.take(self._tokens, np.maximum(self.direction[b], 0), axis=0, out=instr, mode="clip")
        has_dir = seen & (self.direction[b] >= 0)
        instr[~has_dir] = 0
        if self.sprites is None or self.robots == 1:
            return out
        # cheap visibility pre-test, as [viewer, other-robot-of-its-house] matrices: the sprite of each
        # pair's grid offset, seen from the viewer's heading, by one table look-up (-1: out of reach or
        # invisible); only pairs with a sprite reach the (pixel) compositing
        n = self.robots
        pose32 = self.pose.astype(np.int32)  # the pre-test's arithmetic at half the bytes
        if full:  # every robot: its house-mates by a reshape, [K, viewer, other] -> [B, n]
            others = self._others
            vpose = pose32
            house = pose32.reshape(self.slots, n, 3)
            d_r = (house[:, None, :, 0] - house[:, :, None, 0]).reshape(-1, n)
            d_c = (house[:, None, :, 1] - house[:, :, None, 1]).reshape(-1, n)
        else:
            others = (self._slot_of[b] * n)[:, None] + self._arange_n
            vpose = pose32[b]
            opose = pose32[others]  # [m, n, 3]
            d_r = opose[:, :, 0] - vpose[:, 0:1]
            d_c = opose[:, :, 1] - vpose[:, 1:2]
        span = self._sprite_span
        near = (np.abs(d_r) <= self.sprites.reach) & (np.abs(d_c) <= self.sprites.reach)
        key = (vpose[:, 2:3] * span + d_r) * span + d_c + self._sprite_key0
        sprite = self._sprite_at[np.where(near, key, 0)]
        ok = near & (sprite >= 0) & self.active[others] & seen[:, None] & (others != b[:, None])
        row, col = np.nonzero(ok)
        if row.size == 0:
            return out
        self._composite(out, vidx, row, sprite[row, col].astype(np.int64))
        return out

    # ------------------------------------------------------------------------------- scalar kernel
    def _step_scalar(self, act: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`step` in plain Python, robot by robot (the rules of the module docstring; the same
        results as the vectorised kernel, bit for bit)."""
        B = self.num_robots
        reward = np.zeros(B, dtype=np.float64)
        term = np.zeros(B, dtype=bool)
        trunc = np.zeros(B, dtype=bool)
        live = [b for b, on in enumerate(self.active.tolist()) if on]
        if not live:
            return reward, term, trunc
        acts = act.tolist()
        pose = self.pose.tolist()
        fwd = []
        for b in live:  # rule 1: turns
            a = acts[b]
            if a == FORWARD:
                fwd.append(b)
            else:
                pose[b][2] = (pose[b][2] + (a - 1)) & 3
        if fwd:
            self._move_scalar(fwd, pose)
        cols, wp_offset, wp_flat, nw_of = self._cols_py, self._wp_offset_py, self._wp_flat, self._nw_py
        slot_house = self.slot_house.tolist()
        steps_all, direction, next_wp = self.steps, self.direction, self.next_waypoint
        ended = []
        for b in live:  # rules 3 and 4: waypoints, rewards, the episode's end
            r, c, h = pose[b]
            self.pose[b] = (r, c, h)
            steps = int(steps_all[b]) + 1
            steps_all[b] = steps
            self.path[b, steps] = (r, c, h)
            cell = r * cols[slot_house[b // self.robots]] + c
            d = int(direction[b])
            nw = nw_of[d]
            j = int(next_wp[b])
            paid = 0.0
            while j < nw and wp_flat[wp_offset[d][j] + cell]:
                paid += FINAL_REWARD if j + 1 >= nw else INTERMEDIATE_REWARD
                self.reached[b, j] = steps
                j += 1
            next_wp[b] = j
            reward[b] = paid
            self.ret[b] += paid
            if j >= nw:
                term[b] = self.terminated[b] = True
                ended.append(b)
            elif steps >= self.step_limit:
                trunc[b] = self.truncated[b] = True
                ended.append(b)
        for b in ended:
            r, c, _ = pose[b]
            self._occ[(b // self.robots) * self._max_cells + r * cols[slot_house[b // self.robots]] + c] = -1
            self.active[b] = False
        return reward, term, trunc

    def _move_scalar(self, fwd: list[int], pose: list[list[int]]) -> None:
        """:meth:`_move` robot by robot on ``pose`` (Python lists, updated in place; rule 2)."""
        n, max_cells = self.robots, self._max_cells
        cols, pose_offset = self._cols_py, self._pose_offset_py
        slot_house = self.slot_house.tolist()
        blocked, occ, bumps = self._blocked, self._occ, self.bumps
        movers, source, target, claims = [], [], [], {}
        for b in fwd:
            r, c, h = pose[b]
            house = slot_house[b // n]
            if blocked[pose_offset[house] + (r * cols[house] + c) * 4 + h]:
                bumps[b] += 1
                continue
            base = (b // n) * max_cells
            key = base + (r + self._dr_py[h]) * cols[house] + c + self._dc_py[h]
            movers.append(b)
            source.append(base + r * cols[house] + c)
            target.append(key)
            claims[key] = claims.get(key, 0) + 1
        if not movers:
            return
        holder = [int(occ[key]) for key in target]
        sole = [claims[key] == 1 for key in target]
        # least fixed point: a move into a held node succeeds once its holder's move has
        ok = [s and h < 0 for s, h in zip(sole, holder)]
        moved: set[int] = set()
        while True:
            moved.update(b for b, go in zip(movers, ok) if go)
            new_ok = [s and (h < 0 or h in moved) for s, h in zip(sole, holder)]
            if new_ok == ok:
                break
            ok = new_ok
        for b, go, key in zip(movers, ok, source):
            if go:
                occ[key] = -1
            else:
                bumps[b] += 1
        for b, go, key in zip(movers, ok, target):
            if go:
                h = pose[b][2]
                pose[b][0] += self._dr_py[h]
                pose[b][1] += self._dc_py[h]
                occ[key] = b

    def _observe_scalar(self, robots: list[int], include_inactive: bool,
                        out: dict[str, np.ndarray] | None) -> dict[str, np.ndarray]:
        """:meth:`observe` of a few robots, one by one (the same arrays as the vectorised kernel)."""
        m = len(robots)
        if out is None:
            out = {
                "semantic": np.empty((m, self.height, self.width), dtype=np.uint8),
                "depth": np.empty((m, self.height, self.width), dtype=np.float32),
                "instruction": np.empty((m, self.max_tokens), dtype=np.int64),
            }
        semantic, depth, instruction = out["semantic"], out["depth"], out["instruction"]
        n = self.robots
        cols, pose_offset = self._cols_py, self._pose_offset_py
        views, seen = [], []
        for i, b in enumerate(robots):
            d = int(self.direction[b])
            on = d >= 0 if include_inactive else bool(self.active[b])
            v = self.blank_view
            r = c = h = 0
            if on:
                r, c, h = self.pose[b].tolist()
                house = int(self.slot_house[b // n])
                v = int(self._view_of_pose[pose_offset[house] + (r * cols[house] + c) * 4 + h])
            semantic[i] = self._semantic_table[v]
            depth[i] = self._depth_table[v]
            if on and d >= 0:
                instruction[i] = self._tokens[d]
            else:
                instruction[i] = 0
            views.append(v)
            seen.append((on, r, c, h))
        if self.sprites is None or n == 1:
            return out
        active = self.active
        reach = self.sprites.reach
        visible = self.sprites.visible
        hw = self.height * self.width
        flat_depth, flat_semantic = depth.reshape(-1), semantic.reshape(-1)
        for i, b in enumerate(robots):
            on, r, c, h = seen[i]
            if not on:
                continue
            r1 = (h + 1) & 3
            first = (b // n) * n
            for o in range(first, first + n):  # the others of its house (the drawing is order-free)
                if o == b or not active[o]:
                    continue
                orow, ocol, _ = self.pose[o].tolist()
                d_r, d_c = orow - r, ocol - c
                f = d_r * self._dr_py[h] + d_c * self._dc_py[h]
                lat = d_r * self._dr_py[r1] + d_c * self._dc_py[r1]
                if not (0 <= f <= reach and -reach <= lat <= reach) or not visible[f, lat + reach]:
                    continue
                sprite = f * self._sp_nl + lat + reach
                base = views[i] * self._colmax_stride
                far = max(self._colmax_flat[base + self._sp_far_a[sprite]], self._colmax_flat[base + self._sp_far_b[sprite]])
                if not far > self._sp_near[sprite]:
                    continue
                start, length = int(self._sp_start[sprite]), int(self._sp_len[sprite])
                if length == 0:
                    continue
                target = i * hw + self._sp_pix[start:start + length]
                d = self._sp_dep[start:start + length]
                nearer = d < flat_depth[target]
                target = target[nearer]
                flat_depth[target] = d[nearer]
                flat_semantic[target] = ROBOT
        return out

    # ------------------------------------------------------------------------------- records
    def stats(self, b: int) -> EpisodeStats:
        """The statistics of robot ``b``'s current (or last) episode."""
        d = int(self.direction[b])
        if d < 0:
            raise ValueError(f"robot slot {b} has not played an episode")
        nw = int(self.num_waypoints[d])
        steps = int(self.steps[b])
        reached = [int(x) if x >= 0 else None for x in self.reached[b, :nw]]
        return EpisodeStats(
            episode=int(self.episode[b]),
            direction=self.directions[d].id,
            start=tuple(int(x) for x in self.start_pose[b]),
            waypoints=nw,
            ret=float(self.ret[b]),
            steps=steps,
            bumps=int(self.bumps[b]),
            reached=reached,
            path=self.path[b, : steps + 1].tolist(),
            terminated=bool(self.terminated[b]),
            truncated=bool(self.truncated[b]),
        )

    def observation_bounds(self) -> dict[str, tuple[float, float]]:
        """(low, high) of each observation key as the engine's data imply (faces use the camera's
        ``max_depth`` and the vocabulary size, which bound these)."""
        return {
            "semantic": (0, NUM_CLASSES - 1),
            "depth": (0.0, self.max_depth),
            "instruction": (0, int(self._tokens.max()) if self._tokens.size else 0),
        }


def default_vocabulary(split: Any = None) -> Any:
    """The shipped vocabulary; if its file is not there yet, one built from ``split``'s texts."""
    from envs.language import Vocabulary, load_vocabulary

    try:
        return load_vocabulary()
    except FileNotFoundError:
        if split is None:
            raise
        return Vocabulary.from_corpus(d.text for d in split.directions.values())


def stats_dict(stats: EpisodeStats) -> Mapping[str, Any]:
    """An :class:`EpisodeStats` as the plain dict the faces put in infos."""
    return {
        "episode_id": stats.episode,  # as in every info; "episode" is RecordEpisodeStatistics'
        "direction_id": stats.direction,
        "start": list(stats.start),
        "waypoints": stats.waypoints,
        "return": stats.ret,
        "steps": stats.steps,
        "bumps": stats.bumps,
        "reached": stats.reached,
        "path": stats.path,
        "outcome": stats.outcome,
    }
