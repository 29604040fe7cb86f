"""Grounded direction generator: plan a route in a house, cut it where a person would speak, say it.

Pipeline (each piece is a function of its own, testable on its own):

1. :func:`start_options` / :func:`goal_options`: where a direction may begin (a room with one door,
   a landmark in such a room, or a pose facing a door) and end (a room, a furniture landmark, the
   opposite corner of a room).
2. :func:`plan_route`: the fewest-actions route over poses (turns and moves cost 1), as a node path
   with the heading the robot has on arriving at each node.
3. :func:`clause_candidates`: every phrase that is *true* of the route from a given point, each with
   the route index where it is complete and its waypoint region.
4. :func:`generate_annotated`: picks clauses covering the route, groups them into 1-5 steps, words
   them from :data:`LEXICON` and returns ``(Direction, [StepPlan])`` pairs whose annotations say
   exactly what each phrase claims (turn, ordinal, landmark, route segment), so tests can check
   every claim against the house.

Truth rules (left/right are relative to the heading the robot has when it reaches that point of the
route, which after the first door does not depend on the start pose):

- ``turn left``: the route's heading changes by -1 (mod 4) there.
- ``take the second left``: counted along the straight run ahead of the robot (an opening beside
  its start node, such as the door it came through, is not counted), the turn node lies in the
  second opening (maximal run of wall-free edges) on the left.
- ``until you see the X``: an X is visible (``envs.world.views.visible_furniture``) from the pose where the
  step ends and from no earlier pose of that run.
- ``the door in front of you``: the run is straight from the point where it is said to the door edge.
- ``until you hit the wall``: the edge ahead of the end node is a wall.
- ``after the corner of the wall, turn left``: the run is walled on the left from the node after its
  start up to the node before the turn, and the turn node's left edge is open (not a door or an
  open-plan passage): the wall ends there.
- ``go straight across the R and through the door on the far side``: the run enters R through a door
  and leaves it through another without turning.
- ``enter the R`` / ``go through the door``: the run's first room change is into R.
- ``go to the opposite corner``: the corner of the room farthest from the entry node, by a margin.
- ``go to the X`` / ``stop at the X``: the goal is ``House.furniture_at`` of an X unique in its room.
"""

from __future__ import annotations

import re
import weakref
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from envs.language.directions import Direction, Step
from envs.world.catalog import FURNITURE, ROOM_TYPES
from envs.world.house import DELTAS, OUTSIDE, House

Node = tuple[int, int]
Pose = tuple[int, int, int]

LEFT, RIGHT = -1, 1
SIDE_WORDS: dict[int, str] = {LEFT: "left", RIGHT: "right"}
ORDINALS: tuple[str, ...] = ("first", "second", "third")
GO_WORDS: tuple[str, ...] = ("go", "walk", "head")
CONNECTORS: tuple[str, ...] = ("then", "and")
MAX_CLAUSES_PER_STEP = 3
MAX_TOKENS = 64  # envs.language.MAX_TOKENS; kept here so this module does not import the vocabulary

# The whole vocabulary of the generator, one tuple of templates per phrase kind. Slots: {go} (a verb
# of GO_WORDS), {side} (left / right), {ordinal}, {room}, {room2} (room-type display names), {thing}
# (furniture display name). A template mentioning "door" or "doorway" is only used for an edge of
# kind "door" (an open-plan passage is no doorway).
LEXICON: dict[str, tuple[str, ...]] = {
    "exit": ("exit the room", "leave the room", "go out the door", "walk out the door", "go out of the room",
             "exit through the door", "leave the room through the door"),
    "turn": ("turn {side}", "take a {side}", "{go} {side}"),
    "turn_again": ("turn {side} again", "then {side} again"),
    "ordinal": ("take the {ordinal} {side}", "turn {side} at the {ordinal} opening",
                "take the {ordinal} opening on the {side}"),
    "corner_turn": ("after the corner of the wall, turn {side}", "turn {side} after the corner of the wall",
                    "{go} past the corner of the wall and turn {side}"),
    "landmark_turn": ("turn {side} at the {thing}", "at the {thing}, turn {side}", "take a {side} at the {thing}"),
    "through_door": ("{go} through the door in front of you", "{go} through the door ahead",
                     "{go} through the doorway in front of you", "{go} through the door ahead of you",
                     "{go} straight through the door", "{go} forward and through the door in front of you",
                     "enter the doorway in front of you"),
    "through_that": ("{go} through that one", "{go} through it"),
    "enter": ("enter the {room}", "{go} into the {room}", "{go} through the door into the {room}"),
    "across": ("{go} straight across the {room} and through the door on the far side",
               "{go} straight through the {room} and out the door on the far side",
               "{go} across the {room} and through the far door",
               "cross the {room} and {go} through the door on the far side"),
    "across_into": ("{go} straight across the {room} into the {room2}", "cross the {room} and enter the {room2}"),
    "across_only": ("{go} straight across the {room}", "cross the {room}", "{go} straight through the {room}"),
    "until_doorway": ("{go} straight until you reach a doorway", "{go} forward until you reach a doorway",
                      "continue until you reach a doorway", "keep going until you come to a doorway"),
    "until_another_doorway": ("{go} straight until you reach another doorway",
                              "continue until you reach another doorway"),
    "until_see": ("{go} forward until you see the {thing}", "{go} straight until you see the {thing}",
                  "continue until you see the {thing}", "keep going until you see the {thing}"),
    "until_wall": ("{go} straight until you hit the wall", "continue straight until you hit the wall",
                   "{go} forward until you reach the wall", "keep going until you hit the wall"),
    "to_thing": ("{go} to the {thing}", "stop at the {thing}", "{go} up to the {thing}", "{go} over to the {thing}"),
    "corner": ("{go} to the opposite corner of the room", "{go} to the far corner of the room",
               "{go} to the opposite corner of the {room}"),
    "see": ("you should see the {thing}", "you will see the {thing}"),
    "turn_prefix": ("turn {side} and",),
}
#: The wider phrasing (``generate_annotated(..., lexicon=WIDE_LEXICON)``): LEXICON and, for some kinds,
#: more templates with the same truth condition, in the words people use in the paper's hand-written
#: directions ("leave the bathroom", "take the first door on the left", "go straight through the
#: doorway in front of you"). A template with {room} in "exit" names the start room; an "ordinal"
#: template that says "door" is used only when every opening counted on that side is a door. The
#: registered generated splits are built with LEXICON, so they stay as they are.
WIDE_LEXICON: dict[str, tuple[str, ...]] = {**LEXICON, **{
    "exit": LEXICON["exit"] + ("leave the {room}", "exit the {room}", "go out the {room} door",
                               "go out of the {room}", "walk out of the {room}"),
    "through_door": LEXICON["through_door"] + ("{go} straight through the door in front of you",
                                               "{go} straight through the doorway in front of you",
                                               "{go} straight ahead and through the door",
                                               "{go} straight ahead and through the doorway in front of you",
                                               "{go} straight through the door ahead of you"),
    "ordinal": LEXICON["ordinal"] + ("take the {ordinal} door on the {side}", "take the {ordinal} door on your {side}",
                                     "{go} through the {ordinal} door on the {side}",
                                     "take the {ordinal} doorway on the {side}"),
}}
#: The lexicons by name (the ``phrasing`` option of the imitation stream).
LEXICONS: dict[str, dict[str, tuple[str, ...]]] = {"v1": LEXICON, "wide": WIDE_LEXICON}

