"""Authoring tool for the two paper houses (FollowNet, Table I) and their hand-written directions.

The shipped JSON files (``envs/data/houses/paper-house{1,2}.json``) are the source of truth; this
module wrote them once from the specs below and keeps the tools used while designing them: an ASCII
map (:func:`ascii_map`), shortest routes in pose space (:func:`route`, :func:`all_leg_turns`), a
visibility check (:func:`sees`) and :func:`check_direction`, which checks a direction's ``turns`` and
``sees`` claims from every start pose (used by ``tests/test_direction_files.py``).
``python -m tools.paper_build map paper-house1`` prints a map; ``python -m tools.paper_build houses
--force`` rewrites the house files from the specs below, discarding any hand edits of the JSON (only
while designing; edit the JSON files directly otherwise).

Map legend (:func:`ascii_map`): a cell is drawn as its room key (upper case) or, when furniture covers
its centre, the furniture's first letter in lower case; ``|``/``-`` are walls, a blank in a wall is an
opening, ``D`` a door, ``o`` an open-plan passage, ``#`` an extra wall inside a room.
"""

from __future__ import annotations

import argparse
import json
from collections import deque
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from envs.world.house import DELTAS, OUTSIDE, House, edge_key, house_path, load_house

Node = tuple[int, int]
Pose = tuple[int, int, int]

