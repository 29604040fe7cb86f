"""Run independent tasks in order, here, in local processes or as Ray tasks: the evaluation grids of
``benchmark baselines``, ``reference`` and ``controls`` (``--jobs``, ``--ray``, :mod:`benchmark.grid`) and
the imitation trainer's oracle collection (``python -m agents.imitate --workers N [--ray ADDRESS]``) and its
runs of several seeds (``python -m agents.imitate --seeds 0 1 2 [--jobs N | --ray ADDRESS]``).

:func:`run_grid` takes a list of ``(function, args)`` tasks whose function is importable (a module-level
function) and returns their results in the tasks' order:

- ``jobs=1`` and no ``ray``: one after the other, here.
- ``jobs=N``: in ``N`` local processes (spawn, not fork: a forked copy of a parent that has started
  torch's threads can hang).
- ``ray=ADDRESS``: each task a Ray task (``pip install -c constraints.txt 'follownet-bench[ray]'``).
  ``"local"`` starts a Ray on this machine (``ray.init()``), ``"auto"`` joins the cluster that ``ray
  start`` made here, any other value is a cluster address (``ray.init(address=...)``). Each task
  asks for ``cpus`` CPUs (one by default). Inside a Ray task, a nested grid uses the Ray already there. The package must be importable on every node (installed there, as on the head).

Every task is seeded on its own and writes its own files (or returns its result), so what it makes is
byte for byte what ``jobs=1`` makes, wherever it ran. The first task to fail stops the rest (those not started are
dropped; on Ray those running are cancelled, in local processes they finish first) and its exception
is raised here. A worker that dies under a task (killed, out of memory, its node lost) is not
replaced: the grid stops with :class:`GridWorkerDied`, whose one-line message names the task (on Ray)
or the unfinished tasks (a local pool fails them all alike, so which one's process died is not known),
and no task is retried (a rerun of the command resumes what can be resumed: each task's files are its
own).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

__all__ = ["GRID_FAILURES", "GridWorkerDied", "RayUnavailableError", "report_grid_failure", "run_grid"]

Task = tuple[Callable[..., Any], tuple[Any, ...]]


class RayUnavailableError(RuntimeError):
    """``--ray`` was asked for but Ray is not installed (the message says how to install it)."""


class GridWorkerDied(RuntimeError):
    """The process (or Ray worker or node) running a task died under it, or Ray killed it for memory; the
    one-line message names the task, or in a local pool the unfinished tasks."""


#: What a grid raises of its own that a command-line tool reports in one line (:func:`report_grid_failure`).
GRID_FAILURES = (RayUnavailableError, GridWorkerDied)


def report_grid_failure(error: BaseException) -> int:
    """Print one of :data:`GRID_FAILURES` as an ``error:`` line and return the command's exit status:
    2 when Ray is missing (the command asked for what is not installed), 1 when a worker died."""
    import sys

    print(f"error: {error}", file=sys.stderr)
    return 2 if isinstance(error, RayUnavailableError) else 1


def _describe(tasks: Sequence[Task], index: int) -> str:
    function, args = tasks[index]

    def show(value: Any) -> str:
        if hasattr(value, "seed") and hasattr(value, "out"):  # a trainer's run: which one
            return f"<{type(value).__name__} seed={value.seed} out={value.out}>"
        return repr(value) if len(repr(value)) <= 40 else f"<{type(value).__name__}>"

    shown = ", ".join(show(a) for a in args)
    return f"{getattr(function, '__name__', function)}({shown})"


def run_grid(tasks: Sequence[Task], jobs: int = 1, ray: str | None = None, cpus: int = 1) -> list[Any]:
    """The results of ``tasks`` (``(function, args)`` pairs), in order (see the module docstring); on Ray
    each task asks for ``cpus`` CPUs."""
    tasks = list(tasks)
    if ray is not None:
        return _run_ray(tasks, ray, cpus)
    if jobs == 1 or len(tasks) <= 1:
        return [function(*args) for function, args in tasks]
    import multiprocessing
    from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    with ProcessPoolExecutor(min(jobs, len(tasks)), mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = [pool.submit(function, *args) for function, args in tasks]
        wait(futures, return_when=FIRST_EXCEPTION)
        failed = [i for i, f in enumerate(futures) if f.done() and not f.cancelled() and f.exception() is not None]
        if failed:  # the first run to fail stops the others: those not started are dropped
            pool.shutdown(wait=True, cancel_futures=True)
            error = futures[failed[0]].exception()
            if isinstance(error, BrokenProcessPool):  # a worker died: every unfinished task fails alike
                broken = [i for i in failed if isinstance(futures[i].exception(), BrokenProcessPool)]
                names = ", ".join(str(i + 1) for i in broken[:6]) + (", ..." if len(broken) > 6 else "")
                raise GridWorkerDied(f"a worker process died (killed or out of memory?) with tasks {names} of "
                                     f"{len(tasks)} unfinished, the first {_describe(tasks, broken[0])}; the grid "
                                     "stopped") from None
            raise error
        return [future.result() for future in futures]


def _call(function: Callable[..., Any], args: tuple[Any, ...]) -> Any:
    return function(*args)


def _run_ray(tasks: list[Task], address: str, cpus: int = 1) -> list[Any]:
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
        remote = ray_module.remote(num_cpus=cpus, max_retries=0)(_call)
        refs = [remote.remote(function, args) for function, args in tasks]
        pending = list(refs)
        died = tuple(getattr(ray_module.exceptions, name) for name in
                     ("WorkerCrashedError", "NodeDiedError", "ObjectLostError", "OutOfMemoryError", "LocalRayletDiedError")
                     if hasattr(ray_module.exceptions, name))
        while pending:
            done, pending = ray_module.wait(pending, num_returns=1)
            try:
                ray_module.get(done[0])
            except Exception as error:  # the first failure stops the rest
                for ref in pending:
                    ray_module.cancel(ref, force=True)
                if isinstance(error, died):
                    index = refs.index(done[0])
                    raise GridWorkerDied(f"the Ray worker running task {index + 1} of {len(tasks)}, "
                                         f"{_describe(tasks, index)}, died "
                                         f"({type(error).__name__}); the grid stopped") from None
                cause = getattr(error, "cause", None)
                raise (cause if isinstance(cause, BaseException) else error) from None
        return ray_module.get(refs)
    finally:
        if started:
            ray_module.shutdown()
