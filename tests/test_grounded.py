"""The grounded direction generator: every phrase is checked against its route and its house.

The checks below re-derive each claim from the house's primitives (walls, doors, furniture_at, the
renderer's visible_furniture), not from the generator's own helpers, so a wrong claim fails here.
"""

from __future__ import annotations

import re
import time

import numpy as np
import pytest

from envs.world.house import DELTAS, OUTSIDE, House
from envs.language.grounded import (
    LEXICON,
    LEXICON_WORDS,
    ORDINALS,
    clause_candidates,
    generate_annotated,
    generate_directions,
    plan_route,
    start_options,
    surface_forms,
)

# A hallway (row 3) with a study at its west end (one door), two rooms north and two south of it.
# Leaving the study and turning left (east), the lefts are the bedroom (col 4) and the bathroom (col 7).
CORRIDOR = {
    "schema_version": 1,
    "name": "corridor",
    "grid_shape": [7, 9],
    "rooms": [
        {"key": "S", "name": "study", "type": "study"},
        {"key": "A", "name": "bedroom", "type": "bedroom"},
        {"key": "B", "name": "bathroom", "type": "bathroom"},
        {"key": "H", "name": "hall", "type": "hallway"},
        {"key": "C", "name": "kids", "type": "kids_bedroom"},
        {"key": "K", "name": "kitchen", "type": "kitchen"},
    ],
    "room_map": ["SSSAAABBB", "SSSAAABBB", "SSSAAABBB", "HHHHHHHHH", "CCCCKKKKK", "CCCCKKKKK", "CCCCKKKKK"],
    "doors": [
        {"cells": [[2, 1], [3, 1]]},
        {"cells": [[2, 4], [3, 4]]},
        {"cells": [[2, 7], [3, 7]]},
        {"cells": [[3, 2], [4, 2]]},
        {"cells": [[3, 6], [4, 6]]},
    ],
    "furniture": [
        {"kind": "plant", "footprint": [8.1, 0.1, 8.6, 0.6]},
        {"kind": "bed", "footprint": [3.0, 0.0, 4.6, 1.0]},
        {"kind": "toilet", "footprint": [8.2, 2.2, 8.9, 2.9]},
        {"kind": "fridge", "footprint": [8.1, 6.2, 8.9, 6.9]},
        {"kind": "desk", "footprint": [0.0, 0.0, 1.4, 0.7]},
        {"kind": "toy_box", "footprint": [0.0, 6.4, 0.8, 6.9]},
    ],
}
# A study whose door opens onto an L-shaped hallway: east to the wall, the wall on the right ends at
# col 3 (a corner), then south through a door into the kitchen.
ELBOW = {
    "schema_version": 1,
    "name": "elbow",
    "grid_shape": [5, 6],
    "rooms": [
        {"key": "S", "name": "study", "type": "study"},
        {"key": "H", "name": "hall", "type": "hallway"},
        {"key": "K", "name": "kitchen", "type": "kitchen"},
    ],
    "room_map": ["SSS...", "HHHH..", "...H..", "..KKKK", "..KKKK"],
    "doors": [{"cells": [[0, 0], [1, 0]]}, {"cells": [[2, 3], [3, 3]]}],
    "furniture": [{"kind": "stove", "footprint": [5.1, 4.1, 5.9, 4.9]}],
}


def _views():
    return pytest.importorskip("envs.world.views")


# ------------------------------------------------------------------------ independent checks
def _add(node, heading):
    dr, dc = DELTAS[heading % 4]
    return (node[0] + dr, node[1] + dc)


def _side_open(house: House, node, heading) -> bool:
    nb = _add(node, heading)
    return house.room_of(nb) != OUTSIDE and not house.wall_between(node, nb)


def _door(house: House, a, b):
    return house.door_edges.get((a, b) if a <= b else (b, a))


def _moves(segment):
    """(node, heading) after each forward move of a pose segment, and the turns (index, delta)."""
    out, turns = [], []
    for p, q in zip(segment, segment[1:]):
        if p[:2] == q[:2]:
            turns.append((len(out), (q[2] - p[2]) % 4))
        else:
            out.append(q)
    return out, turns


def _side_word(delta: int) -> str:
    return {3: "left", 1: "right", -1: "left"}[delta]


