"""The leaderboard: tables rebuilt from the stored episode logs, byte for byte.

``python -m benchmark tables`` reads every ``episodes.jsonl.gz`` (and ``episodes.jsonl``) under
``results/logs/`` (the committed, compressed logs; ``results/runs/`` is scratch and is not read
unless asked), groups the records by (split, agent, seed) *from the records themselves*, and
writes

- ``results/leaderboard.md``: full success per agent and split, the IQM across splits, and one
  detailed table per split;
- ``results/leaderboard.csv``: one row per (split, agent), every metric with its interval;
- ``results/tables/<split>.md``: the detailed table of one split and its breakdown by number of
  waypoints;
- ``results/tables/seeds.md``, when some agent has several seeds: each seed's full success per
  split beside their mean;
- ``results/tables/language_controls.md``, when there are logs of runs under a language control
  (:mod:`benchmark.controls`, records with a ``language``): full success with the agent's own
  direction and under each control. Those records never enter the leaderboard.

Rows are ordered as ``results/experiments.json`` says (:mod:`benchmark.experiments`): the baselines
(oracle, random, forward, turn-at-wall), then the reference agents family by family, each family's
variants together (``follownet-il``, ``no-attention-il``, their ``-norule`` rows; ``follownet``,
``no-attention``, their ``-greedy`` rows; ...), then any other agent by name, then the paper's
published figures on the paper splits; splits are sorted by name.
Floats have fixed formats and the bootstrap has a fixed seed, so the same logs always give the
same bytes.

Marked rows. A (split, agent) whose logs are not the split's standard run, that is, whose seeds do
not each hold exactly the split's episodes (a run with ``--episodes N``, or one cut short), or
whose records say another number of robots per house than the split's default (``robots``, see
:mod:`benchmark.records`), or whose split is not registered, is marked † (its cell in "Full success
by split", its agent in the split's table), with a footnote saying why, and is left out of the IQM
across splits (``(n splits)``, or ``(1 split)``, counts the standard ones). An agent whose records say ``privileged``
(it was given the house, the start pose, the waypoints and every robot's pose) is shown as
``<agent> (privileged)`` in every leaderboard table, and one whose records say ``"isolation":
"in-process"`` (an agent that is not the project's, played in the evaluator's own process, where it
could reach the evaluator's objects: :mod:`benchmark.isolation`) as ``<agent> (in-process)``.
``leaderboard.csv`` says all of these in its ``notes`` column. The standard runs are :func:`split_standards` of the registered splits unless given.

One seed: rates carry 95% Wilson intervals, means 95% bootstrap intervals. Several seeds: the
value is the mean over seeds of the per-seed value and the interval is the 95% t interval across
seeds.
"""

from __future__ import annotations

import json
import math
import sys
from collections import defaultdict
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from benchmark import metrics as M
from benchmark.records import RecordError, read_records, robots_of, write_or_remove
from benchmark.experiments import load_experiments
from benchmark.verify import verify_record
from envs.tasks.splits import list_splits, load_split

__all__ = [
    "METRICS",
    "PRIVILEGED",
    "Standard",
    "build_all",
    "build_tables",
    "controls_table",
    "find_logs",
    "group_by_language",
    "group_records",
    "nonstandard",
    "nonstandard_note",
    "paper_results",
    "privileged_agents",
    "seeds_table",
    "split_standards",
    "split_table",
    "write_tables",
]

#: (column key in summaries, column title, is a rate shown in percent)
METRICS: tuple[tuple[str, str, bool], ...] = (
    ("full_success", "full", True),
    ("partial_success", "partial", True),
    ("no_success", "none", True),
    ("spl", "SPL", False),
    ("ndtw", "nDTW", False),
    ("sdtw", "SDTW", False),
)
_PAPER_KEYS = {"full_success": "full", "partial_success": "partial", "no_success": "none"}
# Two-sided 95% Student t quantiles by degrees of freedom (no scipy here).
_T975 = (
    12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145,
    2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048,
    2.045, 2.042,
)

