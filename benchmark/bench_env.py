"""Speed of the environments, in robot-steps per second, against MiniGrid's BabyAI in the same run.

``python -m benchmark.bench_env [--split NAME] [--repeats N] [--steps N]`` prints, for each setting,
the median over repeats of robot-steps per second, and its ratio to BabyAI-GoToLocal-v0 stepped with
random actions (one env, one agent: one step is one robot-step):

- the batched env (``envs.batched_env``) at 1 x 1, 64 x 4 and 1024 x 4 houses x robots (train mode,
  random actions, default ``copy=True``, and ``copy=False`` at 1024 x 4);
- the PettingZoo ParallelEnv with 3 robots (random actions, reset when all robots are done);
- the Gymnasium env of one robot, as ``gymnasium.make`` wraps it (random actions).

The bare gather (:func:`gather_runner`) is the physical ceiling of the 1024 x 4 setting: the same
observation bytes (from the same tables) moved by ``np.take`` alone. The batched rows at 1024 x 4
(the engine's default kernel, ``copy=False``, and the vectorised kernel when the compiled one is in
use) print their share of it: the median over repeats of each run's rate against the ceiling's,
timed just before it (:func:`against_ceiling`), with the range.

The BabyAI reference needs MiniGrid, which is in the ``dev`` extra only
(``pip install -c constraints.txt '.[dev]'``); without it the command stops with that advice, and
``--no-reference`` measures the project's environments alone (no ratios).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import io
import statistics
import sys
import time
from collections.abc import Callable, Sequence

import numpy as np

#: How to install MiniGrid, for the BabyAI reference: it is in pyproject.toml's ``dev`` extra only.
MINIGRID_INSTALL = "pip install -c constraints.txt '.[dev]'"


def _median_rate(run: Callable[[], int], repeats: int) -> float:
    """Median over ``repeats`` of (robot-steps done by ``run()``) / seconds."""
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        done = run()
        rates.append(done / (time.perf_counter() - start))
    return statistics.median(rates)


def babyai_rate(steps: int, repeats: int, seed: int = 0) -> float:
    """Random-action steps per second of MiniGrid's BabyAI-GoToLocal-v0."""
    import gymnasium
    import minigrid  # noqa: F401  (registers the BabyAI envs)

    env = gymnasium.make("BabyAI-GoToLocal-v0")
    rng = np.random.default_rng(seed)
    n = env.action_space.n

    def run() -> int:
        actions = rng.integers(0, n, size=steps)
        for a in actions:
            _, _, term, trunc, _ = env.step(int(a))
            if term or trunc:
                env.reset()
        return steps

    # BabyAI's level generator prints its rejected samples; keep the table readable
    with contextlib.redirect_stdout(io.StringIO()):
        env.reset(seed=seed)
        run()  # warm up
        return _median_rate(run, repeats)


def batched_runner(split, houses: int, robots: int, steps: int, copy: bool = True,
                   kernel: str = "auto") -> Callable[[], int]:
    """A warmed-up run of ``steps`` steps of the batched env (train mode, random actions) that returns
    the robot-steps it made; ``kernel`` is the engine's (:data:`envs.faces.engine.KERNELS`)."""
    from envs.faces.batched import batched_env

    env = batched_env(split, houses=houses, robots=robots, seed=0, copy=copy)
    env.engine.kernel = kernel
    env.reset()
    rng = np.random.default_rng(0)

    def run() -> int:
        actions = rng.integers(0, 3, size=(steps, env.num_envs))
        done = 0
        for a in actions:
            done += int(np.count_nonzero(env.engine.active))
            env.step(a)
        return done

    run()  # warm up (view tables, sprite tables, buffer pools)
    return run


def batched_rate(split, houses: int, robots: int, steps: int, repeats: int, copy: bool = True,
                 kernel: str = "auto") -> float:
    """Robot-steps per second of the batched env (train mode, random actions)."""
    return _median_rate(batched_runner(split, houses, robots, steps, copy=copy, kernel=kernel), repeats)