def _check_segment_is_walkable(house: House, segment):
    for p, q in zip(segment, segment[1:]):
        if p[:2] == q[:2]:
            assert (q[2] - p[2]) % 4 in (1, 3), f"in-place change {p}->{q} is not one turn"
        else:
            assert p[2] == q[2] and _add(p[:2], p[2]) == q[:2], f"move {p}->{q} is not forward"
            assert not house.blocked[p[0], p[1], p[2]], f"move {p}->{q} is blocked"


def check_direction(house: House, direction, plans, camera=None) -> set[str]:
    """Assert every claim of a generated direction; returns the phrase kinds seen."""
    views = None
    try:
        from envs.world import views
    except ImportError:
        pass
    assert direction.text == " ".join(p.text for p in plans)
    assert tuple(s.text for s in direction.steps) == tuple(p.text for p in plans)
    assert tuple(s.region for s in direction.steps) == tuple(p.region for p in plans)
    route: list = []
    for plan in plans:
        seg = plan.segment
        route.extend(seg if not route else seg[1:])
    _check_segment_is_walkable(house, route)
    # Waypoints: non-empty, walkable, reached in order along the route, never already held.
    prev_end = None
    ends = []
    for k, plan in enumerate(plans):
        assert plan.region and all(house.walkable[n] for n in plan.region)
        end = plan.end_pose
        assert end[:2] in plan.region
        if prev_end is not None:
            assert prev_end[:2] not in plan.region, f"step {k} is complete where step {k - 1} ends"
        prev_end = end
        idx = max(i for i, p in enumerate(route) if p == end)
        ends.append(idx)
    assert ends == sorted(ends) and len(set(ends)) == len(ends)
    assert route[-1] == plans[-1].end_pose
    # The start region: every pose can carry out the first phrase.
    first = plans[0].clauses[0]
    assert first.start == -1
    inside, outside = first.door
    assert route[0][:2] == outside and _door(house, inside, outside) is not None
    start_room = house.room_of(inside)
    for (r, c, h) in direction.start_region:
        assert house.walkable[r, c] and house.room_of((r, c)) == start_room
        assert (r, c) not in plans[0].region
    if first.kind == "exit":
        exits = [e for e in house.door_edges if start_room in (house.room_of(e[0]), house.room_of(e[1]))]
        assert len(exits) == 1, "exit the room: the start room must have one way out"
        assert len({p[2] for p in direction.start_region}) == 4
    else:  # facing a door: after the said turn, straight ahead through it
        assert first.kind in ("through_door", "enter")
        for (r, c, h) in direction.start_region:
            heading = (h + first.turn) % 4
            node = (r, c)
            while node != inside:
                assert not house.blocked[node[0], node[1], heading], f"start {(r, c, h)} does not face the door"
                node = _add(node, heading)
            assert _add(inside, heading) == outside
    kinds: set[str] = set()
    for plan in plans:
        for clause in plan.clauses:
            kinds.add(clause.kind)
            _check_clause(house, clause, route, views, camera)
            words = clause.text.split()
            if clause.turn:
                assert "left" in words or "right" in words
        if plan.sees:
            assert views is not None
            seen = views.visible_furniture(house, [plan.end_pose], *([camera] if camera else []))[0]
            assert plan.sees in {house.furniture[i].kind for i in seen}, f"{plan.text!r}: no {plan.sees} in view"
            assert plan.sees.replace("_", " ") in plan.text
    return kinds


