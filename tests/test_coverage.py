"""Route coverage: the share of an evaluation route's moves that training routes make, and its table."""

from __future__ import annotations

import pytest

from benchmark import coverage as C
from benchmark import tables as T
from benchmark.records import make_record, write_records


def rec(split, episode, reference, outcome="full", agent="oracle", house="h", direction="d", seed=0):
    reached = {"full": [1], "none": [None]}[outcome]
    path = [[*reference[0], 1], [*reference[0], 2]]
    return make_record(
        split=split, episode=episode, house=house, direction=direction, text="exit the room.",
        start=path[0], reached=reached, path=path, shortest=1, bumps=0, return_=0.0, agent=agent,
        version="0", seed=seed, reference=reference,
    )


# Training routes in house h: (0,0) -> (0,1) -> (0,2) and (0,2) -> (1,2).
TRAIN = [rec("paper-train-v0", 0, [[0, 0], [0, 1], [0, 2]]), rec("paper-train-v0", 1, [[0, 2], [1, 2]])]


def test_coverage_counts_moves_with_where_they_came_from_in_the_same_house():
    moves = C.training_moves(TRAIN)
    a, b, c, d = (0, 0), (0, 1), (0, 2), (1, 2)
    assert moves == {"h": {(None, a, b), (a, b, c), (None, b, c),  # route 0 and its "from anywhere" moves
                           (None, c, d)}}  # route 1
    # From (0, 1) any heading may leave for (0, 2); arriving from (0, 0) it goes straight on to (0, 2).
    assert C.coverage(rec("e", 0, [[0, 1], [0, 2]]), moves) == 1.0
    assert C.coverage(rec("e", 0, [[0, 0], [0, 1], [0, 2]]), moves) == 1.0
    # Every pair of nodes of (0,0) (0,1) (0,2) (1,2) is trained, but no training route arrives at
    # (0, 2) from (0, 1) and turns to (1, 2): one of three moves is new.
    assert C.coverage(rec("e", 0, [[0, 0], [0, 1], [0, 2], [1, 2]]), moves) == pytest.approx(2 / 3)
    assert C.coverage(rec("e", 0, [[0, 0], [0, 1], [1, 1]]), moves) == 0.5
    # The same nodes walked the other way are moves training never made.
    assert C.coverage(rec("e", 0, [[0, 2], [0, 1], [0, 0]]), moves) == 0.0
    assert C.coverage(rec("e", 0, [[0, 1]]), moves) == 1.0  # no move to make
    assert C.coverage(rec("e", 0, [[0, 0], [0, 1]], house="other"), moves) is None
    no_reference = rec("e", 0, [[0, 0], [0, 1]])
    del no_reference["reference"]
    assert C.coverage(no_reference, moves) is None
    assert C.training_moves([no_reference]) == {}


def test_table_bands_and_per_direction_rows(tmp_path):
    logs = tmp_path / "logs"
    # A long straight training corridor, so that 5-move routes can be 4/5 (band edge 0.8) and 3/5 trained.
    corridor = [[5, c] for c in range(7)]
    write_records(logs / "oracle/paper-train-v0/episodes.jsonl.gz",
                  TRAIN + [rec("paper-train-v0", 2, corridor)])
    novel = {  # episode: (route, direction); coverage 1, 1, 0.5, 0, 0.8, 0.6
        0: ([[0, 0], [0, 1], [0, 2]], "a"), 1: ([[0, 2], [1, 2]], "a"),
        2: ([[0, 0], [0, 1], [1, 1]], "b"), 3: ([[1, 2], [0, 2]], "b"),
        4: (corridor[:5] + [[6, 4]], "c"), 5: (corridor[:4] + [[6, 3], [7, 3]], "c"),
    }
    # turn-at-wall finishes 0, 2 and 4; follownet seed 0 finishes 0, 1 and 5, seed 1 (which never
    # played episode 1) finishes 3 and 4.
    write_records(logs / "turn-at-wall/paper-novel-v0/episodes.jsonl.gz", [
        rec("paper-novel-v0", ep, r, "full" if ep in (0, 2, 4) else "none", "turn-at-wall", direction=d)
        for ep, (r, d) in novel.items()])
    for seed, done in ((0, (0, 1, 5)), (1, (3, 4))):
        write_records(logs / f"follownet/paper-novel-v0/s{seed}/episodes.jsonl.gz", [
            rec("paper-novel-v0", ep, r, "full" if ep in done else "none", "follownet", direction=d, seed=seed)
            for ep, (r, d) in novel.items() if (seed, ep) != (1, 1)])
    written = {p.relative_to(tmp_path).as_posix() for p in T.write_tables(tmp_path)}
    assert T.COVERAGE_TABLE in written
    text = (tmp_path / T.COVERAGE_TABLE).read_text()
    assert "## paper-train-v0" not in text and "## paper-novel-v0" in text
    assert "6 episodes with a reference route; mean coverage 65.0%." in text
    assert "| agent | 100% (2 ep.) | 80% to <100% (1 ep.) | under 80% (3 ep.) |" in text
    assert "| turn-at-wall | 50.0 | 100.0 | 33.3 |" in text
    # The mean of the seeds' rates, 2/2 and 0/1 on the covered band (pooled it would be 2/3 = 66.7).
    assert "| follownet | 50.0 | 50.0 | 33.3 |" in text
    assert "| direction | text | episodes | coverage | turn-at-wall | follownet |" in text
    assert "| a | exit the room. | 2 | 100% | 50.0 | 50.0 |" in text
    assert "| b | exit the room. | 2 | 25% | 50.0 | 25.0 |" in text
    assert "| c | exit the room. | 2 | 70% | 50.0 | 50.0 |" in text
    # Without training routes in the logs the table has nothing to say, and a stale one goes.
    (logs / "oracle/paper-train-v0/episodes.jsonl.gz").unlink()
    written = {p.relative_to(tmp_path).as_posix() for p in T.write_tables(tmp_path)}
    assert T.COVERAGE_TABLE not in written and not (tmp_path / T.COVERAGE_TABLE).exists()


