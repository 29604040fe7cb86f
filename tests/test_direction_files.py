"""Direction files: the loader's regions and errors, and the shipped paper directions (Table I
verbatim, the paper's counts, training-only vocabulary, reachability, and the geometry words)."""

from __future__ import annotations

import copy
import json
from collections import Counter

import pytest

from envs.language.direction_files import (
    DirectionFormatError,
    direction_file_path,
    dump_directions,
    load_direction_records,
    load_directions,
    paper_directions_with_metadata,
    parse_direction_records,
    resolve_region,
)
from envs.world.house import House, load_house
from envs.language import tokenize
from tools.paper_build import check_direction

# Table I of the paper, copied from its LaTeX source (house, start, goal, instruction).
TABLE1 = [
    ("paper-house1", "Kids Bedroom", "Bedroom", "Exit the room, turn left and walk through the hall and enter the doorway in front of you"),
    ("paper-house1", "Kitchen", "Couch", "Go out the door, to the opposite corner of the hallway, and go through the door. Then go to the opposite corner of the room."),
    ("paper-house1", "Bathroom", "TV", "Go out the door and forward until you see the plant. Then turn left and go through the door in front of you. Turn left and you should see the tv."),
    ("paper-house2", "Study", "Gym", "Go out the door and turn left. Go forward until you reach a doorway, then turn left. Go forward and through the door in front of you. Go straight through the bedroom and through the door on the far side."),
    ("paper-house2", "Gym", "Kitchen", "Go out the door, straight through the bedroom and out the door on the far side. Continue straight until you hit the wall, then turn right. After the corner of the wall, turn left and go through the door ahead."),
    ("paper-house2", "Hallway", "Gym", "Go out through the bedroom, straight across and through the far door."),
    ("paper-house2", "Couch in Living Room", "Bedroom", "Go out the door and turn right, then right again, then left at the bathroom. Go straight ahead and through the doorway in front of you."),
    ("paper-house2", "Dining Table", "Bathroom", "Go out the door and turn right after the corner of the wall. Go straight ahead and through the door."),
    ("paper-house2", "Bathroom", "TV", "Go out the door and turn right, then forward and through the door ahead of you. Go forward and turn left to reach the tv."),
    ("paper-house2", "Kitchen", "Gym", "Go out the door and straight across the hallway until you reach a doorway, then turn right. Go straight until you reach another doorway, then turn left. Go straight forward until you reach another doorway and go through that one. Go straight across the bedroom and through the door on the far side."),
]
# Where each Table I direction starts and ends (room of the start nodes, room of the goal nodes).
TABLE1_ROOMS = {
    "Kids Bedroom": "kids bedroom", "Kitchen": "kitchen", "Bathroom": "bathroom", "Study": "study", "Gym": "gym",
    "Hallway": "hallway", "Couch in Living Room": "living room", "Dining Table": "dining room",
    "Bedroom": "bedroom", "Couch": "living room", "TV": "living room",
}


@pytest.fixture(scope="module")
def houses():
    return {name: load_house(name) for name in ("paper-house1", "paper-house2")}


@pytest.fixture(scope="module")
def records():
    return paper_directions_with_metadata()


@pytest.fixture(scope="module")
def raw():
    return json.loads(direction_file_path("paper").read_text())["directions"]


def texts(records, role):
    return [d.text for d, meta in records if meta["split_role"] == role]


# ------------------------------------------------------------------------------ the paper data
def test_table1_directions_are_present_verbatim(records, houses):
    by_text = {d.text: (d, meta) for d, meta in records}
    for house, start, goal, text in TABLE1:
        assert text in by_text, text[:50]
        d, meta = by_text[text]
        assert meta["table1"] and meta["split_role"] == "train" and d.house == house
        h = houses[house]
        assert {h.rooms[h.room_of(p[:2])].name for p in d.start_region} == {TABLE1_ROOMS[start]}
        assert {h.rooms[h.room_of(n)].name for n in d.goal} == {TABLE1_ROOMS[goal]}
    assert sum(meta["table1"] for _, meta in records) == 10