def _check_clause(house: House, clause, route, views, camera) -> None:
    seg = clause.segment
    text = clause.text
    kind = clause.kind
    if clause.start == -1:
        return  # checked with the start region
    moves, turns = _moves(seg)
    node0 = seg[0][:2]
    # The leading turn is the heading change at the clause's first node.
    if clause.turn:
        assert turns and turns[0][0] == 0, f"{text!r}: no turn at its start"
        assert turns[0][1] == clause.turn % 4
        assert re.search(rf"\b(turn|take a|go|walk|head|then) {_side_word(clause.turn)}\b", text)
    else:
        assert not turns or turns[0][0] > 0, f"{text!r}: an unsaid turn at its start"
    heading = seg[1][2] if clause.turn else seg[0][2]
    run = [node0]
    for *n, h in moves:  # the straight run after the leading turn
        n = tuple(n)
        if h != heading:
            break
        run.append(n)
    end = seg[-1]
    if kind in ("turn", "turn_again"):
        assert len(moves) == 1 and re.search(rf"\b{_side_word(clause.turn)}\b", text)
    if kind in ("ordinal", "corner_turn", "landmark_turn"):
        # The route runs straight from the start, turns once (the said side) and moves one node.
        assert len(turns) == 1 + bool(clause.turn) and len(moves) == len(run)
        assert turns[-1][1] == clause.end_turn % 4
        assert re.search(rf"\b{_side_word(clause.end_turn)}\b", text)
        turn_node = run[-1]
        side = (heading + clause.end_turn) % 4
        assert end[:2] == _add(turn_node, side)
        if kind == "ordinal":
            opened = [_side_open(house, n, side) for n in run]
            # Openings ahead: maximal runs of open side edges after the start node; the start node's
            # own opening (the door behind) is not counted and must not continue ahead.
            assert not (opened[0] and opened[1])
            passed, prev = 0, False
            for flag in opened[1:-1]:
                if flag and not prev:
                    passed += 1
                prev = flag
            starts_new = not opened[-2] or len(run) == 2
            ordinal_seen = passed + (1 if starts_new else 0)
            assert opened[-1] and ordinal_seen == clause.ordinal, f"{text!r}: turn is at opening {ordinal_seen}"
            assert ORDINALS[clause.ordinal - 1] in text.split()
            if re.search(r"\bdoor(way)?\b", text):  # "the second door on the left" counts doors only
                for a in range(1, len(run)):
                    if opened[a]:
                        door = _door(house, run[a], _add(run[a], side))
                        assert door is not None and door.kind == "door", f"{text!r}: an opening that is no door"
                        assert a == 1 or not opened[a - 1], f"{text!r}: an opening wider than one door"
        if kind == "corner_turn":
            assert all(not _side_open(house, n, side) for n in run[1:-1]) and len(run) >= 3
            assert _side_open(house, turn_node, side) and _door(house, turn_node, _add(turn_node, side)) is None
            assert "corner of the wall" in text
        if kind == "landmark_turn":
            ats = [set(house.furniture_at(i)) for i, f in enumerate(house.furniture) if f.kind == clause.thing]
            assert any(turn_node in at for at in ats)
    if kind in ("through_door", "through_that", "enter", "across", "across_into"):
        assert not turns or (clause.turn and len(turns) == 1), f"{text!r}: the door is not straight ahead"
        crossed = [i for i, (a, b) in enumerate(zip(run, run[1:])) if _door(house, a, b)]
        assert crossed == [len(run) - 2], f"{text!r}: crosses doors at {crossed}, not just at its end"
        door = _door(house, run[-2], run[-1])
        if kind in ("through_door", "through_that", "across"):
            assert door.kind == "door"
        if kind in ("enter", "across_into"):
            assert clause.room.replace("_", " ") in text
            assert house.rooms[house.room_of(run[-1])].type == clause.room or kind == "across_into"
        if kind in ("across", "across_into"):
            assert clause.turn == 0
            here = house.room_of(node0)
            assert all(house.room_of(n) == here for n in run[:-1])
            before = [p for p in route if p[:2] == node0][0]
            i0 = route.index(before)
            # The room was entered through a door at the clause's start (or it is the first node).
            assert i0 == 0 or house.room_of(route[i0 - 1][:2]) != here or _door(house, route[i0 - 1][:2], node0)
    if kind == "across_only":
        assert not turns and _door(house, run[-1], _add(run[-1], heading)) is not None
    if kind == "until_wall":
        assert end[:2] == run[-1] and len(run) >= 2
        assert house.wall_between(end[:2], _add(end[:2], end[2])), f"{text!r}: no wall ahead of {end}"
        assert "wall" in text.split()
    if kind in ("until_doorway", "until_another_doorway"):
        assert end[:2] == run[-1] and len(run) >= 2
        def has_doorway(n, h):
            return any((d := _door(house, n, _add(n, h + s))) is not None and d.kind == "door" for s in (-1, 0, 1))
        assert has_doorway(end[:2], end[2]), f"{text!r}: no doorway at {end}"
        assert not any(has_doorway(n, heading) for n in run[1:-1]), f"{text!r}: an earlier doorway was passed"
    if kind == "until_see":
        assert views is not None and end[:2] == run[-1]
        poses = [(*node0, heading)] + [(*n, heading) for n in run[1:]]
        seen = views.visible_furniture(house, poses, *([camera] if camera else []))
        kinds_seen = [{house.furniture[i].kind for i in s} for s in seen]
        assert clause.thing in kinds_seen[-1], f"{text!r}: {clause.thing} not in view at {end}"
        assert all(clause.thing not in k for k in kinds_seen[:-1]), f"{text!r}: {clause.thing} seen earlier"
        assert clause.thing.replace("_", " ") in text
    if kind == "to_thing":
        ats = [frozenset(house.furniture_at(i)) for i, f in enumerate(house.furniture) if f.kind == clause.thing]
        assert clause.region in ats and end[:2] in clause.region
        assert clause.thing.replace("_", " ") in text
    if kind == "corner":
        room = house.room_of(node0)
        corners = [n for n in house.room_nodes(room)
                   if (house.wall_between(n, _add(n, 0)) or house.wall_between(n, _add(n, 2)))
                   and (house.wall_between(n, _add(n, 1)) or house.wall_between(n, _add(n, 3)))]
        near = [c for c in corners if all(max(abs(c[0] - n[0]), abs(c[1] - n[1])) <= 1 for n in clause.region)]
        assert near, f"{text!r}: region {sorted(clause.region)} is not at a corner"
        def dist(c):
            return abs(c[0] - node0[0]) + abs(c[1] - node0[1])
        far = max(near, key=dist)
        assert all(dist(c) < dist(far) for c in corners if c != far), f"{text!r}: not the opposite corner"
        assert "corner" in text.split()


