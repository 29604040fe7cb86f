"""``--jobs N`` and ``--ray [ADDRESS]`` of ``benchmark baselines``, ``reference`` and ``controls``: their runs
as tasks of :func:`agents.grid.run_grid` (in order, in local processes or on Ray, the logs one by one
writes; its docstring is the contract)."""

from __future__ import annotations

from typing import Any

from agents.grid import GRID_FAILURES, GridWorkerDied, RayUnavailableError, report_grid_failure, run_grid

__all__ = ["GRID_FAILURES", "GridWorkerDied", "RayUnavailableError", "add_grid_arguments", "check_jobs",
           "report_grid_failure", "run_grid"]


def check_jobs(jobs: Any) -> int:
    """``jobs`` when it is a positive integer (``--jobs``), else ``ValueError`` saying so."""
    if not isinstance(jobs, int) or isinstance(jobs, bool) or jobs < 1:
        raise ValueError(f"--jobs must be a positive integer, got {jobs!r}")
    return jobs


def add_grid_arguments(parser: Any) -> None:
    """``--jobs N`` and ``--ray [ADDRESS]`` on an argparse parser (``baselines``, ``reference``, ``controls``)."""
    parser.add_argument("--jobs", type=int, default=1,
                        help="play the runs in this many local processes, without progress bars; the logs are the "
                             "same as with 1 (default: 1)")
    parser.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                        help="play each run as a Ray task: on a Ray started here (no ADDRESS), the cluster of "
                             "`ray start` (auto) or ADDRESS; the logs are the same as with --jobs 1")