def gather_runner(split, houses: int, robots: int, steps: int) -> Callable[[], int]:
    """The physical ceiling of the batched env at ``houses`` x ``robots``: a run of ``steps`` bare
    ``np.take`` gathers of the same observation bytes (the semantic, depth and instruction rows of the
    env's own engine tables, gathered by random view and direction indices into preallocated
    buffers, as the engine's observe does), and nothing else: no rules, no sprites, no infos."""
    from envs.faces.batched import batched_env

    engine = batched_env(split, houses=houses, robots=robots, seed=0).engine
    semantic, depth, tokens = engine._semantic_table, engine._depth_table, engine._tokens
    m = houses * robots
    out_s = np.empty((m, *semantic.shape[1:]), dtype=semantic.dtype)
    out_d = np.empty((m, *depth.shape[1:]), dtype=depth.dtype)
    out_i = np.empty((m, tokens.shape[1]), dtype=tokens.dtype)
    rng = np.random.default_rng(0)

    def run() -> int:
        views = rng.integers(0, semantic.shape[0], size=(steps, m))
        directions = rng.integers(0, tokens.shape[0], size=(steps, m))
        for row, direction in zip(views, directions):
            np.take(semantic, row, axis=0, out=out_s, mode="clip")
            np.take(depth, row, axis=0, out=out_d, mode="clip")
            np.take(tokens, direction, axis=0, out=out_i, mode="clip")
        return steps * m

    run()
    return run


def gather_rate(split, houses: int, robots: int, steps: int, repeats: int) -> float:
    """Observations per second of :func:`gather_runner` (median over ``repeats``)."""
    return _median_rate(gather_runner(split, houses, robots, steps), repeats)


def against_ceiling(runs: dict[str, Callable[[], int]], ceiling: Callable[[], int],
                    repeats: int) -> tuple[float, dict[str, tuple[float, float, float, float]]]:
    """Each run timed right after the ceiling, ``repeats`` times, so that the machine's drift weighs
    on both alike: the ceiling's median rate, and per run ``(median rate, median share of the
    ceiling, least share, largest share)``, each share against the ceiling of its own repeat."""

    def rate(run: Callable[[], int]) -> float:
        start = time.perf_counter()
        done = run()
        return done / (time.perf_counter() - start)

    ceilings: list[float] = []
    rates: dict[str, list[float]] = {label: [] for label in runs}
    shares: dict[str, list[float]] = {label: [] for label in runs}
    for _ in range(repeats):
        for label, run in runs.items():
            top = rate(ceiling)
            ceilings.append(top)
            rates[label].append(rate(run))
            shares[label].append(rates[label][-1] / top)
    return statistics.median(ceilings), {
        label: (statistics.median(rates[label]), statistics.median(shares[label]), min(shares[label]),
                max(shares[label])) for label in runs}


def single_rate(split, steps: int, repeats: int) -> float:
    """Steps per second of the Gymnasium env as ``gymnasium.make("FollowNet/<split>")`` builds it (its
    default wrappers; random actions, reset at each episode's end)."""
    import gymnasium

    import envs  # noqa: F401  (registers the ids)
    from envs.faces.single import FollowNetEnv

    try:
        env = gymnasium.make(f"FollowNet/{split.name}")
    except gymnasium.error.Error:  # a split without an id: make's own wrappers by hand
        env = gymnasium.wrappers.PassiveEnvChecker(gymnasium.wrappers.OrderEnforcing(FollowNetEnv(split)))
    env.reset(seed=0)
    rng = np.random.default_rng(0)

    def run() -> int:
        for a in rng.integers(0, 3, size=steps).tolist():
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        return steps

    run()
    return _median_rate(run, repeats)


def parallel_rate(split, robots: int, steps: int, repeats: int) -> float:
    """Robot-steps per second of the PettingZoo ParallelEnv (random actions)."""
    from envs.faces.parallel import parallel_env

    env = parallel_env(split, robots=robots)
    env.reset(seed=0)
    rng = np.random.default_rng(0)

    def run() -> int:
        done = 0
        for _ in range(steps):
            if not env.agents:
                env.reset()
            acts = rng.integers(0, 3, size=len(env.agents))
            env.step(dict(zip(env.agents, acts.tolist())))
            done += len(acts)
        return done

    run()
    return _median_rate(run, repeats)


