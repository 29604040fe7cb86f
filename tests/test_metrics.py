"""Metrics against values computed by hand from the published formulas."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from benchmark import metrics as M
from benchmark.records import make_record


def rec(episode, reached, path, shortest=4, text="exit the room, then turn left.", reference=None):
    return make_record(
        split="toy-v0", episode=episode, house="h", direction=f"d{episode}", text=text, start=path[0],
        reached=reached, path=path, shortest=shortest, bumps=0, return_=0.0, agent="a", version="0",
        seed=0, reference=reference,
    )


def straight(n):
    """A path of n forward moves east from (0, 0)."""
    return [[0, c, 1] for c in range(n + 1)]


def test_spl_by_hand():
    full_long = rec(0, [1, 5], straight(5), shortest=4)  # 4 / max(5, 4) = 0.8
    full_short = rec(1, [1, 3], straight(3), shortest=4)  # 4 / max(3, 4) = 1.0
    partial = rec(2, [1, None], straight(6), shortest=4)  # not a success: 0
    assert M.spl(full_long) == pytest.approx(0.8)
    assert M.spl(full_short) == 1.0
    assert M.spl(partial) == 0.0
    assert M.summarize([full_long, full_short, partial])["spl"] == pytest.approx(0.6)


def test_dtw_is_the_textbook_recurrence_to_the_bit():
    """DTW against the full table filled cell by cell in numpy (the definition), on random grid
    paths of the lengths logs hold: the same float, not merely close, so tables do not move."""
    rng = np.random.default_rng(0)
    for _ in range(200):
        r = rng.integers(0, 20, size=(int(rng.integers(1, 30)), 2))
        q = rng.integers(0, 20, size=(int(rng.integers(1, 120)), 2))
        cost = np.sqrt(((r[:, None, :].astype(float) - q[None, :, :]) ** 2).sum(-1))
        acc = np.full((len(r) + 1, len(q) + 1), np.inf)
        acc[0, 0] = 0.0
        for i in range(1, len(r) + 1):
            for j in range(1, len(q) + 1):
                acc[i, j] = cost[i - 1, j - 1] + min(acc[i - 1, j], acc[i, j - 1], acc[i - 1, j - 1])
        got = M.dtw(r.tolist(), q.tolist())
        assert type(got) is float and got == acc[-1, -1], (r.tolist(), q.tolist())
    with pytest.raises(ValueError, match="non-empty paths, got 0 and 1"):
        M.dtw([], [(0, 0)])


def test_dtw_and_ndtw_by_hand():
    # R = (0,0),(0,1); Q = (0,0),(1,0),(1,1): best alignment costs 0 + 1 + 1 = 2 (worked by hand).
    assert M.dtw([(0, 0), (0, 1)], [(0, 0), (1, 0), (1, 1)]) == pytest.approx(2.0)
    # A detour of one node off a 3-node reference: DTW 1, nDTW = exp(-1 / (3 * 3)).
    path = [[0, 0, 1], [1, 1, 1], [0, 2, 1]]
    r = rec(0, [1, 2], path, reference=[[0, 0], [0, 1], [0, 2]])
    assert M.ndtw(r) == pytest.approx(math.exp(-1 / 9))
    assert M.sdtw(r) == pytest.approx(math.exp(-1 / 9))
    assert M.sdtw(rec(1, [1, None], path, reference=[[0, 0], [0, 1], [0, 2]])) == 0.0
    # Turning in place and bumping repeat nodes; they are collapsed, so the exact path scores 1.
    exact = rec(2, [1, 2], [[0, 0, 0], [0, 0, 1], [0, 1, 1], [0, 1, 1], [0, 2, 1]], reference=[[0, 0], [0, 1], [0, 2]])
    assert M.ndtw(exact) == 1.0
    assert M.ndtw(rec(3, [1, 2], path)) is None


def test_wilson_known_values():
    lo, hi = M.wilson_interval(5, 10)
    assert (lo, hi) == (pytest.approx(0.23659, abs=1e-5), pytest.approx(0.76341, abs=1e-5))
    lo, hi = M.wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.27753, abs=1e-5)
    assert all(math.isnan(v) for v in M.wilson_interval(0, 0))
    with pytest.raises(ValueError, match="successes=3, n=2"):
        M.wilson_interval(3, 2)


def test_iqm_known_arrays():
    assert M.iqm(range(1, 9)) == 4.5  # keeps 3, 4, 5, 6
    assert M.iqm(range(1, 11)) == 5.5  # cuts 2 from each end: 3..8
    assert M.iqm([10, 1, 2, 3]) == 2.5  # sorted 1, 2, 3, 10 -> 2, 3


def test_bootstrap_is_seeded_and_sane():
    values = [0.0, 1.0, 1.0, 0.0, 1.0, 1.0, 1.0, 0.0]
    a = M.bootstrap_mean_interval(values, np.random.default_rng(1))
    b = M.bootstrap_mean_interval(values, np.random.default_rng(1))
    assert a == b and a[0] < np.mean(values) < a[1]
    assert M.bootstrap_mean_interval([2.0] * 5, np.random.default_rng(0)) == (2.0, 2.0)


def test_iqm_aggregate_stratified():
    groups = {("s1", 0): [1, 1, 1, 1], ("s2", 0): [0, 0, 0, 0], ("s3", 0): [1, 0, 1, 0], ("s4", 0): [1, 1, 1, 0]}
    point, lo, hi = M.iqm_aggregate(groups, np.random.default_rng(0), reps=200)
    # Per-stratum means 1, 0, 0.5, 0.75 -> IQM of the middle two: (0.5 + 0.75) / 2.
    assert point == pytest.approx(0.625)
    assert lo <= point <= hi and hi - lo > 0
    const = {("a", 0): [1, 1], ("b", 0): [0, 0]}
    assert M.iqm_aggregate(const, np.random.default_rng(0), reps=50) == (0.5, 0.5, 0.5)


def test_outcomes_histogram_and_dataframe():
    recs = [rec(0, [1, 2], straight(2)), rec(1, [1, None], straight(2)), rec(2, [None, None], straight(2)),
            rec(3, [1, 2], straight(2))]
    rates = M.outcome_rates(recs)
    assert rates == {"full_success": 0.5, "partial_success": 0.25, "no_success": 0.25, "partial_or_better": 0.75}
    assert M.waypoint_fraction_histogram(recs) == {0.0: 1, 0.5: 1, 1.0: 2}
    assert M.outcome_rates(pd.DataFrame(recs)) == rates
    s = M.summarize(recs)
    assert s["episodes"] == 4 and s["waypoint_progress"] == pytest.approx(0.625)
    assert s["intervals"]["full_success"] == list(M.wilson_interval(2, 4))
    assert s == M.summarize(recs)  # deterministic without a generator


def test_actions_and_turn_fraction():
    path = [[1, 1, 0], [1, 1, 1], [1, 2, 1], [1, 2, 1], [1, 2, 0]]
    assert M.actions_from_path(path) == [2, 1, 1, 0]
    r = rec(0, [None, None], path)
    assert M.turn_fraction(r) == 0.5
    assert M.path_length(r) == 1


def test_breakdowns():
    recs = [
        rec(0, [1], straight(1), text="Turn left."),
        rec(1, [None], straight(1), text="turn right"),
        rec(2, [1, 2], straight(2), text="turn left, exit"),
    ]
    rows = {r["waypoints"]: r for r in M.by_waypoints(recs)}
    assert rows[1]["episodes"] == 2 and rows[1]["full"] == 0.5 and rows[1]["none"] == 0.5
    assert rows[2]["full"] == 1.0
    words = {r["word"]: r for r in M.by_word(recs)}
    assert sorted(words) == ["exit", "left", "right", "turn"]
    assert words["left"]["full"] == 1.0 and words["turn"]["episodes"] == 3
    assert words["turn"]["full"] == pytest.approx(2 / 3)
    assert [r["word"] for r in M.by_word(recs, min_count=2)] == ["left", "turn"]
    assert M.tokenize("Go out, then left.") == ["go", "out", ",", "then", "left", "."]
    assert M.steps_of_successful(recs) == [1, 2]
    turning = M.turning_by_waypoints(recs)
    assert [(t["waypoints"], t["successful"]) for t in turning] == [(1, False), (1, True), (2, True)]