# --------------------------------------------------------------------------------------- house 1
# 23 x 18 nodes. A long hallway (cols 7-9, rows 5-16) with the bedroom at its north end, the kitchen
# off its north-east corner, the kids bedroom, study and storage on its west side, the bathroom on its
# east side near the south end, and the living room beyond the door in its south wall (a small gym off it).
HOUSE1_MAP = [
    "BBBBBBBBBBBUUUUUUU",  # 0
    "BBBBBBBBBBBUUUUUUU",  # 1
    "BBBBBBBBBBBUUUUUUU",  # 2
    "BBBBBBBBBBBUUUUUUU",  # 3
    "BBBBBBBBBBBKKKKKKK",  # 4
    "TTTTTTTHHHKKKKKKKK",  # 5
    "TTTTTTTHHHKKKKKKKK",  # 6
    "TTTTTTTHHHKKKKKKKK",  # 7
    "TTTTTTTHHHDDDDDDDD",  # 8
    "CCCCCCCHHHDDDDDDDD",  # 9
    "CCCCCCCHHHDDDDDDDD",  # 10
    "CCCCCCCHHHDDDDDDDD",  # 11
    "CCCCCCCHHHAAAAPPPP",  # 12
    "CCCCCCCHHHAAAAPPPP",  # 13
    "OOOOOOOHHHAAAAPPPP",  # 14
    "OOOOOOOHHHAAAAPPPP",  # 15
    "OOOOOOOHHHAAAAPPPP",  # 16
    ".......LLLLLLLGGGG",  # 17
    ".......LLLLLLLGGGG",  # 18
    ".......LLLLLLLGGGG",  # 19
    ".......LLLLLLLGGGG",  # 20
    ".......LLLLLLLGGGG",  # 21
    ".......LLLLLLLGGGG",  # 22
]
HOUSE1_ROOMS = [
    ("B", "bedroom", "bedroom"),
    ("U", "laundry", "laundry"),
    ("K", "kitchen", "kitchen"),
    ("T", "study", "study"),
    ("H", "hallway", "hallway"),
    ("D", "dining room", "dining_room"),
    ("C", "kids bedroom", "kids_bedroom"),
    ("A", "bathroom", "bathroom"),
    ("P", "pantry", "storage"),
    ("O", "storage", "storage"),
    ("L", "living room", "living_room"),
    ("G", "gym", "gym"),
]
HOUSE1_DOORS = [
    ((4, 7), (5, 7), "door"),  # bedroom - hallway (north end of the hallway, col 7)
    ((5, 9), (5, 10), "door"),  # hallway - kitchen (north-east corner of the hallway)
    ((7, 6), (7, 7), "door"),  # study - hallway
    ((11, 6), (11, 7), "door"),  # kids bedroom - hallway
    ((14, 6), (14, 7), "door"),  # storage - hallway
    ((11, 9), (11, 10), "door"),  # hallway - dining room (straight across from the kids bedroom door)
    ((15, 9), (15, 10), "door"),  # hallway - bathroom
    ((16, 7), (17, 7), "door"),  # hallway - living room (south wall, at the hallway's south-west corner)
    ((3, 15), (4, 15), "door"),  # laundry - kitchen
    ((7, 12), (8, 12), "open"),  # kitchen - dining room, open plan
    ((7, 13), (8, 13), "open"),
    ((11, 15), (12, 15), "door"),  # dining room - pantry
    ((17, 13), (17, 14), "door"),  # living room - gym
]
HOUSE1_WALLS: list[tuple[Node, Node]] = []
# (kind, footprint [x0, y0, x1, y1] in metres, explicit "at" nodes or None)
HOUSE1_FURNITURE: list[tuple[str, list[float], list[Node] | None]] = [
    # bedroom
    ("bed", [4.2, 0.0, 5.8, 2.0], None),
    ("nightstand", [3.6, 0.05, 4.1, 0.45], None),
    ("nightstand", [5.9, 0.05, 6.4, 0.45], None),
    ("wardrobe", [0.0, 1.4, 0.6, 2.6], None),
    ("lamp", [10.5, 0.1, 10.9, 0.5], None),
    # laundry
    ("washing_machine", [16.3, 0.1, 16.9, 0.7], None),
    ("sink", [17.3, 0.1, 17.9, 0.6], None),
    ("cabinet", [11.0, 0.0, 12.0, 0.55], None),
    # kitchen
    ("kitchen_counter", [11.2, 4.0, 13.0, 4.6], None),
    ("stove", [16.2, 4.0, 16.9, 4.7], None),
    ("fridge", [17.2, 4.0, 18.0, 4.7], None),
    # dining room
    ("dining_table", [12.1, 9.1, 13.9, 10.0], [(8, 12), (8, 13), (9, 11), (9, 14)]),
    ("chair", [12.25, 10.2, 12.75, 10.7], None),
    ("chair", [13.25, 10.2, 13.75, 10.7], None),
    ("cabinet", [17.4, 8.2, 17.95, 9.2], None),
    ("plant", [17.3, 11.3, 17.8, 11.8], None),
    # study
    ("desk", [0.0, 5.3, 0.7, 6.7], None),
    ("bookshelf", [2.0, 5.0, 3.0, 5.4], None),
    ("armchair", [5.0, 8.0, 5.9, 8.9], None),
    ("lamp", [0.1, 8.4, 0.5, 8.9], None),
    # kids bedroom
    ("bed", [0.0, 9.2, 2.0, 10.8], None),
    ("desk", [4.5, 9.0, 5.9, 9.7], None),
    ("toy_box", [0.1, 12.4, 0.9, 12.9], None),
    ("wardrobe", [2.5, 13.4, 3.7, 14.0], None),
    # storage and pantry
    ("cabinet", [0.0, 14.0, 1.0, 14.55], None),
    ("cabinet", [5.0, 16.4, 6.0, 17.0], None),
    ("cabinet", [17.4, 13.0, 17.95, 14.0], None),
    ("cabinet", [14.0, 16.4, 15.0, 17.0], None),
    # bathroom
    ("toilet", [13.3, 12.1, 13.8, 12.8], None),
    ("sink", [10.1, 12.05, 10.7, 12.6], None),
    ("bathtub", [11.1, 16.2, 12.8, 17.0], None),
    # hallway: a small plant against the west wall, straight ahead of the bathroom door (its node
    # [15,7] stays walkable: the pot stands between the node's centre and the wall)
    ("plant", [7.05, 15.25, 7.45, 15.75], [(14, 7), (15, 7), (15, 8), (16, 7)]),
    # living room: couch in the south-east corner, tv on the east wall
    ("couch", [11.2, 22.1, 13.2, 23.0], [(21, 11), (21, 12), (21, 13), (22, 13)]),
    ("tv", [13.6, 19.0, 14.0, 20.2], [(19, 13), (20, 13)]),
    ("coffee_table", [11.0, 20.2, 12.0, 20.8], None),
    ("armchair", [8.1, 21.1, 9.0, 22.0], None),
    ("bookshelf", [7.0, 19.0, 7.4, 20.0], None),
    ("plant", [7.1, 22.2, 7.6, 22.7], None),
    ("lamp", [13.55, 21.4, 13.95, 21.8], None),
    # gym (off the living room)
    ("treadmill", [17.1, 19.0, 17.9, 20.8], None),
    ("exercise_bike", [14.2, 22.3, 15.4, 22.9], None),
]

