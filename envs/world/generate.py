"""Procedural houses: floor plans, room types, doors and furniture drawn from a numpy Generator.

``generate_house(rng, rooms=..., size=..., layout=...)`` builds a :class:`envs.world.house.House` in four
steps, each drawing only from the generator it is given (so one seed gives one house, bit for bit):

1. **Layout**: the grid is cut into hallway(s) and rectangular rooms by one of four families
   (``LAYOUTS``):

   - ``spine``: a straight hallway along the long axis, rooms on both sides (and at its ends when it
     stops short of the outer wall);
   - ``bsp``: a corridor across the short axis, each side cut by recursive binary space partition
     into deep rooms that are often reached through one another; sometimes a second hallway
     branches off it;
   - ``lshape``: an L- or T-shaped hallway (one room with a bend, so it has wall corners) and the
     leftover blocks around it merged into zones and cut into rooms;
   - ``openplan``: an open-plan core (living room, kitchen, sometimes a dining room, joined by open
     passages) with bedrooms and bathrooms off a corridor.

   The canonical plan is then transposed and mirrored at random, so every family appears in every
   orientation.
2. **Room types**: living room the largest, kitchen next to it, bathrooms / laundry / storage in
   the small rooms, bedrooms, kids bedrooms, study, gym, dining room in the rest.
3. **Doors**: a spanning tree over the rooms' shared walls (hallway links first; bathrooms, laundry
   and storage as dead ends), open passages between living room, dining room and kitchen, and a
   few extra doors so that some rooms have two.
4. **Furniture** from :data:`envs.world.catalog.FURNITURE` by room type: against-wall kinds flush with a
   wall (rotated to face into the room), others free standing. A piece never touches a cell next to
   a door or opening, never disconnects the walkable nodes of its room, and every room keeps at
   least half of its nodes free.

``python -m envs.world.generate --seed 3 --rooms 8 -o house.json`` writes one house and prints a summary.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from envs.world.catalog import FURNITURE, FURNITURE_BY_NAME, ROOM_TYPES
from envs.world.house import House

GENERATOR_VERSION = 1
LAYOUTS: tuple[str, ...] = ("spine", "bsp", "lshape", "openplan")
# Preset sizes: (rows range, cols range, rooms range), all inclusive.
SIZES: dict[str, tuple[tuple[int, int], tuple[int, int], tuple[int, int]]] = {
    "apartment": ((8, 11), (9, 13), (4, 6)),
    "house": ((13, 24), (13, 24), (5, 10)),
    "large": ((25, 32), (25, 32), (8, 12)),
}
SIZE_WEIGHTS: tuple[float, ...] = (0.3, 0.5, 0.2)
# Square metres per room (hallways included) that a preset's outline aims for.
AREA_PER_ROOM_BAND: dict[str, tuple[int, int]] = {"apartment": (13, 30), "house": (22, 50), "large": (60, 110)}
MIN_ROOMS, MAX_ROOMS = 4, 12
MIN_SIDE, MAX_SIDE = 7, 40  # grid rows / cols accepted when given explicitly
AREA_PER_ROOM = 12  # explicit grids hold at most rows * cols // AREA_PER_ROOM rooms
OPENPLAN_MIN_ROOMS = 5

# Room geometry: every non-hallway room is a rectangle at least MS nodes on a side, with at least
# MIN_AREA nodes and an aspect ratio of at most ASPECT.
MS = 2
MIN_AREA = 6
ASPECT = 3.0
MAX_ROOM_RATIO = 2.5  # a zone's mean room area is at most this times the plan's mean room area
NOTCH_CHANCE = 0.25  # a house's outline is an L (one corner left outside)
FREE_FRACTION = 0.5  # furniture leaves at least this share of a room's nodes walkable
WALL_GAP = 0.05  # metres between a wall and the back of an against-wall piece

Rect = tuple[int, int, int, int]  # r0, c0, r1, c1 (half open)
Cell = tuple[int, int]

HALLWAY = "hallway"
OPEN_PAIRS = frozenset({frozenset({"living_room", "kitchen"}), frozenset({"living_room", "dining_room"}),
                        frozenset({"kitchen", "dining_room"})})
# Dead-end rooms: reached by one door, never a way through to another room (when avoidable).
DEAD_END = ("bathroom", "laundry", "storage")
SMALL_TYPES = ("bathroom", "laundry", "storage")
# Extra room types after the core program, with how many of each a house may have on top of the core
# and how likely each is drawn.
EXTRA_TYPES: tuple[tuple[str, int, float], ...] = (
    ("bedroom", 3, 3.0),
    ("kids_bedroom", 2, 2.0),
    ("dining_room", 1, 2.0),
    ("study", 1, 2.0),
    ("gym", 1, 1.5),
    ("bathroom", 1, 1.5),
    ("laundry", 1, 1.0),
    ("storage", 1, 1.0),
)
# Larger types go to larger rooms.
SIZE_RANK = {"storage": 0, "laundry": 1, "bathroom": 2, "study": 3, "gym": 4, "kids_bedroom": 5,
             "dining_room": 6, "bedroom": 7, "kitchen": 6, "living_room": 9, "hallway": 0}
KEY_CHARS = {"bedroom": "b", "kids_bedroom": "c", "kitchen": "k", "bathroom": "t", "living_room": "l",
             "dining_room": "d", "study": "s", "gym": "g", "hallway": "h", "laundry": "w", "storage": "o"}
SPARE_KEYS = "23456789mnpqrxyzaefijuvABCDEFGHIJMNPQRSTUVWXYZ"

# Furniture program per room type: kinds always tried, kinds tried with a probability; the rest of
# the catalogue's kinds for the type fill up to the drawn number of pieces.
FURNISH: dict[str, tuple[tuple[str, ...], tuple[tuple[str, float], ...]]] = {
    "living_room": (("couch",), (("tv", 0.85), ("coffee_table", 0.4))),
    "kitchen": (("fridge",), (("stove", 0.85), ("kitchen_counter", 0.7))),
    "bathroom": (("toilet",), (("sink", 0.9), ("bathtub", 0.5))),
    "bedroom": (("bed",), (("wardrobe", 0.6), ("nightstand", 0.5))),
    "kids_bedroom": (("bed",), (("toy_box", 0.6), ("desk", 0.4))),
    "dining_room": (("dining_table",), (("chair", 0.8),)),
    "study": (("desk",), (("chair", 0.7), ("bookshelf", 0.6))),
    "gym": (("treadmill",), (("exercise_bike", 0.6),)),
    "hallway": ((), (("plant", 0.5), ("cabinet", 0.25))),
    "laundry": (("washing_machine",), (("sink", 0.6),)),
    "storage": (("cabinet",), ()),
}
KINDS_FOR_ROOM: dict[str, tuple[str, ...]] = {
    rtype: tuple(kind.name for kind in FURNITURE if rtype in kind.rooms) for rtype in ROOM_TYPES
}
for _rtype, (_required, _likely) in FURNISH.items():
    for _kind in (*_required, *(k for k, _ in _likely)):
        assert _kind in KINDS_FOR_ROOM[_rtype], f"{_kind} is not catalogued for {_rtype}"
assert set(FURNISH) == set(ROOM_TYPES)


@dataclass
class _Plan:
    """A layout before typing: region ids on the grid and what each region is."""

    grid: np.ndarray  # int16 [rows, cols]: region id or -1 (outside)
    kinds: list[str]  # per region: "hallway", "room", or a fixed room type (open-plan core)
    layout: str


# ---------------------------------------------------------------------------------- parameters
def _check_int(name: str, value: object, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not lo <= int(value) <= hi:
        raise ValueError(f"{name} must be an integer in {lo}..{hi}, got {name}={value!r}")
    return int(value)


def _resolve_shape(rng: np.random.Generator, rooms: int | None, size: str | None, rows: int | None,
                   cols: int | None) -> tuple[int, int, int, str]:
    """(rows, cols, rooms, size name) from the parameters, drawing what was not given."""
    if rooms is not None:
        rooms = _check_int("rooms", rooms, MIN_ROOMS, MAX_ROOMS)
    if size is not None and size not in SIZES:
        raise ValueError(f"size must be one of {', '.join(map(repr, SIZES))}, got size={size!r}")
    if size is not None and (rows is not None or cols is not None):
        raise ValueError(f"give size or rows/cols, not both: got size={size!r}, rows={rows!r}, cols={cols!r}")
    if rows is not None:
        rows = _check_int("rows", rows, MIN_SIDE, MAX_SIDE)
    if cols is not None:
        cols = _check_int("cols", cols, MIN_SIDE, MAX_SIDE)
    if rows is None and cols is None:
        names = list(SIZES)
        if size is None:
            fits = [i for i, s in enumerate(names) if rooms is None or SIZES[s][2][0] <= rooms <= SIZES[s][2][1]]
            weights = np.asarray([SIZE_WEIGHTS[i] for i in fits])
            size = names[fits[int(rng.choice(len(fits), p=weights / weights.sum()))]]
        (r_lo, r_hi), (c_lo, c_hi), (n_lo, n_hi) = SIZES[size]
        if rooms is not None and not n_lo <= rooms <= n_hi:
            raise ValueError(f"size={size!r} holds {n_lo}..{n_hi} rooms, got rooms={rooms}")
        if rooms is None:
            rooms = int(rng.integers(n_lo, n_hi + 1))
        # Draw the outline so that the rooms are neither cramped nor halls: a few tries at an area
        # per room in the preset's band, else the closest draw.
        lo, hi = rooms * AREA_PER_ROOM_BAND[size][0], rooms * AREA_PER_ROOM_BAND[size][1]
        best: tuple[float, int, int] | None = None
        for _ in range(30):
            rows = int(rng.integers(r_lo, r_hi + 1))
            cols = int(rng.integers(c_lo, c_hi + 1))
            miss = max(0, lo - rows * cols, rows * cols - hi)
            if best is None or miss < best[0]:
                best = (miss, rows, cols)
            if miss == 0:
                break
        assert best is not None
        return best[1], best[2], rooms, size
    # One side given: the other is drawn near it.
    if rows is None:
        rows = int(rng.integers(max(MIN_SIDE, cols - 4), min(MAX_SIDE, cols + 4) + 1))
    if cols is None:
        cols = int(rng.integers(max(MIN_SIDE, rows - 4), min(MAX_SIDE, rows + 4) + 1))
    most = min(MAX_ROOMS, rows * cols // AREA_PER_ROOM)
    if most < MIN_ROOMS:
        raise ValueError(f"rows={rows}, cols={cols} is too small for {MIN_ROOMS} rooms "
                         f"(needs rows * cols >= {MIN_ROOMS * AREA_PER_ROOM})")
    if rooms is None:
        rooms = int(rng.integers(MIN_ROOMS, most + 1))
    elif rooms > most:
        raise ValueError(f"rows={rows}, cols={cols} holds at most {most} rooms, got rooms={rooms}")
    return rows, cols, rooms, "custom"


# ------------------------------------------------------------------------------ rectangles
def _dims(rect: Rect) -> tuple[int, int]:
    return rect[2] - rect[0], rect[3] - rect[1]


def _room_ok(h: int, w: int) -> bool:
    return min(h, w) >= MS and h * w >= MIN_AREA and max(h, w) <= ASPECT * min(h, w)


def _capacity(h: int, w: int) -> int:
    """An upper bound on how many rooms a rectangle can be cut into."""
    if min(h, w) < MS or h * w < MIN_AREA:
        return 0
    return min((h // MS) * (w // MS), (h * w) // MIN_AREA)


def _min_rooms(h: int, w: int) -> int:
    """Fewest rooms a rectangle must be cut into to respect the aspect limit."""
    if min(h, w) <= 0:
        return 0
    return max(1, math.ceil(max(h, w) / (ASPECT * min(h, w))))


def _split_rect(rect: Rect, k: int, rng: np.random.Generator, prefer: int | None, budget: list[int]) -> list[Rect] | None:
    """Cut ``rect`` into ``k`` rooms by recursive binary partition, or None.

    ``prefer`` is the axis whose cuts are tried first (0: cut between rows, 1: between columns),
    e.g. cuts perpendicular to a hallway so that the rooms keep touching it.
    """
    budget[0] -= 1
    if budget[0] < 0:
        return None
    h, w = _dims(rect)
    if k == 1:
        return [rect] if _room_ok(h, w) else None
    axes = [axis for axis in (0, 1) if (h if axis == 0 else w) >= 2 * MS]
    if not axes:
        return None
    if len(axes) == 2:
        first = prefer if prefer is not None and rng.random() < 0.8 else (0 if h > w else 1 if w > h else int(rng.integers(2)))
        if prefer is None and rng.random() < 0.15:
            first = 1 - first
        axes = [first, 1 - first]
    r0, c0, r1, c1 = rect
    for axis in axes:
        length = h if axis == 0 else w
        for _ in range(3):
            k1 = int(np.clip(round(k * rng.uniform(0.3, 0.7)), 1, k - 1))
            # Not an even share: rooms of one zone differ in size (so small ones can be bathrooms).
            s = int(np.clip(round(length * (k1 / k + rng.normal(0.0, 0.1))), MS, length - MS))
            a, b = ((r0, c0, r0 + s, c1), (r0 + s, c0, r1, c1)) if axis == 0 else ((r0, c0, r1, c0 + s), (r0, c0 + s, r1, c1))
            (ha, wa), (hb, wb) = _dims(a), _dims(b)
            if not (_min_rooms(ha, wa) <= k1 <= _capacity(ha, wa) and _min_rooms(hb, wb) <= k - k1 <= _capacity(hb, wb)):
                continue
            left = _split_rect(a, k1, rng, prefer, budget)
            if left is None:
                continue
            right = _split_rect(b, k - k1, rng, prefer, budget)
            if right is not None:
                return left + right
    return None


def _allocate(zones: Sequence[Rect], k: int, rng: np.random.Generator) -> list[int] | None:
    """How many rooms each zone gets (each at least one), ``k`` in all, by area; None if impossible."""
    caps = [_capacity(*_dims(z)) for z in zones]
    counts = [_min_rooms(*_dims(z)) for z in zones]
    if any(c > cap for c, cap in zip(counts, caps)) or sum(counts) > k or sum(caps) < k:
        return None
    areas = [(z[2] - z[0]) * (z[3] - z[1]) for z in zones]
    for _ in range(k - sum(counts)):
        scores = [areas[i] / (counts[i] + 1) * rng.uniform(0.7, 1.3) if counts[i] < caps[i] else -1.0
                  for i in range(len(zones))]
        counts[int(np.argmax(scores))] += 1
    return counts


def _fill_zones(grid: np.ndarray, kinds: list[str], zones: Sequence[tuple[Rect, int | None]], k: int,
                rng: np.random.Generator) -> bool:
    """Cut the zones into ``k`` rooms in all, writing new region ids into ``grid``."""
    counts = _allocate([z for z, _ in zones], k, rng)
    if counts is None:
        return False
    # Reject lopsided plans (one hall-sized room while thin strips hold the rest).
    mean = sum((z[2] - z[0]) * (z[3] - z[1]) for z, _ in zones) / k
    if any((z[2] - z[0]) * (z[3] - z[1]) / count > MAX_ROOM_RATIO * mean for (z, _), count in zip(zones, counts)):
        return False
    for (zone, prefer), count in zip(zones, counts):
        rects = _split_rect(zone, count, rng, prefer, [400])
        if rects is None:
            return False
        for r0, c0, r1, c1 in rects:
            grid[r0:r1, c0:c1] = len(kinds)
            kinds.append("room")
    return True


def _new_grid(rows: int, cols: int) -> np.ndarray:
    return np.full((rows, cols), -1, dtype=np.int16)


def _hall_width(rows: int, rng: np.random.Generator) -> int:
    return 2 if rows >= 18 and rng.random() < 0.5 else 1


# ---------------------------------------------------------------------------------- layouts
# Each layout works in a canonical orientation (rows <= cols) and returns None when its draws do
# not fit; the caller then draws again.
def _layout_spine(rows: int, cols: int, n: int, rng: np.random.Generator) -> _Plan | None:
    """A straight hallway along the long axis; rooms above, below and at its ends."""
    w = _hall_width(rows, rng)
    lo = 3 if rows - w >= 6 else MS
    if rows - w < 2 * lo:
        return None
    hr = int(rng.integers(lo, rows - w - lo + 1))
    cs = ce = 0
    if rng.random() < 0.5 and cols >= 10:
        cs = int(rng.integers(3, max(4, cols // 4) + 1))
    if rng.random() < 0.35 and cols >= 12:
        ce = int(rng.integers(3, max(4, cols // 4) + 1))
    ce = cols - ce
    grid = _new_grid(rows, cols)
    grid[hr:hr + w, cs:ce] = 0
    kinds = [HALLWAY]
    zones: list[tuple[Rect, int | None]] = [((0, cs, hr, ce), 1), ((hr + w, cs, rows, ce), 1)]
    if cs > 0:
        zones.append(((0, 0, rows, cs), 0))
    if ce < cols:
        zones.append(((0, ce, rows, cols), 0))
    if not _fill_zones(grid, kinds, zones, n - 1, rng):
        return None
    return _Plan(grid, kinds, "spine")


def _layout_bsp(rows: int, cols: int, n: int, rng: np.random.Generator) -> _Plan | None:
    """A corridor across the short axis; each side cut by BSP (rooms reached through rooms)."""
    w = _hall_width(cols, rng)
    cc = int(rng.integers(max(MS, int(cols * 0.3)), max(MS, int(cols * 0.7) - w) + 1))
    if cc < MS or cols - cc - w < MS:
        return None
    # The corridor may stop short of the far wall; a room then spans the house beyond its end.
    end = rows
    if rng.random() < 0.4 and rows >= 10:
        end = rows - int(rng.integers(3, max(4, rows // 3) + 1))
    grid = _new_grid(rows, cols)
    grid[0:end, cc:cc + w] = 0
    kinds = [HALLWAY]
    left, right = (0, 0, end, cc), (0, cc + w, end, cols)
    zones: list[tuple[Rect, int | None]] = []
    halls = 1
    # A second hallway branching off the corridor into the bigger side.
    if n >= 7 and end >= 9 and rng.random() < 0.5:
        big = left if cc >= cols - cc - w else right
        hr = int(rng.integers(3, end - 3 - 1 + 1))
        r0, c0, r1, c1 = big
        grid[hr:hr + 1, c0:c1] = 1
        kinds.append(HALLWAY)
        halls = 2
        zones += [((r0, c0, hr, c1), None), ((hr + 1, c0, r1, c1), None)]
        zones.append(((left if big is right else right), None))
    else:
        zones += [(left, None), (right, None)]
    if end < rows:
        zones.append(((end, 0, rows, cols), None))
    if not _fill_zones(grid, kinds, zones, n - halls, rng):
        return None
    return _Plan(grid, kinds, "bsp")


def _merge_blocks(blocks: list[Rect], target: int, rng: np.random.Generator) -> list[Rect] | None:
    """Merge free blocks pairwise into rectangles until each is a usable zone and there are at most
    ``target`` of them (plus some random merges for variety)."""
    zones = list(blocks)

    def mergeable(a: Rect, b: Rect) -> Rect | None:
        if a[0] == b[0] and a[2] == b[2] and (a[3] == b[1] or b[3] == a[1]):
            return (a[0], min(a[1], b[1]), a[2], max(a[3], b[3]))
        if a[1] == b[1] and a[3] == b[3] and (a[2] == b[0] or b[2] == a[0]):
            return (min(a[0], b[0]), a[1], max(a[2], b[2]), a[3])
        return None

    while True:
        pairs = [(i, j, m) for i in range(len(zones)) for j in range(i + 1, len(zones))
                 if (m := mergeable(zones[i], zones[j])) is not None]
        bad = [i for i, z in enumerate(zones) if _capacity(*_dims(z)) == 0]
        if bad:
            pairs = [p for p in pairs if p[0] in bad or p[1] in bad]
            if not pairs:
                return None
        elif len(zones) > target:
            if not pairs:
                return None
        elif not pairs or rng.random() < 0.6:
            return zones
        i, j, merged = pairs[int(rng.integers(len(pairs)))]
        zones = [z for t, z in enumerate(zones) if t not in (i, j)] + [merged]


def _layout_lshape(rows: int, cols: int, n: int, rng: np.random.Generator) -> _Plan | None:
    """An L- or T-shaped hallway (one room with a bend) and rooms in the blocks around it."""
    w = _hall_width(rows, rng)
    if rows < 2 * MS + w or cols < 2 * MS + w:
        return None
    hc = int(rng.integers(MS, cols - MS - w + 1))  # the vertical bar's column
    hr = int(rng.integers(MS, rows - MS - w + 1))  # the horizontal bar's row
    shape = "T" if rng.random() < 0.4 else "L"
    if shape == "L":
        # Vertical bar from the top wall (or near it) down to the bend, horizontal bar to the east.
        v0 = 0 if rng.random() < 0.6 else int(rng.integers(MS, max(MS, hr - MS) + 1))
        vertical = (min(v0, hr), hc, hr + w, hc + w)
        h1 = cols if rng.random() < 0.6 else int(rng.integers(min(cols, hc + w + 2), cols + 1))
        horizontal = (hr, hc, hr + w, h1)
    else:
        # Horizontal bar across (maybe not to both walls), stem down to the south wall.
        h0 = 0 if rng.random() < 0.6 else int(rng.integers(0, max(1, hc - MS) + 1))
        h1 = cols if rng.random() < 0.6 else int(rng.integers(min(cols, hc + w + MS), cols + 1))
        horizontal = (hr, h0, hr + w, h1)
        vertical = (hr, hc, rows, hc + w)
    grid = _new_grid(rows, cols)
    for r0, c0, r1, c1 in (vertical, horizontal):
        grid[r0:r1, c0:c1] = 0
    kinds = [HALLWAY]
    rcuts = sorted({0, rows, vertical[0], vertical[2], horizontal[0], horizontal[2]})
    ccuts = sorted({0, cols, vertical[1], vertical[3], horizontal[1], horizontal[3]})
    blocks = [(rcuts[i], ccuts[j], rcuts[i + 1], ccuts[j + 1])
              for i in range(len(rcuts) - 1) for j in range(len(ccuts) - 1)
              if grid[rcuts[i], ccuts[j]] < 0]
    zones = _merge_blocks(blocks, n - 1, rng)
    if zones is None:
        return None
    # Cut perpendicular to the hallway bar a zone lies along, so its rooms keep touching it.
    prefs: list[tuple[Rect, int | None]] = []
    for z in zones:
        h, wz = _dims(z)
        prefs.append((z, 1 if wz >= h else 0))
    if not _fill_zones(grid, kinds, prefs, n - 1, rng):
        return None
    return _Plan(grid, kinds, "lshape")


def _layout_openplan(rows: int, cols: int, n: int, rng: np.random.Generator) -> _Plan | None:
    """An open-plan core (living room, kitchen, maybe dining room) and a corridor of bedrooms."""
    if n < OPENPLAN_MIN_ROOMS:
        return None
    core_rooms = 3 if n >= 7 and rng.random() < 0.7 else 2
    cc = int(rng.integers(max(4, int(cols * 0.35)), max(4, int(cols * 0.5)) + 1))
    if cols - cc < 2 * MS + 1:
        return None
    grid = _new_grid(rows, cols)
    kinds: list[str] = [HALLWAY]
    w = _hall_width(rows, rng)
    lo = 3 if rows - w >= 6 else MS
    if rows - w < 2 * lo:
        return None
    hr = int(rng.integers(lo, rows - w - lo + 1))
    ce = cols
    if rng.random() < 0.4 and cols - cc >= 10:
        ce = cols - int(rng.integers(3, 5))
    grid[hr:hr + w, cc:ce] = 0
    core = _split_rect((0, 0, rows, cc), core_rooms, rng, None, [200])
    if core is None:
        return None
    areas = [(r1 - r0) * (c1 - c0) for r0, c0, r1, c1 in core]
    order = sorted(range(len(core)), key=lambda i: -areas[i])
    core_types = ["living_room", "kitchen", "dining_room"]
    typed = {order[rank]: core_types[rank] for rank in range(len(core))}
    # The kitchen is usually smaller than the dining room when there are three core rooms.
    if len(core) == 3 and rng.random() < 0.5:
        typed[order[1]], typed[order[2]] = typed[order[2]], typed[order[1]]
    for i, (r0, c0, r1, c1) in enumerate(core):
        grid[r0:r1, c0:c1] = len(kinds)
        kinds.append(typed[i])
    zones: list[tuple[Rect, int | None]] = [((0, cc, hr, ce), 1), ((hr + w, cc, rows, ce), 1)]
    if ce < cols:
        zones.append(((0, ce, rows, cols), 0))
    if not _fill_zones(grid, kinds, zones, n - 1 - len(core), rng):
        return None
    return _Plan(grid, kinds, "openplan")


_LAYOUT_FUNCS: dict[str, Callable[[int, int, int, np.random.Generator], _Plan | None]] = {
    "spine": _layout_spine,
    "bsp": _layout_bsp,
    "lshape": _layout_lshape,
    "openplan": _layout_openplan,
}
assert tuple(_LAYOUT_FUNCS) == LAYOUTS


# ------------------------------------------------------------------------------- adjacency
def _adjacency(grid: np.ndarray) -> dict[tuple[int, int], list[tuple[Cell, Cell]]]:
    """Shared wall edges per pair of regions ``(i, j)``, ``i < j``; edges as sorted cell pairs."""
    out: dict[tuple[int, int], list[tuple[Cell, Cell]]] = {}
    rows, cols = grid.shape
    for dr, dc in ((0, 1), (1, 0)):
        a = grid[: rows - dr, : cols - dc]
        b = grid[dr:, dc:]
        rr, cc = np.nonzero((a != b) & (a >= 0) & (b >= 0))
        for r, c in zip(rr.tolist(), cc.tolist()):
            i, j = int(grid[r, c]), int(grid[r + dr, c + dc])
            out.setdefault((min(i, j), max(i, j)), []).append(((r, c), (r + dr, c + dc)))
    return {pair: sorted(edges) for pair, edges in sorted(out.items())}


def _runs(edges: list[tuple[Cell, Cell]]) -> list[list[tuple[Cell, Cell]]]:
    """Split edges into collinear runs of consecutive edges."""
    runs: list[list[tuple[Cell, Cell]]] = []
    # Edges between (r, c) and (r, c + 1) run down a column; edges between (r, c) and (r + 1, c) along a row.
    for across, along in ((1, 0), (0, 1)):
        group = sorted((e for e in edges if e[1][across] == e[0][across] + 1), key=lambda e: (e[0][across], e[0][along]))
        current: list[tuple[Cell, Cell]] = []
        for e in group:
            if current and current[-1][0][across] == e[0][across] and current[-1][0][along] + 1 == e[0][along]:
                current.append(e)
            else:
                if current:
                    runs.append(current)
                current = [e]
        if current:
            runs.append(current)
    return runs


# ------------------------------------------------------------------------------ room types
def _draw_program(count: int, taken: list[str], rng: np.random.Generator) -> list[str]:
    """``count`` room types for the free rooms, given the types already fixed (``taken``)."""
    core = ["bedroom", "kitchen", "bathroom"] if count + len(taken) <= 3 else ["living_room", "kitchen", "bathroom", "bedroom"]
    program = [t for t in core if t not in taken][:count]
    used = {name: 0 for name, _, _ in EXTRA_TYPES}
    for t in taken:
        if t in used:
            used[t] = 1  # e.g. an open-plan dining room counts against its cap
    while len(program) < count:
        names = [name for name, cap, _ in EXTRA_TYPES if used[name] < cap]
        if not names:
            names = ["bedroom"]
        weights = np.asarray([wt for name, cap, wt in EXTRA_TYPES if name in names] or [1.0])
        choice = names[int(rng.choice(len(names), p=weights / weights.sum()))]
        used[choice] = used.get(choice, 0) + 1
        program.append(choice)
    return program


def _assign_types(plan: _Plan, adjacency: dict[tuple[int, int], list], rng: np.random.Generator) -> list[str]:
    """A room type per region: fixed ones kept, the rest from a drawn program by size and neighbours."""
    n = len(plan.kinds)
    areas: list[float] = []
    narrows: list[bool] = []
    for i in range(n):
        rr, cc = np.nonzero(plan.grid == i)
        narrow = min(rr.max() - rr.min(), cc.max() - cc.min()) + 1 < 3
        # A room two nodes wide takes a bed only at its ends: count it as small.
        areas.append(len(rr) / 2.0 if narrow else float(len(rr)))
        narrows.append(bool(narrow))
    neighbours: list[set[int]] = [set() for _ in range(n)]
    for i, j in adjacency:
        neighbours[i].add(j)
        neighbours[j].add(i)
    types: list[str | None] = [k if k != "room" else None for k in plan.kinds]
    free = [i for i in range(n) if types[i] is None]
    program = _draw_program(len(free), [t for t in types if t is not None and t != HALLWAY], rng)

    def near(i: int, wanted: str) -> bool:
        return any(types[j] == wanted for j in neighbours[i])

    wide = [not narrow for narrow in narrows]

    def take(rtype: str, score: Callable[[int], float], keep_beds: bool = True) -> None:
        # Leave enough wide rooms for the bedrooms still to come (a bed needs one).
        beds = sum(t in ("bedroom", "kids_bedroom") for t in program)
        spare = sum(wide[i] for i in free) - beds
        allowed = [i for i in free if not keep_beds or not wide[i] or spare > 0] or free
        best = max(allowed, key=lambda i: (score(i) + rng.uniform(0.0, 1e-3), -i))
        types[best] = rtype
        free.remove(best)
        program.remove(rtype)

    if "living_room" in program:
        take("living_room", lambda i: areas[i] * (1.3 if near(i, HALLWAY) else 1.0), keep_beds=False)
    if "kitchen" in program:
        take("kitchen", lambda i: (2.0 if near(i, "living_room") else 0.0) + (1.0 if near(i, HALLWAY) else 0.0)
             + min(areas[i], 20) / 20.0 + rng.uniform(0.0, 0.5))
    if "dining_room" in program:
        take("dining_room", lambda i: (2.0 if near(i, "kitchen") else 0.0) + (1.0 if near(i, "living_room") else 0.0)
             + min(areas[i], 20) / 20.0 + rng.uniform(0.0, 0.5))
    # The rest by size: larger types to larger rooms, with a little shuffling for variety.
    rest = sorted(program, key=lambda t: (SIZE_RANK[t] + rng.uniform(0.0, 1.5), t))
    rooms_by_area = sorted(free, key=lambda i: (areas[i] * rng.uniform(0.85, 1.15), i))
    # A dead-end type (bathroom, laundry, storage) never goes where it would be the only way
    # through to other rooms, when another room can take it.
    cut = [_is_cut(i, neighbours) for i in range(n)]
    for rtype in rest:
        pick = rooms_by_area[0]
        if rtype in DEAD_END:
            pick = next((i for i in rooms_by_area if not cut[i]), pick)
        types[pick] = rtype
        rooms_by_area.remove(pick)
    return [t if t is not None else "storage" for t in types]


def _is_cut(room: int, neighbours: list[set[int]]) -> bool:
    """Whether removing ``room`` splits the other rooms of the adjacency graph."""
    others = [i for i in range(len(neighbours)) if i != room]
    if not others:
        return False
    seen = {others[0]}
    todo = [others[0]]
    while todo:
        i = todo.pop()
        for j in sorted(neighbours[i]):
            if j != room and j not in seen:
                seen.add(j)
                todo.append(j)
    return len(seen) < len(others)


# ------------------------------------------------------------------------------------ doors
class _Union:
    def __init__(self, n: int) -> None:
        self.parent = list(range(n))

    def find(self, i: int) -> int:
        while self.parent[i] != i:
            self.parent[i] = self.parent[self.parent[i]]
            i = self.parent[i]
        return i

    def join(self, i: int, j: int) -> bool:
        a, b = self.find(i), self.find(j)
        if a == b:
            return False
        self.parent[max(a, b)] = min(a, b)
        return True


def _door_edge(edges: list[tuple[Cell, Cell]], used: np.ndarray, rng: np.random.Generator) -> tuple[Cell, Cell]:
    """One edge of a shared wall for a door: away from the wall's ends and from other doors if possible."""
    options: list[tuple[Cell, Cell]] = []
    for run in _runs(edges):
        options += run[1:-1] if len(run) >= 3 else run
    fresh = [e for e in options if not (used[e[0]] or used[e[1]])]
    pool = fresh or options
    return pool[int(rng.integers(len(pool)))]


