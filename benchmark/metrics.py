"""Metrics over episode records: pure functions, they never touch an environment.

Records are the dicts of :mod:`benchmark.records` (a list of dicts or a pandas DataFrame with
the same columns). Definitions, chosen once and used everywhere:

- **Outcome** (the paper's): ``full`` every waypoint reached, ``partial`` at least one but not all,
  ``none`` none. ``full_success``, ``partial_success`` and ``no_success`` are the fractions of
  episodes with each outcome, so they sum to 1. The paper's "partially" figure (61% on novel
  directions) is *partial or better* = ``partial_success + full_success`` = ``1 - no_success``,
  given here as ``partial_or_better``.
- **Waypoint fraction**: waypoints reached / waypoints (the paper's Fig. 4b histogram);
  ``waypoint_progress`` is its mean.
- **SPL** (Anderson et al. 2018): ``S * l / max(p, l)`` with ``S`` full success, ``l`` the oracle's
  shortest number of *actions* (``shortest``: turns and moves) and ``p`` the actions the robot took
  (``steps``: turns, moves and bumps). Actions, not moves, because on this grid a turn costs a step
  exactly as a move does, and ``shortest`` counts both.
- **Path length**: the number of node-to-node moves (bumps and turns excluded), in metres.
- **nDTW** (Ilharco et al. 2019): ``exp(-DTW(R, Q) / (|R| * d_th))`` where ``R`` is the reference
  node path (the record's ``reference``: the oracle's shortest path, start included), ``Q`` the
  robot's node path (``path`` without headings, repeated nodes from turns and bumps collapsed),
  the distance between nodes is Euclidean in nodes (1 node = 1 m; Euclidean keeps the metric a
  pure function of the record, without the house), and ``d_th = 3`` nodes (:data:`DTW_THRESHOLD`,
  the 3 m success radius of R2R). **SDTW** = full success * nDTW.
- **Turning fraction**: turn actions / steps (the paper's Fig. 7b); actions are read off the path:
  a heading change is a turn, anything else a forward action (moved or bumped).
- **Intervals**: 95% Wilson score intervals for rates, percentile bootstrap for means (explicit
  ``numpy.random.Generator``), and, across splits, the rliable-style interquartile mean (IQM)
  with a stratified bootstrap (episodes resampled within each split and seed).
"""

from __future__ import annotations

import math
import re
from collections import defaultdict
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np

__all__ = [
    "BOOTSTRAP_REPS",
    "BOOTSTRAP_SEED",
    "DTW_THRESHOLD",
    "Z95",
    "actions_from_path",
    "as_records",
    "bootstrap_mean_interval",
    "by_waypoints",
    "by_word",
    "dtw",
    "iqm",
    "iqm_aggregate",
    "ndtw",
    "node_path",
    "outcome_rates",
    "path_length",
    "sdtw",
    "spl",
    "steps_of_successful",
    "stratified_bootstrap_interval",
    "summarize",
    "tokenize",
    "turn_fraction",
    "turning_by_waypoints",
    "waypoint_fraction",
    "waypoint_fraction_histogram",
    "wilson_interval",
]

#: nDTW threshold d_th, in nodes (= metres).
DTW_THRESHOLD = 3.0
#: The two-sided 95% normal quantile.
Z95 = 1.959963984540054
#: Bootstrap defaults used when the caller gives no generator (tables must be reproducible).
BOOTSTRAP_SEED = 20180927
BOOTSTRAP_REPS = 2000

Record = Mapping[str, Any]


def as_records(data: Any) -> list[dict[str, Any]]:
    """A list of record dicts from a list of dicts or a pandas DataFrame."""
    if hasattr(data, "to_dict") and hasattr(data, "columns"):
        return data.to_dict("records")
    return list(data)


# --- intervals ---------------------------------------------------------------------------------


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval for ``successes`` out of ``n`` (``(nan, nan)`` when ``n == 0``)."""
    if n < 0 or successes < 0 or successes > n:
        raise ValueError(f"wilson_interval needs 0 <= successes <= n, got successes={successes}, n={n}")
    if n == 0:
        return (math.nan, math.nan)
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def bootstrap_mean_interval(
    values: Sequence[float], rng: np.random.Generator, reps: int = BOOTSTRAP_REPS, level: float = 0.95
) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean of ``values``, resampled with ``rng``."""
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        return (math.nan, math.nan)
    idx = rng.integers(0, x.size, size=(reps, x.size))
    means = x[idx].mean(axis=1)
    lo, hi = np.quantile(means, [(1 - level) / 2, (1 + level) / 2])
    return (float(lo), float(hi))