def test_agents_trained_on_other_houses_are_marked():
    """Coverage of the generated houses' episodes is against gen-train-v0's routes: it describes
    follownet-gen, not follownet (trained on paper-train-v0), whose row and column get a dagger."""
    from benchmark.experiments import load_experiments

    trained_on = load_experiments().trained_on
    assert [trained_on(a) for a in ("follownet", "no-attention-greedy", "follownet-200k", "follownet-gen",
                                    "no-attention-gen-greedy", "turn-at-wall", "my-agent", "my-agent-greedy",
                                    "follownet-gen-x", "follownet-gen-150k", "no-attention-gen-150k-greedy")] == [
        "paper-train-v0", "paper-train-v0", "paper-train-v0", "gen-train-v0", "gen-train-v0", None, None, None, None,
        "gen-train-v0", "gen-train-v0"]
    groups = {("gen-train-v0", "oracle"): {0: [rec("gen-train-v0", 0, [[0, 0], [0, 1], [0, 2]], house="g")]}}
    for agent in ("turn-at-wall", "follownet", "follownet-gen", "no-attention-greedy"):
        groups[("gen-novel-v0", agent)] = {0: [rec("gen-novel-v0", 0, [[0, 0], [0, 1]], agent=agent, house="g")]}
    text = C.coverage_table(groups)
    rows = {line.split(" | ")[0]: line for line in text.splitlines() if line.startswith("| ")}
    assert {"| follownet †", "| no-attention-greedy †", "| follownet-gen", "| turn-at-wall"} <= set(rows)
    assert "† trained on paper-train-v0, not on these houses." in text
    # Per direction, follownet gives way to follownet-gen, trained on these houses; no-attention has
    # no such variant here and stays, marked.
    assert "| direction | text | episodes | coverage | turn-at-wall | follownet-gen |" in text
    groups[("gen-novel-v0", "no-attention")] = groups.pop(("gen-novel-v0", "no-attention-greedy"))
    text = C.coverage_table(groups)
    assert "| direction | text | episodes | coverage | turn-at-wall | follownet-gen | no-attention † |" in text
    # On paper houses (paper-train-v0's routes) follownet is unmarked and follownet-gen is marked.
    groups = {("paper-train-v0", "oracle"): {0: TRAIN}}
    for agent in ("follownet", "follownet-gen"):
        groups[("paper-novel-v0", agent)] = {0: [rec("paper-novel-v0", 0, [[0, 0], [0, 1]], agent=agent)]}
    text = C.coverage_table(groups)
    assert "| follownet | 100.0" in text and "| follownet-gen † | 100.0" in text
    assert "| direction | text | episodes | coverage | follownet |" in text
    assert "† trained on gen-train-v0, not on these houses." in text


def test_committed_novel_routes_are_mostly_trained_moves():
    """The figures README reports: 22 of the 100 paper-novel-v0 routes make only moves that
    paper-train-v0's routes make, and some make fewer than half."""
    from pathlib import Path

    from benchmark.records import read_records

    oracle = Path(__file__).resolve().parents[1] / "results" / "logs" / "oracle"
    moves = C.training_moves(read_records(oracle / "paper-train-v0" / "episodes.jsonl.gz"))
    novel = read_records(oracle / "paper-novel-v0" / "episodes.jsonl.gz")
    covered = [C.coverage(r, moves) for r in novel]
    assert len(novel) == 100 and None not in covered
    assert covered.count(1.0) == 22 and min(covered) < 0.5