def _make_doors(grid: np.ndarray, types: list[str], adjacency: dict[tuple[int, int], list],
                rng: np.random.Generator, openplan: bool) -> list[tuple[Cell, Cell, str]] | None:
    """Doors and open passages that connect every room; None if the rooms cannot all be joined."""
    n = len(types)
    union = _Union(n)
    used = np.zeros(grid.shape, dtype=bool)
    doors: list[tuple[Cell, Cell, str]] = []
    linked: set[tuple[int, int]] = set()

    def add_door(pair: tuple[int, int]) -> None:
        a, b = _door_edge(adjacency[pair], used, rng)
        doors.append((a, b, "door"))
        used[a] = used[b] = True
        union.join(*pair)
        linked.add(pair)

    def add_open(pair: tuple[int, int], width: int) -> None:
        runs = sorted(_runs(adjacency[pair]), key=len, reverse=True)
        run = runs[0]
        width = min(width, len(run))
        start = int(rng.integers(len(run) - width + 1))
        for a, b in run[start:start + width]:
            doors.append((a, b, "open"))
            used[a] = used[b] = True
        union.join(*pair)
        linked.add(pair)

    # Open passages: between hallways, and between living room, dining room and kitchen.
    for pair in adjacency:
        ti, tj = types[pair[0]], types[pair[1]]
        if ti == HALLWAY and tj == HALLWAY:
            add_open(pair, 3)
        elif frozenset({ti, tj}) in OPEN_PAIRS and (openplan or rng.random() < 0.5) and union.find(pair[0]) != union.find(pair[1]):
            add_open(pair, int(rng.integers(2, 5)) if not openplan else int(rng.integers(3, 7)))

    def weight(pair: tuple[int, int]) -> float:
        ti, tj = types[pair[0]], types[pair[1]]
        if HALLWAY in (ti, tj):
            base = 1.0
        elif frozenset({ti, tj}) in OPEN_PAIRS:
            base = 2.0
        else:
            base = 4.0
        return base + rng.uniform(0.0, 1.5)

    through = [p for p in adjacency if types[p[0]] not in DEAD_END and types[p[1]] not in DEAD_END]
    for pair in sorted(through, key=lambda p: (weight(p), p)):
        if union.find(pair[0]) != union.find(pair[1]):
            add_door(pair)
    # Dead-end rooms: one door each, to a hallway if they can, else an en-suite style neighbour.
    for i in range(n):
        if types[i] not in DEAD_END or any(i in p for p in linked):
            continue
        options = [p for p in adjacency if i in p and types[p[0] if p[1] == i else p[1]] not in DEAD_END]
        if not options:
            continue

        def rank(p: tuple[int, int]) -> float:
            other = types[p[0] if p[1] == i else p[1]]
            return {HALLWAY: 0.0, "bedroom": 1.0, "kitchen": 1.5}.get(other, 2.5) + rng.uniform(0.0, 1.2)

        add_door(min(options, key=lambda p: (rank(p), p)))
    # Anything still apart: join through whatever walls there are (a dead end then becomes a way through).
    for pair in sorted(adjacency, key=lambda p: (weight(p), p)):
        if union.find(pair[0]) != union.find(pair[1]):
            add_door(pair)
    if len({union.find(i) for i in range(n)}) != 1:
        return None
    # A few extra doors so that some rooms have two (living room to hallway and kitchen, ...).
    extra = [p for p in through if p not in linked]
    for pair in extra:
        ti, tj = types[pair[0]], types[pair[1]]
        chance = 0.35 if HALLWAY in (ti, tj) else 0.5 if frozenset({ti, tj}) in OPEN_PAIRS else 0.1
        if rng.random() < chance:
            add_door(pair)
    return doors