# Kinds whose phrase says its own turn (no "turn left and" prefix is added to them).
_OWN_TURN = frozenset({"turn", "turn_again"})
# Kinds that can only be said with no turn at their start.
_STRAIGHT_ONLY = frozenset({"across", "across_into", "across_only", "through_that"})
_TURN_INTO_GOAL = frozenset({"turn", "turn_again", "ordinal", "corner_turn", "landmark_turn"})
PHRASE_KINDS: tuple[str, ...] = tuple(k for k in LEXICON if k not in ("see", "turn_prefix"))


def room_word(room_type: str) -> str:
    """How a room type is said: ``"kids_bedroom"`` -> ``"kids bedroom"``."""
    return room_type.replace("_", " ")


def thing_word(kind: str) -> str:
    """How a furniture kind is said: ``"dining_table"`` -> ``"dining table"``."""
    return kind.replace("_", " ")


def _words(text: str) -> list[str]:
    return re.findall(r"[a-z]+", text.lower())


def _lexicon_words(lexicon: dict[str, tuple[str, ...]] | None = None) -> tuple[str, ...]:
    words: set[str] = set(GO_WORDS) | set(ORDINALS) | set(SIDE_WORDS.values()) | set(CONNECTORS)
    for templates in (LEXICON if lexicon is None else lexicon).values():
        for template in templates:
            words.update(_words(re.sub(r"\{[a-z0-9]+\}", " ", template)))
    for rtype in ROOM_TYPES:
        words.update(_words(room_word(rtype)))
    for kind in FURNITURE:
        words.update(_words(thing_word(kind.name)))
    return tuple(sorted(words))


LEXICON_WORDS: tuple[str, ...] = _lexicon_words()
WIDE_LEXICON_WORDS: tuple[str, ...] = _lexicon_words(WIDE_LEXICON)
LEXICON_PUNCTUATION: tuple[str, ...] = (",", ".")


def surface_forms() -> int:
    """Number of templates in :data:`LEXICON` (before slots are filled)."""
    return sum(len(t) for t in LEXICON.values())


# ============================================================================ annotations
@dataclass(frozen=True)
class ClausePlan:
    """One phrase and exactly what it claims about the route.

    ``start`` / ``end`` index ``route`` nodes (``start == -1``: the phrase begins in the start region);
    ``turn`` is the heading change said at its start, ``end_turn`` the one said at its end (ordinal,
    corner and landmark turns happen at node ``end - 1``); ``ordinal`` is 1..3 for "take the N-th";
    ``thing`` / ``room`` the furniture kind / room type named; ``door`` the door edge crossed (or
    faced); ``segment`` the route poses from its start to its end, in-place turns included.
    """

    kind: str
    text: str
    start: int
    end: int
    region: frozenset[Node]
    segment: tuple[Pose, ...]
    turn: int = 0
    end_turn: int = 0
    ordinal: int = 0
    thing: str = ""
    room: str = ""
    door: tuple[Node, Node] | None = None


@dataclass(frozen=True)
class StepPlan:
    """A step of a generated direction: its text, region, clauses and "you should see" claim."""

    text: str
    region: frozenset[Node]
    clauses: tuple[ClausePlan, ...]
    end_pose: Pose
    sees: str = ""

    @property
    def kinds(self) -> tuple[str, ...]:
        return tuple(c.kind for c in self.clauses)

    @property
    def segment(self) -> tuple[Pose, ...]:
        out: list[Pose] = []
        for c in self.clauses:
            out.extend(c.segment if not out else c.segment[1:])
        return tuple(out)