def test_the_papers_counts(records):
    roles = Counter(meta["split_role"] for _, meta in records)
    assert roles == {"train": 58, "discarded": 26, "novel": 15}
    assert all(1 <= len(d.steps) <= 5 for d, meta in records if meta["split_role"] == "train")
    assert all(len(d.steps) == 2 for d, meta in records if meta["split_role"] == "novel")
    assert len({d.id for d, _ in records}) == len(records)


def test_protocol_seven_tasks_three_writers_forward_and_reversed(records):
    written = [(d, m) for d, m in records if m["split_role"] != "novel"]
    assert len(written) == 84
    for house in ("paper-house1", "paper-house2"):
        cells = Counter((m["task"], m["writer"], d.id.rsplit("-", 1)[1]) for d, m in written if d.house == house)
        tasks = {t for t, _, _ in cells}
        assert len(tasks) == 7
        assert set(cells) == {(t, w, way) for t in tasks for w in ("w1", "w2", "w3") for way in ("fwd", "rev")}
        assert set(cells.values()) == {1}


def test_discarded_exactly_those_with_a_word_no_other_direction_uses(records):
    written = [(d, m) for d, m in records if m["split_role"] != "novel"]
    tokens = {d.id: set(tokenize(d.text)) for d, _ in written}
    count = Counter(t for ts in tokens.values() for t in ts)
    for d, meta in written:
        unique = {t for t in tokens[d.id] if count[t] == 1}
        assert bool(unique) == (meta["split_role"] == "discarded"), (d.id, unique)
        if unique:
            assert all(repr(t) in meta["why"] for t in unique)


def test_novel_directions_use_only_training_words_and_are_new(records):
    train_words = {t for text in texts(records, "train") for t in tokenize(text)}
    for text in texts(records, "novel"):
        assert set(tokenize(text)) <= train_words, set(tokenize(text)) - train_words
        assert text not in texts(records, "train")
    # the paper's own example of an evaluation direction is among them
    assert "Go out the door and straight across the hallway, then through the door in front of you." in texts(records, "novel")


def test_every_waypoint_is_reachable_in_order_from_every_start_node(records, houses):
    for d, _ in records:
        house = houses[d.house]
        previous = {p[:2] for p in d.start_region}
        for region in d.waypoints:
            dist = house.node_distances(region)
            assert all(dist[n] >= 0 for n in previous), d.id
            previous = region
        assert all(house.walkable[p[:2]] for p in d.start_region)


def test_training_directions_have_enough_start_nodes_and_paper_like_lengths(records, houses):
    from tools.paper_build import route

    lengths = []
    for d, meta in records:
        if meta["split_role"] != "train":
            continue
        starts = {p[:2] for p in d.start_region} - set(d.steps[0].region)
        assert len(starts) >= 8, d.id  # 5-10 training starts and held-out ones
        cache: dict = {}
        for node in sorted(starts)[::3]:
            lengths.append(sum(len(leg) for leg in route(houses[d.house], (*node, 0), d.waypoints, cache)))
    assert 5 <= min(lengths) and max(lengths) <= 33  # the paper: 7 to 29 actions, mean 17.4
    assert 15 <= sum(lengths) / len(lengths) <= 22


def test_geometry_words_hold_from_every_start_pose(records, raw, houses):
    # Each step's "turns" is the L/R sequence of every shortest path of its leg (from every start
    # pose) and matches the step's left/right words; "sees" holds where it says.
    assert len(raw) == len(records)
    problems = []
    for (d, _), entry in zip(records, raw):
        problems += [f"{d.id}: {p}" for p in check_direction(houses[d.house], entry, d)]
    assert problems == []
    annotated = sum("turns" in step for entry in raw for step in entry["steps"])
    assert annotated >= 200  # most steps make a checked claim
    assert sum("sees" in step for entry in raw for step in entry["steps"]) >= 5