def _run_all(house, n, seed, steps=(1, 5), lexicon=None):
    rng = np.random.default_rng(seed)
    out = generate_annotated(house, rng, n, steps=steps, lexicon=lexicon)
    kinds = set()
    for direction, plans in out:
        kinds |= check_direction(house, direction, plans)
    return out, kinds


# --------------------------------------------------------------------------------- unit tests
def test_route_and_second_left_in_the_corridor():
    house = House.from_dict(CORRIDOR)
    # From just outside the study (facing south), the fewest-actions route into the bathroom.
    route = plan_route(house, (3, 1, 2), frozenset({(2, 7)}))
    assert route.nodes == ((3, 1), (3, 2), (3, 3), (3, 4), (3, 5), (3, 6), (3, 7), (2, 7))
    assert route.turn_at(0) == -1 and route.turn_at(6) == -1
    from envs.language.grounded import _Context, Goal, _Draft, beyond

    ctx = _Context(house, route, Goal("room", 1, frozenset(house.room_nodes("bathroom"))), beyond(house, (2, 7)),
                   None, frozenset({0, 7}))
    cands = clause_candidates(ctx, 0, [_Draft("exit", 0, frozenset({(3, 1)}))])
    ordinal = [c for c in cands if c.kind == "ordinal"]
    assert len(ordinal) == 1
    assert (ordinal[0].turn, ordinal[0].end_turn, ordinal[0].ordinal) == (-1, -1, 2)
    # It ends the route, on entering the bathroom: its region is the goal's.
    assert ordinal[0].region == beyond(house, (2, 7)) and ordinal[0].end == 7
    # The first doorway on the way is the kids' room on the right, which the route passes: no
    # "until you reach a doorway" here (it would stop at the wrong one).
    assert not [c for c in cands if c.kind.startswith("until_doorway")]
    assert [c.kind for c in cands if c.end == 1] == ["turn"]


def test_wall_and_corner_of_the_wall_in_the_elbow():
    house = House.from_dict(ELBOW)
    route = plan_route(house, (1, 0, 2), frozenset(house.room_nodes("kitchen")))
    assert route.nodes == ((1, 0), (1, 1), (1, 2), (1, 3), (2, 3), (3, 3))
    from envs.language.grounded import _Context, Goal, _Draft, beyond

    ctx = _Context(house, route, Goal("room", 2, frozenset(house.room_nodes("kitchen"))), beyond(house, (3, 3)),
                   None, frozenset({0, 5}))
    cands = {c.kind: c for c in clause_candidates(ctx, 0, [_Draft("exit", 0, frozenset({(1, 0)}))])}
    assert cands["until_wall"].end == 3 and cands["until_wall"].turn == -1
    assert cands["corner_turn"].end == 4 and cands["corner_turn"].end_turn == 1
    assert cands["ordinal"].ordinal == 1 and cands["ordinal"].end_turn == 1
    # From the corner node, the door to the kitchen is straight ahead after turning right.
    after = {c.kind: c for c in clause_candidates(ctx, 3, [cands["until_wall"]])}
    assert after["through_door"].end == 5 and after["through_door"].turn == 1
    assert after["enter"].room == "kitchen"