@dataclass(frozen=True)
class Route:
    """A node path with the heading on arriving at each node (``headings[0]``: heading at the start)."""

    nodes: tuple[Node, ...]
    headings: tuple[int, ...]

    @property
    def last(self) -> int:
        return len(self.nodes) - 1

    def turn_at(self, i: int) -> int:
        """Heading change at node ``i`` before the next move: -1 left, 0 straight, 1 right, 2 back."""
        if i >= self.last:
            return 0
        d = (self.headings[i + 1] - self.headings[i]) % 4
        return -1 if d == 3 else d

    def run_end(self, i: int) -> int:
        """Last node index of the straight run that leaves node ``i``."""
        j = i + 1
        while j < self.last and self.headings[j + 1] == self.headings[i + 1]:
            j += 1
        return j

    def poses(self, i: int, j: int) -> tuple[Pose, ...]:
        """Route poses from node ``i`` (arrival) to node ``j`` (arrival), in-place turns included."""
        out: list[Pose] = [(*self.nodes[i], self.headings[i])]
        for k in range(i + 1, j + 1):
            if self.headings[k] != out[-1][2]:
                out.append((*self.nodes[k - 1], self.headings[k]))
            out.append((*self.nodes[k], self.headings[k]))
        return tuple(out)


@dataclass(frozen=True)
class Start:
    """Where a direction begins: ``kind`` "exit" / "landmark" (rooms with one way out) or "facing"."""

    kind: str
    room: int
    poses: tuple[Pose, ...]
    door: tuple[Node, Node]  # (inside cell, outside cell) of the door the first phrase goes through
    turn: int = 0  # facing starts: the turn said before "go through the door in front of you"
    thing: str = ""


@dataclass(frozen=True)
class Goal:
    """Where a direction ends: ``kind`` "room", "thing" or "corner"; ``nodes`` the route's target."""

    kind: str
    room: int
    nodes: frozenset[Node]
    item: int = -1


# ============================================================================ geometry helpers
def _add(node: Node, heading: int) -> Node:
    dr, dc = DELTAS[heading % 4]
    return (node[0] + dr, node[1] + dc)


def _room_type(house: House, node: Node) -> str:
    return house.rooms[house.room_of(node)].type


def _door_kind(house: House, a: Node, b: Node) -> str | None:
    door = house.door_edges.get((a, b) if a <= b else (b, a))
    return door.kind if door else None


def _side_open(house: House, node: Node, heading: int) -> bool:
    """No wall on the edge towards ``heading`` and a room beyond it (furniture does not count)."""
    nb = _add(node, heading)
    return house.room_of(nb) != OUTSIDE and not house.wall_between(node, nb)


def beyond(house: House, node: Node) -> frozenset[Node]:
    """"Just through the door": ``node`` and its walkable same-room neighbours reachable in one move."""
    room = house.room_of(node)
    out = {node}
    for nb in house.neighbours(node):
        if house.room_of(nb) == room:
            out.add(nb)
    return frozenset(out)


def furniture_room(house: House, index: int) -> int:
    """Room holding the centre of furniture ``index``."""
    x, y = house.furniture[index].center
    return house.room_of((int(y), int(x)))


def unique_in_room(house: House, index: int) -> bool:
    """No other furniture of the same kind stands in the same room."""
    kind, room = house.furniture[index].kind, furniture_room(house, index)
    return sum(1 for j, f in enumerate(house.furniture) if f.kind == kind and furniture_room(house, j) == room) == 1


def room_corners(house: House, room: int) -> list[Node]:
    """Nodes of ``room`` with walls on two perpendicular sides, row-major."""
    out = []
    for node in house.room_nodes(room):
        walls = [house.wall_between(node, _add(node, h)) for h in range(4)]
        if (walls[0] or walls[2]) and (walls[1] or walls[3]):
            out.append(node)
    return out


def opposite_corner(house: House, room: int, entry: Node, heading: int) -> Node | None:
    """The corner of ``room`` farthest (Manhattan) from ``entry``, ahead of it, by a margin of 2; else None."""
    corners = room_corners(house, room)
    if not corners:
        return None
    dist = sorted(((abs(n[0] - entry[0]) + abs(n[1] - entry[1]), n) for n in corners), reverse=True)
    best_d, best = dist[0]
    if len(dist) > 1 and dist[1][0] > best_d - 2:
        return None
    dr, dc = DELTAS[heading]
    ahead = (best[0] - entry[0]) * dr + (best[1] - entry[1]) * dc
    if best_d < 3 or ahead <= 0 or best[0] == entry[0] or best[1] == entry[1]:
        return None
    return best


def corner_region(house: House, room: int, corner: Node) -> frozenset[Node]:
    """Walkable nodes of ``room`` within one node (Chebyshev) of ``corner``."""
    r, c = corner
    return frozenset((r + dr, c + dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1)
                     if house.in_bounds((r + dr, c + dc)) and house.room_of((r + dr, c + dc)) == room
                     and house.walkable[r + dr, c + dc])


def openings(house: House, nodes: Sequence[Node], side_heading: int) -> list[list[int]]:
    """Maximal runs (lists of indices into ``nodes``) of nodes whose ``side_heading`` edge is open."""
    runs: list[list[int]] = []
    prev = False
    for k, node in enumerate(nodes):
        now = _side_open(house, node, side_heading)
        if now and not prev:
            runs.append([k])
        elif now:
            runs[-1].append(k)
        prev = now
    return runs


# ============================================================================ visibility
_VISIBLE: weakref.WeakKeyDictionary[House, dict[object, np.ndarray | None]] = weakref.WeakKeyDictionary()
_KIND_INDEX = {kind.name: i for i, kind in enumerate(FURNITURE)}