def test_geometry_check_catches_a_wrong_turn(records, raw, houses):
    # "turn left" in Table I's kids-bedroom direction: claiming a right turn must be caught, and a
    # left/right word without a turns annotation too.
    index = next(i for i, (d, _) in enumerate(records) if d.id == "h1-t1-w1-fwd")
    d, entry = records[index][0], copy.deepcopy(raw[index])
    house = houses[d.house]
    assert check_direction(house, entry, d) == []
    entry["steps"][1]["turns"] = "R"
    assert any("turns 'R' but its text has ['L']" in p for p in check_direction(house, entry, d))
    entry["steps"][1]["text"] = "turn right and walk through the hall"
    assert any("leg from (11, 7, 1) turns ['L'], annotated 'R'" in p for p in check_direction(house, entry, d))
    del entry["steps"][1]["turns"]
    assert any("says left/right but has no turns" in p for p in check_direction(house, entry, d))


def test_restricted_start_headings_are_kept(houses):
    data = {"schema_version": 1, "house": "paper-house2", "directions": [
        {"id": "x", "start": {"nodes": [[4, 10]], "headings": [0]},
         "steps": [{"text": "Go straight through the door in front of you.", "region": {"room": "living room"}, "turns": ""}]}]}
    (d, meta), = parse_direction_records(data, houses)
    assert d.start_region == ((4, 10, 0),) and meta["split_role"] == "train" and meta["table1"] is False
    assert check_direction(houses["paper-house2"], data["directions"][0], d) == []


# ------------------------------------------------------------------------------------ regions
def test_regions_resolve_to_walkable_nodes(houses):
    h1, h2 = houses["paper-house1"], houses["paper-house2"]
    kids = resolve_region(h1, {"room": "kids bedroom"})
    assert kids == frozenset(n for n in h1.room_nodes("kids bedroom") if h1.walkable[n]) and (9, 0) not in kids  # the bed
    assert resolve_region(h1, {"room": "hallway", "rows": [5, 6], "cols": [7, 7]}) == {(5, 7), (6, 7)}
    assert resolve_region(h1, {"room": "H", "rows": [16, 16]}) == {(16, 7), (16, 8), (16, 9)}  # a room key works too
    assert resolve_region(h1, {"at": "plant", "room": "hallway"}) == {(14, 7), (15, 7), (15, 8), (16, 7)}
    plants = [i for i, f in enumerate(h1.furniture) if f.kind == "plant"]
    assert resolve_region(h1, {"at": "plant", "index": 1}) == frozenset(h1.furniture_at(plants[1]))
    assert resolve_region(h2, {"door": ["bedroom", "gym"]}) == {(4, 3), (4, 4)}
    assert resolve_region(h2, {"door": ["bedroom", "gym"], "side": "gym"}) == {(4, 3)}
    assert resolve_region(h2, {"any": [{"nodes": [[4, 9]]}, {"door": ["bedroom", "hallway"]}]}) == {(4, 8), (4, 9)}


@pytest.mark.parametrize(
    "spec, message",
    [
        ({"room": "kichen"}, "region: room 'kichen' not in house paper-house1 (rooms: bedroom, laundry, kitchen,"),
        ({"at": "sofa"}, "region.at: no furniture of kind 'sofa' in house paper-house1 (kinds: "),
        ({"at": "plant"}, "house paper-house1 has 3 plant (in dining room, hallway, living room); say which"),
        ({"at": "plant", "index": 3}, "region.index: expected 0..2"),
        ({"door": ["kitchen", "bathroom"]}, "region.door: house paper-house1 has no door between 'kitchen' and 'bathroom'"),
        ({"nodes": [[9, 0]]}, "region.nodes[0]: node [9, 0] of house paper-house1 is not walkable (covered by a bed)"),
        ({"nodes": [[30, 0]]}, "region.nodes[0]: node [30, 0] is outside the 23x18 grid"),
        ({"room": "hallway", "rows": [0, 3]}, 'region: {"room": "hallway", "rows": [0, 3]} resolves to no walkable node'),
        ({"room": "hallway", "rows": [3, 1]}, "region.rows: expected [first, last]"),
        ({"rooms": "hallway"}, "region: a region needs exactly one of room, at, door, nodes, any; got keys ['rooms']"),
        ({"room": "hallway", "nodes": [[5, 7]]}, "region: unknown key(s) ['room'] in a 'nodes' region"),
        ({"door": ["kitchen", "hallway"], "sides": "kitchen"}, "unknown key(s) ['sides'] in a 'door' region"),
        ("kitchen", "region: expected a region object"),
    ],
)
def test_bad_region_specs_are_named(houses, spec, message):
    with pytest.raises(DirectionFormatError) as error:
        resolve_region(houses["paper-house1"], spec, "region")
    assert message in str(error.value)


