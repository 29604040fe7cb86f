"""The house model: a grid of nodes 1 m apart, rooms, thin walls, doors and furniture.

A house is immutable. Everything the simulator needs (which moves are allowed, where walls stand,
which nodes count as "at" a piece of furniture) is derived from the few fields that are stored, so
the stored file and the derived tables can never disagree. See ``docs/architecture.md`` for the
coordinate conventions.
"""

from __future__ import annotations

import json
import re
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from envs.world.catalog import FURNITURE_BY_NAME, ROOM_TYPES

SCHEMA_VERSION = 1
#: The largest rows or columns a house file may declare (checked before anything is allocated).
MAX_GRID = 512
OUTSIDE = -1
OUTSIDE_KEY = "."
# (d_row, d_col) for headings north, east, south, west.
DELTAS: tuple[tuple[int, int], ...] = ((-1, 0), (0, 1), (1, 0), (0, -1))
HEADING_NAMES: tuple[str, ...] = ("north", "east", "south", "west")
DOOR_KINDS: tuple[str, ...] = ("door", "open")

Node = tuple[int, int]
Edge = tuple[Node, Node]


class HouseFormatError(ValueError):
    """A house file or dict is malformed; the message names the field and the problem."""


def edge_key(a: Node, b: Node) -> Edge:
    """The canonical (sorted) form of the edge between two 4-neighbour nodes."""
    return (a, b) if a <= b else (b, a)


@dataclass(frozen=True)
class Room:
    """A room: its one-character key in the room map, its name and its type."""

    key: str
    name: str
    type: str


@dataclass(frozen=True)
class Door:
    """An opening in the wall between two 4-neighbour nodes of different rooms.

    ``kind`` is ``"door"`` (a door frame with a lintel above the opening) or ``"open"`` (an open-plan
    passage without a frame).
    """

    a: Node
    b: Node
    kind: str = "door"

    @property
    def edge(self) -> Edge:
        return edge_key(self.a, self.b)


@dataclass(frozen=True)
class Furniture:
    """A piece of furniture: kind, footprint ``(x0, y0, x1, y1)`` in metres, height in metres.

    ``at`` is the set of nodes that count as being at it; ``None`` in a file means "derive it"
    (the walkable nodes in or next to its footprint, not behind a wall).
    """

    kind: str
    footprint: tuple[float, float, float, float]
    height: float
    at: tuple[Node, ...] = ()

    @property
    def center(self) -> tuple[float, float]:
        x0, y0, x1, y1 = self.footprint
        return ((x0 + x1) / 2.0, (y0 + y1) / 2.0)


