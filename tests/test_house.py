"""The house model: walls, doors, walkability, JSON round trip and format errors."""

from __future__ import annotations

import json

import pytest

from envs.world.house import House, HouseFormatError

TINY = {
    "schema_version": 1,
    "name": "tiny",
    "grid_shape": [3, 5],
    "rooms": [{"key": "A", "name": "kitchen", "type": "kitchen"}, {"key": "B", "name": "hall", "type": "hallway"}],
    "room_map": ["AAB..", "AAB..", "AABBB"],
    "doors": [{"cells": [[1, 1], [1, 2]]}],
    "furniture": [{"kind": "fridge", "footprint": [0, 0, 0.8, 0.7], "height": 1.9}],
}


def test_walls_doors_and_walkability():
    house = House.from_dict(TINY)
    assert house.grid_shape == (3, 5)
    assert house.wall_between((0, 1), (0, 2))  # different rooms, no door
    assert not house.wall_between((1, 1), (1, 2))  # the door
    assert not house.wall_between((2, 2), (2, 3))  # same room
    assert house.wall_between((1, 2), (1, 3))  # room next to outside
    assert not house.walkable[0, 0]  # the fridge covers the node's centre
    assert house.neighbours((1, 1)) == [(0, 1), (1, 2), (2, 1), (1, 0)]
    assert house.neighbours((0, 1)) == [(1, 1)]  # west is the fridge, east a wall
    assert house.furniture_at(0) == ((0, 1), (1, 0))
    assert house.is_connected()
    assert house.lintel_segments.tolist() == [[2.0, 1.0, 2.0, 2.0]]


def test_json_round_trip_is_exact():
    house = House.from_dict(TINY)
    again = House.from_json(house.to_json())
    assert again.to_json() == house.to_json()
    assert (again.blocked == house.blocked).all()


@pytest.mark.parametrize(
    "patch, message",
    [
        ({"schema_version": 9}, "schema_version: expected 1, got 9"),
        ({"rooms": [{"key": "A", "name": "k", "type": "kichen"}]}, "rooms[0].type: unknown room type 'kichen'"),
        ({"room_map": ["AAB..", "AAB.."]}, "room_map: expected 3 rows"),
        ({"room_map": ["AAB..", "AXB..", "AABBB"]}, "room_map[1][1]: unknown room key 'X'"),
        ({"doors": [{"cells": [[0, 0], [0, 1]]}]}, "doors[0].cells: both cells are in room 'kitchen'"),
        ({"doors": [{"cells": [[0, 0], [1, 1]]}]}, "doors[0].cells: cells [0, 0] and [1, 1] are not 4-neighbours"),
        ({"furniture": [{"kind": "sofa", "footprint": [0, 0, 1, 1]}]}, "furniture[0].kind: unknown furniture kind 'sofa'"),
        ({"furniture": [{"kind": "couch", "footprint": [0, 0, 9, 1]}]}, "furniture[0].footprint"),
        # sizes and types are checked before anything is allocated or iterated
        ({"grid_shape": [3, 10**10]}, "grid_shape: [3, 10000000000] is larger than 512 x 512 nodes"),
        ({"grid_shape": [3, 1e10]}, "grid_shape: expected [rows, cols] of positive integers"),
        ({"grid_shape": [True, 5]}, "grid_shape: expected [rows, cols] of positive integers"),
        ({"walls": 5}, "walls: expected a list, got int 5"),
        ({"doors": {"cells": []}}, "doors: expected a list, got dict"),
        ({"furniture": [{"kind": "couch", "footprint": [0, 0, 1, 1], "at": 3}]}, "furniture[0].at: expected a list"),
    ],
)
def test_malformed_files_name_the_field(patch, message):
    with pytest.raises(HouseFormatError) as error:
        House.from_json(json.dumps({**TINY, **patch}), source="bad.json")
    assert f"bad.json: {message}" in str(error.value)


def test_generated_houses_load_by_the_name_their_splits_give_them():
    from envs.tasks.splits import generated_houses
    from envs.world.house import load_house
    from envs.tasks.splits import load_split

    names = generated_houses()
    unseen = load_split("gen-unseen-v0")  # not the table's first generated split: the lookup goes past it
    assert {name: names[name] for name in unseen.houses} == {name: "gen-unseen-v0" for name in unseen.houses}
    assert set(load_split("gen-train-v0").houses) <= set(names)
    name = sorted(unseen.houses)[-1]
    assert load_house(name) is unseen.houses[name]  # the split's own frozen copy, not a regenerated one
    with pytest.raises(KeyError) as error:
        load_house("gen-unseen-house99")
    message = str(error.value.args[0])
    assert "unknown house 'gen-unseen-house99'" in message and "paper-house1, paper-house2" in message
    assert "gen-train-house0..7" in message and "gen-unseen-house0..3" in message


def test_every_split_that_holds_a_generated_house_by_name_holds_the_same_house():
    """``load_house(name)`` returns the first split's copy; that is only sound if no two splits of
    the table give one name to different houses (two generating rows with one name prefix would)."""
    from envs.world.house import shipped_houses
    from envs.tasks.splits import list_splits, load_split

    seen: dict[str, tuple[str, str]] = {}
    for split in list_splits():
        for name, house in load_split(split).houses.items():
            text = house.to_json()
            first = seen.setdefault(name, (split, text))
            assert first[1] == text, f"{split} and {first[0]} give the name {name!r} to different houses"
    assert {"gen-train-house0", "gen-unseen-house3"} <= set(seen) and set(shipped_houses()) <= set(seen)


def test_a_house_file_that_is_not_utf8_or_is_nested_too_deeply_is_a_format_error(tmp_path):
    from envs.world.house import load_house

    (tmp_path / "bytes.json").write_bytes(b'{"name": "\xff\xfe"}')
    (tmp_path / "deep.json").write_text("[" * 5000 + "]" * 5000)
    with pytest.raises(HouseFormatError, match=r"bytes.json: not UTF-8 text \(byte 10: invalid start byte\)"):
        load_house(tmp_path / "bytes.json")
    with pytest.raises(HouseFormatError, match="deep.json: nested too deeply to be a house file"):
        load_house(tmp_path / "deep.json")