Groups = dict[tuple[str, str], dict[int, list[dict[str, Any]]]]
#: What follows the name of an agent whose records say ``privileged`` in the leaderboard's tables.
PRIVILEGED = " (privileged)"
#: What follows the name of an agent whose records say ``"isolation": "in-process"``.
IN_PROCESS = " (in-process)"
_MARK = " †"
_PRIVILEGED_NOTE = ("(privileged): an agent given the house, its start pose, the waypoints and every robot's pose"
                    " besides its observations (`privileged = True`, see benchmark/evaluate.py); it is not comparable"
                    " with the agents that act on their observations alone.")
_IN_PROCESS_NOTE = ("(in-process): an agent that is not the project's, played in the evaluator's own process"
                    " (`--isolation in-process`, or an agent object given to `benchmark.evaluate`), where its code"
                    " could reach the evaluator's objects; submitted agents play in a process of their own.")


@dataclass(frozen=True)
class Standard:
    """A split's standard run: the indices of all its episodes and its default robots per house."""

    episodes: frozenset[int]
    robots: int


def split_standards(names: Iterable[str]) -> dict[str, Standard]:
    """:class:`Standard` of every registered split among ``names`` (unregistered names are left out)."""
    from envs.tasks.splits import list_splits, load_split

    known = set(list_splits())
    out = {}
    for name in sorted(set(names) & known):
        split = load_split(name)
        out[name] = Standard(frozenset(int(e.index) for e in split.episodes), int(split.robots))
    return out


def nonstandard(split: str, by_seed: Mapping[int, list[dict[str, Any]]],
                standards: Mapping[str, Standard]) -> str | None:
    """Why the logs of one (split, agent) are not ``split``'s standard run (a short phrase, no commas),
    or None when every seed holds exactly the split's episodes with its default robots per house."""
    standard = standards.get(split)
    if standard is None:
        return "split not registered so its episode set is unknown"
    reasons = []
    for seed in sorted(by_seed):
        got = {r["episode"] for r in by_seed[seed]}
        if got != standard.episodes:
            extra = len(got - standard.episodes)
            what = f"{len(got & standard.episodes)} of the split's {len(standard.episodes)} episodes" + (
                f" and {extra} not in it" if extra else "")
            reasons.append(what if len(by_seed) == 1 else f"seed {seed}: {what}")
    robots = sorted({robots_of(r, standard.robots) for recs in by_seed.values() for r in recs})
    if robots != [standard.robots]:
        noun = "robot" if list(robots) == [1] else "robots"
        reasons.append(f"{' and '.join(map(str, robots))} {noun} per house instead of the split's {standard.robots}")
    return "; ".join(reasons) or None


def nonstandard_note(marked: Mapping[tuple[str, str], str], name_splits: bool = False) -> str | None:
    """The † footnote of a table: every marked ``(split, agent)`` with why it is not the split's
    standard run (:func:`nonstandard`), by split then in leaderboard order; None when none is marked.

    ``name_splits`` says ``<agent> on <split>``, for the leaderboard's table of every split; a split's
    own table names the agent alone.
    """
    entries = [f"{agent} on {split} ({marked[split, agent]})" if name_splits else f"{agent} ({marked[split, agent]})"
               for split, agent in sorted(marked, key=lambda key: (key[0], agent_sort_key(key[1])))]
    if not entries:
        return None
    return "† not the split's standard run, so not in the IQM across splits: " + "; ".join(entries) + "."


def privileged_agents(groups: Groups) -> set[str]:
    """Agents with a record that says ``privileged``."""
    return {agent for (_, agent), by_seed in groups.items()
            if any(r.get("privileged") for recs in by_seed.values() for r in recs)}


def in_process_agents(groups: Groups) -> set[str]:
    """Agents with a record that says ``"isolation": "in-process"``."""
    return {agent for (_, agent), by_seed in groups.items()
            if any(r.get("isolation") == "in-process" for recs in by_seed.values() for r in recs)}


def _label(agent: str, privileged: set[str], in_process: set[str]) -> str:
    return agent + (PRIVILEGED if agent in privileged else "") + (IN_PROCESS if agent in in_process else "")


def find_logs(root: str | Path, include_runs: bool = False) -> list[Path]:
    """Episode logs under ``root/logs`` (and ``root/runs`` if asked), sorted by path."""
    root = Path(root)
    folders = [root / "logs"] + ([root / "runs"] if include_runs else [])
    found: set[Path] = set()
    for folder in folders:
        if folder.is_dir():
            found.update(folder.rglob("episodes.jsonl.gz"))
            found.update(folder.rglob("episodes.jsonl"))
    return sorted(found)


