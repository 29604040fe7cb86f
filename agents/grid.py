"""Run independent tasks in order, here, in local processes or as Ray tasks: the evaluation grids of
``benchmark baselines``, ``reference`` and ``controls`` (``--jobs``, ``--ray``, :mod:`benchmark.grid`) and
the imitation trainer's oracle collection (``python -m agents.imitate --workers N [--ray ADDRESS]``).

:func:`run_grid` takes a list of ``(function, args)`` tasks whose function is importable (a module-level
function) and returns their results in the tasks' order:

- ``jobs=1`` and no ``ray``: one after the other, here.
- ``jobs=N``: in ``N`` local processes (spawn, not fork: a forked copy of a parent that has started
  torch's threads can hang).
- ``ray=ADDRESS``: each task a Ray task (``pip install -c constraints.txt 'follownet-bench[ray]'``).
  ``"local"`` starts a Ray on this machine (``ray.init()``), ``"auto"`` joins the cluster that ``ray
  start`` made here, any other value is a cluster address (``ray.init(address=...)``). Each task
  asks for one CPU. The package must be importable on every node (installed there, as on the head).

Every task is seeded on its own and writes its own files (or returns its result), so what it makes is
byte for byte what ``jobs=1`` makes, wherever it ran. The first task to fail stops the rest (those not started are
dropped; on Ray those running are cancelled, in local processes they finish first) and its exception
is raised here.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

__all__ = ["RayUnavailableError", "run_grid"]

Task = tuple[Callable[..., Any], tuple[Any, ...]]


class RayUnavailableError(RuntimeError):
    """``--ray`` was asked for but Ray is not installed (the message says how to install it)."""


def run_grid(tasks: Sequence[Task], jobs: int = 1, ray: str | None = None) -> list[Any]:
    """The results of ``tasks`` (``(function, args)`` pairs), in order (see the module docstring)."""
    tasks = list(tasks)
    if ray is not None:
        return _run_ray(tasks, ray)
    if jobs == 1 or len(tasks) <= 1:
        return [function(*args) for function, args in tasks]
    import multiprocessing
    from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait

    with ProcessPoolExecutor(min(jobs, len(tasks)), mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = [pool.submit(function, *args) for function, args in tasks]
        wait(futures, return_when=FIRST_EXCEPTION)
        failed = [f for f in futures if f.done() and not f.cancelled() and f.exception() is not None]
        if failed:  # the first run to fail stops the others: those not started are dropped
            pool.shutdown(wait=True, cancel_futures=True)
            raise failed[0].exception()
        return [future.result() for future in futures]


def _call(function: Callable[..., Any], args: tuple[Any, ...]) -> Any:
    return function(*args)


def _run_ray(tasks: list[Task], address: str) -> list[Any]:
    try:
        import ray as ray_module
    except ImportError:
        raise RayUnavailableError("--ray needs Ray: pip install -c constraints.txt 'follownet-bench[ray]'") from None
    started = not ray_module.is_initialized()
    if started:
        if address == "local":
            ray_module.init(include_dashboard=False, log_to_driver=False)
        else:
            ray_module.init(address=address, include_dashboard=False, log_to_driver=False)
    try:
        remote = ray_module.remote(num_cpus=1, max_retries=0)(_call)
        refs = [remote.remote(function, args) for function, args in tasks]
        pending = list(refs)
        while pending:
            done, pending = ray_module.wait(pending, num_returns=1)
            try:
                ray_module.get(done[0])
            except Exception as error:  # the first failure stops the rest
                for ref in pending:
                    ray_module.cancel(ref, force=True)
                cause = getattr(error, "cause", None)
                raise (cause if isinstance(cause, BaseException) else error) from None
        return ray_module.get(refs)
    finally:
        if started:
            ray_module.shutdown()