def visible_kinds_table(house: House, camera=None) -> np.ndarray | None:
    """bool [rows, cols, 4, len(FURNITURE)]: a piece of that kind is in view from the pose.

    From ``envs.world.views.visible_furniture`` over every walkable pose, memoised per (house, camera);
    ``None`` when the renderer is not available (then no "see" phrase is generated).
    """
    per_house = _VISIBLE.setdefault(house, {})
    if camera in per_house:
        return per_house[camera]
    try:
        from envs.world.views import all_poses, visible_furniture
    except ImportError:
        per_house[camera] = None
        return None
    rows, cols = house.grid_shape
    table = np.zeros((rows, cols, 4, len(FURNITURE)), dtype=bool)
    poses = all_poses(house)
    seen = visible_furniture(house, poses, camera) if camera is not None else visible_furniture(house, poses)
    kind_of = [_KIND_INDEX[f.kind] for f in house.furniture]
    for (r, c, h), items in zip(poses.tolist(), seen):
        for i in items:
            table[r, c, h, kind_of[i]] = True
    table.setflags(write=False)
    per_house[camera] = table
    return table


def _kinds_at(table: np.ndarray, pose: Pose) -> set[str]:
    return {FURNITURE[k].name for k in np.nonzero(table[pose])[0]}


# ============================================================================ starts, goals, routes
def _exits(house: House, room: int) -> list[tuple[Node, Node]]:
    """(inside, outside) cells of every door / opening of ``room``, sorted."""
    out = []
    for (a, b) in sorted(house.door_edges):
        if house.room_of(a) == room and house.room_of(b) != room:
            out.append((a, b))
        elif house.room_of(b) == room and house.room_of(a) != room:
            out.append((b, a))
    return out


def _heading_of(a: Node, b: Node) -> int:
    return DELTAS.index((b[0] - a[0], b[1] - a[1]))


def start_options(house: House) -> list[Start]:
    """Every start the generator may use in ``house``, in a fixed order.

    "exit": anywhere in a room with exactly one door or opening (all headings: "exit the room" is
    true from any of them); "landmark": at a piece of furniture unique in such a room; "facing":
    the poses of a room from which, after the said turn, a door is straight ahead with a clear run.
    """
    out: list[Start] = []
    for room in range(len(house.rooms)):
        exits = [e for e in _exits(house, room) if house.walkable[e[0]] and house.walkable[e[1]]]
        if len(exits) == 1 and len(_exits(house, room)) == 1:
            inside, outside = exits[0]
            dist = house.node_distances([inside])
            nodes = [n for n in house.room_nodes(room) if house.walkable[n] and dist[n] >= 0]
            out.append(Start("exit", room, tuple((r, c, h) for r, c in nodes for h in range(4)), exits[0]))
            for index, item in enumerate(house.furniture):
                if furniture_room(house, index) != room or not unique_in_room(house, index):
                    continue
                at = [n for n in house.furniture_at(index) if house.room_of(n) == room and dist[n] >= 0]
                if at:
                    out.append(Start("landmark", room, tuple((r, c, h) for r, c in at for h in range(4)),
                                     exits[0], thing=item.kind))
        for inside, outside in exits:
            h = _heading_of(inside, outside)
            ray = []
            node = inside
            while house.room_of(node) == room and house.walkable[node]:
                ray.append(node)
                back = _add(node, h + 2)
                if house.room_of(back) != room or house.blocked[back[0], back[1], h]:
                    break
                node = back
            for turn in (0, LEFT, RIGHT):
                # After turning by ``turn`` the robot must face h, so it starts facing h - turn.
                start_h = (h - turn) % 4
                out.append(Start("facing", room, tuple((r, c, start_h) for r, c in ray), (inside, outside), turn))
    return out


def goal_options(house: House, start: Start) -> list[Goal]:
    """Goals for ``start``: other rooms, furniture unique in its (other) room, and room corners.

    A "corner" goal's nodes are the room's nodes; the corner itself is fixed once the route's entry
    into the room is known (see :func:`plan_direction_route`).
    """
    out: list[Goal] = []
    for room in range(len(house.rooms)):
        if room == start.room:
            continue
        nodes = frozenset(n for n in house.room_nodes(room) if house.walkable[n])
        if nodes:
            out.append(Goal("room", room, nodes))
            out.append(Goal("corner", room, nodes))
    for index in range(len(house.furniture)):
        room = furniture_room(house, index)
        if room == start.room or room == OUTSIDE or not unique_in_room(house, index):
            continue
        at = frozenset(house.furniture_at(index))
        if at:
            out.append(Goal("thing", room, at, index))
    return out


def plan_route(house: House, start: Pose, goal: frozenset[Node] | set[Node]) -> Route | None:
    """Fewest-actions route (turn or move = 1 action) from pose ``start`` to any node of ``goal``.

    Breadth-first over poses; actions are tried forward, left, right, so ties go the straightest way
    first and the answer is a pure function of the house. ``None`` when the goal is unreachable.
    """
    rows, cols = house.grid_shape
    blocked = house.blocked
    seen = np.zeros((rows, cols, 4), dtype=bool)
    parent: dict[Pose, Pose] = {}
    seen[start] = True
    queue: deque[Pose] = deque([start])
    end: Pose | None = start if start[:2] in goal else None
    while queue and end is None:
        pose = queue.popleft()
        r, c, h = pose
        nxt = []
        if not blocked[r, c, h]:
            dr, dc = DELTAS[h]
            nxt.append((r + dr, c + dc, h))
        nxt.append((r, c, (h - 1) % 4))
        nxt.append((r, c, (h + 1) % 4))
        for p in nxt:
            if not seen[p]:
                seen[p] = True
                parent[p] = pose
                if p[:2] in goal:
                    end = p
                    break
                queue.append(p)
    if end is None:
        return None
    chain = [end]
    while chain[-1] != start:
        chain.append(parent[chain[-1]])
    chain.reverse()
    nodes, heads = [start[:2]], [start[2]]
    for pose in chain[1:]:
        if pose[:2] != nodes[-1]:
            nodes.append(pose[:2])
            heads.append(pose[2])
    return Route(tuple(nodes), tuple(heads))