def main(argv: Sequence[str] | None = None) -> int:
    """Print the environments' speed figures and their ratios to BabyAI.

    Exits 2 with a one-line ``error: ...`` for an unknown ``--split``, a non-positive count, or
    when MiniGrid (the BabyAI reference) is not installed and ``--no-reference`` was not given.
    """
    parser = argparse.ArgumentParser(prog="python -m benchmark bench env", description=__doc__.split("\n\n")[0])
    parser.add_argument("--split", default=None,
                        help="split to run (default: paper-train-v0, or gen-train-v0 if the paper split cannot load)")
    parser.add_argument("--repeats", type=int, default=5, help="timed repeats per figure (median reported)")
    parser.add_argument("--steps", type=int, default=40, help="env steps per repeat of the big batched settings")
    parser.add_argument("--no-reference", action="store_true",
                        help="do not measure MiniGrid's BabyAI-GoToLocal-v0 (needed when MiniGrid is not installed); "
                             "no ratios are printed")
    args = parser.parse_args(argv)
    from envs.tasks.splits import UnknownSplitError, load_split

    def fail(message: str) -> int:
        print(f"error: {message}", file=sys.stderr)
        return 2

    for flag in ("repeats", "steps"):
        if getattr(args, flag) < 1:
            return fail(f"--{flag} must be at least 1, got {getattr(args, flag)}")
    if args.split is None:
        try:
            split = load_split("paper-train-v0")
        except (ImportError, FileNotFoundError, KeyError) as error:
            print(f"paper-train-v0 cannot load ({error}); using gen-train-v0")
            split = load_split("gen-train-v0")
    else:
        try:
            split = load_split(args.split)
        except UnknownSplitError as error:
            return fail(f"--split: {error}")
    if not args.no_reference and importlib.util.find_spec("minigrid") is None:
        return fail("the BabyAI reference (BabyAI-GoToLocal-v0) needs MiniGrid, which is not installed: install the "
                    f"dev extra with `{MINIGRID_INSTALL}` (or `pip install minigrid`), or pass --no-reference to "
                    "measure without it")
    print(f"split {split.name}: {len(split.houses)} houses, {len(split.episodes)} episodes; medians of {args.repeats} repeats")
    rows: list[tuple[str, float]] = []
    base = None
    if args.no_reference:
        print("BabyAI reference not measured (--no-reference): no ratios")
    else:
        base = babyai_rate(2000, args.repeats)
        rows.append(("BabyAI-GoToLocal-v0 (random actions)", base))
    for houses, robots, steps in ((1, 1, 2000), (64, 4, 200)):
        rows.append((f"batched {houses} x {robots}", batched_rate(split, houses, robots, steps, args.repeats)))
    from envs.faces import compiled

    kernel = "compiled" if compiled.library() is not None else "vector"
    print(f"batched 1024 x 4 kernel (auto): {kernel}"
          + ("" if kernel == "compiled" else f" (the compiled kernel is unavailable: {compiled.unavailable_reason()})"))
    big = {"batched 1024 x 4": batched_runner(split, 1024, 4, args.steps),
           "batched 1024 x 4 (copy=False)": batched_runner(split, 1024, 4, args.steps, copy=False)}
    if kernel == "compiled":
        big["batched 1024 x 4 (kernel=vector)"] = batched_runner(split, 1024, 4, args.steps, kernel="vector")
    ceiling, timed = against_ceiling(big, gather_runner(split, 1024, 4, args.steps), args.repeats)
    shares = {}
    for label, (rate, share, low, high) in timed.items():
        rows.append((label, rate))
        shares[label] = f"  {100 * share:>9.1f}%  ({100 * low:.0f} to {100 * high:.0f}%)"
    rows.append(("bare gather of 4096 observations (ceiling)", ceiling))
    rows.append(("PettingZoo parallel_env, 3 robots", parallel_rate(split, 3, 2000, args.repeats)))
    rows.append(("Gymnasium env, 1 robot", single_rate(split, 2000, args.repeats)))
    width = max(len(label) for label, _ in rows)
    print(f"{'setting':<{width}}  {'robot-steps/s':>14}" + ("" if base is None else f"  {'x BabyAI':>9}")
          + f"  {'of ceiling':>10}  (each repeat against the ceiling timed just before it)")
    for label, rate in rows:
        print(f"{label:<{width}}  {rate:>14,.0f}" + ("" if base is None else f"  {rate / base:>9.1f}")
              + shares.get(label, ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
