"""The two paper houses: sizes, Table I's rooms and landmarks, connectivity, furniture placement,
and the geometry that makes Table I's printed directions true."""

from __future__ import annotations

import pytest

from envs.world.catalog import FURNITURE_BY_NAME
from envs.world.house import load_house
from tools.paper_build import all_leg_turns, ascii_map, sees
from envs.world.views import visible_furniture

TABLE1_ROOMS = {
    "paper-house1": {"kids bedroom", "bedroom", "kitchen", "hallway", "bathroom", "living room"},
    "paper-house2": {"study", "gym", "bedroom", "kitchen", "hallway", "living room", "dining room", "bathroom"},
}
TABLE1_LANDMARKS = {
    "paper-house1": {"couch", "plant", "tv"},
    "paper-house2": {"couch", "dining_table", "tv"},
}


@pytest.fixture(scope="module", params=["paper-house1", "paper-house2"])
def house(request):
    return load_house(request.param)


@pytest.fixture(scope="module")
def h1():
    return load_house("paper-house1")


@pytest.fixture(scope="module")
def h2():
    return load_house("paper-house2")


def test_paper_sizes():
    assert load_house("paper-house1").grid_shape == (23, 18)
    assert load_house("paper-house2").grid_shape == (14, 20)


def test_table1_rooms_and_landmarks(house):
    names = {room.name for room in house.rooms}
    assert TABLE1_ROOMS[house.name] <= names
    kinds = {item.kind for item in house.furniture}
    assert TABLE1_LANDMARKS[house.name] <= kinds
    # the landmark furniture stands in the room Table I implies, and there is one tv and one couch
    for kind, room in [("couch", "living room"), ("tv", "living room")]:
        idx = [i for i, f in enumerate(house.furniture) if f.kind == kind]
        assert len(idx) == 1
        assert house.rooms[house.furniture_room(idx[0])].name == room


def test_connected_and_every_room_reachable(house):
    assert house.is_connected()
    for index, room in enumerate(house.rooms):
        assert any(house.walkable[n] for n in house.room_nodes(index)), room.name


def test_furniture_matches_room_types_and_leaves_doors_free(house):
    for i, item in enumerate(house.furniture):
        room = house.rooms[house.furniture_room(i)]
        assert room.type in FURNITURE_BY_NAME[item.kind].rooms, (item.kind, room.name)
        assert house.furniture_at(i), item.kind
    for door in house.doors:
        assert house.walkable[door.a] and house.walkable[door.b], door
        assert door.b in house.neighbours(door.a)


def test_annotations_list_every_printed_direction(house):
    notes = house.annotations["table1"]
    assert len(notes) == {"paper-house1": 3, "paper-house2": 7}[house.name]
    for note in notes:
        assert note["why"] and note["route"]
        for a, b in note["doors"]:
            assert tuple(sorted((tuple(a), tuple(b)))) in house.door_edges, (note["text"][:30], a, b)


def test_ascii_map_draws_doors_and_walls(h2):
    text = ascii_map(h2)
    lines = text.splitlines()
    assert len(lines) == 1 + 2 * 14 + 1
    # row 4 crosses gym | door | bedroom | door | hallway
    row4 = lines[1 + 2 * 4 + 1]
    assert row4.startswith("  4 |") and row4.count("D") == 2


# ------------------------------------------------------------------------ Table I geometry, house 1
def test_h1_kids_bedroom_exit_then_left_leads_straight_to_the_bedroom_door(h1):
    # leaving the kids bedroom heading E, left is N, and the bedroom door is in the same column ahead
    assert (11, 7) in h1.neighbours((11, 6))
    door = h1.door_edges[((4, 7), (5, 7))]
    assert door.kind == "door"
    assert all(not h1.blocked[r, 7, 0] for r in range(5, 12))  # a straight run north to the door
    assert all_leg_turns(h1, (11, 7, 1), {(4, 7)}) == {"L"}