def group_by_language(paths: Iterable[str | Path], verify: bool = False) -> dict[str, Groups]:
    """Records of all logs keyed by the language the agent was shown (``"given"``, or a control of
    :mod:`benchmark.controls`), then ``(split, agent)``, then seed, sorted by episode index.

    The same (language, split, agent, seed, episode) in two places is an error naming both files.
    With ``verify``, every record of a registered split is checked against it
    (:func:`benchmark.verify.verify_record`: its episode, and what its path did), a mismatch a
    :class:`RecordError` naming ``file:line``; records of other splits cannot be checked here.
    """
    seen: dict[tuple[str, str, str, int, int], Path] = {}
    by_language: dict[str, Groups] = defaultdict(lambda: defaultdict(lambda: defaultdict(list)))
    registered = set(list_splits()) if verify else set()
    for path in paths:
        path = Path(path)
        for line, record in enumerate(read_records(path), start=1):
            if record["split"] in registered:
                verify_record(record, load_split(record["split"]), f"{path}:{line}")
            language = record.get("language", "given")
            key = (language, record["split"], record["agent"], record["seed"], record["episode"])
            if key in seen:
                shown = "" if language == "given" else f" (language control {language!r})"
                raise RecordError(
                    f"{path}: episode {key[4]} of split {key[1]!r}, agent {key[2]!r}, seed {key[3]}{shown} "
                    f"is also in {seen[key]}"
                )
            seen[key] = path
            by_language[language][(record["split"], record["agent"])][record["seed"]].append(record)
    for groups in by_language.values():
        for by_seed in groups.values():
            for records in by_seed.values():
                records.sort(key=lambda r: r["episode"])
    return {language: {k: dict(v) for k, v in groups.items()} for language, groups in by_language.items()}


def group_records(paths: Iterable[str | Path]) -> Groups:
    """The records played with their own direction (the leaderboard's), as :func:`group_by_language`."""
    return group_by_language(paths).get("given", {})


#: Steps from which a direction counts as long in the language controls' second table.
LONG = 3


def controls_table(by_language: Mapping[str, Groups]) -> str:
    """``tables/language_controls.md``: full success of every agent that has controlled logs, per
    split, with its own direction and under each control (:mod:`benchmark.controls`); then the same
    on the directions of :data:`LONG` or more steps of the splits that also have shorter ones."""
    from benchmark.controls import LANGUAGE_CONTROLS

    controls = [c for c in LANGUAGE_CONTROLS[1:] if c in by_language]
    keys = sorted({key for c in controls for key in by_language[c]}, key=lambda k: (k[0], agent_sort_key(k[1])))
    languages = ["given", *controls]

    lines = [
        "# Language controls",
        "",
        "<!-- Generated by `python -m benchmark tables` from results/logs/; do not edit by hand. -->",
        "",
        "Full success in percent (95% interval: Wilson for one seed, t across seeds) when the agent is shown"
        " its own direction (`given`, the leaderboard's logs), another direction of the house whose goal is"
        " elsewhere (`swap`), or its own direction's words in a random order (`shuffle`); every episode is"
        " scored on its own direction. An agent that follows its words loses under `swap`; what it keeps"
        " under `shuffle` is what the words give without their order. `given` counts only the seeds and"
        " episodes that the controls played, so every cell of a row is the same episodes. Logs:"
        " `results/logs/controls/<control>/<agent>/<split>/`; `python -m benchmark controls` replays them.",
        "",
    ]
    header = ["| split | agent | seeds | episodes | " + " | ".join(languages) + " |",
              "|" + "---|" * (4 + len(languages))]

    def row(key: tuple[str, str], keep: Callable[[dict[str, Any]], bool]) -> str | None:
        """The row of ``key`` on the episodes that ``keep`` keeps, every column on the same ones."""
        wanted = {(seed, r["episode"]) for c in controls for seed, recs in by_language[c].get(key, {}).items()
                  for r in recs if keep(r)}
        if not wanted:
            return None
        cells = []
        for language in languages:
            by_seed = {seed: kept for seed, recs in by_language.get(language, {}).get(key, {}).items()
                       if (kept := [r for r in recs if (seed, r["episode"]) in wanted])}
            cells.append(_cell(score(by_seed)["full_success"], True) if by_seed else "—")
        seeds = len({seed for seed, _ in wanted})
        return f"| {key[0]} | {key[1]} | {seeds} | {len(wanted) // max(seeds, 1)} | " + " | ".join(cells) + " |"

    lines += [*header, *(line for key in keys if (line := row(key, lambda r: True)))]
    # The splits that mix short and long directions, again on their directions of LONG steps or more
    # only: a short direction can be followed from the views alone more often than a long one.
    given = by_language.get("given", {})
    mixed = [key for key in keys
             if len({r["waypoints"] >= LONG for recs in given.get(key, {}).values() for r in recs}) == 2]
    if mixed:
        lines += ["", f"On the directions of {LONG} or more steps of the splits that also have shorter ones:", "",
                  *header, *(line for key in mixed if (line := row(key, lambda r: r["waypoints"] >= LONG)))]
    return "\n".join(lines) + "\n"