def iqm(values: Iterable[float]) -> float:
    """Interquartile mean: the mean of the middle 50% after cutting ``floor(n / 4)`` from each end.

    The same as rliable's ``scipy.stats.trim_mean(x, 0.25)`` over the flattened scores.
    """
    x = np.sort(np.asarray(list(values), dtype=float).ravel())
    if x.size == 0:
        return math.nan
    cut = int(0.25 * x.size)
    return float(x[cut : x.size - cut].mean())


def stratified_bootstrap_interval(
    strata: Sequence[Sequence[float]],
    statistic: Callable[[list[np.ndarray]], float],
    rng: np.random.Generator,
    reps: int = BOOTSTRAP_REPS,
    level: float = 0.95,
) -> tuple[float, float]:
    """Percentile interval of ``statistic(strata)`` when each stratum is resampled on its own.

    rliable's stratified bootstrap: every replicate draws, with replacement, as many units from
    each stratum as it holds, so every stratum keeps its weight.
    """
    arrays = [np.asarray(s, dtype=float) for s in strata]
    if not arrays or any(a.size == 0 for a in arrays):
        return (math.nan, math.nan)
    stats = np.empty(reps)
    for rep in range(reps):
        stats[rep] = statistic([a[rng.integers(0, a.size, size=a.size)] for a in arrays])
    lo, hi = np.quantile(stats, [(1 - level) / 2, (1 + level) / 2])
    return (float(lo), float(hi))


def iqm_aggregate(
    groups: Mapping[Any, Sequence[float]], rng: np.random.Generator, reps: int = BOOTSTRAP_REPS
) -> tuple[float, float, float]:
    """IQM across groups of the per-group mean, with a stratified-bootstrap 95% interval.

    ``groups`` maps a stratum (for example ``(split, seed)``) to its per-episode scores (1.0 for a
    full success, say). Returns ``(iqm, lo, hi)``. Keys are visited in sorted order so the result
    does not depend on the mapping's order.
    """
    keys = sorted(groups, key=repr)
    strata = [np.asarray(groups[k], dtype=float) for k in keys]
    point = iqm(float(s.mean()) for s in strata) if strata else math.nan
    lo, hi = stratified_bootstrap_interval(strata, lambda xs: iqm(float(x.mean()) for x in xs), rng, reps)
    return (point, lo, hi)


# --- one episode -------------------------------------------------------------------------------


def reached_count(record: Record) -> int:
    """Number of waypoints reached."""
    return sum(1 for r in record["reached"] if r is not None)


def waypoint_fraction(record: Record) -> float:
    """Waypoints reached / waypoints."""
    return reached_count(record) / record["waypoints"] if record["waypoints"] else 0.0


def is_full(record: Record) -> bool:
    return record["outcome"] == "full"


def spl(record: Record) -> float:
    """Success weighted by (normalised inverse) path length, lengths in actions."""
    if not is_full(record):
        return 0.0
    shortest, taken = int(record["shortest"]), int(record["steps"])
    longest = max(shortest, taken)
    return 1.0 if longest == 0 else shortest / longest


def node_path(poses: Iterable[Sequence[int]]) -> list[tuple[int, int]]:
    """The nodes visited, in order, with consecutive repeats (turns, bumps) collapsed."""
    out: list[tuple[int, int]] = []
    for pose in poses:
        node = (int(pose[0]), int(pose[1]))
        if not out or out[-1] != node:
            out.append(node)
    return out


def path_length(record: Record) -> int:
    """Node-to-node moves made (metres walked)."""
    return len(node_path(record["path"])) - 1