# --------------------------------------------------------------------------------------- house 2
# 14 x 20 nodes. Gym (west) -> bedroom -> bedroom door (east wall, row 4) -> a short hall that ends
# at the bathroom wall; the hall runs south along col 10 to a corridor (row 10) that ends at the
# kitchen door. The living room is an L: a band north of the hall (door at (3,10)-(4,10)) and an arm
# east of the bathroom with a second door onto the corridor.
HOUSE2_MAP = [
    "GGGGBBBBBLLLLLLLLLLL",  # 0
    "GGGGBBBBBLLLLLLLLLLL",  # 1
    "GGGGBBBBBLLLLLLLLLLL",  # 2
    "GGGGBBBBBLLLLLLLLLLL",  # 3
    "GGGGBBBBBHHAAALLLLLL",  # 4
    "GGGGBBBBBHHAAALLLLLL",  # 5
    "GGGGBBBBBHHAAALLLLLL",  # 6
    "..DDDDDDDDHAAALLLLLL",  # 7
    "..DDDDDDDDHUUULLLLLL",  # 8
    "..DDDDDDDDHUUULLLLLL",  # 9
    "..TTTTTTTTHHHHHKKKKK",  # 10
    "..TTTTTTTTSSSSSKKKKK",  # 11
    "..TTTTTTTTSSSSSKKKKK",  # 12
    "..TTTTTTTTSSSSSKKKKK",  # 13
]
HOUSE2_ROOMS = [
    ("G", "gym", "gym"),
    ("B", "bedroom", "bedroom"),
    ("L", "living room", "living_room"),
    ("H", "hallway", "hallway"),
    ("A", "bathroom", "bathroom"),
    ("D", "dining room", "dining_room"),
    ("U", "laundry", "laundry"),
    ("T", "study", "study"),
    ("S", "storage", "storage"),
    ("K", "kitchen", "kitchen"),
]
HOUSE2_DOORS = [
    ((4, 3), (4, 4), "door"),  # gym - bedroom (bedroom's west wall)
    ((4, 8), (4, 9), "door"),  # bedroom - hallway (bedroom's east wall, straight across from the gym door)
    ((3, 10), (4, 10), "door"),  # living room (band) - hallway, north of the hall's corner
    ((5, 10), (5, 11), "door"),  # hallway - bathroom (bathroom's west wall)
    ((6, 9), (7, 9), "door"),  # hallway nook - dining room (dining room's north wall)
    ((10, 9), (10, 10), "door"),  # study - hallway (west end of the corridor)
    ((9, 12), (10, 12), "door"),  # laundry - corridor
    ((9, 14), (10, 14), "door"),  # living room (arm) - corridor
    ((10, 14), (10, 15), "door"),  # corridor - kitchen (east end of the corridor)
    ((10, 11), (11, 11), "door"),  # corridor - storage
]
# The wall between the nook (6,9) and the hall (6,10): going north out of the dining room you have
# it on your right; its end at (x=10, y=6) is "the corner of the wall" of Table I's dining-table
# direction.
HOUSE2_WALLS: list[tuple[Node, Node]] = [((6, 9), (6, 10))]
HOUSE2_FURNITURE: list[tuple[str, list[float], list[Node] | None]] = [
    # gym
    ("treadmill", [0.1, 0.1, 0.9, 1.9], None),
    ("exercise_bike", [2.2, 0.1, 2.8, 1.3], None),
    ("treadmill", [0.1, 5.1, 1.9, 5.9], None),
    # bedroom
    ("bed", [5.2, 0.0, 6.8, 2.0], None),
    ("nightstand", [4.6, 0.05, 5.1, 0.45], None),
    ("nightstand", [6.9, 0.05, 7.4, 0.45], None),
    ("wardrobe", [5.4, 6.4, 6.6, 7.0], None),
    ("lamp", [8.5, 0.1, 8.9, 0.5], None),
    # living room, band: tv on the west wall, armchair, bookshelf, plant; arm: couch near its door
    ("tv", [9.0, 0.9, 9.4, 2.1], [(1, 9), (2, 9)]),
    ("armchair", [11.0, 0.1, 11.9, 1.0], None),
    ("bookshelf", [13.0, 0.0, 14.0, 0.4], None),
    ("plant", [19.2, 0.1, 19.7, 0.6], None),
    ("couch", [14.9, 9.1, 16.9, 10.0], [(8, 15), (8, 16), (9, 14), (9, 17)]),
    ("coffee_table", [16.0, 7.2, 17.0, 7.8], None),
    ("armchair", [18.1, 6.0, 19.0, 6.9], None),
    ("lamp", [19.5, 9.5, 19.9, 9.9], None),
    # bathroom
    ("toilet", [13.3, 4.1, 13.8, 4.8], None),
    ("sink", [12.2, 4.0, 12.8, 4.55], None),
    ("bathtub", [11.2, 7.2, 12.9, 8.0], None),
    # laundry
    ("washing_machine", [11.1, 8.1, 11.7, 8.7], None),
    ("sink", [13.2, 8.1, 13.8, 8.6], None),
    # dining room
    ("dining_table", [4.1, 8.05, 5.9, 8.95], [(7, 4), (7, 5), (9, 4), (9, 5)]),
    ("chair", [3.3, 8.25, 3.8, 8.75], None),
    ("chair", [6.2, 8.25, 6.7, 8.75], None),
    ("cabinet", [2.0, 7.0, 2.6, 8.0], None),
    ("plant", [9.3, 9.3, 9.8, 9.8], None),
    # study
    ("desk", [2.1, 12.2, 3.5, 12.9], None),
    ("bookshelf", [6.0, 13.6, 7.0, 14.0], None),
    ("armchair", [8.0, 12.0, 8.9, 12.9], None),
    ("lamp", [2.1, 10.1, 2.6, 10.6], None),
    # kitchen
    ("fridge", [19.2, 10.0, 20.0, 10.7], None),
    ("stove", [19.3, 11.2, 20.0, 11.9], None),
    ("kitchen_counter", [16.0, 13.4, 17.8, 14.0], None),
    # storage
    ("cabinet", [10.0, 13.4, 11.0, 13.9], None),
    ("cabinet", [13.4, 11.0, 14.0, 12.0], None),
]