@dataclass(frozen=True, eq=False)
class House:
    """An immutable floor plan. Build one with :meth:`from_dict`, :meth:`from_json` or the generator."""

    name: str
    room_map: np.ndarray  # int16 [rows, cols]: index into ``rooms``, or OUTSIDE
    rooms: tuple[Room, ...]
    doors: tuple[Door, ...] = ()
    furniture: tuple[Furniture, ...] = ()
    extra_walls: tuple[Edge, ...] = ()
    annotations: dict[str, Any] = field(default_factory=dict)

    # ----------------------------------------------------------------------------------- shape
    @property
    def grid_shape(self) -> tuple[int, int]:
        """(rows, cols) in nodes."""
        return (int(self.room_map.shape[0]), int(self.room_map.shape[1]))

    def in_bounds(self, node: Node) -> bool:
        r, c = node
        rows, cols = self.grid_shape
        return 0 <= r < rows and 0 <= c < cols

    def room_of(self, node: Node) -> int:
        """Index of the room holding ``node``, or OUTSIDE."""
        return int(self.room_map[node]) if self.in_bounds(node) else OUTSIDE

    def room_index(self, name_or_key: str) -> int:
        """Index of the room with this name or key; ``KeyError`` listing the rooms otherwise."""
        for index, room in enumerate(self.rooms):
            if name_or_key in (room.name, room.key):
                return index
        raise KeyError(f"house {self.name!r} has no room {name_or_key!r}; rooms: {[r.name for r in self.rooms]}")

    def room_nodes(self, room: int | str) -> list[Node]:
        """All nodes of a room (walkable or not), in row-major order."""
        index = self.room_index(room) if isinstance(room, str) else room
        return [(int(r), int(c)) for r, c in zip(*np.nonzero(self.room_map == index))]

    # ----------------------------------------------------------------------------------- walls
    @cached_property
    def door_edges(self) -> dict[Edge, Door]:
        return {door.edge: door for door in self.doors}

    @cached_property
    def _walls(self) -> tuple[np.ndarray, np.ndarray]:
        """(wall_east [rows, cols], wall_south [rows, cols]): a wall on the east / south edge of a node.

        The last column's east edge and the last row's south edge border the outside.
        """
        rows, cols = self.grid_shape
        rm = self.room_map
        east = np.ones((rows, cols), dtype=bool)
        south = np.ones((rows, cols), dtype=bool)
        east[:, :-1] = (rm[:, :-1] != rm[:, 1:]) | (rm[:, :-1] == OUTSIDE)
        south[:-1, :] = (rm[:-1, :] != rm[1:, :]) | (rm[:-1, :] == OUTSIDE)
        # Two outside cells never need a wall between them.
        east[:, :-1] &= ~((rm[:, :-1] == OUTSIDE) & (rm[:, 1:] == OUTSIDE))
        south[:-1, :] &= ~((rm[:-1, :] == OUTSIDE) & (rm[1:, :] == OUTSIDE))
        east[:, -1] = rm[:, -1] != OUTSIDE
        south[-1, :] = rm[-1, :] != OUTSIDE
        for (a, b) in self.door_edges:
            (east if a[0] == b[0] else south)[a] = False
        for (a, b) in self.extra_walls:
            (east if a[0] == b[0] else south)[a] = True
        return east, south

    def wall_between(self, a: Node, b: Node) -> bool:
        """Whether a wall stands between two 4-neighbour nodes (outside the grid counts as wall)."""
        if not (self.in_bounds(a) and self.in_bounds(b)):
            return True
        a, b = edge_key(a, b)
        east, south = self._walls
        if a[0] == b[0] and b[1] == a[1] + 1:
            return bool(east[a])
        if a[1] == b[1] and b[0] == a[0] + 1:
            return bool(south[a])
        raise ValueError(f"nodes {a} and {b} are not 4-neighbours")

    @cached_property
    def walkable(self) -> np.ndarray:
        """bool [rows, cols]: in a room and no furniture footprint covers the node's centre."""
        free = self.room_map != OUTSIDE
        for item in self.furniture:
            for node in _covered_nodes(item.footprint, self.grid_shape):
                free[node] = False
        free.setflags(write=False)
        return free

    @cached_property
    def blocked(self) -> np.ndarray:
        """bool [rows, cols, 4]: moving forward from the node along the heading is impossible."""
        rows, cols = self.grid_shape
        east, south = self._walls
        wall = np.ones((rows, cols, 4), dtype=bool)
        wall[1:, :, 0] = south[:-1, :]
        wall[:, :, 1] = east
        wall[:, :, 2] = south
        wall[:, 1:, 3] = east[:, :-1]
        target_free = np.zeros((rows, cols, 4), dtype=bool)
        walk = self.walkable
        target_free[1:, :, 0] = walk[:-1, :]
        target_free[:, :-1, 1] = walk[:, 1:]
        target_free[:-1, :, 2] = walk[1:, :]
        target_free[:, 1:, 3] = walk[:, :-1]
        out = wall | ~target_free
        out.setflags(write=False)
        return out

    def neighbours(self, node: Node) -> list[Node]:
        """Walkable 4-neighbours reachable from ``node`` in one forward move, in heading order."""
        r, c = node
        return [(r + dr, c + dc) for h, (dr, dc) in enumerate(DELTAS) if not self.blocked[r, c, h]]

    def node_distances(self, sources: Iterable[Node]) -> np.ndarray:
        """int32 [rows, cols]: fewest moves (ignoring turns) from any source; -1 where unreachable."""
        dist = np.full(self.grid_shape, -1, dtype=np.int32)
        queue: deque[Node] = deque()
        for node in sources:
            if dist[node] < 0:
                dist[node] = 0
                queue.append(node)
        while queue:
            node = queue.popleft()
            for nxt in self.neighbours(node):
                if dist[nxt] < 0:
                    dist[nxt] = dist[node] + 1
                    queue.append(nxt)
        return dist

    def walkable_nodes(self) -> list[Node]:
        return [(int(r), int(c)) for r, c in zip(*np.nonzero(self.walkable))]

    def is_connected(self) -> bool:
        """Every walkable node can reach every other."""
        nodes = self.walkable_nodes()
        if not nodes:
            return False
        return bool((self.node_distances(nodes[:1])[self.walkable] >= 0).all())

    # -------------------------------------------------------------------------- render geometry
    @cached_property
    def wall_segments(self) -> np.ndarray:
        """float64 [S, 4]: full-height wall segments ``(x0, y0, x1, y1)``, collinear runs merged."""
        east, south = self._walls
        return _merge_edges(east, south, self.room_map != OUTSIDE)

    @cached_property
    def lintel_segments(self) -> np.ndarray:
        """float64 [D, 4]: door-frame lintels (above each ``"door"`` opening), one per door edge."""
        segments = []
        for door in self.doors:
            if door.kind != "door":
                continue
            (r0, c0), (r1, c1) = door.edge
            if r0 == r1:  # east edge of (r0, c0): vertical segment at x = c0 + 1
                segments.append((c0 + 1.0, float(r0), c0 + 1.0, r0 + 1.0))
            else:  # south edge: horizontal segment at y = r0 + 1
                segments.append((float(c0), r0 + 1.0, c0 + 1.0, r0 + 1.0))
        return np.asarray(segments, dtype=np.float64).reshape(-1, 4)

    def furniture_at(self, index: int) -> tuple[Node, ...]:
        """Nodes that count as being at furniture ``index`` (stored, or derived)."""
        return self._furniture_at[index]

    @cached_property
    def _furniture_at(self) -> tuple[tuple[Node, ...], ...]:
        return tuple(item.at or self._derive_at(item) for item in self.furniture)

    def _derive_at(self, item: Furniture) -> tuple[Node, ...]:
        touched = _touched_cells(item.footprint, self.grid_shape)
        home = {self.room_of(cell) for cell in touched}
        out: set[Node] = set()
        for cell in touched:
            if self.walkable[cell]:
                out.add(cell)
            for dr, dc in DELTAS:
                nb = (cell[0] + dr, cell[1] + dc)
                if self.in_bounds(nb) and self.walkable[nb] and self.room_of(nb) in home and not self.wall_between(cell, nb):
                    out.add(nb)
        return tuple(sorted(out))

    def furniture_room(self, index: int) -> int:
        """The room the centre of furniture ``index`` stands in."""
        x, y = self.furniture[index].center
        return self.room_of((int(y), int(x)))

    # ------------------------------------------------------------------------------ (de)serialise
    def to_dict(self) -> dict[str, Any]:
        key_of = {index: room.key for index, room in enumerate(self.rooms)} | {OUTSIDE: OUTSIDE_KEY}
        return {
            "schema_version": SCHEMA_VERSION,
            "name": self.name,
            "grid_shape": list(self.grid_shape),
            "rooms": [{"key": r.key, "name": r.name, "type": r.type} for r in self.rooms],
            "room_map": ["".join(key_of[int(v)] for v in row) for row in self.room_map],
            "doors": [{"cells": [list(d.a), list(d.b)], "kind": d.kind} for d in self.doors],
            "walls": [[list(a), list(b)] for a, b in self.extra_walls],
            "furniture": [
                {"kind": f.kind, "footprint": [round(v, 4) for v in f.footprint], "height": f.height,
                 **({"at": [list(n) for n in f.at]} if f.at else {})}
                for f in self.furniture
            ],
            "annotations": self.annotations,
        }

    def to_json(self, indent: int | None = 1) -> str:
        return json.dumps(self.to_dict(), indent=indent)

    @classmethod
    def from_json(cls, text: str, source: str = "<string>") -> House:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as error:
            raise HouseFormatError(f"{source}: not valid JSON: {error}") from None
        except RecursionError:
            raise HouseFormatError(f"{source}: nested too deeply to be a house file") from None
        return cls.from_dict(data, source=source)

    @classmethod
    def from_dict(cls, data: Any, source: str = "<dict>") -> House:
        """Build and validate a house; errors name the source, the field and the problem."""
        v = _Validator(source)
        v.check(isinstance(data, dict), "", f"expected a JSON object, got {type(data).__name__}")
        version = data.get("schema_version")
        v.check(version == SCHEMA_VERSION, "schema_version", f"expected {SCHEMA_VERSION}, got {version!r}")
        name = v.field(data, "name", str)
        shape = v.field(data, "grid_shape", list)
        v.check(len(shape) == 2 and all(isinstance(n, int) and not isinstance(n, bool) and n > 0 for n in shape),
                "grid_shape", f"expected [rows, cols] of positive integers, got {shape!r}")
        v.check(max(shape) <= MAX_GRID, "grid_shape", f"{shape!r} is larger than {MAX_GRID} x {MAX_GRID} nodes")
        rows, cols = shape

        def optional_list(key: str) -> list:
            value = data.get(key, [])
            v.check(isinstance(value, list), key, f"expected a list, got {type(value).__name__} {value!r}"[:120])
            return value

        rooms = []
        for i, entry in enumerate(v.field(data, "rooms", list)):
            where = f"rooms[{i}]"
            v.check(isinstance(entry, dict), where, "expected an object")
            key = v.field(entry, "key", str, where)
            v.check(len(key) == 1 and key != OUTSIDE_KEY, f"{where}.key",
                    f"expected one character other than {OUTSIDE_KEY!r}, got {key!r}")
            rtype = v.field(entry, "type", str, where)
            v.check(rtype in ROOM_TYPES, f"{where}.type", f"unknown room type {rtype!r} (known: {', '.join(ROOM_TYPES)})")
            rooms.append(Room(key, v.field(entry, "name", str, where), rtype))
        keys = [room.key for room in rooms]
        v.check(len(set(keys)) == len(keys), "rooms", f"room keys are not unique: {keys}")
        index_of = {key: i for i, key in enumerate(keys)} | {OUTSIDE_KEY: OUTSIDE}
        lines = v.field(data, "room_map", list)
        v.check(len(lines) == rows, "room_map", f"expected {rows} rows (grid_shape), got {len(lines)}")
        room_map = np.full((rows, cols), OUTSIDE, dtype=np.int16)
        for r, line in enumerate(lines):
            v.check(isinstance(line, str) and len(line) == cols, f"room_map[{r}]",
                    f"expected a string of {cols} characters, got {line!r}")
            for c, ch in enumerate(line):
                v.check(ch in index_of, f"room_map[{r}][{c}]", f"unknown room key {ch!r} (keys: {''.join(keys)})")
                room_map[r, c] = index_of[ch]
        for i in range(len(rooms)):
            v.check(bool((room_map == i).any()), f"rooms[{i}]", f"room {rooms[i].name!r} has no cell in room_map")

        def node(value: Any, where: str) -> Node:
            v.check(isinstance(value, list) and len(value) == 2 and all(isinstance(n, int) for n in value),
                    where, f"expected [row, col], got {value!r}")
            v.check(0 <= value[0] < rows and 0 <= value[1] < cols, where, f"node {value} is outside the {rows}x{cols} grid")
            return (value[0], value[1])

        def edge(value: Any, where: str) -> Edge:
            v.check(isinstance(value, list) and len(value) == 2, where, f"expected [[row, col], [row, col]], got {value!r}")
            a, b = node(value[0], f"{where}[0]"), node(value[1], f"{where}[1]")
            v.check(abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1, where, f"cells {list(a)} and {list(b)} are not 4-neighbours")
            return edge_key(a, b)

        doors = []
        for i, entry in enumerate(optional_list("doors")):
            where = f"doors[{i}]"
            v.check(isinstance(entry, dict), where, "expected an object")
            a, b = edge(v.field(entry, "cells", list, where), f"{where}.cells")
            kind = entry.get("kind", "door")
            v.check(kind in DOOR_KINDS, f"{where}.kind", f"expected one of {DOOR_KINDS}, got {kind!r}")
            ra, rb = int(room_map[a]), int(room_map[b])
            v.check(OUTSIDE not in (ra, rb), f"{where}.cells", f"a door must join two rooms; {list(a if ra == OUTSIDE else b)} is outside")
            v.check(ra != rb, f"{where}.cells", f"both cells are in room {rooms[ra].name!r}: a door must sit in a wall between rooms")
            doors.append(Door(a, b, kind))
        walls = [edge(value, f"walls[{i}]") for i, value in enumerate(optional_list("walls"))]
        furniture = []
        for i, entry in enumerate(optional_list("furniture")):
            where = f"furniture[{i}]"
            v.check(isinstance(entry, dict), where, "expected an object")
            kind = v.field(entry, "kind", str, where)
            v.check(kind in FURNITURE_BY_NAME, f"{where}.kind", f"unknown furniture kind {kind!r} (known: {', '.join(FURNITURE_BY_NAME)})")
            fp = v.field(entry, "footprint", list, where)
            v.check(len(fp) == 4 and all(isinstance(x, (int, float)) for x in fp), f"{where}.footprint",
                    f"expected [x0, y0, x1, y1] in metres, got {fp!r}")
            x0, y0, x1, y1 = (float(x) for x in fp)
            v.check(0 <= x0 < x1 <= cols and 0 <= y0 < y1 <= rows, f"{where}.footprint",
                    f"{fp} is empty or outside the {cols} m x {rows} m house")
            height = entry.get("height", FURNITURE_BY_NAME[kind].height)
            v.check(isinstance(height, (int, float)) and 0 < height, f"{where}.height", f"expected a positive number, got {height!r}")
            at_list = entry.get("at", [])
            v.check(isinstance(at_list, list), f"{where}.at", f"expected a list of [row, col], got {at_list!r}"[:120])
            at = tuple(node(n, f"{where}.at[{j}]") for j, n in enumerate(at_list))
            furniture.append(Furniture(kind, (x0, y0, x1, y1), float(height), at))
        annotations = data.get("annotations", {})
        v.check(isinstance(annotations, dict), "annotations", "expected an object")
        house = cls(name, room_map, tuple(rooms), tuple(doors), tuple(furniture), tuple(walls), annotations)
        for i, item in enumerate(house.furniture):
            for j, n in enumerate(item.at):
                v.check(bool(house.walkable[n]), f"furniture[{i}].at[{j}]", f"node {list(n)} is not walkable")
        return house

    def save(self, path: str | Path) -> None:
        """Write the house as JSON, atomically."""
        path = Path(path)
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text(self.to_json() + "\n")
        tmp.replace(path)

    def __repr__(self) -> str:
        rows, cols = self.grid_shape
        return f"House({self.name!r}, {rows}x{cols}, {len(self.rooms)} rooms, {len(self.doors)} doors, {len(self.furniture)} furniture)"