def paper_results() -> list[dict[str, Any]]:
    """The paper's published figures (``benchmark/data/paper_results.json``, ``results`` list)."""
    text = resources.files("benchmark").joinpath("data/paper_results.json").read_text(encoding="utf-8")
    return json.loads(text)["results"]


def agent_sort_key(agent: str) -> tuple[int, str]:
    """The leaderboard's row order (:meth:`benchmark.experiments.Experiments.sort_key`)."""
    return load_experiments().sort_key(agent)


def _t_interval(values: Sequence[float]) -> tuple[float, float]:
    x = np.asarray(values, dtype=float)
    if x.size < 2:
        return (math.nan, math.nan)
    t = _T975[min(x.size - 2, len(_T975) - 1)] if x.size - 1 <= len(_T975) else M.Z95
    half = t * float(x.std(ddof=1)) / math.sqrt(x.size)
    return (float(x.mean()) - half, float(x.mean()) + half)


def score(by_seed: Mapping[int, list[dict[str, Any]]]) -> dict[str, Any]:
    """One leaderboard cell set: ``{metric: (value, lo, hi)}`` plus ``seeds`` and ``episodes``."""
    seeds = sorted(by_seed)
    summaries = [M.summarize(by_seed[s]) for s in seeds]
    out: dict[str, Any] = {"seeds": len(seeds), "episodes": sum(s["episodes"] for s in summaries)}
    for key, _, _ in METRICS:
        if len(seeds) == 1:
            lo, hi = summaries[0]["intervals"][key]
            out[key] = (summaries[0][key], lo, hi)
        else:
            values = [s[key] for s in summaries]
            lo, hi = _t_interval(values)
            # Every leaderboard metric lies in [0, 1]; a t interval from few seeds can overshoot.
            out[key] = (float(np.mean(values)), max(0.0, lo), min(1.0, hi))
    return out


def _fmt(value: float, percent: bool) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "—"
    return f"{100 * value:.1f}" if percent else f"{value:.3f}"


def _cell(triple: tuple[float, float, float] | None, percent: bool) -> str:
    if triple is None:
        return "—"
    value, lo, hi = triple
    if math.isnan(lo):
        return _fmt(value, percent)
    return f"{_fmt(value, percent)} [{_fmt(lo, percent)}, {_fmt(hi, percent)}]"


def _csv_num(value: Any) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    return f"{value:.6f}" if isinstance(value, float) else str(value)


def _splits(n: int) -> str:
    """``"1 split"``, ``"<n> splits"``: how many splits an IQM across splits is over."""
    return f"{n} split" if n == 1 else f"{n} splits"


def _paper_by_split() -> dict[str, list[dict[str, Any]]]:
    out: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for row in paper_results():
        out[row["split"]].append(row)
    return out