def house_dict(name: str, room_map: list[str], rooms, doors, walls, furniture, annotations: dict) -> dict[str, Any]:
    """The JSON object of a house built from a spec (validated when loaded)."""
    return {
        "schema_version": 1,
        "name": name,
        "grid_shape": [len(room_map), len(room_map[0])],
        "rooms": [{"key": k, "name": n, "type": t} for k, n, t in rooms],
        "room_map": list(room_map),
        "doors": [{"cells": [list(a), list(b)], "kind": kind} for a, b, kind in doors],
        "walls": [[list(a), list(b)] for a, b in walls],
        "furniture": [
            {"kind": kind, "footprint": fp, **({"at": [list(n) for n in at]} if at else {})}
            for kind, fp, at in furniture
        ],
        "annotations": annotations,
    }


# ------------------------------------------------------------------------------------ formatting
def dump_house_json(data: dict[str, Any]) -> str:
    """House JSON with one line per room, map row, door, wall and piece of furniture (easy to edit)."""
    lines = ["{"]
    simple = ["schema_version", "name", "grid_shape"]
    for key in simple:
        lines.append(f' "{key}": {json.dumps(data[key])},')
    for key in ("rooms", "room_map", "doors", "walls", "furniture"):
        items = data.get(key, [])
        if not items:
            lines.append(f' "{key}": [],')
            continue
        lines.append(f' "{key}": [')
        lines.extend(f"  {json.dumps(item)}{',' if i < len(items) - 1 else ''}" for i, item in enumerate(items))
        lines.append(" ],")
    ann = json.dumps(data.get("annotations", {}), indent=1)
    lines.append(' "annotations": ' + ann.replace("\n", "\n "))
    lines.append("}")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------------- ASCII map
def ascii_map(house: House, marks: dict[Node, str] | None = None) -> str:
    """The floor plan as text (see the module docstring for the legend); ``marks`` overwrite cells."""
    rows, cols = house.grid_shape
    grid = [[" "] * (2 * cols + 1) for _ in range(2 * rows + 1)]
    covered: dict[Node, str] = {}
    for item in house.furniture:
        x0, y0, x1, y1 = item.footprint
        for r in range(rows):
            for c in range(cols):
                if x0 < c + 0.5 < x1 and y0 < r + 0.5 < y1:
                    covered[(r, c)] = item.kind[0]
    doors = house.door_edges
    extra = set(house.extra_walls)
    for r in range(rows):
        for c in range(cols):
            room = house.room_of((r, c))
            ch = "." if room == OUTSIDE else house.rooms[room].key
            if (r, c) in covered:
                ch = covered[(r, c)]
            if marks and (r, c) in marks:
                ch = marks[(r, c)]
            grid[2 * r + 1][2 * c + 1] = ch
    for r in range(rows):
        for c in range(cols + 1):
            a, b = (r, c - 1), (r, c)
            if house.wall_between(a, b) if (c > 0 and c < cols) else house.room_of(a if c > 0 else b) != OUTSIDE:
                grid[2 * r + 1][2 * c] = "#" if edge_key(a, b) in extra else "|"
            elif 0 < c < cols and edge_key(a, b) in doors:
                grid[2 * r + 1][2 * c] = "D" if doors[edge_key(a, b)].kind == "door" else "o"
    for r in range(rows + 1):
        for c in range(cols):
            a, b = (r - 1, c), (r, c)
            if house.wall_between(a, b) if (r > 0 and r < rows) else house.room_of(a if r > 0 else b) != OUTSIDE:
                grid[2 * r][2 * c + 1] = "#" if edge_key(a, b) in extra else "-"
            elif 0 < r < rows and edge_key(a, b) in doors:
                grid[2 * r][2 * c + 1] = "D" if doors[edge_key(a, b)].kind == "door" else "o"
    for r in range(0, 2 * rows + 1, 2):
        for c in range(0, 2 * cols + 1, 2):
            around = [grid[r][c + d] if 0 <= c + d < 2 * cols + 1 else " " for d in (-1, 1)]
            around += [grid[r + d][c] if 0 <= r + d < 2 * rows + 1 else " " for d in (-1, 1)]
            if any(ch in "-|#" for ch in around):
                grid[r][c] = "+"
    header = "    " + "".join(f"{c % 10} " for c in range(cols))
    out = [header]
    for i, line in enumerate(grid):
        label = f"{(i - 1) // 2:>3} " if i % 2 else "    "
        out.append(label + "".join(line))
    return "\n".join(out)


# ---------------------------------------------------------------------------------- pose routes
ACTIONS = ("L", "F", "R")


