"""``python -m benchmark baselines``: score the oracle and the simple baselines on every split.

Each (agent, split) is evaluated with seed 0 into ``results/runs/<agent>/<split>/`` (scratch) and
its records are stored compressed, byte-stably, as ``results/logs/<agent>/<split>/episodes.jsonl.gz``
(committed: a fresh clone rebuilds the tables from them without running anything).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from pathlib import Path

from benchmark.records import write_records

__all__ = ["BASELINES", "check_arguments", "main", "run_baselines"]

BASELINES: tuple[str, ...] = ("oracle", "random", "forward", "turn-at-wall")


def check_arguments(agents: Sequence[str], splits: Sequence[str] | None, jobs: int = 1) -> list[str]:
    """The splits to play (``splits``, or every registered split when None), after checking that
    ``jobs`` is a positive integer, every split is registered and every agent spec loads; raises
    ``ValueError`` naming the first bad one (:class:`agents.registry.AgentSpecError` for an agent)
    before anything is played."""
    from agents.registry import AgentSpecError, load_agent
    from benchmark.grid import check_jobs
    from envs.tasks.splits import list_splits

    check_jobs(jobs)
    known = list_splits()
    splits = known if splits is None else list(splits)
    unknown = [s for s in splits if s not in known]
    if unknown:
        raise ValueError(f"--splits: unknown split {unknown[0]!r} (known: {', '.join(known)})")
    if not splits or not agents:
        raise ValueError(f"--{'splits' if not splits else 'agents'}: nothing to evaluate")
    for agent in agents:
        try:
            load_agent(agent)
        except AgentSpecError as error:  # names the spec, e.g. "unknown agent 'nosuch': use one of ..."
            raise AgentSpecError(f"--agents: {error}") from error
    return splits


def run_baselines(results: str | Path = "results", agents: Sequence[str] = BASELINES,
                  splits: Sequence[str] | None = None, seed: int = 0, progress: bool = True,
                  jobs: int = 1, ray: str | None = None) -> list[tuple[str, str, dict, float]]:
    """Evaluate ``agents`` on ``splits`` (default: every split) and store their compressed logs.

    Returns ``(agent, split, summary, seconds)`` per run, split by split in the order asked. The
    arguments are checked first (:func:`check_arguments`), so a bad name overwrites no log. With
    ``jobs`` > 1 the runs are played in that many worker processes (without progress bars): each
    run is seeded on its own, so its log is byte for byte the one ``jobs=1`` writes; with ``ray`` (an
    address, ``"local"`` or ``"auto"``) each run is a Ray task (:mod:`benchmark.grid`).
    """
    return _play(results, agents, check_arguments(agents, splits, jobs), seed, progress, jobs, ray)


def _play_one(results: str | Path, agent: str, split: str, seed: int, progress: bool) -> tuple[str, str, dict, float]:
    """Evaluate one agent on one split into ``<results>/runs/`` and store its compressed log."""
    from benchmark.evaluate import evaluate

    results = Path(results)
    start = time.perf_counter()
    report = evaluate(agent, split, seed=seed, out=results / "runs" / agent / split, progress=progress,
                      overwrite=True)
    write_records(results / "logs" / agent / split / "episodes.jsonl.gz", report.records)
    return agent, split, report.summary, time.perf_counter() - start


def _play(results: str | Path, agents: Sequence[str], splits: Sequence[str], seed: int,
          progress: bool, jobs: int = 1, ray: str | None = None) -> list[tuple[str, str, dict, float]]:
    """:func:`run_baselines` on arguments already checked (the grid: :func:`benchmark.grid.run_grid`)."""
    from benchmark.grid import run_grid

    runs = [(agent, split) for split in splits for agent in agents]
    alone = jobs == 1 and ray is None
    return run_grid([(_play_one, (str(results), agent, split, seed, progress and alone)) for agent, split in runs],
                    jobs=jobs, ray=ray)


def main(argv: Sequence[str] | None = None) -> int:
    """The command line (``--agents``, ``--splits``, ``--results``, ``--seed``, ``--progress``, ``--jobs``)."""
    import argparse

    from benchmark.evaluate import summary_row
    from benchmark.grid import add_grid_arguments

    parser = argparse.ArgumentParser(prog="python -m benchmark baselines", description=__doc__.split("\n\n")[0])
    parser.add_argument("--agents", nargs="+", default=list(BASELINES),
                        help=f"agent specs to evaluate (default: {' '.join(BASELINES)})")
    parser.add_argument("--splits", nargs="+", default=None,
                        help="splits to evaluate on (default: every split; python -m benchmark splits lists them)")
    parser.add_argument("--results", default="results",
                        help="results folder: logs go to <results>/logs/, scratch runs to <results>/runs/")
    parser.add_argument("--seed", type=int, default=0, help="evaluation seed (given to the env and seeded agents)")
    parser.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True,
                        help="show a progress bar on stderr (default: shown; --no-progress hides it)")
    add_grid_arguments(parser)
    args = parser.parse_args(argv)
    try:  # only the arguments' checks: an error while playing keeps its traceback
        splits = check_arguments(args.agents, args.splits, args.jobs)
    except ValueError as error:  # a bad --jobs, an unknown split, an agent spec that does not load
        print(f"error: {' '.join(str(error).split())}", file=sys.stderr)
        return 2
    from benchmark.grid import GRID_FAILURES, report_grid_failure

    try:
        rows = _play(args.results, args.agents, splits, args.seed, args.progress, args.jobs, args.ray)
    except GRID_FAILURES as error:
        return report_grid_failure(error)
    for agent, split, s, seconds in rows:
        print(summary_row(split, agent, s, seconds), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