def split_table(split: str, scores: Mapping[str, dict[str, Any]], paper: Sequence[dict[str, Any]],
                marked: Mapping[str, str] | None = None, privileged: Iterable[str] = (),
                in_process: Iterable[str] = ()) -> list[str]:
    """Markdown lines of one split's table (agents in leaderboard order, paper rows last).

    ``marked`` maps an agent whose logs are not the split's standard run to why (:func:`nonstandard`):
    its row is marked † and a footnote after the table gives the reason. Agents in ``privileged`` are
    shown as ``<agent> (privileged)`` and those in ``in_process`` as ``<agent> (in-process)``, each
    with a footnote saying what that means.
    """
    marked, privileged, in_process = dict(marked or {}), set(privileged), set(in_process)
    head = "| agent | seeds | episodes | " + " | ".join(title for _, title, _ in METRICS) + " |"
    lines = [head, "|" + "---|" * (3 + len(METRICS))]
    agents = sorted(scores, key=agent_sort_key)
    for agent in agents:
        s = scores[agent]
        cells = [_cell(s[key], pct) for key, _, pct in METRICS]
        label = _label(agent, privileged, in_process) + (_MARK if agent in marked else "")
        lines.append(f"| {label} | {s['seeds']} | {s['episodes']} | " + " | ".join(cells) + " |")
    for row in paper:
        cells = [_fmt(row[_PAPER_KEYS[key]], pct) if key in _PAPER_KEYS else "—" for key, _, pct in METRICS]
        episodes = row["episodes"] if row["episodes"] is not None else "—"
        lines.append(f"| paper: {row['agent']} | — | {episodes} | " + " | ".join(cells) + " |")
    footnote = nonstandard_note({(split, agent): marked[agent] for agent in agents if agent in marked})
    notes = [footnote] if footnote else []
    if privileged & set(agents):
        notes.append(_PRIVILEGED_NOTE)
    if in_process & set(agents):
        notes.append(_IN_PROCESS_NOTE)
    return lines + [line for note in notes for line in ("", note)]


def _waypoint_lines(split: str, groups: Groups, agents: Sequence[str]) -> list[str]:
    counts = sorted({r["waypoints"] for a in agents for recs in groups[(split, a)].values() for r in recs})
    lines = ["| agent | " + " | ".join(f"{k} wp" for k in counts) + " |", "|" + "---|" * (1 + len(counts))]
    for agent in agents:
        pooled = [r for recs in groups[(split, agent)].values() for r in recs]
        rows = {row["waypoints"]: row for row in M.by_waypoints(pooled)}
        cells = [
            f"{_fmt(rows[k]['full'], True)} (n={rows[k]['episodes']})" if k in rows else "—" for k in counts
        ]
        lines.append(f"| {agent} | " + " | ".join(cells) + " |")
    return lines