def test_start_options_exit_and_facing():
    house = House.from_dict(CORRIDOR)
    starts = start_options(house)
    exits = [s for s in starts if s.kind == "exit"]
    # Every room but the hallway has exactly one door.
    assert sorted(house.rooms[s.room].name for s in exits) == ["bathroom", "bedroom", "kids", "kitchen", "study"]
    facing = [s for s in starts if s.kind == "facing" and house.rooms[s.room].name == "hall" and s.turn == 0]
    # In the 1-wide hallway, each door is faced only from the node in front of it.
    expected = [((3, 1, 0),), ((3, 4, 0),), ((3, 7, 0),), ((3, 2, 2),), ((3, 6, 2),)]
    assert sorted(s.poses for s in facing) == sorted(expected)


# ------------------------------------------------------------------------ whole-direction checks
@pytest.mark.parametrize("spec", [CORRIDOR, ELBOW])
def test_every_phrase_is_true_in_small_houses(spec):
    house = House.from_dict(spec)
    _, kinds = _run_all(house, 40, seed=1)
    assert {"exit", "turn"} <= kinds


def test_every_phrase_is_true_in_generated_houses():
    envs = pytest.importorskip("envs")
    pytest.importorskip("envs.world.generate")
    kinds: set[str] = set()
    for seed in range(6):
        house = envs.generate_house(np.random.default_rng(seed))
        _, got = _run_all(house, 25, seed=seed)
        kinds |= got
    expected = {"exit", "turn", "ordinal", "through_door", "enter", "until_doorway", "until_wall", "to_thing"}
    assert expected <= kinds, f"missing phrase kinds {expected - kinds}"


def test_paper_houses_when_present():
    from envs.world.house import load_house

    try:
        house = load_house("paper-house1")
    except KeyError:
        pytest.skip("paper houses not shipped yet")
    _run_all(house, 30, seed=3)


def test_see_phrases_are_in_view():
    _views()
    envs = pytest.importorskip("envs")
    seen_kinds = 0
    for seed in range(4):
        house = envs.generate_house(np.random.default_rng(seed))
        out, kinds = _run_all(house, 25, seed=10 + seed)
        seen_kinds += ("until_see" in kinds) + any(p.sees for _, plans in out for p in plans)
    assert seen_kinds >= 2


def test_exact_step_counts_and_clear_error():
    envs = pytest.importorskip("envs")
    house = envs.generate_house(np.random.default_rng(2), size="house")
    for k in range(1, 6):
        out = generate_directions(house, np.random.default_rng(k), 4, steps=k)
        assert all(len(d.steps) == k for d in out)
    lonely = House.from_dict({"schema_version": 1, "name": "one-room", "grid_shape": [2, 2],
                              "rooms": [{"key": "A", "name": "a", "type": "study"}], "room_map": ["AA", "AA"]})
    with pytest.raises(ValueError, match="one-room"):
        generate_directions(lonely, np.random.default_rng(0), 1)
    with pytest.raises(ValueError, match="steps"):
        generate_directions(house, np.random.default_rng(0), 1, steps=7)


def test_min_start_nodes_drops_small_start_regions():
    house = House.from_dict(CORRIDOR)
    out = generate_directions(house, np.random.default_rng(0), 30, min_start_nodes=5)
    assert all(len({p[:2] for p in d.start_region}) >= 5 for d in out)
    # Without the floor, single-node "facing" starts (the 1-wide hallway, into a room) do occur.
    small = generate_directions(house, np.random.default_rng(0), 30, steps=1)
    assert any(len({p[:2] for p in d.start_region}) == 1 for d in small)


def test_deterministic_given_the_seed():
    house = House.from_dict(CORRIDOR)
    a = generate_directions(house, np.random.default_rng(5), 15)
    b = generate_directions(house, np.random.default_rng(5), 15)
    c = generate_directions(house, np.random.default_rng(6), 15)
    assert [(d.text, d.waypoints, d.start_region) for d in a] == [(d.text, d.waypoints, d.start_region) for d in b]
    assert [d.text for d in a] != [d.text for d in c]