def test_h1_kitchen_door_and_living_room_door_at_opposite_hallway_corners(h1):
    hall = [n for n in h1.room_nodes("hallway")]
    rows = [r for r, _ in hall]
    cols = [c for _, c in hall]
    ne, sw = (min(rows), max(cols)), (max(rows), min(cols))
    assert ((5, 9), (5, 10)) in h1.door_edges and ne == (5, 9)
    assert sw == (16, 7) and ((16, 7), (17, 7)) in h1.door_edges  # the door at the south-west corner
    couch = next(i for i, f in enumerate(h1.furniture) if f.kind == "couch")
    lr = h1.room_nodes("living room")
    assert (17, 7) == (min(r for r, _ in lr), min(c for _, c in lr))  # entering at the north-west corner
    far = (max(r for r, _ in lr), max(c for _, c in lr))
    assert far in h1.furniture_at(couch)


def test_h1_bathroom_plant_left_door_left_tv(h1):
    # out of the bathroom heading W the plant is straight ahead; from the bathroom it shows only
    # through the doorway, never from the bathroom's north half
    plant = next(i for i, f in enumerate(h1.furniture) if f.kind == "plant" and h1.furniture_room(i) == h1.room_index("hallway"))
    assert plant in visible_furniture(h1, [(15, 9, 3)])[0]
    assert h1.walkable[15, 7] and (15, 7) in h1.furniture_at(plant)  # the pot stands against the wall
    inside = [(r, c, h) for r, c in h1.room_nodes("bathroom") if h1.walkable[r, c] and r < 14 for h in range(4)]
    assert not any(plant in seen for seen in visible_furniture(h1, inside))
    # left of W is S, where the living-room door is in front; inside, left of S is E and the tv is in view
    assert all_leg_turns(h1, (15, 7, 3), {(17, 7)}) == {"L"}
    assert all_leg_turns(h1, (15, 9, 3), {(15, 7)}) == {""}
    assert sees(h1, (17, 7, 1), "tv")


# ------------------------------------------------------------------------ Table I geometry, house 2
def test_h2_gym_door_is_straight_across_the_bedroom(h2):
    assert ((4, 3), (4, 4)) in h2.door_edges and ((4, 8), (4, 9)) in h2.door_edges
    assert all(not h2.blocked[4, c, 1] for c in range(3, 10))  # one straight line from gym to hall


def test_h2_hit_the_wall_then_right_then_corner_then_left_to_the_kitchen(h2):
    assert h2.wall_between((4, 10), (4, 11))  # you hit the wall 2 m after the bedroom door
    # going S along col 10 the wall on your left runs from y=4 to y=10 (the bathroom door at row 5
    # is an opening in it) and ends at its corner (x=11, y=10), where the corridor opens east
    assert all(h2.wall_between((r, 10), (r, 11)) for r in (4, 6, 7, 8, 9))
    assert not h2.wall_between((10, 10), (10, 11)) and h2.wall_between((9, 11), (10, 11))
    assert all_leg_turns(h2, (4, 10, 1), {(10, 11)}) == {"RL"}
    assert ((10, 14), (10, 15)) in h2.door_edges and h2.rooms[h2.room_of((10, 15))].name == "kitchen"


def test_h2_couch_route_right_right_left(h2):
    assert h2.rooms[h2.room_of((9, 14))].name == "living room" and ((9, 14), (10, 14)) in h2.door_edges
    assert all_leg_turns(h2, (10, 14, 2), {(4, 9)}) == {"RRL"}
    assert ((5, 10), (5, 11)) in h2.door_edges  # the bathroom door beside the last turn


def test_h2_dining_room_exit_wall_on_the_right_then_its_corner(h2):
    assert ((6, 9), (6, 10)) in h2.extra_walls
    assert not h2.wall_between((5, 9), (5, 10))  # past the wall's end you can turn right
    assert all_leg_turns(h2, (6, 9, 0), {(5, 11)}) == {"R"}


def test_h2_bathroom_right_door_ahead_left_tv(h2):
    assert all_leg_turns(h2, (5, 10, 3), {(3, 10)}) == {"R"}
    assert sees(h2, (2, 10, 3), "tv")
    tv = next(i for i, f in enumerate(h2.furniture) if f.kind == "tv")
    assert set(h2.furniture_at(tv)) == {(1, 9), (2, 9)}
