"""``python -m benchmark bench eval``: evaluation speed, episodes per second, of the oracle and random agents.

Each (agent, split) is evaluated end to end (env, agent, records, oracle shortest paths, summary)
into a temporary folder, ``--repeats`` times; the median wall time gives episodes per second.

``--isolation both`` also plays each agent in a child process of its own (:mod:`benchmark.isolation`,
how submitted agents play) and prints its episodes per second as a share of the in-process figure of
the same run: the cost of isolation. The child is started and the agent loaded once, before the
timed runs (that start-up, printed as ``load s``, is paid once per evaluation, not per episode)::

    python -m benchmark bench eval --agents turn-at-wall follownet --splits paper-novel-v0 --isolation both
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from collections.abc import Sequence
from typing import Any

__all__ = ["main", "measure"]

SPLITS = ("paper-novel-v0", "gen-unseen-v0")
AGENTS = ("oracle", "random")


def measure(agent: Any, split: str, repeats: int = 3, episodes: int | None = None) -> tuple[int, float]:
    """``(episodes, median seconds)`` of evaluating ``agent`` (a spec, or an agent object such as an
    :class:`~benchmark.isolation.IsolatedAgent`) on ``split`` (its first ``episodes``, at most all of
    them: one count serves splits of different sizes)."""
    from benchmark.evaluate import evaluate
    from envs.tasks.splits import load_split

    loaded = load_split(split)
    if episodes is not None:
        episodes = min(episodes, len(loaded.episodes))
    with tempfile.TemporaryDirectory() as warm:  # warm the caches
        evaluate(agent, loaded, episodes=min(4, len(loaded.episodes)), out=warm, progress=False)
    times, count = [], 0
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as out:
            start = time.perf_counter()
            report = evaluate(agent, loaded, episodes=episodes, out=out, progress=False)
            times.append(time.perf_counter() - start)
            count = report.summary["episodes"]
    return count, statistics.median(times)


def measure_isolated(agent: str, split: str, repeats: int = 3, episodes: int | None = None) -> tuple[int, float, float]:
    """``(episodes, median seconds, load seconds)`` of ``agent`` played in a child process of its own."""
    from benchmark.isolation import IsolatedAgent

    start = time.perf_counter()
    with IsolatedAgent(agent, seed=0) as isolated:
        loaded = time.perf_counter() - start
        n, seconds = measure(isolated, split, repeats, episodes)
    return n, seconds, loaded


def main(argv: Sequence[str] | None = None) -> int:
    """Print episodes per second for each agent and split.

    Every split and agent is checked first: an unknown one, or a count below 1, prints one
    ``error: ...`` line and exits 2 before anything is measured.
    """
    import argparse

    from benchmark.baselines import check_arguments

    parser = argparse.ArgumentParser(prog="python -m benchmark bench eval", description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3,
                        help="timed evaluations per agent and split (median reported)")
    parser.add_argument("--splits", nargs="+", default=list(SPLITS),
                        help=f"splits to evaluate on (default: {' '.join(SPLITS)}; "
                             "python -m benchmark splits lists them)")
    parser.add_argument("--agents", nargs="+", default=list(AGENTS),
                        help=f"agent specs to evaluate (default: {' '.join(AGENTS)})")
    parser.add_argument("--episodes", type=int, default=None, help="only the first N episodes of each split (all of a smaller split's)")
    parser.add_argument("--isolation", choices=("in-process", "process", "both"), default="in-process",
                        help="where the agents play: in the evaluator's process, in one of their own (as submitted "
                             "agents do), or both, with the isolated figure as a share of the in-process one")
    args = parser.parse_args(argv)
    try:
        check_arguments(args.agents, args.splits)  # the splits are registered, the agents load
        for flag in ("repeats", "episodes"):
            value = getattr(args, flag)
            if value is not None and value < 1:
                raise ValueError(f"--{flag} must be at least 1, got {value}")
    except ValueError as error:
        print(f"error: {' '.join(str(error).split())}", file=sys.stderr)
        return 2
    print(f"{'split':<18} {'agent':<14} {'played':<10} {'episodes':>8} {'median s':>9} {'episodes/s':>11} "
          f"{'load s':>7} {'of in-process':>13}")
    for split in args.splits:
        for agent in args.agents:
            rate = None
            if args.isolation in ("in-process", "both"):
                n, seconds = measure(agent, split, args.repeats, args.episodes)
                rate = n / seconds
                print(f"{split:<18} {agent:<14} {'in-process':<10} {n:>8} {seconds:>9.3f} {rate:>11.1f} {'':>7} "
                      f"{'':>13}", flush=True)
            if args.isolation in ("process", "both"):
                n, seconds, load = measure_isolated(agent, split, args.repeats, args.episodes)
                share = f"{100 * n / seconds / rate:12.1f}%" if rate else ""
                print(f"{split:<18} {agent:<14} {'process':<10} {n:>8} {seconds:>9.3f} {n / seconds:>11.1f} "
                      f"{load:>7.2f} {share:>13}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