def test_variety_synonyms_and_vocabulary():
    envs = pytest.importorskip("envs")
    texts = []
    for seed in range(4):
        house = envs.generate_house(np.random.default_rng(100 + seed))
        texts += [d.text for d in generate_directions(house, np.random.default_rng(seed), 25)]
    assert len(set(texts)) >= 95
    words = {w for t in texts for w in re.findall(r"[a-z]+", t.lower())}
    for synonym in ("go", "walk", "head", "exit", "leave", "door", "doorway", "then", "left", "right", "straight"):
        assert synonym in words, synonym
    assert words <= set(LEXICON_WORDS), f"words outside LEXICON_WORDS: {words - set(LEXICON_WORDS)}"
    # Many distinct templates used: count templates matched by some text (slots as wildcards).
    used = 0
    for templates in LEXICON.values():
        for t in templates:
            pattern = re.escape(t)
            pattern = re.sub(r"\\\{[a-z0-9]+\\\}", r"[a-z ]+", pattern)
            if any(re.search(pattern, x.lower()) for x in texts):
                used += 1
    assert used >= 40 and surface_forms() >= 60
    for t in texts:  # capitalised sentences ending with periods
        assert t[0].isupper() and t.endswith(".")
        for sentence in t.split(". ")[1:]:
            assert sentence[0].isupper()
    assert {"dining", "table", "kids", "bedroom", "living", "room"} <= set(LEXICON_WORDS)


def test_texts_fit_the_tokenizer():
    language = pytest.importorskip("envs.language")
    envs = pytest.importorskip("envs")
    house = envs.generate_house(np.random.default_rng(7))
    for d in generate_directions(house, np.random.default_rng(0), 30, steps=5):
        assert len(language.tokenize(d.text)) <= language.MAX_TOKENS


def test_oracle_completes_generated_directions():
    from envs.world.paths import shortest_actions

    envs = pytest.importorskip("envs")
    house = envs.generate_house(np.random.default_rng(3))
    for d in generate_directions(house, np.random.default_rng(1), 10):
        for pose in d.start_region[:: max(1, len(d.start_region) // 3)]:
            actions = shortest_actions(house, pose, d.waypoints)
            assert len(actions) > 0


def test_speed_per_direction():
    envs = pytest.importorskip("envs")
    house = envs.generate_house(np.random.default_rng(11), size="house")
    generate_directions(house, np.random.default_rng(0), 1)  # warm the visibility cache
    t0 = time.perf_counter()
    generate_directions(house, np.random.default_rng(1), 20)
    per = (time.perf_counter() - t0) / 20
    assert per < 0.1, f"{per * 1000:.0f} ms per direction"


def test_every_phrase_of_the_wide_lexicon_is_true_and_names_the_start_room():
    from envs.language.grounded import WIDE_LEXICON, WIDE_LEXICON_WORDS

    envs = pytest.importorskip("envs")
    texts, kinds = [], set()
    for seed in range(6):
        house = envs.generate_house(np.random.default_rng(seed))
        out, got = _run_all(house, 25, seed=seed, lexicon=WIDE_LEXICON)
        kinds |= got
        for direction, plans in out:
            texts.append(direction.text)
            first = plans[0].clauses[0]
            said = re.fullmatch(r"(?:leave|exit|go out of|walk out of|go out) the ([a-z ]+?)(?: door)?", first.text)
            if first.kind == "exit" and said and not said.group(1).startswith(("room", "door")):
                room = house.rooms[house.room_of(first.door[0])].type.replace("_", " ")
                assert said.group(1) == room, f"{first.text!r}: the start room is the {room}"
    words = {w for t in texts for w in re.findall(r"[a-z]+", t.lower())}
    assert words <= set(WIDE_LEXICON_WORDS)
    lowered = " ".join(texts).lower()
    assert re.search(r"(leave|exit) the (bathroom|bedroom|kitchen|study|kids bedroom|laundry|gym)", lowered)
    assert re.search(r"take the (first|second|third) door on (the|your) (left|right)", lowered)
    assert "straight through the door" in lowered


def test_the_default_lexicon_still_builds_the_shipped_generated_splits():
    from envs.tasks.splits import stale_generated_files

    assert stale_generated_files() == []
