"""The procedural house generator: structure, doors, furniture, determinism and parameters."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import envs
from envs.world.catalog import FURNITURE_BY_NAME
from envs.world.generate import LAYOUTS, generate_house, main
from envs.world.house import DELTAS, OUTSIDE, House

SEEDS = range(200)
# Pieces each room type always gets (the generator guarantees these; optional ones vary).
REQUIRED = {"living_room": "couch", "bedroom": "bed", "kids_bedroom": "bed", "kitchen": "fridge",
            "bathroom": "toilet", "gym": "treadmill", "dining_room": "dining_table", "study": "desk",
            "laundry": "washing_machine", "storage": "cabinet"}


@pytest.fixture(scope="module")
def houses() -> list[House]:
    return [generate_house(np.random.default_rng(seed)) for seed in SEEDS]


def touched(footprint: tuple[float, float, float, float]) -> list[tuple[int, int]]:
    """Cells whose square a footprint overlaps with positive area."""
    x0, y0, x1, y1 = footprint
    return [(r, c) for r in range(math.floor(y0), math.ceil(y1)) for c in range(math.floor(x0), math.ceil(x1))]


def test_houses_are_connected_and_round_trip(houses):
    for house in houses:
        assert house.is_connected(), house.name
        again = House.from_dict(json.loads(house.to_json()))
        assert again.to_json() == house.to_json(), house.name


def test_room_counts_sizes_and_layout_families(houses):
    counts = [len(h.rooms) for h in houses]
    assert min(counts) >= 4 and max(counts) <= 12
    assert len(set(counts)) >= 7  # the whole range is used, not one count
    areas = [h.grid_shape[0] * h.grid_shape[1] for h in houses]
    assert min(areas) <= 110  # small apartments (~8 x 10)
    assert max(areas) >= 700  # large houses (~30 x 30)
    assert any(13 <= h.grid_shape[0] <= 24 and 13 <= h.grid_shape[1] <= 24 for h in houses)  # paper-sized
    families = {h.annotations["generator"]["layout"] for h in houses}
    assert families == set(LAYOUTS)
    for house in houses:
        types = [r.type for r in house.rooms]
        assert "hallway" in types and "kitchen" in types and "bathroom" in types
        assert "bedroom" in types
        if len(house.rooms) >= 5:
            assert "living_room" in types
        names = [r.name for r in house.rooms]
        assert len(set(names)) == len(names), names


def test_every_room_has_a_door_in_a_shared_wall(houses):
    for house in houses:
        rooms_with_door = set()
        for door in house.doors:
            (r0, c0), (r1, c1) = door.a, door.b
            assert abs(r0 - r1) + abs(c0 - c1) == 1, (house.name, door)
            ra, rb = house.room_of(door.a), house.room_of(door.b)
            assert OUTSIDE not in (ra, rb) and ra != rb, (house.name, door)
            assert not house.wall_between(door.a, door.b)
            rooms_with_door |= {ra, rb}
        assert rooms_with_door == set(range(len(house.rooms))), house.name


def test_some_rooms_have_two_doors_and_kitchens_open_up(houses):
    two_doors = opened = 0
    for house in houses:
        per_room = [0] * len(house.rooms)
        for door in house.doors:
            if door.kind == "door":
                per_room[house.room_of(door.a)] += 1
                per_room[house.room_of(door.b)] += 1
            else:
                types = {house.rooms[house.room_of(door.a)].type, house.rooms[house.room_of(door.b)].type}
                assert types <= {"living_room", "dining_room", "kitchen", "hallway"}, (house.name, types)
                opened += "kitchen" in types or "living_room" in types
        two_doors += any(n >= 2 and house.rooms[i].type != "hallway" for i, n in enumerate(per_room))
    assert two_doors >= 100 and opened >= 50


def test_furniture_never_blocks_doors_and_matches_room_types(houses):
    for house in houses:
        door_cells = {cell for door in house.doors for cell in (door.a, door.b)}
        for cell in door_cells:
            assert house.walkable[cell], (house.name, cell)
        for index, item in enumerate(house.furniture):
            cells = touched(item.footprint)
            assert not door_cells & set(cells), (house.name, item)  # covers no node next to a door
            home = {house.room_of(cell) for cell in cells}
            assert len(home) == 1 and OUTSIDE not in home, (house.name, item)  # never through a wall
            room = house.rooms[home.pop()]
            assert room.type in FURNITURE_BY_NAME[item.kind].rooms, (house.name, item.kind, room.type)
            assert house.furniture_at(index), (house.name, item)  # a robot can stand at it
            kind = FURNITURE_BY_NAME[item.kind]
            x0, y0, x1, y1 = item.footprint
            assert sorted([round(x1 - x0, 4), round(y1 - y0, 4)]) == sorted([kind.width, kind.depth])


def test_rooms_keep_free_connected_nodes_and_get_their_furniture(houses):
    for house in houses:
        kinds_in = [[] for _ in house.rooms]
        for index, item in enumerate(house.furniture):
            kinds_in[house.furniture_room(index)].append(item.kind)
        for i, room in enumerate(house.rooms):
            nodes = house.room_nodes(i)
            free = [n for n in nodes if house.walkable[n]]
            assert len(free) >= max(2, math.ceil(len(nodes) / 2)), (house.name, room.name)
            # The free nodes of a room are connected within the room.
            seen, todo = {free[0]}, [free[0]]
            while todo:
                r, c = todo.pop()
                for dr, dc in DELTAS:
                    nb = (r + dr, c + dc)
                    if nb in free and nb not in seen and house.room_of(nb) == i:
                        seen.add(nb)
                        todo.append(nb)
            assert len(seen) == len(free), (house.name, room.name)
            if room.type in REQUIRED:
                assert REQUIRED[room.type] in kinds_in[i], (house.name, room.name, kinds_in[i])
            assert len(kinds_in[i]) <= 4
            assert len(kinds_in[i]) >= (0 if room.type == "hallway" else 1)


def test_hallways_have_corners(houses):
    bent = 0
    for house in houses:
        for i, room in enumerate(house.rooms):
            if room.type == "hallway":
                nodes = house.room_nodes(i)
                rs, cs = [n[0] for n in nodes], [n[1] for n in nodes]
                bent += len(nodes) < (max(rs) - min(rs) + 1) * (max(cs) - min(cs) + 1)  # not a rectangle
    assert bent >= 30


def test_same_seed_same_house_and_different_seeds_differ(houses):
    again = generate_house(np.random.default_rng(7))
    assert again.to_json() == houses[7].to_json()
    np.random.seed(123)  # the global generator plays no part
    assert envs.generate_house(np.random.default_rng(7)).to_json() == houses[7].to_json()
    assert len({h.to_json() for h in houses}) == len(houses)
    assert len({h.name for h in houses}) == len(houses)
    assert all(h.name.startswith("gen-") and len(h.name) == 12 for h in houses)
    assert generate_house(np.random.default_rng(7), name="mine").name == "mine"


@pytest.mark.parametrize("rooms", range(4, 13))
def test_rooms_argument_is_honoured(rooms):
    for seed in range(3):
        house = generate_house(np.random.default_rng(seed), rooms=rooms)
        assert len(house.rooms) == rooms
        assert house.is_connected()


@pytest.mark.parametrize("layout", LAYOUTS)
def test_layout_argument_is_honoured(layout):
    for seed in range(5):
        house = generate_house(np.random.default_rng(seed), layout=layout, rooms=7, size="house")
        assert house.annotations["generator"]["layout"] == layout
        assert len(house.rooms) == 7 and house.is_connected()


def test_explicit_grid_and_size_presets():
    house = generate_house(np.random.default_rng(1), rows=23, cols=18, rooms=9)
    assert house.grid_shape == (23, 18) and len(house.rooms) == 9
    house = generate_house(np.random.default_rng(1), rows=14, cols=20)
    assert house.grid_shape == (14, 20)
    for seed in range(5):
        rows, cols = generate_house(np.random.default_rng(seed), size="apartment").grid_shape
        assert 8 <= rows <= 11 and 9 <= cols <= 13
        rows, cols = generate_house(np.random.default_rng(seed), size="large").grid_shape
        assert rows >= 25 and cols >= 25


@pytest.mark.parametrize(
    "params, message",
    [
        ({"rooms": 2}, "rooms=2"),
        ({"rooms": 13}, "rooms=13"),
        ({"rows": 3}, "rows=3"),
        ({"cols": 99}, "cols=99"),
        ({"size": "huge"}, "size='huge'"),
        ({"layout": "maze"}, "layout='maze'"),
        ({"size": "apartment", "rooms": 11}, "rooms=11"),
        ({"size": "house", "rows": 10}, "size='house'"),
        ({"rows": 7, "cols": 7, "rooms": 9}, "rooms=9"),
        ({"layout": "openplan", "rooms": 4}, "rooms=4"),
    ],
)
def test_bad_parameters_name_themselves(params, message):
    with pytest.raises(ValueError) as error:
        generate_house(np.random.default_rng(0), **params)
    assert message in str(error.value)


def test_command_line_writes_a_house(tmp_path, capsys):
    out = tmp_path / "house.json"
    assert main(["--seed", "3", "--rooms", "8", "-o", str(out)]) == 0
    printed = capsys.readouterr().out.strip().splitlines()
    assert len(printed) == 1 and "8 rooms" in printed[0] and str(out) in printed[0]
    house = envs.load_house(out)
    assert house.to_json() == generate_house(np.random.default_rng(3), rooms=8).to_json()
