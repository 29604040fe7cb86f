"""Figures of the trained reference agents, learning curves (paper Fig. 4a) and attention (Fig. 5), and the held-out table.

- ``fig4a_learning_curves.png`` is drawn from the training logs in ``results/training/``
  (``<agent>-<split>-s<seed>.csv``, long format ``env_step, updates, wall_time, key, value`` written
  by :mod:`agents.train`): the held-out evaluation's mean return and full success, and the full
  success of the training episodes, against env steps, the mean over seeds with the range across
  them. The 200,000-step runs of benchmark.reference's ``paper-200k`` family are logged as
  ``<agent>-200k-<split>-s<seed>.csv`` and drawn dashed, in the agent's colour. The figure draws
  the runs of one training split, ``paper-train-v0``; ``fig4a_learning_curves_gen.png`` those of
  ``gen-train-v0`` (the full-budget runs, and dashed the 150,000-step ``gen-150k`` runs,
  ``<agent>-150k-gen-train-v0-s<seed>.csv``), held out on ``gen-novel-v0`` (:data:`FIG4A_FILES`).
- ``fig4a_learning_curves_il.png``: the imitation runs (``<agent>-il-s<seed>.csv``, written by
  :mod:`agents.imitate`) against frames trained: their held-out full success on the first 60
  episodes of gen-novel-v0 and paper-novel-v0, and their training accuracy and loss.
- ``tables/held_out.md``: each run's mean held-out full success over the quarters of its run after
  the first 200,000 steps (:func:`held_out_table`), the figures README quotes for "no trend", for
  the runs of both training splits.
- ``fig5_attention.png`` plays one episode of a split with a checkpoint (the shipped
  FollowNet, ``follownet-paper-s0.pt``, unless ``--checkpoint`` names one; the only figure that
  runs an environment, because attention weights are not in the episode logs) and draws the
  attention over the direction's tokens at every step; ``fig5_attention_il.png`` the same for the
  shipped ``follownet-il``.
"""

from __future__ import annotations

import csv
import itertools
import re
from collections import defaultdict
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.base import REFERENCE_AGENTS
from benchmark.figures import pyplot, save_figure
from benchmark.records import write_or_remove
from benchmark.experiments import load_experiments

def training_log_pattern() -> re.Pattern[str]:
    """``<agent>[<tag>]-<split>-s<seed>.csv``: a reference agent's training log; the tag names a
    shorter budget (the families' ``log_tag`` in results/experiments.json: ``-200k`` for the
    ``paper-200k`` family, ``-150k`` for ``gen-150k``)."""
    return re.compile(r"^(?P<agent>(?:%s)(?:%s)?)-(?P<split>.+)-s(?P<seed>\d+)\.csv$"
                      % ("|".join(map(re.escape, REFERENCE_AGENTS)),
                         "|".join(map(re.escape, load_experiments().log_tags()))))
#: (log key, axis label): the held-out evaluation every 10k steps (greedy, 100 fixed episodes of the
#: held-out split), and the full success of the training episodes themselves over each 10k-step
#: log window (epsilon-greedy on the training schedule; the paper's Fig. 4a top panel plots the
#: training set's average return).
CURVES = (("eval/episodic_return", "held-out mean return"), ("eval/full_success", "held-out full success"),
          ("charts/full_success", "training episodes: full success"))
COLORS = {"follownet": "tab:blue", "no-attention": "tab:red"}  # the paper's colours


def read_series(path: Path) -> dict[str, list[tuple[int, float]]]:
    """``{key: [(env_step, value), ...]}`` of one long-format training log (agents.train, agents.imitate)."""
    series: dict[str, list] = defaultdict(list)
    with path.open(newline="") as handle:
        for row in csv.DictReader(handle):
            series[row["key"]].append((int(row["env_step"]), float(row["value"])))
    return dict(series)