def dtw(reference: Sequence[Sequence[float]], query: Sequence[Sequence[float]]) -> float:
    """Dynamic time warping distance with Euclidean point distance (sum over the best alignment)."""
    r = np.asarray(reference, dtype=float).reshape(-1, 2)
    q = np.asarray(query, dtype=float).reshape(-1, 2)
    if len(r) == 0 or len(q) == 0:
        raise ValueError(f"dtw needs non-empty paths, got {len(r)} and {len(q)} points")
    cost = np.sqrt(((r[:, None, :] - q[None, :, :]) ** 2).sum(-1)).tolist()
    # acc[i][j] = cost[i-1][j-1] + min(acc[i-1][j], acc[i][j-1], acc[i-1][j-1]), row by row over
    # Python floats (the same IEEE arithmetic as numpy's float64, several times faster than
    # indexing an array cell by cell). The costs are finite, so the two comparisons are min's;
    # they take 2.5 times less than a call of min() of three.
    prev = [0.0] + [math.inf] * len(q)
    for c in cost:
        row = [math.inf]
        left = math.inf
        for here, up, diagonal in zip(c, prev[1:], prev):
            best = up if up < diagonal else diagonal  # noqa: FURB136
            if left < best:  # noqa: PLR1730
                best = left
            left = here + best
            row.append(left)
        prev = row
    return prev[-1]


def ndtw(record: Record, threshold: float = DTW_THRESHOLD) -> float | None:
    """Normalised DTW of the robot's node path against ``record["reference"]`` (None if absent)."""
    reference = record.get("reference")
    if not reference:
        return None
    ref = node_path(reference)
    return math.exp(-dtw(ref, node_path(record["path"])) / (len(ref) * threshold))


def sdtw(record: Record, threshold: float = DTW_THRESHOLD) -> float | None:
    """Success-weighted nDTW: nDTW for a full success, else 0 (None if no reference)."""
    value = ndtw(record, threshold)
    if value is None:
        return None
    return value if is_full(record) else 0.0


def actions_from_path(path: Sequence[Sequence[int]]) -> list[int]:
    """The actions (0 left, 1 forward, 2 right) implied by consecutive poses of a path."""
    actions = []
    for a, b in zip(path[:-1], path[1:]):
        turn = (int(b[2]) - int(a[2])) % 4
        actions.append(2 if turn == 1 else 0 if turn == 3 else 1)
    return actions


def turn_fraction(record: Record) -> float:
    """Fraction of the episode's actions that were turns (0 for an episode of no steps)."""
    actions = actions_from_path(record["path"])
    return sum(1 for a in actions if a != 1) / len(actions) if actions else 0.0


# --- many episodes -----------------------------------------------------------------------------


def outcome_rates(records: Any) -> dict[str, float]:
    """``full_success``, ``partial_success`` (strictly partial), ``no_success``, ``partial_or_better``."""
    recs = as_records(records)
    n = len(recs)
    counts = {k: sum(1 for r in recs if r["outcome"] == k) for k in ("full", "partial", "none")}
    rate = (lambda c: c / n) if n else (lambda c: math.nan)
    return {
        "full_success": rate(counts["full"]),
        "partial_success": rate(counts["partial"]),
        "no_success": rate(counts["none"]),
        "partial_or_better": rate(counts["full"] + counts["partial"]),
    }


def waypoint_fraction_histogram(records: Any) -> dict[float, int]:
    """Episode counts per fraction of waypoints reached (the paper's Fig. 4b), sorted by fraction."""
    counts: dict[float, int] = defaultdict(int)
    for r in as_records(records):
        counts[round(waypoint_fraction(r), 6)] += 1
    return dict(sorted(counts.items()))


def _rate_entry(successes: int, n: int) -> dict[str, float]:
    lo, hi = wilson_interval(successes, n)
    return {"value": successes / n if n else math.nan, "lo": lo, "hi": hi, "n": n}