def _pose_successors(house: House, pose: Pose) -> list[tuple[str, Pose]]:
    r, c, h = pose
    out = [("L", (r, c, (h - 1) % 4)), ("R", (r, c, (h + 1) % 4))]
    if not house.blocked[r, c, h]:
        dr, dc = DELTAS[h]
        out.insert(1, ("F", (r + dr, c + dc, h)))
    return out


def pose_distances_to(house: House, goal: Iterable[Node]) -> dict[Pose, int]:
    """Fewest actions from every pose to any pose on a goal node (backward BFS in pose space)."""
    goal = set(goal)
    dist: dict[Pose, int] = {}
    queue: deque[Pose] = deque()
    for (r, c) in goal:
        for h in range(4):
            dist[(r, c, h)] = 0
            queue.append((r, c, h))
    while queue:
        r, c, h = queue.popleft()
        d = dist[(r, c, h)]
        preds = [(r, c, (h + 1) % 4), (r, c, (h - 1) % 4)]  # a left / right turn led here
        dr, dc = DELTAS[h]
        pr, pc = r - dr, c - dc
        if house.in_bounds((pr, pc)) and house.walkable[pr, pc] and not house.blocked[pr, pc, h]:
            preds.append((pr, pc, h))
        for p in preds:
            if p not in dist and house.walkable[p[0], p[1]]:
                dist[p] = d + 1
                queue.append(p)
    return dist


def _distances(house: House, region: Iterable[Node], cache: dict | None) -> dict[Pose, int]:
    key = frozenset(region)
    if cache is None:
        return pose_distances_to(house, key)
    if key not in cache:
        cache[key] = pose_distances_to(house, key)
    return cache[key]


def route(house: House, start: Pose, waypoints: Sequence[Iterable[Node]], cache: dict | None = None) -> list[list[str]]:
    """Actions of a shortest route from ``start`` through the waypoints in order, one list per leg.

    Each leg is a shortest path from where the previous leg ended to its region (legs are planned
    one after the other, as the oracle does). Among equally short paths the one that moves forward
    as early as possible is taken (people walk before they turn), then left before right. Raises
    ``ValueError`` when a region cannot be reached. ``cache`` (a dict) keeps distance tables between calls.
    """
    legs: list[list[str]] = []
    pose = start
    for i, region in enumerate(waypoints):
        region = set(region)
        dist = _distances(house, region, cache)
        if pose not in dist:
            raise ValueError(f"waypoint {i} unreachable from {pose}")
        leg: list[str] = []
        while (pose[0], pose[1]) not in region:
            options = [(a, p) for a, p in _pose_successors(house, pose) if dist.get(p, 1 << 30) == dist[pose] - 1]
            options.sort(key=lambda ap: "FLR".index(ap[0]))
            action, pose = options[0]
            leg.append(action)
        legs.append(leg)
    return legs


def all_leg_turns(house: House, start: Pose, region: Iterable[Node], cap: int = 64, cache: dict | None = None) -> set[str]:
    """Every turn string (the leg's L/R actions in order) over all shortest paths to ``region``."""
    region = set(region)
    dist = _distances(house, region, cache)
    if start not in dist:
        return set()
    memo: dict[Pose, set[str]] = {}

    def turns_from(pose: Pose) -> set[str]:
        if (pose[0], pose[1]) in region:
            return {""}
        if pose in memo:
            return memo[pose]
        out: set[str] = set()
        for a, p in _pose_successors(house, pose):
            if dist.get(p, 1 << 30) == dist[pose] - 1:
                for rest in turns_from(p):
                    out.add((a if a != "F" else "") + rest)
                    if len(out) > cap:
                        break
        memo[pose] = out
        return out

    return turns_from(start)


def end_pose(start: Pose, actions: Sequence[str]) -> Pose:
    """The pose after ``actions`` (assumed legal)."""
    r, c, h = start
    for a in actions:
        if a == "L":
            h = (h - 1) % 4
        elif a == "R":
            h = (h + 1) % 4
        else:
            dr, dc = DELTAS[h]
            r, c = r + dr, c + dc
    return (r, c, h)


# ----------------------------------------------------------------------------------------- views
def sees(house: House, pose: Pose, kind: str, min_pixels: int = 1) -> bool:
    """Whether furniture of ``kind`` is in view from ``pose`` (default camera, the project's renderer)."""
    from envs.world.views import visible_furniture

    seen = visible_furniture(house, [pose], min_pixels=min_pixels)[0]
    return any(house.furniture[i].kind == kind for i in seen)



# ------------------------------------------------------------------------ checking directions
def _turn_letters(text: str) -> set[str]:
    from envs.language import tokenize

    tokens = tokenize(text)
    return {"L" for t in tokens if t == "left"} | {"R" for t in tokens if t == "right"}


