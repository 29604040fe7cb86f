"""``python -m benchmark baselines``: score the oracle and the simple baselines on every split.

Each (agent, split) is evaluated with seed 0 into ``results/runs/<agent>/<split>/`` (scratch) and
its records are stored compressed, byte-stably, as ``results/logs/<agent>/<split>/episodes.jsonl.gz``
(committed: a fresh clone rebuilds the tables from them without running anything).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Sequence

from benchmark.records import write_records

__all__ = ["BASELINES", "main", "run_baselines"]

BASELINES: tuple[str, ...] = ("oracle", "random", "forward", "turn-at-wall")


def run_baselines(results: str | Path = "results", agents: Sequence[str] = BASELINES,
                  splits: Sequence[str] | None = None, seed: int = 0, progress: bool = True) -> list[tuple[str, str, dict, float]]:
    """Evaluate ``agents`` on ``splits`` (default: every split) and store their compressed logs.

    Returns ``(agent, split, summary, seconds)`` per run.
    """
    from benchmark.evaluate import evaluate
    from envs.splits import list_splits

    results = Path(results)
    out = []
    for split in (list_splits() if splits is None else splits):
        for agent in agents:
            start = time.perf_counter()
            report = evaluate(agent, split, seed=seed, out=results / "runs" / agent / split, progress=progress,
                              overwrite=True)
            write_records(results / "logs" / agent / split / "episodes.jsonl.gz", report.records)
            out.append((agent, split, report.summary, time.perf_counter() - start))
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """The command line (``--agents``, ``--splits``, ``--results``, ``--seed``)."""
    import argparse

    from benchmark.evaluate import summary_row

    parser = argparse.ArgumentParser(prog="python -m benchmark baselines", description=__doc__.splitlines()[0])
    parser.add_argument("--agents", nargs="*", default=list(BASELINES))
    parser.add_argument("--splits", nargs="*", default=None, help="default: every split")
    parser.add_argument("--results", default="results")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    for agent, split, s, seconds in run_baselines(args.results, args.agents, args.splits, args.seed, not args.no_progress):
        print(summary_row(split, agent, s, seconds), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