def summarize(
    records: Any, rng: np.random.Generator | None = None, reps: int = BOOTSTRAP_REPS
) -> dict[str, Any]:
    """Every headline metric of a set of episodes, with 95% intervals.

    Returns ``{"episodes": n, <metric>: value, ..., "intervals": {<metric>: [lo, hi]}}`` for
    ``full_success``, ``partial_success``, ``no_success``, ``partial_or_better`` (Wilson) and
    ``spl``, ``ndtw``, ``sdtw``, ``waypoint_progress``, ``path_length``, ``steps``, ``bumps``,
    ``return`` (bootstrap means). Without ``rng`` the bootstrap uses
    ``numpy.random.default_rng(BOOTSTRAP_SEED)`` so a summary is a pure function of the records.
    """
    recs = as_records(records)
    rng = np.random.default_rng(BOOTSTRAP_SEED) if rng is None else rng
    n = len(recs)
    out: dict[str, Any] = {"episodes": n}
    intervals: dict[str, list[float]] = {}
    counts = {k: sum(1 for r in recs if r["outcome"] == k) for k in ("full", "partial", "none")}
    for key, c in (
        ("full_success", counts["full"]),
        ("partial_success", counts["partial"]),
        ("no_success", counts["none"]),
        ("partial_or_better", counts["full"] + counts["partial"]),
    ):
        entry = _rate_entry(c, n)
        out[key] = entry["value"]
        intervals[key] = [entry["lo"], entry["hi"]]
    ndtws = [ndtw(r) for r in recs]
    per_episode: dict[str, list[float]] = {
        "spl": [spl(r) for r in recs],
        "ndtw": [v for v in ndtws if v is not None],
        "sdtw": [v if is_full(r) else 0.0 for r, v in zip(recs, ndtws) if v is not None],
        "waypoint_progress": [waypoint_fraction(r) for r in recs],
        "path_length": [path_length(r) for r in recs],
        "steps": [r["steps"] for r in recs],
        "bumps": [r["bumps"] for r in recs],
        "return": [r["return"] for r in recs],
    }
    for key, values in per_episode.items():
        out[key] = float(np.mean(values)) if values else math.nan
        intervals[key] = list(bootstrap_mean_interval(values, rng, reps))
    out["intervals"] = intervals
    return out


def by_waypoints(records: Any) -> list[dict[str, Any]]:
    """Outcome rates (with Wilson intervals) per number of waypoints (the paper's Fig. 7c)."""
    groups: dict[int, list[Record]] = defaultdict(list)
    for r in as_records(records):
        groups[int(r["waypoints"])].append(r)
    rows = []
    for k in sorted(groups):
        g = groups[k]
        row: dict[str, Any] = {"waypoints": k, "episodes": len(g)}
        for outcome, key in (("full", "full"), ("partial", "partial"), ("none", "none")):
            entry = _rate_entry(sum(1 for r in g if r["outcome"] == outcome), len(g))
            row[key], row[key + "_lo"], row[key + "_hi"] = entry["value"], entry["lo"], entry["hi"]
        rows.append(row)
    return rows


_TOKEN = re.compile(r"[a-z0-9']+|[.,;!?]")


def tokenize(text: str) -> list[str]:
    """The paper's tokenisation: lower case, words and punctuation marks as separate tokens."""
    return _TOKEN.findall(text.lower())


def by_word(records: Any, min_count: int = 1) -> list[dict[str, Any]]:
    """Full-success rate per word (the paper's Fig. 6).

    An episode counts once for every distinct word of its direction (punctuation excluded), so a
    word's rate is the full-success rate of the episodes whose direction uses it. Words used by
    fewer than ``min_count`` episodes are left out; rows are sorted by word.
    """
    groups: dict[str, list[bool]] = defaultdict(list)
    for r in as_records(records):
        for word in sorted({t for t in tokenize(r["text"]) if t[0].isalnum()}):
            groups[word].append(is_full(r))
    rows = []
    for word in sorted(groups):
        flags = groups[word]
        if len(flags) < min_count:
            continue
        entry = _rate_entry(sum(flags), len(flags))
        rows.append({"word": word, "episodes": len(flags), "full": entry["value"], "lo": entry["lo"], "hi": entry["hi"]})
    return rows


def steps_of_successful(records: Any) -> list[int]:
    """Steps of the fully successful episodes (the paper's Fig. 7a), in record order."""
    return [int(r["steps"]) for r in as_records(records) if is_full(r)]


def turning_by_waypoints(records: Any) -> list[dict[str, Any]]:
    """Mean turning fraction per number of waypoints, for successful and unsuccessful episodes.

    "Successful" is a full success (the paper's Fig. 7b). Rows sorted by (waypoints, successful).
    """
    groups: dict[tuple[int, bool], list[float]] = defaultdict(list)
    for r in as_records(records):
        groups[(int(r["waypoints"]), is_full(r))].append(turn_fraction(r))
    return [
        {"waypoints": k, "successful": s, "episodes": len(v), "turn_fraction": float(np.mean(v))}
        for (k, s), v in sorted(groups.items())
    ]