def read_training_logs(folder: str | Path, split: str = "paper-train-v0") -> dict[str, dict[int, dict[str, list]]]:
    """``{agent: {seed: {key: [(env_step, value), ...]}}}`` for the training logs of ``split``."""
    out: dict[str, dict[int, dict[str, list]]] = defaultdict(dict)
    for path in sorted(Path(folder).glob("*.csv")):
        match = training_log_pattern().match(path.name)
        if not match or match["split"] != split:
            continue
        out[match["agent"]][int(match["seed"])] = read_series(path)
    return dict(out)


#: Points of the centred moving average drawn over each curve (the raw mean is drawn faintly
#: beneath): one held-out evaluation is only 100 greedy episodes, so consecutive points scatter by
#: several percent.
SMOOTHING = 9


def smooth(values: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average of ``values`` over ``window`` (odd) points, over fewer near the ends so
    that the result has the same length; a window wider than the series averages all of it."""
    if window < 1 or window % 2 == 0:
        raise ValueError(f"the moving average needs an odd window of at least 1 point, got {window}")
    values = np.asarray(values, dtype=float)
    half = window // 2
    sums = np.concatenate([[0.0], np.cumsum(values)])
    lo = np.clip(np.arange(len(values)) - half, 0, len(values))
    hi = np.clip(np.arange(len(values)) + half + 1, 0, len(values))
    return (sums[hi] - sums[lo]) / (hi - lo)


def fig4a(logs: dict[str, dict[int, dict[str, list]]], path: Path, title: str = "paper-train-v0") -> Path:
    """Held-out return and full success, and the training episodes' full success, against env steps,
    per agent: mean over seeds (faint) and its moving average over :data:`SMOOTHING` points, the
    range across seeds shaded. When some agent's runs are much shorter than the longest (the
    ``-200k`` family beside the full budget), a second row zooms on their range."""
    plt = pyplot()
    curves: dict[str, list[tuple[str, list[int], np.ndarray]]] = {}
    for key, _ in CURVES:
        curves[key] = []
        for agent in sorted(logs):
            runs = [dict(s.get(key, [])) for s in logs[agent].values()]
            steps = sorted(set.intersection(*(set(r) for r in runs))) if runs else []
            if steps:
                curves[key].append((agent, steps, np.array([[r[t] for t in steps] for r in runs])))
    ends = [steps[-1] for drawn in curves.values() for _, steps, _ in drawn]
    zoom = min(ends) if ends and min(ends) < 0.5 * max(ends) else None
    rows = 1 if zoom is None else 2
    fig, axes = plt.subplots(rows, len(CURVES), figsize=(4.2 * len(CURVES), 3.2 * rows), squeeze=False)
    for row in range(rows):
        for ax, (key, label) in zip(axes[row], CURVES):
            for agent, steps, values in curves[key]:
                short = next((tag for tag in load_experiments().log_tags() if agent.endswith(tag)), "")
                color = COLORS.get(agent.removesuffix(short))
                style = "--" if short else "-"
                seeds = f"{len(values)} seed{'s' if len(values) > 1 else ''}"
                mean = values.mean(0)
                ax.plot(steps, mean, style, color=color, alpha=0.25, linewidth=0.6)
                ax.plot(steps, smooth(mean, SMOOTHING), style, color=color, label=f"{agent} ({seeds})")
                if len(values) > 1:
                    ax.fill_between(steps, smooth(values.min(0), SMOOTHING), smooth(values.max(0), SMOOTHING),
                                    color=color, alpha=0.2, linewidth=0)
            ax.xaxis.set_major_formatter(lambda x, _pos: f"{x / 1000:g}k")
            ax.set_xlabel("env steps (robot-steps)")
            ax.set_ylabel(label)
            if row == 0:
                ax.set_title(f"trained on {title}", fontsize=9)
            else:
                ax.set_xlim(0, zoom * 1.02)
                ax.set_title(f"trained on {title}: the first {zoom / 1000:.0f}k steps", fontsize=9)
            ax.legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, path)


def attention_episode(checkpoint: str | Path | None, split: str, episode: int, agent: Any = None,
                      env: Any = None) -> tuple[list[str], np.ndarray, str]:
    """Play one episode alone with a FollowNet checkpoint (epsilon-greedy as on the leaderboard, seed
    0); (tokens, attention [steps, tokens], outcome). ``agent`` / ``env`` reuse ones already built."""
    from agents.follownet import FollowNetAgent
    from envs.faces.single import FollowNetEnv
    from envs.language import tokenize

    agent = FollowNetAgent(checkpoint, attention=True) if agent is None else agent
    env = FollowNetEnv(split) if env is None else env
    obs, info = env.reset(options={"episode": episode})
    tokens = tokenize(info["direction"])
    agent.reset({"robot": info})
    rows, outcome = [], "none"
    done = False
    while not done:
        action = agent.act({"robot": obs})["robot"]
        rows.append(agent.last_attention["robot"][: len(tokens)])
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        if done:
            outcome = info["episode_stats"]["outcome"]
    return tokens, np.array(rows), outcome


def fig5(checkpoint: str | Path | None, split: str, episode: int | None, path: Path, search: int | None = None,
         agent: Any = None) -> Path:
    """Heat map of the attention over the direction's tokens (rows) at every step (columns).

    ``episode=None`` shows the first fully successful episode among the split's first ``search``
    (default: all of them; the paper shows a successful one), or episode 0 when there is none.
    ``agent`` replaces the FollowNet checkpoint's agent by any agent with ``last_attention`` (the
    recurrent ``follownet-il``, whose attention moves along the direction as it goes).
    """
    from agents.follownet import FollowNetAgent
    from envs.faces.single import FollowNetEnv

    agent = FollowNetAgent(checkpoint, attention=True) if agent is None else agent
    env = FollowNetEnv(split)
    candidates = [episode] if episode is not None else range(len(env.split.episodes) if search is None else search)
    first = None
    for candidate in candidates:
        played = attention_episode(checkpoint, split, candidate, agent=agent, env=env)
        first = first or (candidate, played)
        if episode is not None or played[2] == "full":
            break
    else:  # no successful episode among the candidates: show the first one
        candidate, played = first
    tokens, attention, outcome = played
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(min(13.0, max(5.0, 0.25 * len(attention) + 3)), max(3.0, 0.18 * len(tokens) + 1)))
    image = ax.imshow(attention.T, aspect="auto", cmap="magma", interpolation="nearest", vmin=0.0, vmax=1.0)
    fig.colorbar(image, ax=ax, fraction=0.04, pad=0.02).set_label("attention weight", fontsize=7)
    ax.set_yticks(range(len(tokens)))
    ax.set_yticklabels(tokens, fontsize=7)
    ax.set_xlabel("time step")
    how = f"epsilon {agent.epsilon:g}" if hasattr(agent, "epsilon") else "greedy"
    ax.set_title(f"{agent.name} attention ({how}), {split} episode {candidate} ({outcome})", fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path)


#: Env steps after which :func:`held_out_table` cuts a run into quarters (the ``-200k`` runs end here).
QUARTERS_FROM = 200_000
HELD_OUT_TABLE = "tables/held_out.md"


def held_out_table(runs: Mapping[str, dict[str, dict[int, dict[str, list]]]], start: int = QUARTERS_FROM,
                   key: str = "eval/full_success") -> str | None:
    """``tables/held_out.md``: for every run longer than ``start`` env steps, the mean of its held-out
    ``key`` over each quarter of the rest of it (evaluations at ``a < step <= b``), and over all of
    the rest; None when no run is that long. A curve that still climbs rises from quarter to quarter.
    ``runs`` maps a training split to its runs (``read_training_logs(folder, split)``); each row names
    the split a run was trained on and the held-out split it was evaluated on."""
    from agents.train import HELD_OUT

    rows = []
    for split in sorted(runs, key=lambda name: (not name.startswith("paper"), name)):  # the paper's first
        logs = runs[split]
        for agent in sorted(logs):
            for seed, series in sorted(logs[agent].items()):
                points = series.get(key, [])
                end = max((step for step, _ in points), default=0)
                if end <= start:
                    continue
                edges = np.linspace(start, end, 5)
                cells = []
                for a, b in [*itertools.pairwise(edges), (start, end)]:
                    values = [v for step, v in points if a < step <= b]
                    cells.append(f"{100 * np.mean(values):.1f}" if values else "—")
                rows.append(f"| {split} | {HELD_OUT.get(split, split)} | {agent} | {seed} | {start:,}-{end:,} | "
                            + " | ".join(cells) + " |")
    if not rows:
        return None
    return "\n".join([
        "# Held-out success over training",
        "",
        "<!-- Generated by `python -m benchmark learning` from results/training/; do not edit by hand. -->",
        "",
        (f"Mean held-out full success in percent (`{key}`: the greedy evaluation on 100 fixed episodes of the"
         " run's held-out split every 10,000 env steps; Fig. 4a's middle panel) of each run, over each quarter"
         f" of the run after its first {start:,} env steps, and over all of them."),
        "",
        "| trained on | held out | agent | seed | env steps | quarter 1 | quarter 2 | quarter 3 | quarter 4 | all |",
        "|---|---|---|---|---|---|---|---|---|---|",
        *rows,
    ]) + "\n"


#: ``<agent>-il-s<seed>.csv``: an imitation run's log (agents.imitate; ``env_step`` counts frames trained).
IL_LOG = re.compile(r"^(?P<agent>(?:%s)-il)-s(?P<seed>\d+)\.csv$" % "|".join(map(re.escape, REFERENCE_AGENTS)))
#: (log key, axis label) of the imitation runs' figure.
IL_CURVES = (("eval/gen-novel-v0/full_success", "gen-novel-v0 full success (first 60 ep.)"),
             ("eval/paper-novel-v0/full_success", "paper-novel-v0 full success (first 60 ep.)"),
             ("charts/accuracy", "training: accuracy on the oracle's actions"),
             ("losses/bc_loss", "training: cross-entropy"))
IL_FIGURE = "fig4a_learning_curves_il.png"


def read_il_logs(folder: str | Path) -> dict[str, dict[int, dict[str, list]]]:
    """``{agent: {seed: {key: [(frames, value), ...]}}}`` of the imitation runs' logs in ``folder``."""
    out: dict[str, dict[int, dict[str, list]]] = defaultdict(dict)
    for path in sorted(Path(folder).glob("*-il-s*.csv")):
        match = IL_LOG.match(path.name)
        if not match:
            continue
        out[match["agent"]][int(match["seed"])] = read_series(path)
    return dict(out)


