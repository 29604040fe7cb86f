"""Records checked against their split: forged, foreign and impossible records are refused."""

from __future__ import annotations

import copy

import pytest

from benchmark.evaluate import evaluate
from benchmark.records import RecordError, read_records, write_records
from benchmark.verify import verify_record
from envs.tasks.splits import load_split


@pytest.fixture(scope="module")
def played(tmp_path_factory):
    out = tmp_path_factory.mktemp("verify")
    report = evaluate("turn-at-wall", "paper-novel-v0", episodes=20, out=out, progress=False)
    return out, report.records


def _forged(record, **changes):
    forged = copy.deepcopy(record)
    forged.update(changes)
    return forged


def test_true_records_pass(played):
    split = load_split("paper-novel-v0")
    for record in played[1]:
        verify_record(record, split)


def test_forged_outcomes_and_foreign_episodes_are_refused(played):
    split = load_split("paper-novel-v0")
    failed = next(r for r in played[1] if r["outcome"] != "full")
    n = failed["waypoints"]
    cases = [
        (_forged(failed, outcome="full", reached=list(range(1, n + 1)), **{"return": 1.0 + 0.05 * (n - 1)}),
         "reached is|the record says full"),
        (_forged(failed, episode=987654), "episode 987654 is not an episode of split 'paper-novel-v0'"),
        (_forged(failed, house="paper-house9"), "house is"),
        (_forged(failed, start=[0, 0, 0]), "start is"),
        (_forged(failed, text="Go to the kitchen."), "text is"),
        (_forged(failed, bumps=failed["bumps"] + 1), "bumps is"),
        (_forged(failed, shortest=1), "shortest is 1, the oracle's is"),
        (_forged(failed, steps=failed["steps"] - 1), "steps is"),
        (_forged(failed, path=failed["path"][:5], steps=4), "stops at step 4, before its last waypoint"),
    ]
    for record, message in cases:
        with pytest.raises(RecordError, match=message):
            verify_record(record, split, "log:3")
    jump = copy.deepcopy(failed)
    r, c, h = jump["path"][1]
    jump["path"][1] = [r + 3, c, h]  # three nodes in one step
    with pytest.raises(RecordError, match=r"log:3: step 1: .* is not a legal move|log:3: step 1: pose"):
        verify_record(jump, split, "log:3")


def test_resume_refuses_a_forged_record_naming_its_line(played, tmp_path):
    out, records = played
    forged = [copy.deepcopy(r) for r in records]
    victim = next(i for i, r in enumerate(forged) if r["outcome"] != "full")
    n = forged[victim]["waypoints"]
    forged[victim].update(outcome="full", reached=[1] * n, **{"return": 1.0 + 0.05 * (n - 1)})
    write_records(tmp_path / "episodes.jsonl", forged)
    with pytest.raises(RecordError, match=rf"episodes.jsonl:{victim + 1}: "):
        evaluate("turn-at-wall", "paper-novel-v0", episodes=20, out=tmp_path, resume=True, progress=False)
    write_records(tmp_path / "episodes.jsonl", records)  # the true log resumes and plays nothing more
    again = evaluate("turn-at-wall", "paper-novel-v0", episodes=20, out=tmp_path, resume=True, progress=False)
    assert [r["path"] for r in again.records] == [r["path"] for r in records]
    assert len(read_records(tmp_path / "episodes.jsonl")) == len(records)