class _Validator:
    def __init__(self, source: str) -> None:
        self.source = source

    def check(self, ok: bool, where: str, problem: str) -> None:
        if not ok:
            location = f"{self.source}: {where}" if where else self.source
            raise HouseFormatError(f"{location}: {problem}")

    def field(self, data: dict, key: str, kind: type, where: str = "") -> Any:
        path = f"{where}.{key}" if where else key
        self.check(key in data, path, "missing")
        value = data[key]
        self.check(isinstance(value, kind), path, f"expected {kind.__name__}, got {type(value).__name__} {value!r}")
        return value


def _covered_nodes(footprint: tuple[float, float, float, float], shape: tuple[int, int]) -> list[Node]:
    """Nodes whose centre (c + 0.5, r + 0.5) lies strictly inside the footprint."""
    x0, y0, x1, y1 = footprint
    rows, cols = shape
    return [(r, c) for r in range(rows) for c in range(cols) if x0 < c + 0.5 < x1 and y0 < r + 0.5 < y1]


def _touched_cells(footprint: tuple[float, float, float, float], shape: tuple[int, int]) -> list[Node]:
    """Cells whose square overlaps the footprint with positive area."""
    x0, y0, x1, y1 = footprint
    rows, cols = shape
    return [(r, c) for r in range(rows) for c in range(cols) if x0 < c + 1 and c < x1 and y0 < r + 1 and r < y1]