def check_direction(house: House, raw: dict[str, Any], direction) -> list[str]:
    """Problems with a direction's claims (its steps' ``turns`` and ``sees``), from every start pose.

    ``raw`` is the direction's entry in the file, ``direction`` the loaded :class:`Direction`. Legs
    are followed as :func:`route` plans them (the oracle's shortest paths). A step's ``turns`` must
    equal the L/R sequence of *every* shortest path of its leg; on the first leg of a direction whose
    start headings are unrestricted, turns are counted from where the route first leaves the start
    room (the heading is then fixed by the door). ``turns`` letters must be exactly the left/right
    words of the step's text, and a step whose text says left or right must carry ``turns``.
    ``sees`` must hold at the leg's start, end, or the pose just after its first turn.
    """
    problems: list[str] = []
    steps = raw["steps"]
    any_heading = raw["start"].get("headings", "any") == "any"
    start_rooms = {house.room_of(p[:2]) for p in direction.start_region}
    memo: dict[tuple[Pose, int], set[str]] = {}
    cache: dict = {}
    looks: list[tuple[Pose, str, str]] = []
    for j, step in enumerate(steps):
        letters = _turn_letters(step["text"])
        if "turns" in step and set(step["turns"]) != letters:
            problems.append(f"steps[{j}] turns {step['turns']!r} but its text has {sorted(letters)}: {step['text']!r}")
        if letters and "turns" not in step:
            problems.append(f"steps[{j}] says left/right but has no turns: {step['text']!r}")
    for start in direction.start_region:
        pose = start
        for j, (step, region) in enumerate(zip(steps, direction.waypoints)):
            if (pose[0], pose[1]) in region and j == 0:
                break  # starts inside the first waypoint are never used
            leg = route(house, pose, [region], cache)[0]
            check_from = pose
            prefix: list[str] = []
            if j == 0 and any_heading:
                # count from the first pose outside the start room(s)
                probe = pose
                for k, a in enumerate(leg):
                    if house.room_of(probe[:2]) not in start_rooms:
                        break
                    probe = end_pose(probe, [a])
                    prefix = leg[: k + 1]
                check_from = probe
            if "turns" in step:
                key = (check_from, j)
                if key not in memo:
                    memo[key] = all_leg_turns(house, check_from, region, cache=cache) if (check_from[0], check_from[1]) not in region else {""}
                if memo[key] != {step["turns"]}:
                    problems.append(f"steps[{j}] from start {start}: leg from {check_from} turns {sorted(memo[key])}, annotated {step['turns']!r}")
            if "sees" in step:
                kind, when = step["sees"]["kind"], step["sees"].get("when", "end")
                rest = leg[len(prefix):]
                if when == "start":
                    at_pose = check_from
                elif when == "end":
                    at_pose = end_pose(pose, leg)
                else:
                    first = next((k for k, a in enumerate(rest) if a != "F"), None)
                    at_pose = end_pose(check_from, rest[: first + 1]) if first is not None else end_pose(pose, leg)
                looks.append((at_pose, kind, f"steps[{j}] from start {start}: no {kind} in view at {at_pose} ({when})"))
            pose = end_pose(pose, leg)
    if looks:
        from envs.world.views import visible_furniture

        unique = sorted({p for p, _, _ in looks})
        seen = dict(zip(unique, visible_furniture(house, unique)))
        for at_pose, kind, problem in looks:
            if not any(house.furniture[i].kind == kind for i in seen[at_pose]):
                problems.append(problem)
    return sorted(set(problems))


# ---------------------------------------------------------------------------------- annotations
# Per printed Table I direction: the route (nodes as (row, col); headings N/E/S/W, north = row - 1),
# the doors and wall corners that make each phrase true. Corners are points [x, y] in metres
# (x = col, y = row on the grid lines).
LEGEND = ("Nodes are [row, col]; headings N = row - 1, E = col + 1, S = row + 1, W = col - 1; left of N is W. "
          "Doors are pairs of nodes; corners are wall-corner points [x, y] in metres (x = column line, y = row line).")
