"""The split table: bases and overrides, seeds, names, user splits, and the shipped splits' promises."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import time

import pytest

from envs.language.directions import Direction, Step
from envs.world.house import House
from envs.language import Vocabulary, tokenize
from envs.tasks.splits import (SplitDataError, UnknownSplitError, build_split, describe_split, generated_splits, list_splits,
                         load_split, resolve_table, split_row, start_nodes)

from helpers import per_split

REQUIRED = ["paper-train-v0", "paper-newstart-v0", "paper-novel-v0", "paper-table1-v0", "gen-train-v0",
            "gen-newstart-v0", "gen-novel-v0", "gen-unseen-v0", *(f"gen-steps{k}-v0" for k in range(1, 6))]

TWO_ROOMS = {
    "schema_version": 1, "name": "two", "grid_shape": [3, 5],
    "rooms": [{"key": "A", "name": "kitchen", "type": "kitchen"}, {"key": "B", "name": "hall", "type": "hallway"}],
    "room_map": ["AABBB", "AABBB", "AABBB"],
    "doors": [{"cells": [[2, 1], [2, 2]]}],
    "furniture": [{"kind": "plant", "footprint": [4.1, 0.1, 4.9, 0.9]}],
}
KITCHEN_POSES = tuple((r, c, h) for r in range(3) for c in range(2) for h in range(4))
VOCAB = Vocabulary.from_corpus(["exit the room, turn left and go to the corner."])


def direction(id="d0", house="two", regions=({(2, 2)}, {(0, 3)}), texts=("exit the room,", "turn left."),
              start=KITCHEN_POSES) -> Direction:
    return Direction(id, house, tuple(Step(t, frozenset(r)) for t, r in zip(texts, regions)), start)


# ---------------------------------------------------------------------------------- table machinery
def row(name, **fields):
    return {"name": name, **fields}


BASE = dict(role="train", houses={"shipped": ["h"]}, directions={"source": "paper", "select": {"a": 1}},
            episodes={"mode": "sampled", "count": 5}, step_limit=50, robots=2)


def test_rows_inherit_from_base_and_override_nested_fields():
    table = resolve_table({"schema_version": 1, "splits": [
        row("_b", abstract=True, **BASE),
        row("x-v0", base="_b", seed=1, directions={"select": {"a": 2}}),
        row("y-v0", base="x-v0", role="eval", seed=1001, robots=4),
    ]})
    assert table["_b"]["abstract"] and not table["x-v0"]["abstract"]
    assert table["x-v0"]["directions"] == {"source": "paper", "select": {"a": 2}}
    assert table["y-v0"]["robots"] == 4 and table["y-v0"]["step_limit"] == 50
    assert table["y-v0"]["directions"]["select"] == {"a": 2}


def test_table_errors_name_the_row():
    with pytest.raises(SplitDataError, match="split 'x-v0': unknown base '_nope'"):
        resolve_table({"schema_version": 1, "splits": [row("x-v0", base="_nope", seed=1)]})
    with pytest.raises(SplitDataError, match="split 'x-v0': missing field 'seed'"):
        resolve_table({"schema_version": 1, "splits": [row("x-v0", **BASE)]})
    with pytest.raises(SplitDataError, match="splits 'x-v0' and 'y-v0' share seed 1"):
        resolve_table({"schema_version": 1, "splits": [row("x-v0", seed=1, **BASE), row("y-v0", seed=1, **BASE)]})


def test_evaluation_seeds_never_overlap_training_seeds():
    gen_train = {**BASE, "houses": {"generate": {"seed": 21, "count": 2}}}
    ok = [row("t-v0", seed=1, **gen_train), row("e-v0", seed=1001, **{**gen_train, "role": "eval"})]
    resolve_table({"schema_version": 1, "splits": ok})  # same training houses: allowed
    with pytest.raises(SplitDataError, match="evaluation split 'e-v0' generates new houses from seed 21, a training seed"):
        resolve_table({"schema_version": 1, "splits": [ok[0], row("e-v0", seed=1001, **{
            **gen_train, "role": "eval", "houses": {"generate": {"seed": 21, "count": 3}}})]})
    with pytest.raises(SplitDataError, match="evaluation split 'e-v0' uses seed 21, a training seed"):
        resolve_table({"schema_version": 1, "splits": [ok[0], row("e-v0", seed=21, **{**BASE, "role": "eval"})]})


def test_shipped_table_lists_the_required_splits_and_keeps_seeds_apart():
    names = list_splits()
    assert set(REQUIRED) <= set(names)
    assert not any(name.startswith("_") for name in names)
    train = {split_row(n)["seed"] for n in names if split_row(n)["role"] == "train"}
    evaluation = {split_row(n)["seed"] for n in names if split_row(n)["role"] == "eval"}
    assert train and evaluation and not train & evaluation


def test_unknown_split_suggests_the_closest_name():
    with pytest.raises(UnknownSplitError, match=r"unknown split 'paper-novl-v0'; did you mean paper-novel-v0"):
        load_split("paper-novl-v0")
    with pytest.raises(UnknownSplitError, match=r"unknown split '_paper'; did you mean"):
        load_split("_paper")  # abstract rows are not splits


# -------------------------------------------------------------------------------------- user splits
def test_build_split_is_seeded_and_starts_outside_the_first_waypoint():
    house = House.from_dict(TWO_ROOMS)
    # The first waypoint covers (2, 1): it is never a start node.
    d = direction(regions=({(2, 1), (2, 2)}, {(0, 3)}))
    a = build_split("mine", [house], [d], episodes=9, seed=5, vocabulary=VOCAB, robots=2)
    b = build_split("mine", [house], [d], episodes=9, seed=5, vocabulary=VOCAB, robots=2)
    c = build_split("mine", [house], [d], episodes=9, seed=6, vocabulary=VOCAB, robots=2)
    assert a.episodes == b.episodes and a.episodes != c.episodes
    assert len(a.episodes) == 9 and all(e.start in KITCHEN_POSES and e.start[:2] != (2, 1) for e in a.episodes)
    # 9 episodes over 5 usable nodes: every node is used before any repeats.
    assert {e.start[:2] for e in a.episodes} == {(0, 0), (0, 1), (1, 0), (1, 1), (2, 0)}
    assert a.step_limit == 50 and a.robots == 2
    assert all(len({e.start[:2] for e in r}) == len(r) <= 2 for r in a.rounds())
    info = describe_split(a)
    assert info["episodes"] == 9 and info["steps_per_direction"] == {2: 1} and info["houses"] == 1


@pytest.mark.parametrize("options, message", [
    ({"episodes": -3}, "episodes must be an integer in [1, 1,000,000], got -3"),
    ({"episodes": 0}, "episodes must be an integer in [1, 1,000,000], got 0"),
    ({"episodes": 10**7}, "episodes must be an integer in [1, 1,000,000], got 10000000"),
    ({"episodes": 2.5}, "episodes must be an integer"),
    ({"robots": 0}, "robots must be an integer in [1, 64], got 0"),
    ({"step_limit": 0}, "step_limit must be an integer in [1, 100,000], got 0"),
    ({"seed": -1}, "seed must be an integer in [0, "),
    ({"seed": "7"}, "seed must be an integer"),
])
def test_build_split_refuses_counts_out_of_bounds_before_doing_anything(options, message):
    with pytest.raises(SplitDataError) as error:
        build_split("mine", [House.from_dict(TWO_ROOMS)], [direction()], vocabulary=VOCAB, **options)
    assert str(error.value).startswith(f"build_split 'mine': {message}")


def test_build_split_from_files(tmp_path):
    house = House.from_dict(TWO_ROOMS)
    path = tmp_path / "two.json"
    house.save(path)
    split = build_split("mine", [path], [direction()], episodes=3, vocabulary=VOCAB)
    assert list(split.houses) == ["two"] and len(split.episodes) == 3


@pytest.mark.parametrize("bad, message", [
    (direction(house="three"), "direction 'd0': unknown house 'three'"),
    (direction(regions=({(2, 2)}, {(0, 4)})), r"direction 'd0': step 1 \('turn left.'\) waypoint nodes \[\(0, 4\)\] .* not walkable"),
    (direction(regions=({(2, 2)}, {(5, 4)})), r"step 1 .* waypoint nodes \[\(5, 4\)\] are outside house 'two'"),
    (direction(texts=("exit the room,", "turn right.")), r"direction 'd0': words outside the vocabulary: \['right'\]"),
    (direction(start=((0, 4, 0),)), r"direction 'd0': start poses \[\(0, 4, 0\)\]"),
    (direction(start=((2, 2, 0),), regions=({(2, 2)}, {(0, 3)})), "no start node outside its first waypoint region"),
])
def test_build_split_refuses_bad_entries_by_name(bad, message):
    with pytest.raises(SplitDataError, match=message):
        build_split("mine", [House.from_dict(TWO_ROOMS)], [bad], vocabulary=VOCAB)


def test_build_split_refuses_unreachable_waypoints():
    walled = House.from_dict({**TWO_ROOMS, "doors": []})
    with pytest.raises(SplitDataError, match=r"direction 'd0': its waypoints cannot be reached in order from start pose \(0, 0, 0\)"
                                             r" \(first unreachable step: 0 \('exit the room,'\)\)"):
        build_split("mine", [walled], [direction()], vocabulary=VOCAB)


# ------------------------------------------------------------------------------- the shipped splits
PAPER = ["paper-train-v0", "paper-newstart-v0", "paper-novel-v0", "paper-table1-v0"]
GENERATED = [n for n in REQUIRED if n.startswith("gen-")]
TRAINING = ["paper-train-v0", "gen-train-v0"]
NOVEL = ["paper-novel-v0", "gen-novel-v0", *(f"gen-steps{k}-v0" for k in range(1, 6))]


def episode_lists(names):
    return {n: [[e.house, e.direction, list(e.start)] for e in load_split(n).episodes] for n in names}


def test_paper_split_sizes():
    train = load_split("paper-train-v0")
    assert len(train.directions) == 58 and len(train.houses) == 2
    per_direction = {d: 0 for d in train.directions}
    for e in train.episodes:
        per_direction[e.direction] += 1
    few = {d: n for d, n in per_direction.items() if n < 5}
    # A direction needs at least 6 usable start nodes: 5 training starts and one held out.
    assert not few, f"directions with fewer than 5 training starts (start region too small): {few}"
    assert max(per_direction.values()) <= 10
    novel = load_split("paper-novel-v0")
    assert len(novel.directions) == 15 and len(novel.episodes) == 100
    assert all(len(d.steps) == 2 for d in novel.directions.values())
    assert len(load_split("paper-table1-v0").directions) == 10
    assert set(load_split("paper-table1-v0").directions) <= set(train.directions)
    assert set(load_split("paper-newstart-v0").directions) == set(train.directions)


@pytest.mark.parametrize("train_split, held_out", [("paper-train-v0", "paper-newstart-v0"),
                                                   ("paper-train-v0", "paper-table1-v0"),
                                                   ("gen-train-v0", "gen-newstart-v0")])
def test_held_out_starts_are_disjoint_from_training_starts(train_split, held_out):
    train = {(e.direction, e.start[:2]) for e in load_split(train_split).episodes}
    held = {(e.direction, e.start[:2]) for e in load_split(held_out).episodes}
    assert held and not held & train
    assert {e.direction for e in load_split(held_out).episodes} <= set(load_split(train_split).directions)


def test_gen_newstart_has_the_training_directions_and_one_new_start_where_one_is_left():
    train, newstart = load_split("gen-train-v0"), load_split("gen-newstart-v0")
    assert set(newstart.houses) == set(train.houses)
    for name, house in newstart.houses.items():  # gen-train-v0's frozen houses, not regenerated ones
        assert house.to_dict() == train.houses[name].to_dict()
    per_direction = {}
    for e in newstart.episodes:
        per_direction[e.direction] = per_direction.get(e.direction, 0) + 1
    assert set(per_direction.values()) == {1} and len(per_direction) == 402
    assert set(newstart.directions) == set(per_direction)  # only the directions it plays
    assert all(newstart.directions[d] == train.directions[d] for d in per_direction)
    used = {}
    for e in train.episodes:
        used.setdefault(e.direction, set()).add(e.start[:2])
    for d_id, direction in train.directions.items():  # a direction is left out only when no start node is left
        if d_id not in per_direction:
            assert set(start_nodes(direction, train.houses[direction.house])) <= used[d_id]


@pytest.mark.parametrize("directions, others, message", [
    ({"source": "split"}, [], "directions.split must name another concrete split"),
    ({"source": "split", "split": "a"}, [], "directions.split must name"),  # itself
    ({"source": "split", "split": "_x"}, [{"name": "_x", "abstract": True}], "directions.split must name"),
    ({"source": "split", "split": "c"}, [{"name": "c", "seed": 1003, "directions": {"source": "split", "split": "a"}}],
     "directions.split must name"),  # a cycle a -> c -> a (and any chain) is refused
    ({"source": "web"}, [], "directions.source must be one of"),
])
def test_a_split_row_with_bad_directions_is_refused(directions, others, message):
    row = {"name": "a", "role": "eval", "seed": 1001, "houses": {"shipped": ["paper-house1"]},
           "directions": directions, "episodes": {"mode": "sampled", "count": 1}, "robots": 1, "step_limit": 50}
    others = [{**row, **other} for other in others]
    with pytest.raises(SplitDataError, match=message):
        resolve_table({"schema_version": 1, "splits": [row, *others]})
    good = dict(row, name="b", seed=1002, directions={"source": "split", "split": "a"})
    assert resolve_table({"schema_version": 1, "splits": [dict(row, directions={"source": "paper"}), good]})["b"]


@pytest.mark.parametrize("name", per_split(PAPER))
def test_same_seed_same_episodes(name):
    from envs.tasks.splits import _build_registered

    again = _build_registered(name, split_row(name), fresh=True)
    assert again.episodes == load_split(name).episodes
    assert [d.text for d in again.directions.values()] == [d.text for d in load_split(name).directions.values()]


def test_episodes_do_not_depend_on_the_hash_seed():
    names = PAPER + GENERATED
    code = ("import json; from envs.tasks.splits import load_split; names = json.loads(input());"
            "print(json.dumps({n: [[e.house, e.direction, list(e.start)] for e in load_split(n).episodes] for n in names}))")
    outs = []
    for hash_seed in ("0", "4242"):
        env = {**os.environ, "PYTHONHASHSEED": hash_seed}
        done = subprocess.run([sys.executable, "-c", code], input=json.dumps(names), capture_output=True, text=True,
                              env=env, cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))), check=True)
        outs.append(json.loads(done.stdout))
    assert outs[0] == outs[1] == episode_lists(names)


@pytest.mark.parametrize("name", per_split(REQUIRED))
def test_episodes_start_inside_their_start_region(name):
    split = load_split(name)
    assert split.episodes and [e.index for e in split.episodes] == list(range(len(split.episodes)))
    for e in split.episodes:
        d = split.direction_of(e)
        assert e.house == d.house and e.house in split.houses
        assert e.start in d.start_region, (e, d.id)
        assert e.start[:2] not in d.steps[0].region
        assert split.house_of(e).walkable[e.start[:2]]


def test_vocabulary_file_is_up_to_date():
    from envs.language import Vocabulary
    from tools.build_data import build_vocabulary

    assert Vocabulary.load().tokens == build_vocabulary().tokens, "run: python tools/build_data.py vocab"


@pytest.mark.parametrize("name", per_split([n for n in REQUIRED if n not in TRAINING]))
def test_evaluation_splits_use_only_training_vocabulary(name):
    from envs.language import load_vocabulary

    vocab = load_vocabulary()
    assert describe_split(name)["unknown_words"] == []
    for d in load_split(name).directions.values():
        assert all(t in vocab for t in tokenize(d.text)), d.id


@pytest.mark.parametrize("name", per_split(NOVEL))
def test_novel_texts_appear_in_no_training_split(name):
    training = {d.text for t in TRAINING for d in load_split(t).directions.values()}
    novel = {d.text for d in load_split(name).directions.values()}
    assert novel and not novel & training


def test_generated_splits_share_training_houses_and_unseen_is_new():
    train = load_split("gen-train-v0")
    for name in ["gen-novel-v0", *(f"gen-steps{k}-v0" for k in range(1, 6))]:
        assert set(load_split(name).houses) <= set(train.houses), name
    unseen = load_split("gen-unseen-v0")
    assert unseen.houses and not set(unseen.houses) & set(train.houses)
    train_plans = {json.dumps(h.to_dict()["room_map"]) for h in train.houses.values()}
    assert not {json.dumps(h.to_dict()["room_map"]) for h in unseen.houses.values()} & train_plans
    for k in range(1, 6):
        assert {len(d.steps) for d in load_split(f"gen-steps{k}-v0").directions.values()} == {k}


def test_describe_and_load_time():
    for name in REQUIRED:
        start = time.perf_counter()
        load_split(name)
        assert time.perf_counter() - start < 5.0, name
        info = describe_split(name)
        assert info["episodes"] == len(load_split(name).episodes) and info["step_limit"] >= 50


@pytest.mark.slow
@pytest.mark.parametrize("name", per_split(generated_splits()))
def test_shipped_generated_file_equals_regeneration(name):
    from envs.tasks.splits import generated_file, regenerate

    assert generated_file(name).exists(), "run: python tools/build_data.py generated"
    assert generated_file(name).read_bytes() == regenerate(name), "run: python tools/build_data.py generated"


def test_the_generated_splits_are_the_gen_splits_but_gen_newstart():
    assert generated_splits() == [n for n in GENERATED if n != "gen-newstart-v0"]


def write_directions(path, entries):
    path.write_text(json.dumps({"schema_version": 1, "house": "two", "directions": entries}))
    return path


def entry(id="mine-1", start_room="kitchen", texts=("exit the room,", "turn left."), **extra):
    return {"id": id, "start": {"room": start_room}, **extra,
            "steps": [{"text": texts[0], "region": {"door": ["kitchen", "hall"], "side": "hall"}},
                      {"text": texts[1], "region": {"nodes": [[0, 3]]}}]}


def test_build_split_reads_a_direction_file_and_skips_discarded_entries(tmp_path):
    path = write_directions(tmp_path / "d.json", [entry(), entry("old", split_role="discarded", why="a test")])
    split = build_split("mine", [House.from_dict(TWO_ROOMS)], path, episodes=4, vocabulary=VOCAB)
    assert list(split.directions) == ["mine-1"] and len(split.episodes) == 4
    assert split.directions["mine-1"].steps[0].region == frozenset({(2, 2)})


@pytest.mark.parametrize("bad, message", [
    (entry(start_room="garage"), r"directions\[0\] \(id mine-1\): start: room 'garage' not in house two"),
    (entry(texts=("exit the room,", "turn right.")), r"direction 'mine-1': words outside the vocabulary: \['right'\]"),
])
def test_build_split_refuses_a_bad_file_by_entry(tmp_path, bad, message):
    path = write_directions(tmp_path / "d.json", [bad])
    with pytest.raises(SplitDataError, match=message):
        build_split("mine", [House.from_dict(TWO_ROOMS)], path, vocabulary=VOCAB)


def test_rows_state_their_counts_and_a_wrong_count_is_refused():
    from envs.tasks.splits import _check_expected

    for name in list_splits():
        assert set(split_row(name)["expect"]) == {"houses", "directions", "episodes", "digest"}, name
    split = build_split("mine", [House.from_dict(TWO_ROOMS)], [direction()], episodes=4, vocabulary=VOCAB)
    assert _check_expected(split, {"expect": {"houses": 1, "episodes": 4}}) is split
    with pytest.raises(SplitDataError, match="split 'mine': the table states 3 episodes, the split has 4"):
        _check_expected(split, {"expect": {"episodes": 3}})


@pytest.mark.slow
def test_regeneration_does_not_depend_on_the_hash_seed():
    from envs.tasks.splits import generated_file

    code = ("import sys, hashlib; from envs.tasks.splits import regenerate;"
            "print(' '.join(hashlib.sha256(regenerate(n)).hexdigest() for n in sys.argv[1:]))")
    names = ["gen-novel-v0", "gen-steps5-v0"]
    env = {**os.environ, "PYTHONHASHSEED": "977"}
    done = subprocess.run([sys.executable, "-c", code, *names], capture_output=True, text=True, env=env, check=True,
                          cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    import hashlib

    assert done.stdout.split() == [hashlib.sha256(generated_file(n).read_bytes()).hexdigest() for n in names]


def test_a_changed_split_is_refused_by_its_digest():
    from envs.tasks.splits import SplitDataError, _check_expected, load_split, split_row, split_digest

    split = load_split("paper-novel-v0")
    row = split_row("paper-novel-v0")
    assert split_digest(split).startswith(row["expect"]["digest"])
    moved = dataclasses.replace(split, step_limit=split.step_limit + 1)
    with pytest.raises(SplitDataError, match="paper-novel-v0.*data changed"):
        _check_expected(moved, row)


def test_with_prefixes_adds_each_directions_first_steps_from_the_same_starts():
    from envs.world.paths import value_table
    from helpers import fixture_split
    from envs.tasks.splits import with_prefixes

    split = fixture_split()
    aug = with_prefixes(split)
    assert aug.name == "fixture-v0+prefixes" and set(aug.directions) == {"d0", "d1", "d2", "d0:1", "d0:2", "d2:1"}
    d0, p2 = aug.directions["d0"], aug.directions["d0:2"]
    assert p2.steps == d0.steps[:2] and p2.text == "walk to the door. go into the hall." and p2.goal == {(1, 4)}
    assert p2.start_region == d0.start_region
    # m = lcm(3 - 1, 2 - 1) = 2, so each episode becomes 4: d0 (3 steps) twice, then d0:1 and d0:2 once
    # each; d1 (1 step) 4 times; d2 (2 steps) twice, then d2:1 twice.
    assert [(e.index, e.direction) for e in aug.episodes[:8]] == [
        (0, "d0"), (1, "d0"), (2, "d0:1"), (3, "d0:2"), (4, "d1"), (5, "d1"), (6, "d1"), (7, "d1")]
    assert len(aug.episodes) == 4 * len(split.episodes)
    for source in split.episodes:  # from its own start and house, every episode keeps its share, half of it prefixes
        mine = aug.episodes[4 * source.index: 4 * source.index + 4]
        assert {(e.house, e.start) for e in mine} == {(source.house, source.start)}
        assert [e.direction.split(":")[0] for e in mine] == [source.direction] * 4
        assert sum(e.direction == source.direction for e in mine) == (4 if source.direction == "d1" else 2)
    for episode in aug.episodes:  # every prefix episode is feasible
        table = value_table(aug.house_of(episode), aug.direction_of(episode).waypoints)
        assert 0 < table.distance(episode.start, 0) < 100, episode  # -1 is unreachable
    assert with_prefixes(split) == aug  # a pure function of the split


def test_with_generated_adds_true_directions_in_the_vocabulary_and_never_an_evaluation_task(monkeypatch):
    from collections import Counter

    import envs.tasks.splits as S
    from envs.world.paths import route_lengths
    from envs.language import load_vocabulary
    from envs.tasks.splits import with_generated

    split = load_split("paper-train-v0")
    aug = with_generated(split, 5, seed=0, max_route=33)
    assert aug.name == "paper-train-v0+generated5" and with_generated(split, 5, seed=0, max_route=33) == aug
    new = {k: d for k, d in aug.directions.items() if k not in split.directions}
    assert sorted(new) == [f"gen/{h}/{i:03d}" for h in ("paper-house1", "paper-house2") for i in range(5)]
    vocabulary = load_vocabulary()
    for d in new.values():
        assert not vocabulary.unknown_tokens(d.text) and 1 <= len(d.steps) <= 3
    # The split's own episodes are all there, once each; every generated one is feasible.
    own = Counter((e.house, e.direction, e.start) for e in aug.episodes if e.direction in split.directions)
    assert own == Counter((e.house, e.direction, e.start) for e in split.episodes)
    for house in split.houses:  # about half of each house's draws
        mine = [e for e in aug.episodes if e.house == house]
        share = sum(e.direction in new for e in mine) / len(mine)
        assert 0.4 < share < 0.6, (house, share)
    many = with_generated(split, 120, seed=0)  # more generated episodes than the split's own: still about half
    assert 0.4 < sum(e.direction.startswith("gen/") for e in many.episodes) / len(many.episodes) < 0.6
    assert {d.text for d in with_generated(split, 5, seed=1).directions.values()} != {d.text for d in aug.directions.values()}

    # max_route drops the starts whose shortest route is longer (some are, at 12 actions).
    short = with_generated(split, 5, seed=0, max_route=12)
    gen_only = lambda sp: dataclasses.replace(sp, episodes=tuple(e for e in sp.episodes if e.direction.startswith("gen/")))
    assert max(route_lengths(gen_only(short))) <= 12 < max(route_lengths(gen_only(with_generated(split, 5, seed=0))))

    # An evaluation direction's words, or its route in other words, are never taken.
    novel = next(iter(load_split("paper-novel-v0").directions.values()))
    real = S._generate

    def with_evaluation_tasks(house, rng, count, steps, options):
        if house.name == novel.house:
            yield dataclasses.replace(novel, id="copy")
            words = ["go", "straight", "down", "the", "hall", "and", "turn", "left"]  # training words in another order
            yield dataclasses.replace(novel, id="paraphrase", steps=tuple(
                dataclasses.replace(step, text=" ".join(words[i:] + words[:i])) for i, step in enumerate(novel.steps)))
        yield from real(house, rng, count, steps, options)

    monkeypatch.setattr(S, "_generate", with_evaluation_tasks)
    guarded = with_generated(split, 5, seed=0)
    assert all(d.waypoints != novel.waypoints for k, d in guarded.directions.items() if k.startswith("gen/"))
