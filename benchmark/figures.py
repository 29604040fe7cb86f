"""The paper's figures, redrawn from the stored episode logs (``python -m benchmark figures``).

Written to ``results/figures/`` (matplotlib, Agg), records of several seeds pooled:

- ``fig4b_waypoint_fraction.png``: histogram of the fraction of waypoints reached, per agent, on
  each figure split, with the paper's published histogram as black markers where it is known
  (on two-step directions the paper's full / partial-or-better / none figures fix it entirely);
- ``fig7c_success_vs_waypoints.png``: full-success rate (95% Wilson bars) against the direction's
  number of waypoints;
- ``fig7a_steps_successful.png``: steps of the fully successful episodes (box plots);
- ``fig7b_turning.png``: fraction of turning actions in successful and unsuccessful episodes, by
  number of waypoints;
- ``fig6_success_per_word.png``: full-success rate per word of the direction, without the privileged
  agents (:func:`fig6_agents`).

Figure splits: :data:`FIGURE_SPLITS` where logs exist (the paper's hold-out and new-start sets and
the unseen-houses split). Agents: the baselines, ``follownet``, ``no-attention`` and any other
agent logged, but not the reference agents' variants (:func:`figure_agents`; ``--agents`` picks).
Fig. 6 leaves out the privileged agents (the oracle) unless ``--agents`` names them: one that
finishes every episode has a 100% bar at every word, which says nothing of the words and crowds out
the bars of the agents that read them.
"""

from __future__ import annotations

import os
import sys
from collections import defaultdict
from collections.abc import Collection, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.base import REFERENCE_AGENTS
from benchmark import metrics as M
from benchmark.experiments import load_experiments
from benchmark.records import RecordError
from benchmark.tables import Groups, agent_sort_key, find_logs, group_records, paper_results, privileged_agents

__all__ = ["FIGURE_SPLITS", "draw_figures", "fig6_agents", "figure_agents", "main", "pooled"]

FIGURE_SPLITS: tuple[str, ...] = ("paper-novel-v0", "paper-newstart-v0", "gen-unseen-v0")
_DPI = 72
_PNG_META = {"Software": None}


def pooled(groups: Mapping[tuple[str, str], Mapping[int, list[dict[str, Any]]]]) -> dict[str, dict[str, list[dict]]]:
    """``{split: {agent: records of every seed}}``."""
    out: dict[str, dict[str, list[dict]]] = defaultdict(dict)
    for (split, agent), by_seed in groups.items():
        out[split][agent] = [r for seed in sorted(by_seed) for r in by_seed[seed]]
    return dict(out)


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend (figures are files; no window opens)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _agents(data: Mapping[str, Mapping[str, list]], splits: Sequence[str]) -> list[str]:
    return sorted({a for s in splits for a in data[s]}, key=agent_sort_key)


def _colors(agents: Sequence[str]) -> dict[str, Any]:
    plt = pyplot()
    cmap = plt.get_cmap("tab10")
    return {a: cmap(i % 10) for i, a in enumerate(agents)}