HOUSE_NOTES: dict[int, dict[str, Any]] = {
    1: {
        "source": "FollowNet (Shah et al.), Table I, house 1; 23 x 18 nodes as in the paper's Setup section.",
        "legend": LEGEND,
        "table1": [
            {"text": "Exit the room, turn left and walk through the hall and enter the doorway in front of you",
             "route": "kids bedroom -> door [11,6]-[11,7] (exit heading E) -> turn left (N) -> [10,7] ... [5,7] along the hallway's west column (past the study door) -> bedroom door [5,7]-[4,7] straight ahead",
             "doors": [[[11, 6], [11, 7]], [[4, 7], [5, 7]]], "corners": [],
             "why": "The kids bedroom's only door is in the hallway's west wall, so leaving it you face E and left is N; the bedroom door is in the hallway's north wall in the same column (7), so after the 6 m walk north it is in front of you."},
            {"text": "Go out the door, to the opposite corner of the hallway, and go through the door. Then go to the opposite corner of the room.",
             "route": "kitchen -> door [5,10]-[5,9] into the hallway's north-east corner -> across to the south-west corner [16,7] -> living-room door [16,7]-[17,7] there -> across the living room to its south-east corner (couch)",
             "doors": [[[5, 9], [5, 10]], [[16, 7], [17, 7]]], "corners": [[10, 5], [7, 17], [14, 23]],
             "why": "The kitchen door opens at the hallway's north-east corner (x=10, y=5); the diagonally opposite corner is the south-west one (x=7, y=17), and the living-room door is in the south wall right at it. That door enters the living room at its north-west corner (x=7, y=17); the opposite corner is the south-east one (x=14, y=23), where the couch stands."},
            {"text": "Go out the door and forward until you see the plant. Then turn left and go through the door in front of you. Turn left and you should see the tv.",
             "route": "bathroom -> door [15,10]-[15,9] (exit heading W) -> forward [15,8], [15,7]: the plant against the west wall straight ahead -> turn left (S) -> [16,7] -> living-room door [16,7]-[17,7] in front -> [17,7] -> turn left (E): tv on the east wall",
             "doors": [[[15, 9], [15, 10]], [[16, 7], [17, 7]]], "corners": [],
             "why": "The bathroom door is in the hallway's east wall; leaving it you face W and the plant stands against the west wall of that row, straight ahead (from inside the bathroom it shows only through the doorway, and not at all from the bathroom's north half). At the plant ([15,7]) left of W is S, and the living-room door is 1 m in front ([16,7]-[17,7]). Entering heading S, left is E, and the tv hangs on the east wall (x=13.6-14, rows 19-20), in view from the door facing E."},
        ],
    },
    2: {
        "source": "FollowNet (Shah et al.), Table I, house 2; 14 x 20 nodes as in the paper's Setup section.",
        "legend": LEGEND,
        "table1": [
            {"text": "Go out the door and turn left. Go forward until you reach a doorway, then turn left. Go forward and through the door in front of you. Go straight through the bedroom and through the door on the far side.",
             "route": "study -> door [10,9]-[10,10] (exit heading E) -> turn left (N) -> [9,10] ... [4,10] -> living-room doorway [4,10]-[3,10] ahead -> turn left (W) -> [4,9] -> bedroom door [4,9]-[4,8] in front -> W along row 4 -> gym door [4,4]-[4,3]",
             "doors": [[[10, 9], [10, 10]], [[3, 10], [4, 10]], [[4, 8], [4, 9]], [[4, 3], [4, 4]]], "corners": [],
             "why": "The study door is in the west wall of the hall's south end, so leaving it you face E and left is N. Walking N up the hall (col 10) you reach the living-room doorway in front of you at [4,10] (the bathroom door at [5,10] is beside you, on the right); left there is W and the bedroom door is 2 m in front. The gym door is in the bedroom's west wall on the same row, the far side."},
            {"text": "Go out the door, straight through the bedroom and out the door on the far side. Continue straight until you hit the wall, then turn right. After the corner of the wall, turn left and go through the door ahead.",
             "route": "gym -> door [4,3]-[4,4] (heading E) -> row 4 through the bedroom -> door [4,8]-[4,9] -> [4,10], wall ahead (bathroom's west wall) -> turn right (S) -> [5,10] ... [10,10] -> the wall on the left ends at the corner (x=11, y=10) -> turn left (E) -> corridor row 10 -> kitchen door [10,14]-[10,15] ahead",
             "doors": [[[4, 3], [4, 4]], [[4, 8], [4, 9]], [[10, 14], [10, 15]]], "corners": [[11, 10]],
             "why": "Gym and bedroom doors face each other across the bedroom on row 4. Out of the bedroom door, 2 m on, the bathroom's west wall (x=11) stops you: right of E is S. Going S along col 10 the wall on your left (bathroom, then laundry) ends at its corner (x=11, y=10), where the corridor opens to the E (left of S); the kitchen door closes the corridor's east end, straight ahead."},
            {"text": "Go out through the bedroom, straight across and through the far door.",
             "route": "hallway by the bedroom door ([4,9], [4,10], [5,9], [5,10]) -> bedroom door [4,9]-[4,8] -> W across the bedroom along row 4 -> gym door [4,4]-[4,3]",
             "doors": [[[4, 8], [4, 9]], [[4, 3], [4, 4]]], "corners": [],
             "why": "The bedroom's two doors are on the same row (4) in opposite walls, so entering from the hallway the gym door is straight across, on the far side."},
            {"text": "Go out the door and turn right, then right again, then left at the bathroom. Go straight ahead and through the doorway in front of you.",
             "route": "couch (south end of the living room's east arm) -> door [9,14]-[10,14] (exit heading S) -> turn right (W) -> corridor row 10 -> [10,10] turn right (N) -> col 10 past the bathroom door [5,10]-[5,11] -> [4,10] turn left (W) -> [4,9] -> bedroom door [4,9]-[4,8] in front",
             "doors": [[[9, 14], [10, 14]], [[5, 10], [5, 11]], [[4, 8], [4, 9]]], "corners": [],
             "why": "The couch is next to the arm's door in the corridor's north wall; leaving it you face S, right is W. The corridor ends at the study door, where right again is N. The bathroom door is on your right at [5,10], one node before the hall turns W at [4,10] (left of N); the bedroom door is then 2 m in front."},
            {"text": "Go out the door and turn right after the corner of the wall. Go straight ahead and through the door.",
             "route": "dining table -> dining-room door [7,9]-[6,9] (exit heading N) into the nook [6,9] -> [5,9]: the wall on your right (x=10, from y=6 down) ends -> turn right (E) -> [5,10] -> bathroom door [5,10]-[5,11] straight ahead",
             "doors": [[[6, 9], [7, 9]], [[5, 10], [5, 11]]], "corners": [[10, 6]],
             "why": "Leaving the dining room you face N in a 1 m nook with a wall on your right (the extra wall [6,9]|[6,10], continuing as the dining room's east wall); its end at (x=10, y=6) is the corner. Right after it, right of N is E, and the bathroom door is 2 m straight ahead in the bathroom's west wall."},
            {"text": "Go out the door and turn right, then forward and through the door ahead of you. Go forward and turn left to reach the tv.",
             "route": "bathroom -> door [5,11]-[5,10] (exit heading W) -> turn right (N) -> [4,10] -> living-room door [4,10]-[3,10] ahead -> [2,10] -> turn left (W) -> tv on the west wall at [1..2, 9]",
             "doors": [[[5, 10], [5, 11]], [[3, 10], [4, 10]]], "corners": [],
             "why": "The bathroom door is in the hall's east wall; leaving it you face W and right is N, where the living-room door is 1 m ahead. Entering heading N, left is W, and the tv hangs on the living room's west wall (x=9-9.4, y=0.9-2.1), 1 m to the left of [2,10]."},
            {"text": "Go out the door and straight across the hallway until you reach a doorway, then turn right. Go straight until you reach another doorway, then turn left. Go straight forward until you reach another doorway and go through that one. Go straight across the bedroom and through the door on the far side.",
             "route": "kitchen -> door [10,15]-[10,14] (exit heading W) -> along the corridor (row 10) to [10,10], the study doorway [10,10]-[10,9] in front -> turn right (N) -> col 10 to [4,10], the living-room doorway [4,10]-[3,10] in front -> turn left (W) -> [4,9] -> bedroom doorway [4,9]-[4,8] -> W across the bedroom -> gym door [4,4]-[4,3]",
             "doors": [[[10, 14], [10, 15]], [[10, 9], [10, 10]], [[3, 10], [4, 10]], [[4, 8], [4, 9]], [[4, 3], [4, 4]]], "corners": [],
             "why": "Leaving the kitchen you face W along the corridor; it ends at the study doorway in front, where right is N. Going N you reach the living-room doorway in front at [4,10] (passing the bathroom door on the right), where left is W; the bedroom doorway is 2 m on, and the gym door is straight across the bedroom on the same row."},
        ],
    },
}

