"""``python -m benchmark controls``: the reference agents under the language controls
(:mod:`benchmark.controls` says what each control shows)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from agents.base import REFERENCE_AGENTS
from benchmark.controls import CONTROL_SPLITS, LANGUAGE_CONTROLS, check_control
from benchmark.evaluate import summary_row
from benchmark.experiments import DEFAULT
from benchmark.grid import GRID_FAILURES, add_grid_arguments, report_grid_failure
from benchmark.reference import run_reference


def run_controls(results: str | Path = "results", splits: Sequence[str] | None = None, family: str = "paper",
                 languages: Sequence[str] = ("swap", "shuffle"), agents: Sequence[str] | None = None,
                 seeds: Sequence[int] | None = None, progress: bool = False, experiments: Any = None,
                 jobs: int = 1, ray: str | None = None) -> Iterator[tuple[str, int, str, str, dict, float]]:
    """Evaluate the reference checkpoints of ``family`` (as on the leaderboard: epsilon 0.05, greedy for the
    imitation family) under
    each control of ``languages`` on ``splits`` (default :data:`CONTROL_SPLITS`), storing each log at
    :func:`reference_log`; yields ``(name, seed, split, language, summary, seconds)``. The arguments
    are checked (a ``ValueError``, ``KeyError`` or ``FileNotFoundError``) on the call, before anything is played."""
    languages = [check_control(language) for language in languages]
    if "given" in languages:
        raise ValueError("the given language is the leaderboard's: python -m benchmark reference plays it")
    runs = [(language, run_reference(results, CONTROL_SPLITS if splits is None else splits, family, progress,
                                     agents=agents, seeds=seeds, language=language, experiments=experiments,
                                     jobs=jobs, ray=ray))
            for language in languages]
    return ((name, seed, split, language, summary, seconds)
            for language, rows in runs for name, seed, split, summary, seconds in rows)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m benchmark controls``: the reference agents under the language controls."""
    parser = argparse.ArgumentParser(prog="python -m benchmark controls", description=__doc__.split("\n\n")[0].replace("\n", " "))
    parser.add_argument("--family", default="paper",
                        help="training family of the checkpoints (the experiments file lists them; default: paper)")
    parser.add_argument("--experiments", default=None, help=f"the experiment families (default: {DEFAULT})")
    parser.add_argument("--splits", nargs="+", default=None, help=f"default: {' '.join(CONTROL_SPLITS)}")
    parser.add_argument("--languages", nargs="+", default=["swap", "shuffle"], choices=LANGUAGE_CONTROLS[1:],
                        help="controls to play (default: both)")
    parser.add_argument("--agents", nargs="+", default=None, choices=tuple(REFERENCE_AGENTS), help="default: both")
    parser.add_argument("--seeds", nargs="+", type=int, default=None, help="training seeds (default: every one shipped)")
    parser.add_argument("--results", default="results")
    parser.add_argument("--progress", action=argparse.BooleanOptionalAction, default=False,
                        help="show a progress bar on stderr (default: hidden; --progress shows it)")
    add_grid_arguments(parser)
    args = parser.parse_args(argv)
    try:  # only the arguments' checks: an error while playing keeps its traceback
        rows = run_controls(args.results, args.splits, args.family, args.languages, args.agents, args.seeds,
                            args.progress, args.experiments, args.jobs, args.ray)
    except (FileNotFoundError, ValueError, KeyError) as error:
        message = error.args[0] if isinstance(error, KeyError) and error.args else error
        print(f"error: {' '.join(str(message).split())}", file=sys.stderr)
        return 2
    try:
        for name, seed, split, language, summary, seconds in rows:
            print(summary_row(split, f"{name} s{seed} {language}", summary, seconds), flush=True)
    except GRID_FAILURES as error:
        return report_grid_failure(error)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