# ------------------------------------------------------------------------------ file errors
GOOD = {
    "schema_version": 1,
    "house": "paper-house1",
    "directions": [
        {"id": "ok", "task": "t1", "writer": "w1", "split_role": "train", "table1": False,
         "start": {"room": "kids bedroom"},
         "steps": [{"text": "Exit the room,", "region": {"nodes": [[11, 7]]}},
                   {"text": "turn left.", "region": {"nodes": [[10, 7]]}, "turns": "L"}]},
        {"id": "h1-t3-w2-fwd", "task": "t3", "writer": "w2", "split_role": "train", "table1": False,
         "start": {"room": "bathroom", "headings": "any"},
         "steps": [{"text": "Go out the door", "region": {"door": ["bathroom", "hallway"], "side": "hallway"}},
                   {"text": "and into the kitchen.", "region": {"room": "kitchen"}}]},
    ],
}


def write(tmp_path, data):
    path = tmp_path / "mine.json"
    path.write_text(json.dumps(data))
    return path


def test_a_good_file_loads_and_round_trips(tmp_path):
    path = write(tmp_path, GOOD)
    directions = load_directions(path)
    assert [d.id for d in directions] == ["ok", "h1-t3-w2-fwd"]
    assert directions[0].text == "Exit the room, turn left." and directions[0].house == "paper-house1"
    assert directions[1].steps[0].region == {(15, 9)}
    # headings "any": every start node of the bathroom with each of the 4 headings
    nodes = {pose[:2] for pose in directions[1].start_region}
    assert len(nodes) > 1 and len(directions[1].start_region) == 4 * len(nodes)
    assert {pose[2] for pose in directions[1].start_region} == {0, 1, 2, 3}
    again = json.loads(dump_directions(GOOD))
    assert again == GOOD
    assert load_direction_records(path)[1][1] == {"id": "h1-t3-w2-fwd", "house": "paper-house1", "task": "t3",
                                                  "writer": "w2", "split_role": "train", "table1": False, "why": "",
                                                  "steps": 2}


def patched(path_in_entry, value, index=1):
    data = copy.deepcopy(GOOD)
    target = data["directions"][index]
    *keys, last = path_in_entry
    for key in keys:
        target = target[key]
    if value is KeyError:
        del target[last]
    else:
        target[last] = value
    return data