def save_figure(fig: Any, path: Path) -> Path:
    """Write ``fig`` to ``path`` as a PNG with fixed metadata (bit-for-bit repeatable), atomically; close it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.png")
    fig.savefig(tmp, dpi=_DPI, metadata=_PNG_META)
    os.replace(tmp, path)
    pyplot().close(fig)
    return path


def _legend(fig: Any, axes: Sequence[Any]) -> None:
    """One legend for the whole figure, below its axes (so that it covers no data), then the layout."""
    handles, labels = [], []
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            if label not in labels:
                handles.append(handle)
                labels.append(label)
    ncol = min(len(labels), 7) or 1
    rows = -(-len(labels) // ncol)
    height = fig.get_figheight()
    bottom = min(0.5, (0.25 * rows + 0.15) / height)  # inches of legend as a fraction of the figure
    if labels:
        fig.legend(handles, labels, loc="lower center", ncol=ncol, fontsize=7, frameon=False)
    fig.tight_layout(rect=(0, bottom if labels else 0, 1, 1))


def _grid(n: int, width: float = 4.2, height: float = 3.0):
    plt = pyplot()
    fig, axes = plt.subplots(1, n, figsize=(width * n, height), squeeze=False)
    return fig, list(axes[0])


def fig4b(data: Mapping[str, Mapping[str, list]], splits: Sequence[str], path: Path) -> Path:
    """Fraction-of-waypoints histograms (the paper's Fig. 4b)."""
    agents = _agents(data, splits)
    colors = _colors(agents)
    paper = list(paper_results())
    fig, axes = _grid(len(splits))
    for ax, split in zip(axes, splits):
        present = [a for a in agents if a in data[split]]
        hists = {a: M.waypoint_fraction_histogram(data[split][a]) for a in present}
        bins = sorted({f for h in hists.values() for f in h})
        width = 0.8 / max(1, len(present))
        x = np.arange(len(bins))
        for i, a in enumerate(present):
            n = len(data[split][a])
            ax.bar(x + (i - (len(present) - 1) / 2) * width, [hists[a].get(b, 0) / n for b in bins], width,
                   label=a, color=colors[a])
        waypoints = {r["waypoints"] for a in present for r in data[split][a]}
        for row in paper:
            # The published histogram is only determined for two-step directions.
            if row["split"] == split and waypoints == {2}:
                known = {0.0: row["none"], 0.5: row["partial"], 1.0: row["full"]}
                xs = [bins.index(b) for b in known if b in bins]
                ys = [known[bins[j]] for j in xs]
                ax.plot(xs, ys, "k^" if row["agent"] == "follownet" else "kv", label=f"paper: {row['agent']}")
        ax.set_xticks(x, [f"{b:.2f}" for b in bins], fontsize=7)
        ax.set_title(split, fontsize=9)
        ax.set_xlabel("fraction of waypoints reached", fontsize=8)
        ax.set_ylabel("fraction of episodes", fontsize=8)
        ax.set_ylim(0, 1)
    _legend(fig, axes)
    return save_figure(fig, path)


def fig7c(data: Mapping[str, Mapping[str, list]], splits: Sequence[str], path: Path) -> Path:
    """Full success against the number of waypoints (the paper's Fig. 7c)."""
    agents = _agents(data, splits)
    colors = _colors(agents)
    fig, axes = _grid(len(splits))
    for ax, split in zip(axes, splits):
        for i, a in enumerate(x for x in agents if x in data[split]):
            rows = M.by_waypoints(data[split][a])
            k = np.array([r["waypoints"] for r in rows], dtype=float) + (i - len(agents) / 2) * 0.04
            full = np.array([r["full"] for r in rows])
            # Clipped at 0: a Wilson bound can sit a rounding error inside the point estimate.
            err = np.clip(np.array([[r["full"] - r["full_lo"] for r in rows], [r["full_hi"] - r["full"] for r in rows]]),
                          0, None)
            ax.errorbar(k, full, yerr=err, marker="o", ms=3, capsize=2, label=a, color=colors[a])
        ax.set_title(split, fontsize=9)
        ax.set_xlabel("waypoints in the direction", fontsize=8)
        ax.set_ylabel("full success", fontsize=8)
        ax.set_ylim(-0.02, 1.02)
    _legend(fig, axes)
    return save_figure(fig, path)


def fig7a(data: Mapping[str, Mapping[str, list]], splits: Sequence[str], path: Path) -> Path:
    """Steps of fully successful episodes (the paper's Fig. 7a)."""
    agents = _agents(data, splits)
    fig, axes = _grid(len(splits))
    for ax, split in zip(axes, splits):
        present = [a for a in agents if a in data[split]]
        steps = [M.steps_of_successful(data[split][a]) for a in present]
        labels = [f"{a}\n(n={len(s)})" for a, s in zip(present, steps)]
        ax.boxplot([s if s else [np.nan] for s in steps], showfliers=False)
        ax.set_xticks(range(1, len(present) + 1), labels, fontsize=6)
        ax.set_title(split, fontsize=9)
        ax.set_ylabel("steps (successful episodes)", fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path)


def fig7b(data: Mapping[str, Mapping[str, list]], splits: Sequence[str], path: Path) -> Path:
    """Fraction of turning actions, successful vs unsuccessful, by number of waypoints (Fig. 7b)."""
    agents = _agents(data, splits)
    colors = _colors(agents)
    fig, axes = _grid(len(splits))
    for ax, split in zip(axes, splits):
        present = [a for a in agents if a in data[split]]
        counts = sorted({r["waypoints"] for a in present for r in data[split][a]})
        width = 0.8 / max(1, len(present))
        for i, a in enumerate(present):
            rows = {(r["waypoints"], r["successful"]): r for r in M.turning_by_waypoints(data[split][a])}
            x = np.arange(len(counts)) + (i - (len(present) - 1) / 2) * width
            ok = [rows[(k, True)]["turn_fraction"] if (k, True) in rows else np.nan for k in counts]
            bad = [rows[(k, False)]["turn_fraction"] if (k, False) in rows else np.nan for k in counts]
            ax.bar(x, bad, width, color=colors[a], alpha=0.35)
            ax.plot(x, ok, "o", ms=3, color=colors[a], label=a)
        ax.set_xticks(np.arange(len(counts)), [str(k) for k in counts])
        ax.set_title(f"{split}\nbars: unsuccessful, dots: successful", fontsize=8)
        ax.set_xlabel("waypoints in the direction", fontsize=8)
        ax.set_ylabel("fraction of turning actions", fontsize=8)
        ax.set_ylim(0, 1)
    _legend(fig, axes)
    return save_figure(fig, path)


def fig6(data: Mapping[str, Mapping[str, list]], splits: Sequence[str], path: Path, min_count: int = 5,
         agents: Collection[str] | None = None) -> Path:
    """Full success per word of the direction (the paper's Fig. 6), words used by >= ``min_count`` episodes.

    ``agents`` (default: every agent in ``data``) are the agents drawn, :func:`fig6_agents` in
    :func:`draw_figures`; each keeps the colour it has in the other figures."""
    plt = pyplot()
    logged = _agents(data, splits)
    colors = _colors(logged)
    drawn = [a for a in logged if agents is None or a in agents]
    fig, axes = plt.subplots(len(splits), 1, figsize=(11, 2.6 * len(splits)), squeeze=False)
    for ax, split in zip(axes[:, 0], splits):
        present = [a for a in drawn if a in data[split]]
        per = {a: {r["word"]: r for r in M.by_word(data[split][a], min_count=min_count)} for a in present}
        words = sorted({w for rows in per.values() for w in rows})
        width = 0.8 / max(1, len(present))
        x = np.arange(len(words))
        for i, a in enumerate(present):
            ax.bar(x + (i - (len(present) - 1) / 2) * width, [per[a][w]["full"] if w in per[a] else 0 for w in words],
                   width, color=colors[a], label=a)
        ax.set_xticks(x, words, rotation=90, fontsize=6)
        ax.set_xlim(-1, len(words))
        ax.set_ylim(0, 1)
        ax.set_title(f"{split}: full success per word (words in >= {min_count} episodes)", fontsize=9)
    _legend(fig, list(axes[:, 0]))
    return save_figure(fig, path)


def figure_agents(agents: Sequence[str]) -> list[str]:
    """The agents the figures draw by default: all but the reference agents' variants (``-greedy``,
    ``-200k``, ``-gen``, ``-il-norule``, ...), which the leaderboard compares; ``follownet``,
    ``no-attention``, ``follownet-il``, ``no-attention-il``, the baselines and any other agent stay."""
    experiments = load_experiments()
    imitation = [name for name, family in experiments.families.items() if family.imitation]
    headline = set(REFERENCE_AGENTS) | {experiments.reference_name(a, f) for f in imitation for a in REFERENCE_AGENTS}
    return [a for a in agents if a in headline or experiments.trained_on(a) is None]


def fig6_agents(agents: Sequence[str], groups: Groups) -> list[str]:
    """The agents Fig. 6 draws by default: ``agents`` but those whose records say ``privileged``
    (:func:`benchmark.tables.privileged_agents` of ``groups``). The oracle finishes every episode, so
    its bar would be 100% at every word: it says nothing of the words and crowds out the learnt agents."""
    privileged = privileged_agents(groups)
    return [a for a in agents if a not in privileged]


def draw_figures(results: str | Path = "results", splits: Sequence[str] | None = None,
                 include_runs: bool = False, agents: Sequence[str] | None = None) -> list[Path]:
    """Draw every figure from the logs under ``results`` for ``agents`` (default:
    :func:`figure_agents` of those logged, and in Fig. 6 :func:`fig6_agents` of them); returns the
    files written."""
    results = Path(results)
    logs = find_logs(results, include_runs=include_runs)
    if not logs:
        raise FileNotFoundError(f"no episode logs (episodes.jsonl[.gz]) under {results / 'logs'}")
    groups = group_records(logs)
    data = pooled(groups)
    logged = sorted({a for by_agent in data.values() for a in by_agent}, key=agent_sort_key)
    if agents is None:
        agents = figure_agents(logged)
        word_agents = fig6_agents(agents, groups)
    elif unknown := [a for a in agents if a not in logged]:
        raise FileNotFoundError(f"no episode logs of agent {unknown[0]!r} under {results / 'logs'}; "
                                f"logged: {', '.join(logged)}")
    else:
        word_agents = list(agents)  # asked for by name: drawn in Fig. 6 too, privileged or not
    data = {split: {a: recs for a, recs in by_agent.items() if a in agents} for split, by_agent in data.items()}
    data = {split: by_agent for split, by_agent in data.items() if by_agent}
    if splits is None:
        chosen = [s for s in FIGURE_SPLITS if s in data] or sorted(data)[:3]
    elif unknown := [s for s in splits if s not in data]:
        raise FileNotFoundError(f"no episode logs of split {unknown[0]!r} (of the agents drawn) under "
                                f"{results / 'logs'}; logged: {', '.join(sorted(data))}")
    else:
        chosen = list(splits)
    out = results / "figures"
    return [
        fig4b(data, chosen, out / "fig4b_waypoint_fraction.png"),
        fig7c(data, chosen, out / "fig7c_success_vs_waypoints.png"),
        fig7a(data, chosen, out / "fig7a_steps_successful.png"),
        fig7b(data, chosen, out / "fig7b_turning.png"),
        fig6(data, chosen, out / "fig6_success_per_word.png", agents=word_agents),
    ]


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m benchmark figures [--results DIR] [--splits NAME ...] [--include-runs]``."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m benchmark figures", description="Draw the paper's figures from the logs.")
    parser.add_argument("--results", default="results")
    parser.add_argument("--splits", nargs="+", default=None, help=f"splits to draw (default {', '.join(FIGURE_SPLITS)})")
    parser.add_argument("--include-runs", action="store_true", help="also read the scratch logs in DIR/runs")
    parser.add_argument("--agents", nargs="+", default=None,
                        help="agents to draw (default: all but the reference agents' -greedy, -200k and -gen variants,"
                             " and in Fig. 6 but the privileged oracle)")
    args = parser.parse_args(argv)
    try:
        written = draw_figures(args.results, args.splits, args.include_runs, args.agents)
    except (FileNotFoundError, RecordError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    for path in written:
        print(path)
    return 0
