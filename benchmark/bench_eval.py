"""``python -m benchmark bench eval``: evaluation speed, episodes per second, of the oracle and random agents.

Each (agent, split) is evaluated end to end (env, agent, records, oracle shortest paths, summary)
into a temporary folder, ``--repeats`` times; the median wall time gives episodes per second.

``--isolation both`` also plays each agent in a child process of its own (:mod:`benchmark.isolation`,
how submitted agents play) and prints its episodes per second as a share of the in-process figure:
the cost of isolation. The two are timed in turn, one in-process evaluation then one isolated, so
that a machine whose speed drifts over the run weighs on both alike; the share is the median of the
pairs' ratios, with their range. The child is started and the agent loaded once, before the timed
runs (that start-up, printed as ``load s``, is paid once per evaluation, not per episode)::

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


def _loaded(agent: Any) -> Any:
    """``agent`` as an object: a spec is loaded here, once, so that no timed evaluation pays for
    loading it (as the isolated side, loaded once in its child, does not) or plays it elsewhere."""
    from agents.registry import load_agent

    return load_agent(agent, seed=0) if isinstance(agent, str) else agent


def _timed(agent: Any, loaded: Any, episodes: int | None) -> tuple[int, float]:
    """``(episodes, seconds)`` of one evaluation of the agent object ``agent`` on the loaded split, in
    this process (an :class:`~benchmark.isolation.IsolatedAgent` plays in its own), into a temporary folder."""
    from benchmark.evaluate import evaluate

    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        report = evaluate(agent, loaded, episodes=episodes, out=out, progress=False, isolation="in-process")
        return report.summary["episodes"], time.perf_counter() - start


def _prepare(split: str, episodes: int | None, agents: Sequence[Any]) -> tuple[Any, int | None]:
    """The loaded split and the episode count to play, after one short evaluation of each agent
    (which warms the caches: rendered views, shortest paths, the agent's own)."""
    from benchmark.evaluate import evaluate
    from envs.tasks.splits import load_split

    loaded = load_split(split)
    if episodes is not None:
        episodes = min(episodes, len(loaded.episodes))
    for agent in agents:
        with tempfile.TemporaryDirectory() as warm:
            evaluate(agent, loaded, episodes=min(4, len(loaded.episodes)), out=warm, progress=False,
                     isolation="in-process")
    return loaded, episodes


def measure(agent: Any, split: str, repeats: int = 3, episodes: int | None = None) -> tuple[int, float]:
    """``(episodes, median seconds)`` of evaluating ``agent`` (a spec, or an agent object such as an
    :class:`~benchmark.isolation.IsolatedAgent`) on ``split`` (its first ``episodes``, at most all of
    them: one count serves splits of different sizes)."""
    agent = _loaded(agent)
    loaded, episodes = _prepare(split, episodes, [agent])
    runs = [_timed(agent, loaded, episodes) for _ in range(repeats)]
    return runs[-1][0], statistics.median(seconds for _, seconds in runs)


def measure_both(agent: str, split: str, repeats: int = 3,
                 episodes: int | None = None) -> tuple[int, list[float], list[float], float]:
    """``(episodes, in-process seconds, isolated seconds, load seconds)`` of ``agent`` evaluated on
    ``split`` in the evaluator's process and in a child process of its own, in turn, ``repeats``
    times each: the i-th seconds of both lists are a pair timed back to back."""
    from benchmark.isolation import IsolatedAgent

    here = _loaded(agent)
    start = time.perf_counter()
    with IsolatedAgent(agent, seed=0) as isolated:
        load = time.perf_counter() - start
        loaded, episodes = _prepare(split, episodes, [here, isolated])
        inside, apart, count = [], [], 0
        for _ in range(repeats):
            count, seconds = _timed(here, loaded, episodes)
            inside.append(seconds)
            _, seconds = _timed(isolated, loaded, episodes)
            apart.append(seconds)
    return count, inside, apart, load


def measure_isolated(agent: str, split: str, repeats: int = 3, episodes: int | None = None) -> tuple[int, float, float]:
    """``(episodes, median seconds, load seconds)`` of ``agent`` played in a child process of its own."""
    from benchmark.isolation import IsolatedAgent

    start = time.perf_counter()
    with IsolatedAgent(agent, seed=0) as isolated:
        loaded = time.perf_counter() - start
        n, seconds = measure(isolated, split, repeats, episodes)
    return n, seconds, loaded


def _row(split: str, agent: str, played: str, n: int, seconds: float, load: str = "", share: str = "") -> str:
    """One line of the table: episodes, median seconds and episodes per second, then the start-up
    and the share of in-process when there are some."""
    return f"{split:<18} {agent:<14} {played:<10} {n:>8} {seconds:>9.3f} {n / seconds:>11.1f} {load:>7} {share:>13}".rstrip()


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
            if args.isolation == "both":
                n, here, apart, load = measure_both(agent, split, args.repeats, args.episodes)
                shares = sorted(100 * h / a for h, a in zip(here, apart))
                print(_row(split, agent, "in-process", n, statistics.median(here)), flush=True)
                print(_row(split, agent, "process", n, statistics.median(apart), f"{load:.2f}",
                           f"{statistics.median(shares):.1f}%"), flush=True)
                print(f"{'':<18} {'':<14} the {len(shares)} pairs' shares: {shares[0]:.1f} to {shares[-1]:.1f}%", flush=True)
            elif args.isolation == "in-process":
                n, seconds = measure(agent, split, args.repeats, args.episodes)
                print(_row(split, agent, "in-process", n, seconds), flush=True)
            else:
                n, seconds, load = measure_isolated(agent, split, args.repeats, args.episodes)
                print(_row(split, agent, "process", n, seconds, f"{load:.2f}"), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