@pytest.mark.parametrize(
    "data, message",
    [
        (patched(["steps", 1, "region"], {"room": "kichen"}),
         "directions[1] (id h1-t3-w2-fwd): steps[1].region: room 'kichen' not in house paper-house1 (rooms: bedroom,"),
        (patched(["steps", 1, "region"], {"at": "sofa"}),
         "directions[1] (id h1-t3-w2-fwd): steps[1].region.at: no furniture of kind 'sofa' in house paper-house1"),
        (patched(["house"], "paper-house9"), "directions[1] (id h1-t3-w2-fwd).house: unknown house 'paper-house9'"),
        (patched(["start"], {"nodes": [[9, 0]]}),
         "directions[1] (id h1-t3-w2-fwd): start.nodes[0]: node [9, 0] of house paper-house1 is not walkable (covered by a bed)"),
        (patched(["start", "headings"], [4]), "directions[1] (id h1-t3-w2-fwd): start.headings: expected \"any\" or a list of headings 0-3"),
        (patched(["steps", 0, "text"], "Go out the door "), "steps[0].text: no leading, trailing or double spaces"),
        (patched(["steps", 0, "region"], KeyError), "directions[1] (id h1-t3-w2-fwd): steps[0].region: missing"),
        (patched(["steps", 0, "turns"], "left"), "steps[0].turns: expected a string of L and R"),
        (patched(["steps", 0, "sees"], {"kind": "plant", "when": "later"}), "steps[0].sees: expected"),
        (patched(["steps", 0, "regoin"], {"room": "hallway"}), "steps[0]: unknown key(s) ['regoin']"),
        (patched(["steps"], []), "directions[1] (id h1-t3-w2-fwd).steps: expected a non-empty list of steps"),
        (patched(["split_role"], "test"), "directions[1] (id h1-t3-w2-fwd).split_role: expected one of train, novel, discarded"),
        (patched(["split_role"], "discarded"), "directions[1] (id h1-t3-w2-fwd).why: a discarded direction needs a non-empty \"why\""),
        (patched(["table1"], "yes"), ".table1: expected true or false"),
        (patched(["id"], "ok"), "directions[1] (id ok): id 'ok' is already used by directions[0]"),
        (patched(["tsak"], "t3"), "directions[1] (id h1-t3-w2-fwd): unknown key(s) ['tsak']"),
        ({**GOOD, "schema_version": 2}, "schema_version: expected 1, got 2"),
    ],
)
def test_malformed_files_name_the_entry_and_the_problem(tmp_path, data, message):
    path = write(tmp_path, data)
    with pytest.raises(DirectionFormatError) as error:
        load_directions(path)
    assert str(error.value).startswith(f"{path}: ")
    assert message in str(error.value)


def test_unreachable_waypoint_is_refused(tmp_path):
    # two rooms with no door between them: the second waypoint cannot be reached from the first
    tiny = House.from_dict({"schema_version": 1, "name": "tiny", "grid_shape": [2, 4],
                            "rooms": [{"key": "A", "name": "kitchen", "type": "kitchen"},
                                      {"key": "B", "name": "study", "type": "study"}],
                            "room_map": ["AABB", "AABB"]})
    data = {"schema_version": 1, "house": "tiny", "directions": [
        {"id": "cut", "start": {"room": "kitchen"},
         "steps": [{"text": "Go to the corner.", "region": {"nodes": [[0, 0]]}},
                   {"text": "Go into the study.", "region": {"room": "study"}}]}]}
    with pytest.raises(DirectionFormatError) as error:
        load_directions(write(tmp_path, data), houses={"tiny": tiny})
    assert "directions[0] (id cut): steps[1].region: unreachable from steps[0] node(s) [[0, 0]]" in str(error.value)
    data["directions"][0]["steps"] = [{"text": "Go into the study.", "region": {"room": "study"}}]
    with pytest.raises(DirectionFormatError, match=r"steps\[0\].region: unreachable from start node\(s\) \[\[0, 0\], \[0, 1\]"):
        load_directions(write(tmp_path, data), houses={"tiny": tiny})
    with pytest.raises(DirectionFormatError, match=r"unknown house 'tiny' \(houses: paper-house1\)"):
        load_directions(write(tmp_path, data), houses={"paper-house1": load_house("paper-house1")})


def test_not_json_and_unknown_shipped_name(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text("{")
    with pytest.raises(DirectionFormatError, match="broken.json: not valid JSON"):
        load_directions(path)
    with pytest.raises(FileNotFoundError, match="no shipped direction file 'papr' \\(shipped: paper\\)"):
        load_directions("papr")


def test_a_direction_file_that_is_not_utf8_or_is_nested_too_deeply_is_a_format_error(tmp_path):
    from envs.language.direction_files import load_direction_records

    (tmp_path / "bytes.json").write_bytes(b'{"directions": "\xff"}')
    (tmp_path / "deep.json").write_text("[" * 5000 + "]" * 5000)
    with pytest.raises(DirectionFormatError, match=r"bytes.json: not UTF-8 text \(byte 16: invalid start byte\)"):
        load_direction_records(tmp_path / "bytes.json")
    with pytest.raises(DirectionFormatError, match="deep.json: nested too deeply to be a direction file"):
        load_direction_records(tmp_path / "deep.json")
