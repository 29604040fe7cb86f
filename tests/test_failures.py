"""``benchmark.failures``: failed episodes classed by how their last steps went."""

from __future__ import annotations

import pytest
from helpers import fixture_house

from benchmark.failures import by_direction, failure_kind, failure_shares


def _record(path, outcome="none"):
    return {"outcome": outcome, "house": "fixture-house", "path": [list(p) for p in path]}


def test_bumps_are_told_apart_by_what_is_ahead():
    house = fixture_house()  # 3 x 6; (1, 0) faces west into the outside wall, (1, 1) east is open
    assert house.blocked[1, 0, 3] and not house.blocked[1, 1, 1]
    assert failure_kind(_record([(1, 0, 3)] * 6), house) == "walls"
    assert failure_kind(_record([(1, 1, 1)] * 6), house) == "robots"  # open ahead: another robot held it
    assert failure_kind(_record([(1, 1, 0), (1, 1, 1), (1, 1, 2), (1, 1, 3)] * 3), house) == "turning"
    assert failure_kind(_record([(1, 1, 1), (1, 2, 1), (1, 3, 1), (1, 3, 0)]), house) == "wandering"
    assert failure_kind(_record([(1, 1, 1)] * 6, outcome="full"), house) is None
    # Only the last 20 steps count: old bumps into a robot, then 20 steps of turning.
    late = [(1, 1, 1)] * 6 + [(1, 1, h % 4) for h in range(21)]
    assert failure_kind(_record(late), house) == "turning"


def test_shares_count_each_failed_episode_once():
    house = fixture_house()
    records = [_record([(1, 0, 3)] * 6), _record([(1, 1, 1)] * 6), _record([(1, 1, 1)] * 2, "full")]
    assert failure_shares(records, {"fixture-house": house}) == {
        "episodes": 3, "failed": 2, "robots": 1, "walls": 1, "turning": 0, "wandering": 0}


def test_by_direction_says_where_the_failures_fall():
    def rec(direction, outcome):
        return {"direction": direction, "text": f"text of {direction}", "outcome": outcome}

    records = ([rec("a", "none")] * 3 + [rec("b", "partial"), rec("b", "full"), rec("b", "none")]
               + [rec("c", "full")] * 2 + [rec("d", "none"), rec("d", "full")])
    spread = by_direction(records)
    assert spread["directions"] == 4 and spread["failed"] == 6
    # a holds 3 of the 6 failures: half of them in one direction
    assert spread["half"] == 1 and spread["always"] == 1 and spread["never"] == 1
    assert spread["worst"] == [("a", "text of a", 3, 3), ("b", "text of b", 2, 3), ("d", "text of d", 1, 2)]
    assert by_direction([rec("a", "none"), rec("b", "none"), rec("c", "none")])["half"] == 2
    assert by_direction([rec("a", "full")]) == {"directions": 1, "failed": 0, "half": 0, "always": 0, "never": 1,
                                                "agree": None, "base": None, "worst": []}
    # two seeds: seed 0 fails a and b, seed 1 fails a; of 0's failures 1 fails half, of 1's 0 fails all
    seeded = [dict(rec(d, o), seed=k) for k, d, o in [(0, "a", "none"), (0, "b", "none"), (0, "c", "full"),
                                                      (1, "a", "none"), (1, "b", "full"), (1, "c", "full")]]
    spread = by_direction(seeded)
    assert spread["agree"] == pytest.approx((1 / 2 + 1) / 2) and spread["base"] == pytest.approx((1 / 3 + 2 / 3) / 2)


def test_the_cli_prints_the_spread_over_directions(capsys):
    from benchmark.failures import main

    assert main(["--agents", "follownet-il", "--splits", "paper-novel-v0", "--by-direction", "2"]) == 0
    out = capsys.readouterr().out
    assert "follownet-il on paper-novel-v0: 62 failed episodes in " in out
    assert "half of them in 2" in out
    assert len([line for line in out.splitlines() if line.startswith("  ")]) == 2