def build_tables(groups: Groups, standards: Mapping[str, Standard] | None = None) -> dict[str, str]:
    """Every table file's text, keyed by its path relative to ``results/``.

    ``standards`` (default :func:`split_standards` of the logged splits) says each split's standard
    run; a (split, agent) that is not one is marked † and left out of the IQM across splits.
    """
    paper = _paper_by_split()
    splits = sorted({split for split, _ in groups})
    agents = sorted({agent for _, agent in groups}, key=agent_sort_key)
    standards = split_standards(splits) if standards is None else standards
    scores: dict[str, dict[str, dict[str, Any]]] = {
        split: {a: score(groups[(split, a)]) for a in agents if (split, a) in groups} for split in splits
    }
    marked: dict[str, dict[str, str]] = {split: {} for split in splits}  # split -> agent -> why not standard
    for (split, agent), by_seed in groups.items():
        if (why := nonstandard(split, by_seed, standards)) is not None:
            marked[split][agent] = why
    privileged, in_process = privileged_agents(groups), in_process_agents(groups)
    # IQM across splits of full success, over the standard runs; strata are (split, seed), resampled
    # within themselves.
    aggregate: dict[str, tuple[float, float, float, int]] = {}
    for agent in agents:
        strata = {
            (split, seed): [1.0 if r["outcome"] == "full" else 0.0 for r in recs]
            for (split, a), by_seed in groups.items() if a == agent and agent not in marked[split]
            for seed, recs in by_seed.items()
        }
        if strata:
            point, lo, hi = M.iqm_aggregate(strata, np.random.default_rng(M.BOOTSTRAP_SEED), reps=1000)
        else:
            point = lo = hi = math.nan
        aggregate[agent] = (point, lo, hi, len({s for s, _ in strata}))

    intro = [
        "<!-- Generated by `python -m benchmark tables` from results/logs/; do not edit by hand. -->",
        "",
        "Rates in percent. full: every waypoint reached; partial: some but not all; none: no waypoint"
        " (full + partial + none = 100; the paper's \"partially\" is full + partial). SPL (lengths in"
        " actions), nDTW and SDTW (Euclidean node distance, threshold 3 nodes) are means in [0, 1]."
        " Brackets: 95% intervals (one seed: Wilson for rates, bootstrap for means; several seeds: t"
        " interval across seeds). `paper:` rows are the published figures on the paper's own SUNCG"
        " houses, a reference rather than the same experiment.",
        "",
    ]
    md = ["# Leaderboard", "", *intro, "## Full success by split", ""]
    md.append("| agent | " + " | ".join(splits) + " | IQM across splits |")
    md.append("|" + "---|" * (2 + len(splits)))
    for agent in agents:
        cells = [(_fmt(scores[s][agent]["full_success"][0], True) + (_MARK if agent in marked[s] else ""))
                 if agent in scores[s] else "—" for s in splits]
        point, lo, hi, n = aggregate[agent]
        label = _label(agent, privileged, in_process)
        md.append(f"| {label} | " + " | ".join(cells) + f" | {_cell((point, lo, hi), True)} ({_splits(n)}) |")
    published: dict[str, dict[str, float]] = {}  # agent -> split -> full success, one row per agent
    for split in splits:
        for row in paper.get(split, []):
            published.setdefault(row["agent"], {})[split] = row["full"]
    for agent, by_split in published.items():
        row_cells = [_fmt(by_split[s], True) if s in by_split else "—" for s in splits]
        md.append(f"| paper: {agent} | " + " | ".join(row_cells) + " | — |")
    footnote = nonstandard_note({(split, agent): why for split in splits for agent, why in marked[split].items()},
                                name_splits=True)
    notes = [footnote] if footnote else []
    if privileged:
        notes.append(_PRIVILEGED_NOTE)
    if in_process:
        notes.append(_IN_PROCESS_NOTE)
    md += [line for note in notes for line in ("", note)]
    files: dict[str, str] = {}
    csv = [
        "split,agent,source,seeds,episodes,"
        + ",".join(f"{key},{key}_lo,{key}_hi" for key, _, _ in METRICS) + ",notes"
    ]

    def csv_notes(agent: str, split: str | None) -> str:  # no commas: the phrases have none
        parts = (["privileged"] if agent in privileged else []) + (["in-process"] if agent in in_process else []) + (
            [f"not standard: {marked[split][agent]}"] if split is not None and agent in marked[split] else [])
        return "; ".join(parts)

    for split in splits:
        table = split_table(split, scores[split], paper.get(split, []), marked[split], privileged, in_process)
        md += ["", f"## {split}", "", *table]
        present = [a for a in agents if a in scores[split]]
        files[f"tables/{split}.md"] = "\n".join(
            [f"# {split}", "", *intro, *table, "", "## Full success by number of waypoints", "",
             *_waypoint_lines(split, groups, present), ""]
        )
        for agent in present:
            s = scores[split][agent]
            nums = [_csv_num(v) for key, _, _ in METRICS for v in s[key]]
            csv.append(",".join([split, agent, "measured", str(s["seeds"]), str(s["episodes"]), *nums,
                                 csv_notes(agent, split)]))
        for row in paper.get(split, []):
            nums = []
            for key, _, _ in METRICS:
                nums += [_csv_num(float(row[_PAPER_KEYS[key]])) if key in _PAPER_KEYS else "", "", ""]
            csv.append(",".join([split, row["agent"], "paper", "", _csv_num(row["episodes"]), *nums, ""]))
    for agent in agents:
        point, lo, hi, n = aggregate[agent]
        nums = [_csv_num(point), _csv_num(lo), _csv_num(hi)] + [""] * (3 * (len(METRICS) - 1))
        csv.append(",".join([f"IQM({_splits(n)})", agent, "aggregate", "", "", *nums, csv_notes(agent, None)]))
    files["leaderboard.md"] = "\n".join(md) + "\n"
    files["leaderboard.csv"] = "\n".join(csv) + "\n"
    return files


CONTROLS_TABLE = "tables/language_controls.md"
COVERAGE_TABLE = "tables/route_coverage.md"
SEEDS_TABLE = "tables/seeds.md"