def plan_direction_route(house: House, start: Start, goal: Goal) -> tuple[Route, frozenset[Node]] | None:
    """The route from just beyond the start's door to the goal, and the goal region; None if unsayable."""
    inside, outside = start.door
    h = _heading_of(inside, outside)
    route = plan_route(house, (*outside, h), goal.nodes)
    if route is None or len(route.nodes) < 1:
        return None
    if any(route.turn_at(i) == 2 for i in range(route.last)):
        return None
    if goal.kind == "room":
        return route, beyond(house, route.nodes[-1])
    if goal.kind == "thing":
        return route, goal.nodes
    entry, entry_h = route.nodes[-1], route.headings[-1]
    corner = opposite_corner(house, goal.room, entry, entry_h)
    if corner is None:
        return None
    region = corner_region(house, goal.room, corner)
    if not region or entry in region:
        return None
    rest = plan_route(house, (*entry, entry_h), region)
    if rest is None or any(house.room_of(n) != goal.room for n in rest.nodes):
        return None
    full = Route(route.nodes + rest.nodes[1:], route.headings + rest.headings[1:])
    if any(full.turn_at(i) == 2 for i in range(full.last)):
        return None
    return full, region


# ============================================================================ clauses
@dataclass
class _Draft:
    kind: str
    end: int
    region: frozenset[Node]
    slots: dict = field(default_factory=dict)
    turn: int = 0
    end_turn: int = 0
    ordinal: int = 0
    thing: str = ""
    room: str = ""
    door: tuple[Node, Node] | None = None
    door_ok: bool = True

    @property
    def last_turn(self) -> int:
        return self.end_turn or self.turn


@dataclass
class _Context:
    house: House
    route: Route
    goal: Goal
    goal_region: frozenset[Node]
    visible: np.ndarray | None
    entries: frozenset[int]  # route indices at which a room is entered (0 and door crossings)


def _crossing(house: House, route: Route, j: int) -> str | None:
    """Kind of the door edge crossed by the move into node ``j`` (None if no door is crossed)."""
    if j <= 0:
        return None
    return _door_kind(house, route.nodes[j - 1], route.nodes[j])


