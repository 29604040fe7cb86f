"""``python -m benchmark bench eval``: evaluation speed, episodes per second, of the oracle and random agents.

Each (agent, split) is evaluated end to end (env, agent, records, oracle shortest paths, summary)
into a temporary folder, ``--repeats`` times; the median wall time gives episodes per second.
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from typing import Sequence

__all__ = ["main", "measure"]

SPLITS = ("paper-novel-v0", "gen-unseen-v0")
AGENTS = ("oracle", "random")


def measure(agent: str, split: str, repeats: int = 3, episodes: int | None = None) -> tuple[int, float]:
    """``(episodes, median seconds)`` of evaluating ``agent`` on ``split``."""
    from benchmark.evaluate import evaluate
    from envs.splits import load_split

    loaded = load_split(split)
    evaluate(agent, loaded, episodes=min(4, len(loaded.episodes)), out=tempfile.mkdtemp(), progress=False)  # warm caches
    times, count = [], 0
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as out:
            start = time.perf_counter()
            report = evaluate(agent, loaded, episodes=episodes, out=out, progress=False)
            times.append(time.perf_counter() - start)
            count = report.summary["episodes"]
    return count, statistics.median(times)


def main(argv: Sequence[str] | None = None) -> int:
    """Print episodes per second for each agent and split."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m benchmark bench eval", description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--splits", nargs="*", default=list(SPLITS))
    parser.add_argument("--agents", nargs="*", default=list(AGENTS))
    parser.add_argument("--episodes", type=int, default=None, help="only the first N episodes of each split")
    args = parser.parse_args(argv)
    print(f"{'split':<18} {'agent':<8} {'episodes':>8} {'median s':>9} {'episodes/s':>11}")
    for split in args.splits:
        for agent in args.agents:
            n, seconds = measure(agent, split, args.repeats, args.episodes)
            print(f"{split:<18} {agent:<8} {n:>8} {seconds:>9.3f} {n / seconds:>11.1f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