def seeds_table(groups: Groups) -> str | None:
    """``tables/seeds.md``: full success of each seed of every agent played with several seeds, per
    split, under the mean over them that the leaderboard shows; None when no agent has two seeds."""
    agents = sorted({agent for (_, agent), by_seed in groups.items() if len(by_seed) > 1}, key=agent_sort_key)
    if not agents:
        return None
    splits = sorted({split for split, _ in groups})
    lines = [
        "# Full success per seed",
        "",
        "<!-- Generated by `python -m benchmark tables` from results/logs/; do not edit by hand. -->",
        "",
        ("Full success in percent of every seed of the agents played with several seeds (for the reference"
         " agents, the training seed: each checkpoint is evaluated with its own seed), and the mean over them,"
         " which is the leaderboard's cell."),
        "",
        "| agent | seed | " + " | ".join(splits) + " |",
        "|" + "---|" * (2 + len(splits)),
    ]
    for agent in agents:
        rates = {split: {seed: sum(r["outcome"] == "full" for r in recs) / len(recs)
                         for seed, recs in groups.get((split, agent), {}).items()} for split in splits}
        for seed in sorted({seed for by_seed in rates.values() for seed in by_seed}):
            cells = [_fmt(rates[split][seed], True) if seed in rates[split] else "—" for split in splits]
            lines.append(f"| {agent} | {seed} | " + " | ".join(cells) + " |")
        means = [_fmt(float(np.mean(list(rates[split].values()))), True) if rates[split] else "—" for split in splits]
        lines.append(f"| {agent} | mean | " + " | ".join(means) + " |")
    return "\n".join(lines) + "\n"


def build_all(by_language: Mapping[str, Groups], standards: Mapping[str, Standard] | None = None) -> dict[str, str]:
    """:func:`build_tables` of the leaderboard's records, :func:`benchmark.coverage.coverage_table`
    as ``tables/route_coverage.md`` when the logs hold training routes and evaluation episodes in
    their houses, :func:`seeds_table` as ``tables/seeds.md`` when some agent has several seeds, and, when there are controlled records, :func:`controls_table` as
    ``tables/language_controls.md``. ``standards`` is :func:`build_tables`'s."""
    from benchmark.coverage import coverage_table

    given = by_language.get("given", {})
    files = build_tables(given, standards)
    if (text := coverage_table(given, agent_sort_key, load_experiments().trained_on)) is not None:
        files[COVERAGE_TABLE] = text
    if (text := seeds_table(given)) is not None:
        files[SEEDS_TABLE] = text
    if set(by_language) - {"given"}:
        files[CONTROLS_TABLE] = controls_table(by_language)
    return files


def write_tables(results: str | Path = "results", include_runs: bool = False,
                 standards: Mapping[str, Standard] | None = None, verify: bool = False) -> list[Path]:
    """Rebuild every table under ``results`` from its logs; returns the files written (sorted).
    ``standards`` is :func:`build_tables`'s (default: the registered splits'); ``verify`` checks every
    record of a registered split first (:func:`group_by_language`; ``benchmark tables`` does).
    A ``tables/language_controls.md``, ``tables/route_coverage.md`` or ``tables/seeds.md`` left from
    logs that are gone is removed."""
    results = Path(results)
    logs = find_logs(results, include_runs=include_runs)
    by_language = group_by_language(logs, verify=verify)
    if "given" not in by_language:
        raise FileNotFoundError(f"no episode logs (episodes.jsonl[.gz]) under {results / 'logs'}"
                                + (" other than runs under a language control" if by_language else ""))
    files = build_all(by_language, standards)
    written = []
    for rel in sorted({*files, CONTROLS_TABLE, COVERAGE_TABLE, SEEDS_TABLE}):
        if write_or_remove(results / rel, files.get(rel)):  # an optional table not built is removed
            written.append(results / rel)
    return written


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m benchmark tables [--results DIR] [--include-runs] [--no-verify]``."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m benchmark tables", description=__doc__.splitlines()[0])
    parser.add_argument("--results", default="results",
                        help="results folder (reads DIR/logs; the experiment families are read from "
                             "results/experiments.json of the working directory: run from the repository)")
    parser.add_argument("--include-runs", action="store_true", help="also read the scratch logs in DIR/runs")
    parser.add_argument("--no-verify", dest="verify", action="store_false",
                        help="skip checking each record against its split (its episode, and what its path did)")
    args = parser.parse_args(argv)
    try:
        written = write_tables(args.results, include_runs=args.include_runs, verify=args.verify)
    except (FileNotFoundError, RecordError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    for path in written:
        print(path)
    return 0