def clause_candidates(ctx: _Context, i: int, history: Sequence[_Draft]) -> list[_Draft]:
    """Every true phrase starting at route node ``i`` (robot there, with its arrival heading).

    A candidate ending at the last node is kept only if it is the goal's phrase kind (and region).
    """
    house, route = ctx.house, ctx.route
    n_last = route.last
    if i >= n_last:
        return []
    nodes, heads = route.nodes, route.headings
    tau = route.turn_at(i)
    if tau == 2:
        return []
    h = heads[i + 1]
    r = route.run_end(i)
    c1 = next((j for j in range(i + 1, r + 1) if _crossing(house, route, j)), None)
    prev = history[-1] if history else None
    out: list[_Draft] = []

    def add(kind: str, end: int, region: frozenset[Node], **kw) -> None:
        region = frozenset(n for n in region if house.walkable[n])
        if not region or nodes[i] in region:
            return
        if end == n_last:
            if ctx.goal.kind == "room" and kind in _TURN_INTO_GOAL:
                # The route ends on entering the goal room, so a turn through its door completes
                # there: "take the second left" into the bathroom ends in the bathroom.
                region = ctx.goal_region
            elif ctx.goal.kind == "room" and kind not in ("through_door", "through_that", "enter", "across",
                                                          "across_into"):
                return
            if ctx.goal.kind == "thing" and kind != "to_thing":
                return
            if ctx.goal.kind == "corner" and kind != "corner":
                return
            if region != ctx.goal_region:
                return
        if kind in _STRAIGHT_ONLY and tau != 0:
            return
        out.append(_Draft(kind, end, region, turn=tau, **kw))

    # Turns said on their own: the step is complete one move after the turn.
    if tau != 0:
        add("turn", i + 1, frozenset({nodes[i + 1]}))
        if prev is not None and prev.last_turn == tau:
            add("turn_again", i + 1, frozenset({nodes[i + 1]}))
    # Doors straight ahead.
    if c1 is not None:
        kind = _crossing(house, route, c1)
        door = (nodes[c1 - 1], nodes[c1])
        region = beyond(house, nodes[c1])
        room = _room_type(house, nodes[c1])
        if kind == "door":
            add("through_door", c1, region, door=door)
            if prev is not None and prev.kind in ("until_doorway", "until_another_doorway") and prev.end == i:
                add("through_that", c1, region, door=door)
        add("enter", c1, region, room=room, door=door, door_ok=kind == "door")
        if i in ctx.entries:
            here = _room_type(house, nodes[i])
            if kind == "door":
                add("across", c1, region, room=here, door=door)
            else:
                add("across_into", c1, region, room=here, slots={"room2": room_word(room)}, door=door)
            if c1 - 1 > i:
                add("across_only", c1 - 1, frozenset({nodes[c1 - 1]}), room=here, door=door)
    # Terminators of the run: a doorway, a thing coming into view, a wall.
    for e in range(i + 1, r + 1):
        if _crossing(house, route, e):
            break
        if any(_door_kind(house, nodes[e], _add(nodes[e], heads[e] + s)) == "door" for s in (-1, 0, 1)):
            if e < n_last and _crossing(house, route, e + 1) == "door":
                earlier = any(k.kind in ("until_doorway", "until_another_doorway") for k in history)
                add("until_another_doorway" if earlier else "until_doorway", e, frozenset({nodes[e]}))
            break
    if ctx.visible is not None:
        ends = {r} if r < n_last else set()
        if c1 is not None and c1 - 1 > i:
            ends.add(c1 - 1)
        if c1 is not None:
            ends = {e for e in ends if e < c1}
        for e in sorted(ends):
            before: set[str] = _kinds_at(ctx.visible, (*nodes[i], h))
            for j in range(i + 1, e):
                before |= _kinds_at(ctx.visible, (*nodes[j], heads[j]))
            new = sorted(_kinds_at(ctx.visible, (*nodes[e], heads[e])) - before)
            for thing in new:
                add("until_see", e, frozenset({nodes[e]}), thing=thing)
    if r < n_last and r > i and house.wall_between(nodes[r], _add(nodes[r], heads[r])):
        add("until_wall", r, frozenset({nodes[r]}))
    # Turns at the end of the run (ordinal, corner, landmark), when no door is crossed on the way.
    sigma = route.turn_at(r) if r < n_last else 0
    if sigma in (LEFT, RIGHT) and r > i and (c1 is None or c1 > r):
        hs = (h + sigma) % 4
        line = list(nodes[i:r + 1])
        # Extend the line past the turn node while it stays straight and open on that side, so an
        # opening wider than one node is one opening.
        nxt = line[-1]
        while not house.blocked[nxt[0], nxt[1], h] and _side_open(house, _add(nxt, h), hs):
            nxt = _add(nxt, h)
            line.append(nxt)
        runs = openings(house, line, hs)
        # Openings are counted ahead of the robot: one beside its start node (the door it just came
        # through) is not counted, unless it runs on ahead, which would make the count ambiguous.
        if runs and runs[0][0] == 0:
            runs = None if len(runs[0]) > 1 else runs[1:]
        if runs is not None:
            k_turn = next((k for k, run in enumerate(runs) if (r - i) in run), None)
            if k_turn is not None and k_turn < len(ORDINALS):
                region = frozenset(_add(line[m], hs) for m in runs[k_turn]
                                   if not house.blocked[line[m][0], line[m][1], hs])
                # "the second door on the left" counts doors: every opening counted is one door.
                doors = all(len(run) == 1 and _door_kind(house, line[run[0]], _add(line[run[0]], hs)) == "door"
                            for run in runs[:k_turn + 1])
                add("ordinal", r + 1, region, end_turn=sigma, ordinal=k_turn + 1, door_ok=doors)
        # The wall on that side runs from the node after the start up to the turn, and ends there.
        walled = r > i + 1 and all(not _side_open(house, n, hs) for n in nodes[i + 1:r])
        if walled and _side_open(house, nodes[r], hs) and _door_kind(house, nodes[r], _add(nodes[r], hs)) is None:
            add("corner_turn", r + 1, frozenset({nodes[r + 1]}), end_turn=sigma)
        for index in range(len(house.furniture)):
            at = house.furniture_at(index)
            if nodes[r] in at and all(n not in at for n in nodes[i:r]) and unique_in_room(house, index) \
                    and furniture_room(house, index) == house.room_of(nodes[r]):
                add("landmark_turn", r + 1, frozenset({nodes[r + 1]}), end_turn=sigma,
                    thing=house.furniture[index].kind)
    # The goal phrases.
    rest_rooms = {house.room_of(n) for n in nodes[i:]}
    if ctx.goal.kind == "thing" and rest_rooms == {ctx.goal.room}:
        add("to_thing", n_last, ctx.goal_region, thing=house.furniture[ctx.goal.item].kind)
    if ctx.goal.kind == "corner" and rest_rooms == {ctx.goal.room} and i in ctx.entries:
        add("corner", n_last, ctx.goal_region, room=_room_type(house, nodes[i]))
    return out


def _cover(ctx: _Context, first: _Draft, rng: np.random.Generator, mode: str, budget: int = 300) -> list[_Draft] | None:
    """Clauses covering the route from node 0 to its end (depth-first, randomised, with a budget)."""
    calls = [0]

    def rec(i: int, history: list[_Draft]) -> list[_Draft] | None:
        if i == ctx.route.last:
            return []
        calls[0] += 1
        if calls[0] > budget:
            return None
        cands = clause_candidates(ctx, i, history)
        noise = rng.random(len(cands))
        if mode == "fine":
            order = sorted(range(len(cands)), key=lambda k: (cands[k].end, noise[k]))
        elif mode == "coarse":
            order = sorted(range(len(cands)), key=lambda k: (-cands[k].end, noise[k]))
        else:
            order = sorted(range(len(cands)), key=lambda k: noise[k])
        for k in order:
            rest = rec(cands[k].end, history + [cands[k]])
            if rest is not None:
                return [cands[k]] + rest
        return None

    return rec(0, [first])