# -------------------------------------------------------------------------------- furniture
def _pick_kinds(rtype: str, area: int, rng: np.random.Generator) -> list[str]:
    """The furniture kinds to try in a room, required ones first, 1-4 in all."""
    required, likely = FURNISH[rtype]
    kinds = list(required)
    for kind, chance in likely:
        if rng.random() < chance:
            kinds.append(kind)
    most = max(1, min(4, area // 3))
    target = int(rng.integers(1, most + 1))
    if rtype != HALLWAY:
        pool = [k for k in KINDS_FOR_ROOM[rtype] if k not in kinds]
        order = rng.permutation(len(pool)) if pool else []
        for index in order:
            if len(kinds) >= target:
                break
            kinds.append(pool[int(index)])
    return kinds[: max(target, len(required))]


def _footprint(kind_name: str, cell: Cell, side: int, against: bool) -> tuple[tuple[float, float, float, float], list[Cell]]:
    """Footprint (x0, y0, x1, y1) and the cells it spans, for a piece anchored at ``cell``.

    Against a wall on ``side`` (0 north, 1 east, 2 south, 3 west) the piece's width runs along the
    wall, its back ``WALL_GAP`` off it; free standing, ``side`` even keeps the width along x, odd
    turns it. The anchor is the span's first cell along the wall (north-west-most).
    """
    kind = FURNITURE_BY_NAME[kind_name]
    span_w, span_d = math.ceil(kind.width - 1e-9), math.ceil(kind.depth - 1e-9)
    r, c = cell
    along_x = side % 2 == 0
    if along_x:
        n_cols, n_rows, size_x, size_y = span_w, span_d, kind.width, kind.depth
    else:
        n_cols, n_rows, size_x, size_y = span_d, span_w, kind.depth, kind.width
    if against and side == 2:
        r -= n_rows - 1
    if against and side == 1:
        c -= n_cols - 1
    x0 = c + (n_cols - size_x) / 2.0
    y0 = r + (n_rows - size_y) / 2.0
    if against:
        gap_x = min(WALL_GAP, n_cols - size_x)
        gap_y = min(WALL_GAP, n_rows - size_y)
        if side == 0:
            y0 = r + gap_y
        elif side == 2:
            y0 = r + n_rows - gap_y - size_y
        elif side == 3:
            x0 = c + gap_x
        else:
            x0 = c + n_cols - gap_x - size_x
    fp = (round(x0, 4), round(y0, 4), round(x0 + size_x, 4), round(y0 + size_y, 4))
    cells = [(rr, cc) for rr in range(r, r + n_rows) for cc in range(c, c + n_cols)]
    return fp, cells


def _room_connected(free_cells: list[Cell]) -> bool:
    if not free_cells:
        return False
    todo = set(free_cells)
    start = free_cells[0]
    todo.discard(start)
    queue = deque([start])
    while queue:
        r, c = queue.popleft()
        for nb in ((r - 1, c), (r, c + 1), (r + 1, c), (r, c - 1)):
            if nb in todo:
                todo.discard(nb)
                queue.append(nb)
    return not todo


def _furnish(grid: np.ndarray, types: list[str], doors: list[tuple[Cell, Cell, str]],
             rng: np.random.Generator) -> list[dict]:
    """Furniture entries (House dict form) for every room."""
    rows, cols = grid.shape
    near_door = np.zeros(grid.shape, dtype=bool)
    for a, b, _ in doors:
        near_door[a] = near_door[b] = True
    taken = np.zeros(grid.shape, dtype=bool)  # cells a piece's footprint overlaps
    covered = np.zeros(grid.shape, dtype=bool)  # cells whose centre a footprint covers
    out: list[dict] = []
    for room, rtype in enumerate(types):
        cells = [(int(r), int(c)) for r, c in zip(*np.nonzero(grid == room))]
        need_free = max(2, math.ceil(FREE_FRACTION * len(cells)))
        placed: list[list[Cell]] = []  # spans of the pieces in this room
        for kind_name in _pick_kinds(rtype, len(cells), rng):
            kind = FURNITURE_BY_NAME[kind_name]
            order = rng.permutation(len(cells) * 4).tolist()
            # A free-standing piece that finds no room in the middle goes against a wall instead.
            tries = [(code, kind.against_wall) for code in order]
            if not kind.against_wall:
                tries += [(code, True) for code in order]
            for code, against in tries:
                cell, side = cells[code // 4], code % 4
                if against:
                    nb = (cell[0] + (-1, 0, 1, 0)[side], cell[1] + (0, 1, 0, -1)[side])
                    if 0 <= nb[0] < rows and 0 <= nb[1] < cols and grid[nb] == room:
                        continue  # no wall on that side
                fp, span = _footprint(kind_name, cell, side, against)
                if not all(0 <= r < rows and 0 <= c < cols and grid[r, c] == room and not taken[r, c] and not near_door[r, c]
                           for r, c in span):
                    continue
                if against and not _flush(grid, room, span, side):
                    continue
                if not against and any(_on_boundary(grid, room, cell_) for cell_ in span):
                    continue  # free-standing pieces keep a walkway all round
                hits = [(r, c) for r, c in span if fp[0] < c + 0.5 < fp[2] and fp[1] < r + 0.5 < fp[3]]
                free = [cc for cc in cells if not covered[cc] and cc not in hits]
                if len(free) < need_free or not _room_connected(free):
                    continue
                free_set = set(free)
                if not all(_reachable(s, free_set) for s in [*placed, span]):
                    continue
                for cc in span:
                    taken[cc] = True
                for cc in hits:
                    covered[cc] = True
                placed.append(span)
                out.append({"kind": kind_name, "footprint": list(fp), "height": kind.height})
                break
    return out


def _flush(grid: np.ndarray, room: int, span: list[Cell], side: int) -> bool:
    """Every span cell on the wall side has a wall there (the piece's back is against one wall)."""
    rows, cols = grid.shape
    dr, dc = (-1, 0, 1, 0)[side], (0, 1, 0, -1)[side]
    if side == 0:
        edge = [cell for cell in span if cell[0] == span[0][0]]
    elif side == 2:
        edge = [cell for cell in span if cell[0] == span[-1][0]]
    elif side == 3:
        edge = [cell for cell in span if cell[1] == span[0][1]]
    else:
        edge = [cell for cell in span if cell[1] == span[-1][1]]
    for r, c in edge:
        nr, nc = r + dr, c + dc
        if 0 <= nr < rows and 0 <= nc < cols and grid[nr, nc] == room:
            return False
    return True


def _on_boundary(grid: np.ndarray, room: int, cell: Cell) -> bool:
    rows, cols = grid.shape
    r, c = cell
    for nr, nc in ((r - 1, c), (r, c + 1), (r + 1, c), (r, c - 1)):
        if not (0 <= nr < rows and 0 <= nc < cols) or grid[nr, nc] != room:
            return True
    return False


def _reachable(span: list[Cell], free: set[Cell]) -> bool:
    """A robot can stand at the piece: a free cell in or next to its span."""
    for r, c in span:
        if (r, c) in free:
            return True
        for nb in ((r - 1, c), (r, c + 1), (r + 1, c), (r, c - 1)):
            if nb in free:
                return True
    return False


def _cut_corner(plan: _Plan, rng: np.random.Generator) -> _Plan | None:
    """Turn one corner room outside (the plan loses a room), or None if none can go.

    The room must touch two outer walls at a corner of the grid, not be a hallway or a fixed
    open-plan room, and not be the only way between other rooms; some room must still touch each
    outer wall, so the grid keeps its size.
    """
    grid = plan.grid
    rows, cols = grid.shape
    corners = [int(grid[0, 0]), int(grid[0, cols - 1]), int(grid[rows - 1, 0]), int(grid[rows - 1, cols - 1])]
    neighbours: list[set[int]] = [set() for _ in plan.kinds]
    for i, j in _adjacency(grid):
        neighbours[i].add(j)
        neighbours[j].add(i)
    options = []
    for room in dict.fromkeys(corners):
        if plan.kinds[room] != "room" or _is_cut(room, neighbours):
            continue
        rest = grid != room
        if not (rest[0].any() and rest[-1].any() and rest[:, 0].any() and rest[:, -1].any()):
            continue
        options.append(room)
    if not options:
        return None
    room = options[int(rng.integers(len(options)))]
    out = grid.copy()
    out[grid == room] = -1
    out[grid > room] -= 1
    return _Plan(out, plan.kinds[:room] + plan.kinds[room + 1:], plan.layout)


# ------------------------------------------------------------------------------------ house
def _orient(grid: np.ndarray, rows: int, rng: np.random.Generator) -> np.ndarray:
    """Turn a canonical plan (rows <= cols) to the requested shape and mirror it at random."""
    if grid.shape[0] != rows or (grid.shape[0] == grid.shape[1] and rng.random() < 0.5):
        grid = grid.T
    if rng.random() < 0.5:
        grid = grid[::-1, :]
    if rng.random() < 0.5:
        grid = grid[:, ::-1]
    return np.ascontiguousarray(grid)


def _renumber(grid: np.ndarray, types: list[str]) -> tuple[np.ndarray, list[str]]:
    """Regions renumbered in reading order of their first cell (stable names, keys and order)."""
    first: dict[int, int] = {}
    for flat, value in enumerate(grid.ravel().tolist()):
        if value >= 0 and value not in first:
            first[value] = flat
    order = sorted(first, key=first.__getitem__)
    mapping = np.full(len(types) + 1, -1, dtype=np.int16)
    for new, old in enumerate(order):
        mapping[old] = new
    return mapping[grid], [types[old] for old in order]


def _rooms_entries(types: list[str]) -> list[dict]:
    counts: dict[str, int] = {}
    used: list[str] = []
    entries = []
    for rtype in types:
        counts[rtype] = counts.get(rtype, 0) + 1
        label = rtype.replace("_", " ")
        name = label if counts[rtype] == 1 else f"{label} {counts[rtype]}"
        key = next(ch for ch in (KEY_CHARS[rtype], KEY_CHARS[rtype].upper(), *SPARE_KEYS) if ch not in used)
        used.append(key)
        entries.append({"key": key, "name": name, "type": rtype})
    return entries


def generate_house(rng: np.random.Generator, *, rooms: int | None = None, size: str | None = None,
                   rows: int | None = None, cols: int | None = None, name: str | None = None,
                   layout: str | None = None) -> House:
    """A procedural house drawn from ``rng`` alone.

    ``rooms`` (4..12, hallways included) is drawn when not given; ``size`` is ``"apartment"``
    (8-11 x 9-13 nodes, 4-6 rooms), ``"house"`` (13-24 a side, 5-10 rooms) or ``"large"``
    (25-32 a side, 8-12 rooms), or give ``rows`` / ``cols`` (7..40) instead; ``layout`` is one of
    :data:`LAYOUTS` (drawn when not given). ``name`` defaults to ``"gen-<8 hex digits>"`` of a hash
    of the plan. Raises ``ValueError`` naming a bad parameter and its value.
    """
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    if layout is not None and layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {', '.join(map(repr, LAYOUTS))}, got layout={layout!r}")
    if name is not None and not isinstance(name, str):
        raise ValueError(f"name must be a string, got name={name!r}")
    n_rows, n_cols, n_rooms, size_name = _resolve_shape(rng, rooms, size, rows, cols)
    if layout == "openplan" and n_rooms < OPENPLAN_MIN_ROOMS:
        raise ValueError(f"layout='openplan' needs at least {OPENPLAN_MIN_ROOMS} rooms, got rooms={n_rooms}")
    short, long = min(n_rows, n_cols), max(n_rows, n_cols)
    # Draw again when a layout's draws do not fit; after a while, let the other families try too
    # (only when the caller did not ask for a family).
    asked = layout is not None
    if layout is None:
        choices = [f for f in LAYOUTS if f != "openplan" or n_rooms >= OPENPLAN_MIN_ROOMS]
        layout = choices[int(rng.integers(len(choices)))]
    families = [layout] * (80 if asked else 40)
    if not asked:
        for other in LAYOUTS:
            if other != layout:
                families += [other] * 20
    for family in families:
        # Sometimes plan one room more and leave a corner room out: an L-shaped outline.
        notch = n_rooms < MAX_ROOMS and rng.random() < NOTCH_CHANCE
        plan = _LAYOUT_FUNCS[family](short, long, n_rooms + notch, rng)
        if plan is None:
            continue
        if notch:
            plan = _cut_corner(plan, rng)
            if plan is None:
                continue
        grid = _orient(plan.grid, n_rows, rng)
        plan = _Plan(grid, plan.kinds, plan.layout)
        adjacency = _adjacency(grid)
        types = _assign_types(plan, adjacency, rng)
        grid, types = _renumber(grid, types)
        adjacency = _adjacency(grid)
        doors = _make_doors(grid, types, adjacency, rng, openplan=family == "openplan")
        if doors is None:
            continue
        furniture = _furnish(grid, types, doors, rng)
        entries = _rooms_entries(types)
        keys = [e["key"] for e in entries]
        data = {
            "schema_version": 1,
            "name": "",
            "grid_shape": [n_rows, n_cols],
            "rooms": entries,
            "room_map": ["".join(keys[v] if v >= 0 else "." for v in row) for row in grid.tolist()],
            "doors": [{"cells": [list(a), list(b)], "kind": kind} for a, b, kind in doors],
            "walls": [],
            "furniture": furniture,
            "annotations": {"generator": {"version": GENERATOR_VERSION, "layout": family, "size": size_name}},
        }
        digest = hashlib.sha1(json.dumps(data, sort_keys=True).encode()).hexdigest()[:8]
        data["name"] = name if name is not None else f"gen-{digest}"
        return House.from_dict(data, source="envs.world.generate")
    if asked:
        raise ValueError(f"layout={layout!r} cannot fit rooms={n_rooms} into rows={n_rows}, cols={n_cols}; "
                         "try another layout, size or room count")
    raise RuntimeError(f"could not lay out {n_rooms} rooms in {n_rows}x{n_cols} nodes")


def summary(house: House) -> str:
    """One line describing a generated house."""
    rows, cols = house.grid_shape
    layout = house.annotations.get("generator", {}).get("layout", "?")
    openings = sum(d.kind == "open" for d in house.doors)
    return (f"{house.name}: {rows}x{cols} nodes, {len(house.rooms)} rooms ({layout}), "
            f"{len(house.doors) - openings} doors, {openings} open edges, {len(house.furniture)} furniture")


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m envs.world.generate --seed 3 [--rooms 8] [-o house.json]``: write one house."""
    parser = argparse.ArgumentParser(prog="python -m envs.world.generate", description="Generate a procedural house.")
    parser.add_argument("--seed", type=int, default=0, help="seed of numpy.random.default_rng")
    parser.add_argument("--rooms", type=int, default=None, help=f"{MIN_ROOMS}..{MAX_ROOMS}, hallways included")
    parser.add_argument("--size", choices=list(SIZES), default=None)
    parser.add_argument("--rows", type=int, default=None)
    parser.add_argument("--cols", type=int, default=None)
    parser.add_argument("--layout", choices=list(LAYOUTS), default=None)
    parser.add_argument("--name", default=None)
    parser.add_argument("-o", "--output", default=None, help="JSON file to write (default: print the JSON)")
    args = parser.parse_args(argv)
    try:
        house = generate_house(np.random.default_rng(args.seed), rooms=args.rooms, size=args.size, rows=args.rows,
                               cols=args.cols, name=args.name, layout=args.layout)
    except ValueError as error:
        parser.error(str(error))
    if args.output:
        house.save(args.output)
        print(f"{summary(house)} -> {args.output}")
    else:
        print(house.to_json())
        print(summary(house), file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