def aligned(runs: Sequence[Sequence[tuple[float, float]]]) -> tuple[np.ndarray, np.ndarray]:
    """``(steps, values[run, step])``: runs logged at their own frame counts (an imitation run logs
    when an update passes the mark, so seeds differ by a few hundred frames), each interpolated
    linearly at the first run's points inside the range every run covers, give or take half the
    first run's median gap (held at its end value there). Empty if a run is."""
    if not runs or not all(runs):
        return np.zeros(0), np.zeros((len(runs), 0))
    series = [np.array(sorted(r), dtype=np.float64) for r in runs]
    first = series[0][:, 0]
    slack = float(np.median(np.diff(first))) / 2 if len(first) > 1 else 0.0
    low, high = max(r[0, 0] for r in series) - slack, min(r[-1, 0] for r in series) + slack
    steps = first[(first >= low) & (first <= high)]
    return steps, np.array([np.interp(steps, r[:, 0], r[:, 1]) for r in series]).reshape(len(series), len(steps))


def fig4a_il(logs: Mapping[str, dict[int, dict[str, list]]], path: Path) -> Path:
    """The imitation runs against frames trained: held-out full success (greedy, the deadlock rule on,
    with the evaluator), and the training accuracy and loss; per agent the mean over seeds with the
    range across them (the points where every seed has a value)."""
    plt = pyplot()
    fig, axes = plt.subplots(1, len(IL_CURVES), figsize=(3.6 * len(IL_CURVES), 3.0), squeeze=False)
    for ax, (key, label) in zip(axes[0], IL_CURVES):
        for agent in sorted(logs):
            steps, values = aligned([s.get(key, []) for s in logs[agent].values()])
            if not len(steps):
                continue
            color = COLORS.get(agent.removesuffix("-il"))
            smoothing = 1 if key.startswith("eval/") else SMOOTHING
            ax.plot(steps, smooth(values.mean(0), smoothing), color=color,
                    label=f"{agent} ({len(values)} seed{'s' if len(values) > 1 else ''})", marker="o" if smoothing == 1 else None,
                    markersize=3)
            if len(values) > 1:
                ax.fill_between(steps, values.min(0), values.max(0), color=color, alpha=0.2, linewidth=0)
        ax.xaxis.set_major_formatter(lambda x, _pos: f"{x / 1e6:g}M")
        ax.set_xlabel("frames trained (robot-steps)")
        ax.set_ylabel(label, fontsize=8)
        ax.legend(fontsize=7)
    fig.suptitle("recurrent FollowNet, behaviour cloning of the oracle (agents.imitate)", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)