# ============================================================================ wording
def _say(kind: str, rng: np.random.Generator, door_ok: bool = True, lexicon: dict | None = None, **slots) -> str:
    source = (LEXICON if lexicon is None else lexicon)[kind]
    templates = [t for t in source if door_ok or not re.search(r"\bdoor(way)?\b", t)]
    if "room" not in slots:  # a template naming a room is used only where the draft knows its room
        templates = [t for t in templates if "{room}" not in t]
    if not templates:
        raise ValueError(f"no template of kind {kind!r} fits (door_ok={door_ok})")
    template = templates[int(rng.integers(len(templates)))]
    slots.setdefault("go", GO_WORDS[int(rng.integers(len(GO_WORDS)))])
    return template.format(**slots)


def _phrase(draft: _Draft, rng: np.random.Generator, lexicon: dict | None = None) -> str:
    slots = dict(draft.slots)
    side = draft.end_turn or draft.turn
    if side:
        slots["side"] = SIDE_WORDS[side]
    if draft.ordinal:
        slots["ordinal"] = ORDINALS[draft.ordinal - 1]
    if draft.thing:
        slots["thing"] = thing_word(draft.thing)
    if draft.room:
        slots["room"] = room_word(draft.room)
    text = _say(draft.kind, rng, door_ok=draft.door_ok, lexicon=lexicon, **slots)
    if draft.turn and draft.kind not in _OWN_TURN:
        text = _say("turn_prefix", rng, lexicon=lexicon, side=SIDE_WORDS[draft.turn]) + " " + text
    return text


def count_tokens(text: str) -> int:
    """Tokens as the paper's tokenizer counts them (words, commas and periods)."""
    return len(re.findall(r"[a-z0-9']+|[.,]", text.lower()))


def _group_sizes(m: int, k: int, rng: np.random.Generator) -> list[int] | None:
    if not k <= m <= MAX_CLAUSES_PER_STEP * k:
        return None
    sizes = [1] * k
    for _ in range(m - k):
        room = [g for g in range(k) if sizes[g] < MAX_CLAUSES_PER_STEP]
        sizes[room[int(rng.integers(len(room)))]] += 1
    return sizes


def _assemble(phrases: list[list[str]], rng: np.random.Generator) -> list[str]:
    """Step texts: clauses joined with "and" / ", then"; steps joined into sentences."""
    bodies = []
    for clauses in phrases:
        body = clauses[0]
        for c in clauses[1:]:
            if c.startswith("then "):
                body += ", " + c
            else:
                body += (" and " if rng.random() < 0.5 and " and " not in c + body else ", then ") + c
        bodies.append(body)
    texts = []
    new_sentence = True
    in_sentence = 0
    for s, body in enumerate(bodies):
        if new_sentence:
            if s > 0 and rng.random() < 0.25 and not body.startswith("then "):
                body = "then " + body
            in_sentence = 1
        else:
            if not body.startswith("then "):
                # "and turn left and ..." reads badly: no "and" before a phrase that has one.
                joins = ("then ", "") if " and " in body else ("then ", "and ", "")
                body = joins[int(rng.integers(len(joins)))] + body
            in_sentence += 1
        last = s == len(bodies) - 1
        end_here = last or in_sentence >= 2 or rng.random() < 0.5
        body = body[0].upper() + body[1:] if new_sentence else body
        texts.append(body + ("." if end_here else ","))
        new_sentence = end_here
    return texts


def _first_clause(ctx: _Context, start: Start, rng: np.random.Generator) -> _Draft:
    house = ctx.house
    region = beyond(house, start.door[1])
    kind = _door_kind(house, *start.door)
    if start.kind in ("exit", "landmark"):
        # The start room's type, for the wide lexicon's "leave the bathroom"; LEXICON's "exit"
        # templates name no room, so its texts and draws are unchanged by it.
        return _Draft("exit", 0, region, door=start.door, door_ok=kind == "door",
                      slots={"room": room_word(_room_type(house, start.door[0]))})
    room = _room_type(house, start.door[1])
    chosen = "through_door" if kind == "door" and rng.random() < 0.6 else "enter"
    return _Draft(chosen, 0, region, turn=start.turn, room=room if chosen == "enter" else "",
                  door=start.door, door_ok=kind == "door")


# ============================================================================ public API
def _parse_steps(steps: tuple[int, int] | int) -> tuple[int, int]:
    if isinstance(steps, (int, np.integer)):
        lo = hi = int(steps)
    else:
        try:
            lo, hi = (int(s) for s in steps)
        except (TypeError, ValueError):
            raise ValueError(f"steps must be an int or a (min, max) pair, got steps={steps!r}") from None
    if not 1 <= lo <= hi <= 5:
        raise ValueError(f"steps must lie in 1..5 with min <= max, got steps={steps!r}")
    return lo, hi