def _merge_edges(east: np.ndarray, south: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """Merge unit wall edges into maximal collinear segments."""
    rows, cols = east.shape
    # North boundary of row 0 and west boundary of column 0 are walls wherever a room touches them;
    # express them through padded arrays so one loop handles every line.
    south_full = np.zeros((rows + 1, cols), dtype=bool)  # horizontal line y = r, r in 0..rows
    south_full[0] = inside[0]
    south_full[1:] = south
    east_full = np.zeros((rows, cols + 1), dtype=bool)  # vertical line x = c, c in 0..cols
    east_full[:, 0] = inside[:, 0]
    east_full[:, 1:] = east
    return _runs(south_full, east_full)


def _true_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``(start, stop)`` of every maximal run of True in a 1-D bool array."""
    padded = np.concatenate(([False], mask, [False])).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]


def _runs(horizontal: np.ndarray, vertical: np.ndarray) -> np.ndarray:
    """Segments of the True runs along each horizontal line y and each vertical line x."""
    segments = [(float(a), float(y), float(b), float(y)) for y in range(horizontal.shape[0])
                for a, b in _true_runs(horizontal[y])]
    segments += [(float(x), float(a), float(x), float(b)) for x in range(vertical.shape[1])
                 for a, b in _true_runs(vertical[:, x])]
    return np.asarray(segments, dtype=np.float64).reshape(-1, 4)


def house_path(name: str) -> Path:
    """Path of a shipped house file."""
    return Path(str(resources.files("envs") / "data" / "houses" / f"{name}.json"))


def shipped_houses() -> list[str]:
    """Names of the houses shipped with the package."""
    folder = resources.files("envs") / "data" / "houses"
    return sorted(p.name[: -len(".json")] for p in folder.iterdir() if p.name.endswith(".json"))


class HouseSource(NamedTuple):
    """Houses known by name beyond the shipped files: ``find(name)`` gives the house or ``None``,
    ``names()`` every name it knows (for the error of an unknown name)."""

    label: str
    find: Callable[[str], "House | None"]
    names: Callable[[], Iterable[str]]


#: Sources :func:`load_house` asks, in order, after the shipped files. The task layer adds the
#: generated houses of the registered splits (``envs.tasks.splits``); the world layer knows no split.
HOUSE_SOURCES: list[HouseSource] = []


def add_house_source(source: HouseSource) -> None:
    """Let :func:`load_house` find the houses of ``source`` by name (once per label)."""
    if all(s.label != source.label for s in HOUSE_SOURCES):
        HOUSE_SOURCES.append(source)


def _read_text(path: Path, source: str) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as error:
        raise HouseFormatError(f"{source}: not UTF-8 text (byte {error.start}: {error.reason})") from None


def load_house(name: str | Path) -> House:
    """Load a house by name (a shipped one, ``"paper-house1"``, or one a :data:`HOUSE_SOURCES` entry knows:
    with ``envs`` imported, a generated one as its splits name it, ``"gen-train-house0"``) or any house
    file by path."""
    path = Path(name)
    if path.suffix == ".json" or path.exists():
        if not path.exists():
            raise FileNotFoundError(f"no house file at {path}")
        return House.from_json(_read_text(path, str(path)), source=str(path))
    path = house_path(str(name))
    if path.exists():
        return House.from_json(_read_text(path, path.name), source=path.name)
    for source in HOUSE_SOURCES:
        house = source.find(str(name))
        if house is not None:
            return house
    import difflib

    shipped = shipped_houses()
    known = {source.label: sorted(source.names()) for source in HOUSE_SOURCES}
    close = difflib.get_close_matches(str(name), shipped + [n for names in known.values() for n in names], n=3)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    others = "".join(f"; {label}: {_name_ranges(names)}" for label, names in known.items())
    raise KeyError(f"unknown house {name!r}{hint} (shipped: {', '.join(shipped)}{others}; or a house JSON file)")


def _name_ranges(names: Iterable[str]) -> str:
    """``gen-a0``, ``gen-a1``, ``gen-a2`` as ``gen-a0..2``: names numbered without gaps, grouped by stem."""
    groups: dict[str, list[tuple[int, str]]] = {}
    for name in names:
        stem, digits = re.fullmatch(r"(.*?)(\d*)", name).groups()
        groups.setdefault(stem, []).append((int(digits) if digits else -1, name))
    parts = []
    for members in groups.values():
        members.sort()
        numbers = [n for n, _ in members]
        if len(members) > 1 and numbers[0] >= 0 and numbers == list(range(numbers[0], numbers[-1] + 1)):
            parts.append(f"{members[0][1]}..{numbers[-1]}")
        else:
            parts.extend(name for _, name in members)
    return ", ".join(parts) or "none"