#: Training splits whose runs ``python -m benchmark learning`` draws, each with its Fig. 4a file.
FIG4A_FILES = {"paper-train-v0": "fig4a_learning_curves.png", "gen-train-v0": "fig4a_learning_curves_gen.png"}


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m benchmark learning [--results DIR] [--split S] [--episode I]``: Fig. 4a, the
    held-out table and Fig. 5.

    An unknown ``--split``, an ``--episode`` outside it or a missing ``--checkpoint`` prints one
    ``error: ...`` line and exits 2 before any figure or table is written."""
    import argparse
    import sys

    parser = argparse.ArgumentParser(prog="python -m benchmark learning", description=__doc__.split("\n\n")[0])
    parser.add_argument("--results", default="results",
                        help="results folder: reads <results>/training/, writes <results>/figures/ and "
                             f"<results>/{HELD_OUT_TABLE}")
    parser.add_argument("--split", default="paper-novel-v0", help="split of the attention episode")
    parser.add_argument("--episode", type=int, default=None,
                        help="episode index of the attention figure (default: the first fully successful one)")
    parser.add_argument("--checkpoint", default=None,
                        help="FollowNet checkpoint (default: the shipped one, follownet-paper-s0.pt)")
    args = parser.parse_args(argv)
    from envs.tasks.splits import UnknownSplitError, load_split

    try:
        split = load_split(args.split)
        problem = None
    except UnknownSplitError as error:
        split, problem = None, f"--split: {error}"
    if problem is None and args.episode is not None and not 0 <= args.episode < len(split.episodes):
        problem = f"--episode {args.episode}: {args.split} has episodes 0 to {len(split.episodes) - 1}"
    if problem is None and args.checkpoint is not None and not Path(args.checkpoint).is_file():
        problem = f"--checkpoint: no such file {args.checkpoint}"
    if problem is not None:
        print(f"error: {' '.join(problem.split())}", file=sys.stderr)
        return 2
    results = Path(args.results)
    runs = {split: read_training_logs(results / "training", split) for split in FIG4A_FILES}
    for split, logs in runs.items():
        if logs:
            print(fig4a(logs, results / "figures" / FIG4A_FILES[split], title=split))
    il_logs = read_il_logs(results / "training")
    if il_logs:
        print(fig4a_il(il_logs, results / "figures" / IL_FIGURE))
    if write_or_remove(results / HELD_OUT_TABLE, held_out_table(runs)):  # None: no logs left, the table goes
        print(results / HELD_OUT_TABLE)
    print(fig5(args.checkpoint, args.split, args.episode, results / "figures" / "fig5_attention.png"))
    from agents.follownet import CHECKPOINT_DIR

    if (CHECKPOINT_DIR / "follownet-il-s0.pt").exists():  # the recurrent agent's attention moves with the steps
        from agents.imitation import follownet_il

        print(fig5(None, args.split, args.episode, results / "figures" / "fig5_attention_il.png", agent=follownet_il()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