# ---------------------------------------------------------------------------------------- writing

def build_house(which: int, annotations: dict[str, Any] | None = None) -> dict[str, Any]:
    """The JSON object of paper house ``which`` (1 or 2) from the specs above."""
    spec = {
        1: (HOUSE1_MAP, HOUSE1_ROOMS, HOUSE1_DOORS, HOUSE1_WALLS, HOUSE1_FURNITURE),
        2: (HOUSE2_MAP, HOUSE2_ROOMS, HOUSE2_DOORS, HOUSE2_WALLS, HOUSE2_FURNITURE),
    }[which]
    return house_dict(f"paper-house{which}", *spec, annotations=annotations or {})


def write_houses(annotations: dict[int, dict[str, Any]] | None = None) -> list[Path]:
    """Rewrite both paper house files from the specs and notes in this module (overwrites hand edits)."""
    paths = []
    for which in (1, 2):
        path = house_path(f"paper-house{which}")
        notes = (annotations or HOUSE_NOTES).get(which, {})
        data = build_house(which, notes)
        House.from_dict(data, source=path.name)  # validate before writing
        path.write_text(dump_house_json(data))
        paths.append(path)
    return paths


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.paper_build", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    m = sub.add_parser("map", help="print the ASCII map of a house")
    m.add_argument("house")
    w = sub.add_parser("houses", help="rewrite the paper house files from the specs in this module")
    w.add_argument("--force", action="store_true", help="really overwrite the shipped JSON (hand edits are lost)")
    args = parser.parse_args(argv)
    if args.cmd == "map":
        house = load_house(args.house)
        print(repr(house))
        print(ascii_map(house))
    elif args.cmd == "houses":
        if not args.force:
            parser.error("the JSON files are the source of truth; pass --force to overwrite them from the specs")
        for path in write_houses():
            print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