def _try_direction(house: House, start: Start, goal: Goal, k: int, rng: np.random.Generator,
                   visible: np.ndarray | None, max_tokens: int, lexicon: dict | None = None
                   ) -> tuple[list[StepPlan], Route] | None:
    planned = plan_direction_route(house, start, goal)
    if planned is None:
        return None
    route, goal_region = planned
    entries = frozenset([0] + [j for j in range(1, len(route.nodes)) if _crossing(house, route, j)])
    ctx = _Context(house, route, goal, goal_region, visible, entries)
    first = _first_clause(ctx, start, rng)
    if route.last == 0 and first.region != goal_region:
        return None
    # Few steps want few, long clauses; many steps want many, short ones.
    modes = ("coarse", "random", "random") if k <= 2 else ("fine", "random", "random") if k >= 4 else \
        ("random", "fine", "coarse")
    for mode in modes:
        rest = _cover(ctx, first, rng, mode) if route.last > 0 else []
        if rest is None:
            continue
        drafts = [first] + rest
        sizes = _group_sizes(len(drafts), k, rng)
        if sizes is None:
            continue
        groups, at = [], 0
        for size in sizes:
            groups.append(drafts[at:at + size])
            at += size
        # A later waypoint must not already hold the node where the previous one is reached.
        if any(route.nodes[g[-1].end] in nxt[-1].region for g, nxt in zip(groups, groups[1:])):
            continue
        phrases = [[_phrase(d, rng, lexicon) for d in g] for g in groups]
        sees = [""] * k
        if visible is not None:
            for s, g in enumerate(groups):
                end = g[-1].end
                pose = (*route.nodes[end], route.headings[end])
                kinds = sorted(_kinds_at(visible, pose))
                final_thing = house.furniture[goal.item].kind if goal.kind == "thing" else ""
                p = 0.35 if s == k - 1 else 0.12
                if kinds and rng.random() < p:
                    thing = final_thing if final_thing in kinds else kinds[int(rng.integers(len(kinds)))]
                    if g[-1].kind != "to_thing" and g[-1].thing != thing:
                        sees[s] = thing
                        phrases[s][-1] += " and " + _say("see", rng, lexicon=lexicon, thing=thing_word(thing))
        texts = _assemble(phrases, rng)
        if count_tokens(" ".join(texts)) > max_tokens:
            continue
        out: list[StepPlan] = []
        prev_end = -1
        for s, (g, text) in enumerate(zip(groups, texts)):
            cps = []
            for d, words in zip(g, phrases[s]):
                begin = prev_end
                seg = route.poses(max(begin, 0), d.end)
                cps.append(ClausePlan(d.kind, words, begin, d.end, d.region, seg, d.turn, d.end_turn, d.ordinal,
                                      d.thing, d.room, d.door))
                prev_end = d.end
            end = g[-1].end
            out.append(StepPlan(text, g[-1].region, tuple(cps), (*route.nodes[end], route.headings[end]), sees[s]))
        return out, route
    return None


def generate_annotated(house: House, rng: np.random.Generator, count: int, steps: tuple[int, int] | int = (1, 5),
                       camera=None, id_prefix: str = "", max_tokens: int = MAX_TOKENS,
                       attempts: int = 300, min_start_nodes: int = 1, lexicon: dict | None = None
                       ) -> list[tuple[Direction, tuple[StepPlan, ...]]]:
    """``count`` generated directions with their annotations, drawn from ``rng`` alone.

    ``steps``: exact number of steps, or an inclusive ``(min, max)`` range drawn per direction.
    Each direction is tried up to ``attempts`` times (random start, goal, phrasing); a ``ValueError``
    names the house and the step count when none succeeds. Distinct texts are preferred.
    ``lexicon``: :data:`LEXICON` (default) or :data:`WIDE_LEXICON`, the templates the phrases are
    worded from (the same truth conditions either way).
    ``min_start_nodes`` drops starts whose region has fewer distinct nodes (a "facing" start can be
    a single pose; splits that hold start nodes out need several).
    """
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    if not isinstance(count, (int, np.integer)) or count < 0:
        raise ValueError(f"count must be a non-negative int, got count={count!r}")
    lo, hi = _parse_steps(steps)
    starts = start_options(house)
    starts = [s for s in starts if len({p[:2] for p in s.poses}) >= max(1, min_start_nodes)]
    if not starts:
        raise ValueError(f"house {house.name!r} has no start for a direction with at least "
                         f"{min_start_nodes} start nodes (no door with a clear run to it)")
    goals = {id(s): goal_options(house, s) for s in starts}
    visible = visible_kinds_table(house, camera)
    out: list[tuple[Direction, tuple[StepPlan, ...]]] = []
    texts: set[str] = set()
    for n in range(count):
        wanted = int(rng.integers(lo, hi + 1))
        order = [wanted] + [k for k in range(lo, hi + 1) if k != wanted]
        made = None
        for k in order:
            fallback = None
            for _ in range(attempts):
                start = starts[int(rng.integers(len(starts)))]
                options = goals[id(start)]
                if not options:
                    continue
                goal = options[int(rng.integers(len(options)))]
                got = _try_direction(house, start, goal, k, rng, visible, max_tokens, lexicon)
                if got is None:
                    continue
                plans, route = got
                text = " ".join(p.text for p in plans)
                if text in texts:
                    fallback = fallback or (start, plans)
                    continue
                made = (start, plans)
                break
            made = made or fallback
            if made is not None:
                break
        if made is None:
            raise ValueError(f"house {house.name!r} cannot support a direction of {lo}..{hi} steps "
                             f"(steps={steps!r}) after {attempts} attempts per step count")
        start, plans = made
        texts.add(" ".join(p.text for p in plans))
        direction = Direction(
            id=f"{id_prefix}{house.name}-g{n:04d}",
            house=house.name,
            steps=tuple(Step(p.text, p.region) for p in plans),
            start_region=tuple(sorted(start.poses)),
            writer="generator",
        )
        out.append((direction, tuple(plans)))
    return out


def generate_directions(house: House, rng: np.random.Generator, count: int, steps: tuple[int, int] | int = (1, 5),
                        camera=None, id_prefix: str = "", min_start_nodes: int = 1,
                        lexicon: dict | None = None) -> list[Direction]:
    """``count`` directions true of ``house``, each with 1-5 steps (see :func:`generate_annotated`)."""
    return [d for d, _ in generate_annotated(house, rng, count, steps, camera, id_prefix,
                                             min_start_nodes=min_start_nodes, lexicon=lexicon)]
