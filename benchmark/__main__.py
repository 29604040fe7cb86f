"""``python -m benchmark <command> [args]`` (also the ``follownet-bench`` script).

Commands:

  evaluate ...          score an agent on a split (same as ``python -m benchmark.evaluate``)
  splits [NAME]         list the splits, or describe one
  tables                rebuild results/leaderboard.{md,csv} and results/tables/ from results/logs/
  readme [--check]      rewrite README.md's results tables from results/leaderboard.md
  figures               draw results/figures/*.png from results/logs/
  replay RUN EPISODE    write an animated GIF of one episode of a run folder or episode log
  baselines             evaluate oracle, random, forward, turn-at-wall on every split into results/logs/
  reference             evaluate the shipped per-seed FollowNet / no-attention checkpoints on every split
  controls              the reference agents under the language controls (swap, shuffle) on the paper splits
  learning              learning curves (Fig. 4a) and tables/held_out.md from results/training/, an attention heat map (Fig. 5)
  failures --agents A   how the failed episodes of the agents' logs end (robots, walls, turning, wandering)
  phrasing              the share of paper-train-v0's step texts whose pattern the grounded generator can say
  bench world|env|eval|train|imitate   speed benchmarks
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Sequence

COMMANDS: dict[str, str] = {
    "evaluate": "benchmark.evaluate",
    "splits": "benchmark.splits_cli",
    "tables": "benchmark.tables",
    "readme": "benchmark.readme",
    "figures": "benchmark.figures",
    "replay": "benchmark.replay",
    "baselines": "benchmark.baselines",
    "reference": "benchmark.reference",
    "controls": "benchmark.controls_cli",
    "learning": "benchmark.learning",
    "phrasing": "benchmark.phrasing",
    "failures": "benchmark.failures",
}
#: ``bench`` subcommand -> what it measures (``python -m benchmark bench --help``).
BENCH_HELP: dict[str, str] = {
    "world": "raycaster rays/s, per-house view-cache build time and memory, robot compositing pairs/s",
    "env": "robot-steps/s of the batched and PettingZoo envs against MiniGrid's BabyAI (needs the dev extra)",
    "eval": "evaluation episodes/s of the oracle and random agents",
    "train": "DQN update time, naive vs optimised, and the training loop's env steps/s",
    "imitate": "oracle-labelled robot-steps/s, behaviour-cloning frames/s, the projected time of a reference run",
}
BENCHES: dict[str, str] = {
    "world": "benchmark.bench_world",
    "env": "benchmark.bench_env",
    "eval": "benchmark.bench_eval",
    "train": "agents.bench_train",
    "imitate": "benchmark.bench_imitate",
}


def _entry(module_name: str, what: str) -> Callable[[Sequence[str]], int] | None:
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as error:
        if error.name and module_name.startswith(error.name):
            print(f"error: {what} is not available: module {module_name} is missing", file=sys.stderr)
            return None
        raise
    main = getattr(module, "main", None)
    if main is None:
        print(f"error: {what} is not available: {module_name} has no main()", file=sys.stderr)
    return main


def main(argv: Sequence[str] | None = None) -> int:
    """Dispatch to the command's module (imported only when used)."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help", "help"):
        print(__doc__.strip())
        return 0 if args else 2
    command, rest = args[0], args[1:]
    if command == "bench":
        usage = f"usage: python -m benchmark bench {{{'|'.join(BENCHES)}}} [args]"
        if not rest or rest[0] in ("-h", "--help", "help"):
            lines = [usage, "", "speed benchmarks (python -m benchmark bench NAME --help for its options):",
                     *(f"  {name:<7} {BENCH_HELP[name]}" for name in BENCHES)]
            print("\n".join(lines), file=sys.stdout if rest else sys.stderr)  # asked for: exit 0; none named: 2
            return 0 if rest else 2
        if rest[0] not in BENCHES:
            print(f"{usage}\nerror: unknown bench {rest[0]!r}; choose from {', '.join(BENCHES)}", file=sys.stderr)
            return 2
        entry = _entry(BENCHES[rest[0]], f"bench {rest[0]}")
        rest = rest[1:]
    elif command in COMMANDS:
        entry = _entry(COMMANDS[command], command)
    else:
        print(f"error: unknown command {command!r}; commands: {', '.join([*COMMANDS, 'bench'])}", file=sys.stderr)
        return 2
    if entry is None:
        return 2
    code = entry(rest)
    return int(code or 0)


if __name__ == "__main__":
    sys.exit(main())
