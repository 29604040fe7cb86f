"""``benchmark.failures``: failed episodes classed by how their last steps went."""

from __future__ import annotations

from helpers import fixture_house

from benchmark.failures import failure_kind, failure_shares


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
