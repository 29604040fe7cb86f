"""Direction files: hand-written directions as JSON a person can read and edit, with a validating loader.

A file looks like this (``envs/data/directions/paper.json`` is the shipped example)::

    {"schema_version": 1,
     "house": "paper-house1",                       # default house of the entries (optional)
     "directions": [
       {"id": "h1-t3-w2-fwd", "house": "paper-house1", "task": "t3", "writer": "w2",
        "split_role": "train",                      # "train" | "novel" | "discarded"
        "table1": false,                            # printed in the paper's Table I
        "why": "...",                               # required when discarded: why it was dropped
        "start": {"room": "bathroom", "headings": "any"},
        "steps": [{"text": "Exit the room,", "region": {"door": ["bathroom", "hallway"], "side": "hallway"}},
                  {"text": "turn left.", "region": {"nodes": [[16, 9]]}, "turns": "L"}]}]}

The direction's text is the steps' texts joined with single spaces, so words and waypoints can never
drift apart. A REGION resolves to walkable nodes of the house:

* ``{"room": NAME}``: every walkable node of the room (name or one-character key); add ``"rows":
  [r0, r1]`` and/or ``"cols": [c0, c1]`` (inclusive) for a sub-rectangle of it;
* ``{"at": KIND}``: the nodes that count as at the furniture of that kind (``House.furniture_at``);
  when the house has several, say which with ``"index": i`` (0-based, in file order among that kind)
  or ``"room": NAME``;
* ``{"door": [ROOM_A, ROOM_B]}``: the nodes on both sides of the door(s) between two rooms; ``"side":
  ROOM`` keeps one side only;
* ``{"nodes": [[r, c], ...]}``: those nodes (each must be walkable);
* ``{"any": [REGION, ...]}``: the union.

``start`` is a REGION with ``"headings"``: a list of headings (0 north, 1 east, 2 south, 3 west) or
``"any"`` (the default). A step may carry ``"turns"``, the turns (``L``/``R``) of the shortest route
of its leg, and ``"sees"``, a furniture kind in view along it (``{"kind": ..., "when": "start" |
"turn" | "end"}``); the loader checks their form, ``tests/test_direction_files.py`` checks them
against the house. Vocabulary is not checked here (that is :mod:`envs.language`'s job).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

from envs.language.directions import Direction, Step
from envs.world.house import House, load_house

Node = tuple[int, int]
Pose = tuple[int, int, int]
SCHEMA_VERSION = 1
SPLIT_ROLES = ("train", "novel", "discarded")
REGION_KINDS = ("room", "at", "door", "nodes", "any")
_REGION_KEYS = {
    "room": {"room", "rows", "cols"},
    "at": {"at", "index", "room"},
    "door": {"door", "side"},
    "nodes": {"nodes"},
    "any": {"any"},
}
_DIRECTION_KEYS = {"id", "house", "task", "writer", "split_role", "table1", "why", "start", "steps", "notes"}
_STEP_KEYS = {"text", "region", "turns", "sees"}
SEES_WHEN = ("start", "turn", "end")


class DirectionFormatError(ValueError):
    """A direction file is malformed; the message names the file, the entry and the problem."""


def _fail(where: str, problem: str) -> None:
    raise DirectionFormatError(f"{where}: {problem}")


# ------------------------------------------------------------------------------------- regions
def resolve_region(house: House, spec: Any, where: str = "region") -> frozenset[Node]:
    """The walkable nodes a REGION spec (see the module docstring) stands for.

    Raises :class:`DirectionFormatError` prefixed with ``where`` when the spec is malformed, names an
    unknown room or furniture kind, or resolves to no walkable node.
    """
    nodes = _resolve(house, spec, where)
    if not nodes:
        _fail(where, f"{_describe(spec)} resolves to no walkable node of house {house.name}")
    return nodes


def _describe(spec: Any) -> str:
    return json.dumps(spec, separators=(", ", ": "))


def _room(house: House, name: Any, where: str) -> int:
    if not isinstance(name, str):
        _fail(where, f"expected a room name, got {name!r}")
    for index, room in enumerate(house.rooms):
        if name in (room.name, room.key):
            return index
    _fail(where, f"room {name!r} not in house {house.name} (rooms: {', '.join(r.name for r in house.rooms)})")
    raise AssertionError  # unreachable


def _span(value: Any, where: str, limit: int) -> tuple[int, int]:
    ok = (isinstance(value, list) and len(value) == 2 and all(isinstance(v, int) and not isinstance(v, bool) for v in value)
          and 0 <= value[0] <= value[1] < limit)
    if not ok:
        _fail(where, f"expected [first, last] with 0 <= first <= last < {limit}, got {value!r}")
    return value[0], value[1]


def _resolve(house: House, spec: Any, where: str) -> frozenset[Node]:
    if not isinstance(spec, dict):
        _fail(where, f"expected a region object with one of {', '.join(REGION_KINDS)}, got {spec!r}")
    # "room" doubles as a filter of "at" regions, so it names the kind only when no other kind key is there
    kinds = [k for k in REGION_KINDS if k in spec and k != "room"] or [k for k in ("room",) if k in spec]
    if len(kinds) != 1:
        _fail(where, f"a region needs exactly one of {', '.join(REGION_KINDS)}; got keys {sorted(spec)}")
    kind = kinds[0]
    extra = set(spec) - _REGION_KEYS[kind]
    if extra:
        _fail(where, f"unknown key(s) {sorted(extra)} in a {kind!r} region (allowed: {sorted(_REGION_KEYS[kind])})")
    walk = house.walkable
    rows, cols = house.grid_shape
    if kind == "room":
        index = _room(house, spec["room"], where)
        r0, r1 = _span(spec["rows"], f"{where}.rows", rows) if "rows" in spec else (0, rows - 1)
        c0, c1 = _span(spec["cols"], f"{where}.cols", cols) if "cols" in spec else (0, cols - 1)
        return frozenset(n for n in house.room_nodes(index) if walk[n] and r0 <= n[0] <= r1 and c0 <= n[1] <= c1)
    if kind == "at":
        name = spec["at"]
        matches = [i for i, item in enumerate(house.furniture) if item.kind == name]
        if not matches:
            kinds_here = sorted({item.kind for item in house.furniture})
            _fail(f"{where}.at", f"no furniture of kind {name!r} in house {house.name} (kinds: {', '.join(kinds_here)})")
        if "room" in spec:
            room = _room(house, spec["room"], f"{where}.room")
            matches = [i for i in matches if house.furniture_room(i) == room]
            if not matches:
                _fail(f"{where}.room", f"no {name} in room {spec['room']!r} of house {house.name}")
        if "index" in spec:
            index = spec["index"]
            if not (isinstance(index, int) and not isinstance(index, bool) and 0 <= index < len(matches)):
                _fail(f"{where}.index", f"expected 0..{len(matches) - 1} (house {house.name} has {len(matches)} {name}), got {index!r}")
            matches = [matches[index]]
        if len(matches) > 1:
            where_they_are = ", ".join(house.rooms[house.furniture_room(i)].name for i in matches)
            _fail(f"{where}.at", f"house {house.name} has {len(matches)} {name} (in {where_they_are}); say which with \"index\" or \"room\"")
        return frozenset(n for i in matches for n in house.furniture_at(i) if walk[n])
    if kind == "door":
        pair = spec["door"]
        if not (isinstance(pair, list) and len(pair) == 2):
            _fail(f"{where}.door", f"expected [room, room], got {pair!r}")
        a, b = (_room(house, name, f"{where}.door[{i}]") for i, name in enumerate(pair))
        found = [d for d in house.doors if {house.room_of(d.a), house.room_of(d.b)} == {a, b}]
        if not found:
            _fail(f"{where}.door", f"house {house.name} has no door between {pair[0]!r} and {pair[1]!r}")
        nodes = {n for d in found for n in (d.a, d.b)}
        if "side" in spec:
            side = _room(house, spec["side"], f"{where}.side")
            if side not in (a, b):
                _fail(f"{where}.side", f"{spec['side']!r} is neither {pair[0]!r} nor {pair[1]!r}")
            nodes = {n for n in nodes if house.room_of(n) == side}
        return frozenset(n for n in nodes if walk[n])
    if kind == "nodes":
        items = spec["nodes"]
        if not isinstance(items, list) or not items:
            _fail(f"{where}.nodes", f"expected a non-empty list of [row, col], got {items!r}")
        out = set()
        for j, value in enumerate(items):
            here = f"{where}.nodes[{j}]"
            if not (isinstance(value, list) and len(value) == 2 and all(isinstance(v, int) and not isinstance(v, bool) for v in value)):
                _fail(here, f"expected [row, col], got {value!r}")
            node = (value[0], value[1])
            if not house.in_bounds(node):
                _fail(here, f"node {value} is outside the {rows}x{cols} grid of house {house.name}")
            if not walk[node]:
                _fail(here, f"node {value} of house {house.name} is not walkable ({_why_not_walkable(house, node)})")
            out.add(node)
        return frozenset(out)
    items = spec["any"]
    if not isinstance(items, list) or not items:
        _fail(f"{where}.any", f"expected a non-empty list of regions, got {items!r}")
    out = set()
    for j, item in enumerate(items):
        out |= _resolve(house, item, f"{where}.any[{j}]")
    return frozenset(out)


def _why_not_walkable(house: House, node: Node) -> str:
    if house.room_of(node) < 0:
        return "outside every room"
    for item in house.furniture:
        x0, y0, x1, y1 = item.footprint
        if x0 < node[1] + 0.5 < x1 and y0 < node[0] + 0.5 < y1:
            return f"covered by a {item.kind}"
    return "blocked"


# ----------------------------------------------------------------------------------- parsing
def parse_direction_records(data: Any, houses: Mapping[str, House] | Callable[[str], House] | None = None,
                            source: str = "<directions>") -> list[tuple[Direction, dict[str, Any]]]:
    """Validate a direction-file object and build ``(Direction, metadata)`` pairs, in file order.

    ``houses`` maps names to houses (only those are known), or is a function from a name to a House;
    ``None`` loads houses by name with :func:`envs.load_house` (shipped, generated, or house files). Metadata:
    ``id, house, task, writer, split_role, table1, why`` (and ``notes`` when given).
    """
    if not isinstance(data, dict):
        _fail(source, f"expected a JSON object, got {type(data).__name__}")
    version = data.get("schema_version")
    if version != SCHEMA_VERSION:
        _fail(f"{source}: schema_version", f"expected {SCHEMA_VERSION}, got {version!r}")
    entries = data.get("directions")
    if not isinstance(entries, list):
        _fail(f"{source}: directions", f"expected a list, got {type(entries).__name__}")
    default_house = data.get("house")
    get_house = _house_getter(houses)
    seen: dict[str, int] = {}
    out = []
    for i, entry in enumerate(entries):
        label = f"{source}: directions[{i}]"
        if not isinstance(entry, dict):
            _fail(label, f"expected an object, got {type(entry).__name__}")
        ident = entry.get("id")
        if not isinstance(ident, str) or not ident:
            _fail(f"{label}.id", f"expected a non-empty string, got {ident!r}")
        label = f"{label} (id {ident})"
        if ident in seen:
            _fail(label, f"id {ident!r} is already used by directions[{seen[ident]}]")
        seen[ident] = i
        out.append(_parse_entry(entry, label, default_house, get_house))
    return out


def _house_getter(houses: Mapping[str, House] | Callable[[str], House] | None) -> Callable[[str, str], House]:
    cache: dict[str, House] = {}

    def get(name: str, where: str) -> House:
        if name in cache:
            return cache[name]
        if houses is None or callable(houses) and not isinstance(houses, Mapping):
            try:
                house = (houses or load_house)(name)
            except (KeyError, FileNotFoundError) as error:
                _fail(where, f"unknown house {name!r}: {error.args[0] if error.args else error}")
        else:
            if name not in houses:
                _fail(where, f"unknown house {name!r} (houses: {', '.join(houses) or 'none'})")
            house = houses[name]
        cache[name] = house
        return house

    return get


def _parse_entry(entry: dict, label: str, default_house: Any, get_house) -> tuple[Direction, dict[str, Any]]:
    extra = set(entry) - _DIRECTION_KEYS
    if extra:
        _fail(label, f"unknown key(s) {sorted(extra)} (allowed: {sorted(_DIRECTION_KEYS)})")
    name = entry.get("house", default_house)
    if not isinstance(name, str):
        _fail(f"{label}.house", f"expected a house name (here or at the top of the file), got {name!r}")
    house = get_house(name, f"{label}.house")
    meta: dict[str, Any] = {"id": entry["id"], "house": name}
    for key in ("task", "writer"):
        value = entry.get(key, "")
        if not isinstance(value, str):
            _fail(f"{label}.{key}", f"expected a string, got {value!r}")
        meta[key] = value
    role = entry.get("split_role", "train")
    if role not in SPLIT_ROLES:
        _fail(f"{label}.split_role", f"expected one of {', '.join(SPLIT_ROLES)}, got {role!r}")
    meta["split_role"] = role
    table1 = entry.get("table1", False)
    if not isinstance(table1, bool):
        _fail(f"{label}.table1", f"expected true or false, got {table1!r}")
    meta["table1"] = table1
    why = entry.get("why", "")
    if not isinstance(why, str) or (role == "discarded" and not why.strip()):
        _fail(f"{label}.why", f"a discarded direction needs a non-empty \"why\", got {why!r}")
    meta["why"] = why
    if "notes" in entry:
        meta["notes"] = entry["notes"]

    steps_raw = entry.get("steps")
    if not isinstance(steps_raw, list) or not steps_raw:
        _fail(f"{label}.steps", f"expected a non-empty list of steps, got {steps_raw!r}")
    steps: list[Step] = []
    for j, raw in enumerate(steps_raw):
        where = f"{label}: steps[{j}]"
        if not isinstance(raw, dict):
            _fail(where, f"expected an object with text and region, got {raw!r}")
        extra = set(raw) - _STEP_KEYS
        if extra:
            _fail(where, f"unknown key(s) {sorted(extra)} (allowed: {sorted(_STEP_KEYS)})")
        text = raw.get("text")
        if not isinstance(text, str) or not text.strip():
            _fail(f"{where}.text", f"expected non-empty text, got {text!r}")
        if text != text.strip() or "  " in text:
            _fail(f"{where}.text", f"no leading, trailing or double spaces (steps are joined with one space): {text!r}")
        if "region" not in raw:
            _fail(f"{where}.region", "missing")
        region = resolve_region(house, raw["region"], f"{where}.region")
        if "turns" in raw and not (isinstance(raw["turns"], str) and set(raw["turns"]) <= {"L", "R"}):
            _fail(f"{where}.turns", f"expected a string of L and R (may be empty), got {raw['turns']!r}")
        if "sees" in raw:
            sees = raw["sees"]
            ok = isinstance(sees, dict) and set(sees) <= {"kind", "when"} and isinstance(sees.get("kind"), str) \
                and sees.get("when", "end") in SEES_WHEN
            if not ok:
                _fail(f"{where}.sees", f"expected {{\"kind\": furniture kind, \"when\": one of {SEES_WHEN}}}, got {sees!r}")
            if not any(item.kind == sees["kind"] for item in house.furniture):
                _fail(f"{where}.sees.kind", f"no furniture of kind {sees['kind']!r} in house {house.name}")
        steps.append(Step(text, region))

    start_raw = entry.get("start")
    if not isinstance(start_raw, dict):
        _fail(f"{label}: start", f"expected a region with optional headings, got {start_raw!r}")
    start_spec = {k: v for k, v in start_raw.items() if k != "headings"}
    headings = start_raw.get("headings", "any")
    if headings == "any":
        headings = [0, 1, 2, 3]
    if not (isinstance(headings, list) and headings and all(isinstance(h, int) and not isinstance(h, bool) and 0 <= h < 4 for h in headings)):
        _fail(f"{label}: start.headings", f"expected \"any\" or a list of headings 0-3 (0 north, 1 east, 2 south, 3 west), got {start_raw.get('headings')!r}")
    start_nodes = resolve_region(house, start_spec, f"{label}: start")
    _check_reachable(house, start_nodes, steps, label)
    poses = tuple((r, c, h) for (r, c) in sorted(start_nodes) for h in sorted(set(headings)))
    direction = Direction(id=entry["id"], house=name, steps=tuple(steps), start_region=poses, writer=meta["writer"])
    meta["steps"] = len(steps)
    return direction, meta


def _check_reachable(house: House, start: frozenset[Node], steps: list[Step], label: str) -> None:
    # Moves are symmetric (a wall blocks both ways, both ends walkable), so the distance *to* a
    # region is the BFS distance *from* it.
    previous, prev_where = start, "start"
    for j, step in enumerate(steps):
        dist = house.node_distances(step.region)
        cut = sorted(n for n in previous if dist[n] < 0)
        if cut:
            _fail(f"{label}: steps[{j}].region",
                  f"unreachable from {prev_where} node(s) {[list(n) for n in cut[:4]]} (no walkable path in house {house.name})")
        previous, prev_where = step.region, f"steps[{j}]"


# ------------------------------------------------------------------------------------ loading
def directions_dir() -> Path:
    return Path(str(resources.files("envs") / "data" / "directions"))


def direction_file_path(name: str | Path) -> Path:
    """A shipped name (``"paper"``) means ``envs/data/directions/paper.json``; otherwise a path."""
    path = Path(name)
    if path.suffix == ".json" or path.exists():
        if not path.exists():
            raise FileNotFoundError(f"no direction file at {path}")
        return path
    shipped = directions_dir() / f"{name}.json"
    if not shipped.exists():
        known = sorted(p.stem for p in directions_dir().glob("*.json"))
        raise FileNotFoundError(f"no shipped direction file {name!r} (shipped: {', '.join(known) or 'none'})")
    return shipped


def load_direction_records(path_or_name: str | Path, houses: Mapping[str, House] | None = None
                           ) -> list[tuple[Direction, dict[str, Any]]]:
    """``(Direction, metadata)`` pairs of a direction file (see :func:`parse_direction_records`)."""
    path = direction_file_path(path_or_name)
    source = path.name if path.parent == directions_dir() else str(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as error:
        raise DirectionFormatError(f"{source}: not UTF-8 text (byte {error.start}: {error.reason})") from None
    except json.JSONDecodeError as error:
        raise DirectionFormatError(f"{source}: not valid JSON: {error}") from None
    except RecursionError:
        raise DirectionFormatError(f"{source}: nested too deeply to be a direction file") from None
    return parse_direction_records(data, houses, source=source)


def load_directions(path_or_name: str | Path, houses: Mapping[str, House] | None = None) -> list[Direction]:
    """The directions of a direction file (a shipped name like ``"paper"`` or a path), validated.

    ``houses`` maps house names to houses; by default houses are loaded by name with
    :func:`envs.load_house`. Raises :class:`DirectionFormatError` naming the entry and the problem.
    """
    return [direction for direction, _ in load_direction_records(path_or_name, houses)]


@lru_cache(maxsize=1)
def _paper_records() -> tuple[tuple[Direction, tuple[tuple[str, Any], ...]], ...]:
    return tuple((d, tuple(meta.items())) for d, meta in load_direction_records("paper"))


def paper_directions_with_metadata() -> list[tuple[Direction, dict[str, Any]]]:
    """Every hand-written direction of the paper houses (``paper.json``) with its metadata, in file order.

    Metadata keys: ``id, house, task, writer, split_role`` (``train`` / ``novel`` / ``discarded``),
    ``table1`` (printed in the paper's Table I), ``why``, ``steps``.
    """
    return [(d, dict(meta)) for d, meta in _paper_records()]


def paper_directions(split_role: str | None = None) -> list[Direction]:
    """The paper directions, optionally only those of one split role (``"train"``, ``"novel"``, ``"discarded"``)."""
    return [d for d, meta in paper_directions_with_metadata() if split_role is None or meta["split_role"] == split_role]


# ------------------------------------------------------------------------------------ writing
def dump_directions(data: Mapping[str, Any]) -> str:
    """A direction-file object as JSON laid out for people: one line per step, one block per direction."""
    lines = ["{", f' "schema_version": {json.dumps(data.get("schema_version", SCHEMA_VERSION))},']
    for key, value in data.items():
        if key not in ("schema_version", "directions"):
            lines.append(f" {json.dumps(key)}: {json.dumps(value)},")
    lines.append(' "directions": [')
    entries = list(data.get("directions", []))
    for i, entry in enumerate(entries):
        head = {k: v for k, v in entry.items() if k not in ("start", "steps")}
        block = ["  {" + json.dumps(head)[1:-1] + ","]
        if "start" in entry:
            block.append(f'   "start": {json.dumps(entry["start"])},')
        block.append('   "steps": [')
        steps = entry.get("steps", [])
        for j, step in enumerate(steps):
            block.append(f"    {json.dumps(step)}{',' if j < len(steps) - 1 else ''}")
        block.append("   ]")
        block.append("  }" + ("," if i < len(entries) - 1 else ""))
        lines.extend(block)
    lines.append(" ]")
    lines.append("}")
    return "\n".join(lines) + "\n"
