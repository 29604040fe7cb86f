"""Score an agent on a split: every agent meets the identical, seeded episodes and companions.

``benchmark.evaluate(agent, split, ...)`` and ``python -m benchmark.evaluate --agent SPEC --split
NAME [--robots N] [--episodes N] [--seed S] [--out DIR] [--resume | --overwrite] [--language given|swap|shuffle]
[--step-timeout SECONDS] [--isolation auto|process|in-process]``.

What is played. The split's episodes are grouped into rounds by ``split.rounds(robots)`` (robots
per house: the split's default unless given); each round is what one house plays at once, so every
agent meets the same companions. ``houses`` house slots (default ``min(rounds, 64)``) are stepped
together by the batched env in eval mode, which plays every round exactly once. With
``episodes=N`` only the split's first ``N`` episodes (``split.episodes[:N]``, ``N`` at most the
split's episode count, else :class:`EvaluateArgumentError`) are recorded and summarised, but each
is still played in its round of the whole split: a round holding episodes on both sides of ``N``
is played whole, and its episodes beyond ``N`` are played as companions and not recorded. An
episode's companions change its record, so this keeps every record the one the whole split's run
gives, whatever ``N``.

What is written, in ``out`` (default ``results/runs/<agent>/<split>/``):

- ``episodes.jsonl``: one record per robot episode (:mod:`benchmark.records`), appended and fsynced
  as each episode finishes, then, at the end, rewritten atomically in episode-index order, so the
  same agent, split and seed give byte-identical files however the run was interrupted or resumed.
  Records carry ``shortest`` (the oracle's fewest actions) and ``reference`` (the oracle's shortest
  node path, for nDTW); ``robots`` when the robots per house are not the split's default, and
  ``privileged: true`` when the agent is privileged (both absent otherwise).
- ``summary.json``, written atomically at the end: :func:`benchmark.metrics.summarize` of the records
  of the requested episodes (full / partial / no success, SPL, nDTW, SDTW, ... with 95% intervals),
  the waypoint-fraction histogram and the breakdown by number of waypoints, with the run's
  ``robots``, ``privileged``, ``language`` and ``episodes_requested``.

What an agent is given (contract 2, :mod:`agents.base`). At an episode's start its ``reset`` info
is ``direction`` (the text shown, see the language controls below) and ``seed``
(:func:`agents.base.episode_seed` of the evaluation seed and the episode: opaque, the same however
the robots are batched). Nothing names the split, the house or the episode, and unlike the
PettingZoo and Gymnasium envs the evaluator gives no ``direction_id``: under a language control the
text shown is not that direction's, and its id would tell the agent which direction it is really
scored on.

Where the agent plays (``isolation``, ``--isolation``). A spec that is not a registered name (a
checkpoint, a file, a module) is loaded and played in a child process of its own
(:class:`benchmark.isolation.IsolatedAgent`), which holds none of the evaluator's objects; a
registered name and an agent object play in this process (``"process"`` isolates a registered name
too, ``"in-process"`` keeps any spec here). The records are the same either way, except that those
of an in-process agent that is not the project's (its class is not defined in the ``agents``
package) say ``isolation: "in-process"``; ``summary.json`` says ``contract`` and ``isolation``.

An ``out`` that already holds finished episodes is never silently emptied: without ``resume`` or
``overwrite`` the call raises :class:`RunExistsError` saying how many it holds. ``overwrite=True``
(``--overwrite``) deletes them and plays afresh. ``resume=True`` (``--resume``) keeps every valid
record of the same run configuration (agent, split, seed, robots per house, language, privileged;
a record of another one is a :class:`~benchmark.records.RecordError` naming ``file:line``, and so
is a record that is not a true episode of the split, checked by replaying its path:
:func:`benchmark.verify.verify_record`), also
those outside the requested episodes: resuming a 100-episode log with ``episodes=10`` plays nothing,
summarises the first 10 and leaves all 100 records on disk, and resuming a 10-episode log with the
whole split plays only the rounds that lack a record (replaying a round's recorded members beside
the missing ones; the first record of each episode is kept). Since every record is played in its
whole round, a resume gives what a fresh run with the same arguments gives. A torn last line (a
crash while writing) and duplicate records (the first is kept) are dropped.

Privileged agents. An agent with ``privileged = True`` is given, in its ``reset`` infos, the house
itself (``house_map``), its start pose and the waypoints (:func:`agents.oracle.privileged_info`) and, through
``observe_privileged``, every robot's pose. Nothing checks that an agent needs this, so its records
and summary say ``privileged: true`` and the leaderboard marks its rows (:mod:`benchmark.tables`).

Language controls. ``language="swap"`` or ``"shuffle"`` (``--language``) shows the agent another
direction of the house, or its own direction's words in a random order, instead of its direction,
while the episode is played and scored on the true one (:mod:`benchmark.controls`); the default
output folder is then ``results/runs/<agent>/<split>-language-<control>/`` and each record says
what was shown.

Bad agents. An action outside {0, 1, 2}, a non-integer, a missing or an unknown robot id raises
:class:`AgentError` naming the robot, the value and the episode; an exception raised by the agent
raises :class:`AgentError` with the agent's own message and the innermost frame of its traceback
(``file.py:LINE in func``), chained to the agent's exception (``raise ... from error``), so the
full traceback is there in Python. Episodes finished before that stay in ``episodes.jsonl``;
``resume=True`` (``--resume``) keeps them and replays every round that is not completely finished
(a round's companions must be replayed together), keeping the first record of each episode. A
``reset``/``act`` call that takes longer than ``step_timeout`` seconds (``--step-timeout``, default
:data:`DEFAULT_STEP_TIMEOUT`; enforced by ``SIGALRM`` in the main thread) and a call to
``sys.exit`` in the agent are an :class:`AgentError` too, and so are an isolated agent's process
that dies or sends a malformed reply (the traceback of an isolated agent's exception stays in its
process: the message has its type, ``file.py:LINE in func`` and text). The CLI prints one line and exits with
status 2, without a traceback, for these and for bad arguments (an unknown split or agent, a bad
log, a negative seed, a folder that cannot be written, ...); Ctrl-C prints one line saying how many
finished episodes are kept and exits with 130; any other exception is a bug and keeps its traceback.

The output folder. ``out`` is locked while a run writes there (``out/.lock``, which holds the
writer's pid): a second run on it raises :class:`RunInUseError` at once. ``summary.json`` exists
only while it describes the log: it is removed before any episode is played and written at the end.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import json
import math
import os
import signal
import sys
import threading
import types
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.base import CONTRACT_VERSION, episode_seed
from benchmark import metrics as M
from benchmark.controls import LANGUAGE_CONTROLS, ControlError, ShownDirections, check_control, controlled_out
from benchmark.isolation import AgentTimeout, IsolatedAgent, RemoteFailure, agent_failure, describe_value
from benchmark.records import (
    RecordError,
    append_record,
    make_record,
    read_records,
    robots_of,
    write_atomic,
    write_records,
)
from benchmark.verify import verify_record
from envs.tasks.episodes import fixed_rounds

__all__ = [
    "DEFAULT_RUNS",
    "DEFAULT_STEP_TIMEOUT",
    "MAX_HOUSES",
    "AgentError",
    "EvaluateArgumentError",
    "Report",
    "RunExistsError",
    "RunInUseError",
    "evaluate",
    "main",
    "package_version",
    "summary_row",
]

DEFAULT_RUNS = Path("results") / "runs"
MAX_HOUSES = 64
#: Seconds one ``reset`` or ``act`` call of the agent may take (``--step-timeout``; 0 or None: no limit).
DEFAULT_STEP_TIMEOUT = 60.0
#: Where the agent plays (``isolation=``, ``--isolation``).
ISOLATION = ("auto", "process", "in-process")
LOCK_FILE = ".lock"
_FALLBACK_VERSION = "0.1.0"


class AgentError(RuntimeError):
    """The agent misbehaved (bad action, bad robot id, or an exception); the message is one line."""


class EvaluateArgumentError(ValueError):
    """An argument of :func:`evaluate` is out of range (robots, episodes, seed, resume with overwrite)."""


class RunExistsError(FileExistsError):
    """``out`` holds finished episodes and neither ``resume`` nor ``overwrite`` was given."""


class RunInUseError(RuntimeError):
    """Another evaluation holds ``out`` (its lock); the message names the folder and that process's pid."""


def package_version() -> str:
    """The installed ``follownet-bench`` version, or the source tree's version when not installed."""
    try:
        from importlib.metadata import PackageNotFoundError, version

        return version("follownet-bench")
    except PackageNotFoundError:
        return _FALLBACK_VERSION


@dataclass
class Report:
    """What :func:`evaluate` returns: the run's summary, its records and where they are."""

    agent: str
    split: str
    seed: int
    out: Path
    summary: dict[str, Any]
    records: list[dict[str, Any]] = field(repr=False)

    def table(self) -> str:
        """The headline metrics as a small text table (what the CLI prints)."""
        s, iv = self.summary, self.summary["intervals"]
        lines = [f"{self.agent} on {self.split} (seed {self.seed}, {s['episodes']} episodes) -> {self.out}"]
        rows = [
            ("full success", "full_success", True),
            ("partial (not full)", "partial_success", True),
            ("no success", "no_success", True),
            ("SPL", "spl", False),
            ("nDTW", "ndtw", False),
            ("SDTW", "sdtw", False),
            ("waypoint progress", "waypoint_progress", False),
            ("steps", "steps", None),
            ("bumps", "bumps", None),
        ]
        for title, key, percent in rows:
            value, (lo, hi) = s[key], iv[key]
            if percent:
                text = f"{100 * value:6.1f}%  [{100 * lo:5.1f}, {100 * hi:5.1f}]"
            elif percent is False:
                text = f"{value:7.3f}  [{lo:.3f}, {hi:.3f}]"
            else:
                text = f"{value:7.2f}  [{lo:.2f}, {hi:.2f}]"
            lines.append(f"  {title:<20}{text}")
        return "\n".join(lines)


class _Oracle:
    """Shortest lengths and reference node paths from :mod:`agents.oracle`, cached per start."""

    def __init__(self, split: Any) -> None:
        self.split = split
        self.cache: dict[tuple[str, tuple[int, int, int]], tuple[int, list[list[int]]]] = {}

    def __call__(self, episode: Any) -> tuple[int, list[list[int]]]:
        key = (episode.direction, tuple(int(v) for v in episode.start))
        if key not in self.cache:
            from envs.world.paths import value_table

            house = self.split.house_of(episode)
            table = value_table(house, self.split.direction_of(episode).waypoints)
            pose, k = key[1], 0
            nodes = [[pose[0], pose[1]]]
            for action in table.actions(pose, 0):
                pose, k = table.step(pose, k, action)
                if [pose[0], pose[1]] != nodes[-1]:
                    nodes.append([int(pose[0]), int(pose[1])])
            self.cache[key] = (table.distance(key[1], 0), nodes)
        return self.cache[key]


def _one_line(text: str) -> str:
    return " ".join(str(text).split()) or "(no message)"


def _robots(n: int) -> str:
    return f"{n} robot" + ("s" if n != 1 else "")


def _episodes(n: int) -> str:
    return f"{n} episode" + ("s" if n != 1 else "")


def _innermost(error: BaseException) -> str:
    """``path.py:LINE in func``: where in the agent's code ``error`` was raised
    (:func:`agents.registry.where_raised`)."""
    from agents.registry import where_raised

    return where_raised(error) or "(no traceback)"


@contextlib.contextmanager
def _locked(out: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``out`` (``out/.lock``, with this process's pid) while a run writes there.

    Creating the folder and the lock file also checks, before anything is played, that ``out`` can be
    written: an ``OSError`` (a file in the way, no permission) is raised here, not mid-run.
    """
    try:
        import fcntl
    except ImportError:  # no flock on this platform: runs are not locked
        yield
        return
    out.mkdir(parents=True, exist_ok=True)
    with open(out / LOCK_FILE, "a+") as handle:
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.seek(0)
            pid = handle.read().strip() or "?"
            raise RunInUseError(f"{out} is in use by pid {pid}: another evaluation writes there (wait for it, "
                                "or pass another --out)") from None
        handle.seek(0)
        handle.truncate()
        handle.write(f"{os.getpid()}\n")
        handle.flush()
        try:
            yield
        finally:
            handle.seek(0)
            handle.truncate()  # the file stays (removing it would let a waiting run lock a deleted file)
            fcntl.flock(handle.fileno(), fcntl.LOCK_UN)


class _AgentCall:
    """Calls into the agent under ``timeout`` seconds each, turning what the agent raises (or, isolated,
    what its process reports: :class:`~benchmark.isolation.RemoteFailure`) into :class:`AgentError`
    with ``where()`` (what the call was doing, formatted only then). In-process the limit is SIGALRM,
    in the main thread only (elsewhere no limit); an isolated agent keeps its own (``alarm=False``).
    A context: the handler is installed for the run, the timer per call."""

    def __init__(self, name: str, timeout: float | None, alarm: bool = True) -> None:
        self.name = name
        self.timeout = float(timeout) if timeout else 0.0
        self.armed = alarm and self.timeout > 0 and hasattr(signal, "setitimer") and \
            threading.current_thread() is threading.main_thread()
        self._previous: Any = None

    def __enter__(self) -> _AgentCall:
        if self.armed:
            def expire(signum: int, frame: Any) -> None:
                raise AgentTimeout()

            self._previous = signal.signal(signal.SIGALRM, expire)
        return self

    def __exit__(self, *exc: object) -> None:
        if self.armed:
            signal.setitimer(signal.ITIMER_REAL, 0)
            # None: the previous handler was not installed from Python; the default is the safe one
            signal.signal(signal.SIGALRM, signal.SIG_DFL if self._previous is None else self._previous)

    def __call__(self, method: str, fn: Callable[[Any], Any], arg: Any, where: Callable[[], str]) -> Any:
        if self.armed:
            signal.setitimer(signal.ITIMER_REAL, self.timeout)
        try:
            return fn(arg)
        except AgentTimeout:
            raise AgentError(f"agent {self.name!r} did not return from {method}() within {self.timeout:g} s "
                             f"(--step-timeout) {where()}") from None
        except RemoteFailure as failure:
            raise AgentError(agent_failure(self.name, method, failure.what, failure.at, where(),
                                           failure.message)) from None
        except SystemExit as error:
            raise AgentError(agent_failure(self.name, method, f"called sys.exit({error.code!r})", _innermost(error),
                                           where())) from error
        except Exception as error:
            raise AgentError(agent_failure(self.name, method, f"raised {type(error).__name__}", _innermost(error),
                                           where(), _one_line(str(error)))) from error
        finally:
            if self.armed:
                signal.setitimer(signal.ITIMER_REAL, 0)


def _check_actions(result: Any, active_ids: Sequence[str], episode_of: Mapping[str, int], agent: str, split: str) -> list[int]:
    """The actions for ``active_ids`` in order, or :class:`AgentError` naming what was wrong."""
    if not isinstance(result, Mapping):
        text, kind = describe_value(result)
        raise AgentError(f"agent {agent!r} act() returned {kind} {_one_line(text)[:80]}, "
                         "expected a dict robot id -> action")
    unknown = [k for k in result if k not in episode_of]
    if unknown:
        raise AgentError(f"agent {agent!r} returned action {result[unknown[0]]!r} for unknown robot "
                         f"{unknown[0]!r}, which is not in an episode (split {split})")
    actions = []
    for robot_id in active_ids:
        if robot_id not in result:
            raise AgentError(f"agent {agent!r} returned no action for robot {robot_id!r} in episode "
                             f"{episode_of[robot_id]} (split {split})")
        value = result[robot_id]
        ok_type = isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
        if not ok_type or int(value) not in (0, 1, 2):
            what = "a non-integer" if not ok_type else "an action outside {0, 1, 2}"
            text, kind = describe_value(value)
            raise AgentError(f"agent {agent!r} returned {what}, {text} ({kind}), for robot "
                             f"{robot_id!r} in episode {episode_of[robot_id]} (split {split}): actions are "
                             "0 (turn left), 1 (forward), 2 (turn right)")
        actions.append(int(value))
    return actions


def _json_clean(value: Any) -> Any:
    if isinstance(value, float):
        return None if math.isnan(value) else value
    if isinstance(value, dict):
        return {str(k): _json_clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_clean(v) for v in value]
    return value


def build_summary(records: Sequence[Mapping[str, Any]], meta: Mapping[str, Any]) -> dict[str, Any]:
    """The summary.json content: metadata, headline metrics with intervals, histogram, breakdown."""
    summary = dict(meta)
    summary.update(M.summarize(records))
    summary["waypoint_fraction_histogram"] = {f"{k:.3f}": v for k, v in M.waypoint_fraction_histogram(records).items()}
    summary["by_waypoints"] = M.by_waypoints(records)
    return _json_clean(summary)


def summary_row(split: str, label: str, summary: Mapping[str, Any], seconds: float) -> str:
    """One line of headline figures of an evaluation (``benchmark baselines`` / ``reference`` print these)."""
    return (f"{split:<20} {label:<16} episodes {summary['episodes']:>5}  full {100 * summary['full_success']:5.1f}%  "
            f"partial {100 * summary['partial_success']:5.1f}%  none {100 * summary['no_success']:5.1f}%  "
            f"SPL {summary['spl']:.3f}  nDTW {summary['ndtw']:.3f}  ({seconds:.1f} s)")


def _load_split(split: Any) -> Any:
    if isinstance(split, str):
        from envs.tasks.splits import load_split

        return load_split(split)
    return split


def evaluate(
    agent: Any,
    split: Any,
    robots: int | None = None,
    episodes: int | None = None,
    seed: int = 0,
    out: str | Path | None = None,
    resume: bool = False,
    houses: int | None = None,
    progress: bool = True,
    language: str = "given",
    overwrite: bool = False,
    step_timeout: float | None = DEFAULT_STEP_TIMEOUT,
    isolation: str = "auto",
) -> Report:
    """Play ``agent`` on ``split`` and write ``out/episodes.jsonl`` and ``out/summary.json``.

    ``agent`` is an agent object or a spec for :func:`agents.registry.load_agent` (given ``seed``);
    ``split`` a split name or :class:`envs.tasks.episodes.Split`. ``language`` is what the agent is shown
    (:mod:`benchmark.controls`): ``"given"``, its episode's direction, or a control, ``"swap"`` or
    ``"shuffle"``. ``isolation`` is where the agent plays: ``"auto"`` (a spec that is not a
    registered name in a child process, anything else in this one), ``"process"`` (a child process,
    for any spec) or ``"in-process"``. See the module docstring for what is played and written.

    An ``out`` holding finished episodes needs ``resume=True`` (keep them, play the rest) or
    ``overwrite=True`` (delete them), else :class:`RunExistsError`; both at once, a negative
    ``seed``, ``robots`` or ``episodes`` below 1 or ``episodes`` above the split's episode count
    raise :class:`EvaluateArgumentError`, and a resumed log of another configuration a
    :class:`~benchmark.records.RecordError` naming ``file:line``. The returned :class:`Report`'s ``records`` and ``summary`` are those of the
    requested episodes; the log on disk keeps every record of the configuration. Raises
    :class:`AgentError` when the agent misbehaves (finished episodes are kept; call again with
    ``resume=True`` to continue).
    """
    from agents.registry import REGISTERED, agent_fingerprint, load_agent

    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise EvaluateArgumentError(f"seed (--seed) must be a non-negative integer, the evaluation seed, got {seed!r}")
    if resume and overwrite:
        raise EvaluateArgumentError("resume and overwrite exclude each other: resume keeps the finished episodes in "
                                    "out, overwrite deletes them")
    language = check_control(language)
    if isolation not in ISOLATION:
        raise EvaluateArgumentError(f"isolation (--isolation) must be one of {', '.join(ISOLATION)}, got {isolation!r}")
    if step_timeout is not None and (isinstance(step_timeout, bool) or not isinstance(step_timeout, (int, float))
                                     or not step_timeout >= 0):
        raise EvaluateArgumentError(f"step_timeout (--step-timeout) must be a number of seconds >= 0 (0: no limit), "
                                    f"got {step_timeout!r}")
    fingerprint = None
    built = isinstance(agent, str)  # an agent built here is closed here
    if built:
        fingerprint = agent_fingerprint(agent)  # of the file as loaded: before load_agent imports it
        trusted = agent in REGISTERED
        if isolation == "process" or (isolation == "auto" and not trusted):
            agent = IsolatedAgent(agent, seed=int(seed), timeout=step_timeout)
        else:
            agent = load_agent(agent, seed=int(seed))
    elif isolation == "process":
        raise EvaluateArgumentError("isolation 'process' needs an agent spec (a registered name, path/to/file.py:Name, "
                                    "package.module:name or path/to/model.pt), not an agent object")
    else:
        trusted = _project_agent(agent)
    # The records' mark: an agent that is not the project's, played here (an IsolatedAgent plays apart)
    mark = None if trusted or isinstance(agent, IsolatedAgent) else "in-process"
    try:
        return _evaluate(agent, _load_split(split), robots, episodes, seed, out, resume, houses, progress, language, overwrite,
                         step_timeout, fingerprint, mark)
    finally:
        if built and isinstance(agent, IsolatedAgent):
            agent.close()


def _project_agent(agent: Any) -> bool:
    """Whether ``agent``'s class is defined in this project's ``agents`` package (its code is the project's)."""
    import agents

    module = sys.modules.get(type(agent).__module__)
    where = getattr(module, "__file__", None)
    return where is not None and Path(where).resolve().is_relative_to(Path(agents.__file__).resolve().parent)


def _evaluate(agent: Any, split: Any, robots: int | None, episodes: int | None, seed: int, out: str | Path | None,
              resume: bool, houses: int | None, progress: bool, language: str, overwrite: bool,
              step_timeout: float | None, fingerprint: str | None, mark: str | None) -> Report:
    """:func:`evaluate` once the agent is built (``mark``: the records' ``isolation``, or None)."""
    from agents.registry import agent_name

    name = agent_name(agent)
    privileged = bool(getattr(agent, "privileged", False))
    if houses is not None and (isinstance(houses, (bool, np.bool_)) or not isinstance(houses, (int, np.integer))
                               or houses < 1):
        raise EvaluateArgumentError(f"houses (--houses) must be an integer >= 1, the houses stepped at once, got {houses!r}")
    robots = int(split.robots if robots is None else robots)
    if robots < 1:
        raise EvaluateArgumentError(f"robots (--robots) must be >= 1, the robots per house, got {robots}")
    chosen = split
    if episodes is not None:
        if int(episodes) < 1:
            raise EvaluateArgumentError(f"episodes (--episodes) must be >= 1, the number of the split's first episodes to play, got {episodes}")
        if int(episodes) > len(split.episodes):
            # Not clipped: a run asked for more episodes than exist would report fewer without saying so.
            raise EvaluateArgumentError(f"episodes (--episodes) is {episodes}, but split {split.name} has "
                                        f"{_episodes(len(split.episodes))}: give at most {len(split.episodes)}, or "
                                        "leave it out to play them all")
        chosen = dataclasses.replace(split, episodes=split.episodes[: int(episodes)])
    wanted = {e.index for e in chosen.episodes}
    # An episode's companions change its record, so every episode is played in its round of the
    # whole split: a run of the first N plays the whole rounds that hold them, and the companions
    # beyond N are played but not recorded. So a record is the same whatever --episodes gave it,
    # and a resume with any --episodes gives what a fresh run gives.
    all_rounds = [r for r in split.rounds(robots) if any(e.index in wanted for e in r)]
    if out is None:
        out = DEFAULT_RUNS / name / controlled_out(split.name, language)
    out = Path(out)
    with _locked(out):
        log, summary_path = out / "episodes.jsonl", out / "summary.json"
        version = package_version()

        kept: dict[int, dict[str, Any]] = {}
        if resume and log.exists():
            this_run = {"agent": name, "split": split.name, "seed": int(seed), "robots": robots, "language": language,
                        "privileged": privileged, "fingerprint": fingerprint, "isolation": mark}
            for i, record in enumerate(read_records(log, allow_partial_last=True), start=1):
                theirs = {"agent": record["agent"], "split": record["split"], "seed": record["seed"],
                          "robots": robots_of(record, split.robots), "language": record.get("language", "given"),
                          "privileged": bool(record.get("privileged", False)), "fingerprint": record.get("fingerprint"),
                          "isolation": record.get("isolation")}
                mismatch = [key for key in this_run if theirs[key] != this_run[key]]
                if mismatch:
                    key = mismatch[0]
                    raise RecordError(f"{log}:{i}: cannot resume: the record's {key} is {theirs[key]!r}, this run's is "
                                      f"{this_run[key]!r} (use another --out, or --overwrite to replace the log)")
                # What the record claims is what its path did in this split's episode (benchmark.verify):
                # a forged outcome, a foreign episode or an illegal move is refused, naming the line.
                verify_record(record, split, f"{log}:{i}")
                if record["episode"] not in kept:  # every valid record stays, also outside this run's episodes
                    kept[record["episode"]] = record
            # Rewrite the log with the kept records only (drops a torn last line or duplicates).
            write_records(log, sorted(kept.values(), key=lambda r: r["episode"]))
        elif not resume:
            finished = len(read_records(log, allow_partial_last=True)) if log.exists() and not overwrite else 0
            if finished:
                raise RunExistsError(f"{out} holds {finished} finished episodes ({log}): pass --resume (resume=True) to "
                                     "continue or --overwrite (overwrite=True) to replace them")
            if log.exists():
                log.unlink()
        to_play = [r for r in all_rounds if not all(e.index in kept for e in r if e.index in wanted)]

        if to_play:
            if summary_path.exists():  # it would describe the log as it was, not as it is being written
                summary_path.unlink()
            try:
                with _AgentCall(name, step_timeout, alarm=not isinstance(agent, IsolatedAgent)) as call:
                    _play(agent, name, split, fixed_rounds(split, to_play), robots, houses, seed, log, kept, version,
                          progress, language, privileged, wanted, call, fingerprint, mark)
            except (AgentError, KeyboardInterrupt) as error:
                error.log, error.kept = log, len(kept)  # type: ignore[union-attr]
                raise

        write_records(log, sorted(kept.values(), key=lambda r: r["episode"]))
        records = [kept[i] for i in sorted(wanted)]
        meta = {"agent": name, "split": split.name, "seed": int(seed), "robots": robots, "version": version,
                "episodes_requested": None if episodes is None else int(episodes), "language": language,
                "privileged": privileged, "contract": CONTRACT_VERSION,
                "isolation": "process" if isinstance(agent, IsolatedAgent) else "in-process"}
        if fingerprint is not None:
            meta["fingerprint"] = fingerprint
        summary = build_summary(records, meta)
        write_atomic(summary_path, json.dumps(summary, indent=1, sort_keys=True, allow_nan=False) + "\n")
        return Report(agent=name, split=split.name, seed=int(seed), out=out, summary=summary, records=records)


def _robot_poses(env: Any, active: np.ndarray, ids: np.ndarray) -> dict[str, tuple[int, int, int]]:
    """Current poses of the active robots, for privileged agents only (from the env's engine)."""
    engine = getattr(env, "engine", None) or getattr(getattr(env, "unwrapped", env), "engine", None)
    poses = getattr(engine, "pose", None)
    if poses is None:
        poses = getattr(engine, "poses", None)
    if poses is None:
        raise RuntimeError("the batched env exposes no robot poses (env.engine.pose); the oracle needs them")
    poses = np.asarray(poses)
    return {str(ids[b]): tuple(int(v) for v in poses[b]) for b in np.flatnonzero(active)}


def _play(agent: Any, name: str, split: Any, play: Any, robots: int, houses: int | None, seed: int, log: Path,
          kept: dict[int, dict[str, Any]], version: str, progress: bool, language: str, privileged: bool,
          wanted: set[int], call: _AgentCall, fingerprint: str | None = None, mark: str | None = None) -> None:
    """Play ``play``'s rounds, appending to ``log`` (and ``kept``) the record of each episode in
    ``wanted`` not already kept; the other episodes of a round are played as its companions only."""
    from envs.faces.batched import batched_env

    rounds = play.rounds(robots)
    slots = int(houses) if houses is not None else min(len(rounds), MAX_HOUSES)
    slots = max(1, min(slots, len(rounds)))
    by_index = {e.index: e for r in rounds for e in r}
    oracle = _Oracle(split)
    isolated = isinstance(agent, IsolatedAgent)
    env = batched_env(play, houses=slots, robots=robots, seed=int(seed), mode="eval", copy=False)
    bar = None
    try:
        shown = None  # drawn for every episode before any is played: a missing substitute stops nothing half-done
        if language != "given":
            shown = ShownDirections(split, language, seed, env.engine.vocabulary, env.engine.max_tokens)
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=sum(index in wanted for index in by_index), desc=f"{name} on {split.name}", unit="ep", file=sys.stderr,
                       dynamic_ncols=True, mininterval=0.5)
        done = full = 0
        episode_of: dict[str, int] = {}
        private: dict[str, Any] = {}  # house name -> the privileged agent's copy of it
        obs, infos = env.reset(seed=int(seed))
        ids = np.asarray(infos["robot_id"]).astype(str)

        def start_episodes(infos: Mapping[str, Any]) -> None:
            starting = np.flatnonzero(np.asarray(infos["episode_start"]) & np.asarray(infos["active"]))
            if starting.size == 0:
                return
            reset_infos = {}
            for b in starting:
                episode = by_index[int(infos["episode_id"][b])]
                text = str(infos["direction"][b]) if shown is None else shown.text(episode)
                info: dict[str, Any] = {"direction": text, "seed": episode_seed(seed, episode.index)}
                if privileged:
                    from agents.oracle import privileged_info

                    info.update(privileged_info(split, episode))
                    # the agent's own copy, one per house: what it does to the map cannot reach the split's
                    if episode.house not in private:
                        private[episode.house] = copy.deepcopy(info["house_map"])
                    info["house_map"] = private[episode.house]
                reset_infos[str(ids[b])] = info
                episode_of[str(ids[b])] = episode.index
            first = next(iter(reset_infos))
            call("reset", agent.reset, reset_infos, lambda: f"while starting {_episodes(len(reset_infos))} (first: "
                 f"robot {first!r} in episode {episode_of[first]})")

        start_episodes(infos)
        if privileged and hasattr(agent, "observe_privileged"):
            call("observe_privileged", agent.observe_privileged, _robot_poses(env, np.asarray(infos["active"]), ids),
                 lambda: "after reset")
        limit = (len(rounds) // slots + 2) * (split.step_limit + 1) + 10
        for _ in range(limit):
            if env.done:
                break
            active = np.asarray(infos["active"], dtype=bool)
            active_slots = np.flatnonzero(active)
            active_ids = [str(ids[b]) for b in active_slots]
            current = {rid: episode_of[rid] for rid in active_ids}
            if shown is not None:
                # Into the env's own instruction buffer (rewritten by the env at every step), so that an
                # agent sees the same writable int64 rows under a control as with its own direction.
                instruction = obs["instruction"]
                for rid, b in zip(active_ids, active_slots):
                    instruction[b] = shown.tokens(by_index[current[rid]])
            first = active_ids[0] if active_ids else "-"

            def acting() -> str:
                return f"while acting for {_robots(len(active_ids))} (first: robot {first!r} in episode " \
                       f"{current.get(first, '-')})"

            if isolated:  # the batch arrays go to its shared buffer as they are
                result = call("act", lambda slots: agent.act_slots(obs, slots, active_ids), active_slots, acting)
            else:
                observations = {
                    rid: {key: obs[key][b] for key in ("semantic", "depth", "instruction")}
                    for rid, b in zip(active_ids, active_slots)
                }
                result = call("act", agent.act, observations, acting)
            chosen = _check_actions(result, active_ids, current, name, split.name)
            actions = np.zeros(len(ids), dtype=np.int64)
            actions[active_slots] = chosen
            obs, _, _, _, infos = env.step(actions)
            if "_final_info" in infos:
                final, mask = infos["final_info"], np.asarray(infos["_final_info"], dtype=bool)
                for b in np.flatnonzero(mask):
                    index = int(final["episode_id"][b])
                    if index not in wanted:  # a companion from beyond --episodes: played, not recorded
                        continue
                    episode = by_index[index]
                    record = _record(split, episode, final, b, name, version, seed, oracle)
                    if shown is not None:
                        record["language"], record["shown"] = language, shown.text(episode)
                    if robots != split.robots:  # only then: the logs of default runs stay as they were
                        record["robots"] = robots
                    if privileged:
                        record["privileged"] = True
                    if fingerprint is not None:
                        record["fingerprint"] = fingerprint
                    if mark is not None:
                        record["isolation"] = mark
                    if index not in kept:
                        kept[index] = record
                        append_record(log, record)
                    done += 1
                    full += record["outcome"] == "full"
                    if bar is not None:
                        # A count over the finished episodes, not a rate: successes finish first, so a
                        # percentage of those done would read high until the last episodes end.
                        bar.set_postfix_str(f"full {full}/{done} finished", refresh=False)
                        bar.update(1)
            start_episodes(infos)
            if privileged and hasattr(agent, "observe_privileged"):
                call("observe_privileged", agent.observe_privileged,
                     _robot_poses(env, np.asarray(infos["active"], dtype=bool), ids), lambda: "after a step")
        else:
            raise RuntimeError(f"the batched env did not finish {len(rounds)} rounds within {limit} steps")
    finally:
        if progress and bar is not None:
            bar.close()
        env.close()


def _record(split: Any, episode: Any, final: Mapping[str, Any], b: int, name: str, version: str, seed: int,
            oracle: _Oracle) -> dict[str, Any]:
    direction = split.direction_of(episode)
    shortest, reference = oracle(episode)
    path = final["path"][b].tolist()
    record = make_record(
        split=split.name, episode=episode.index, house=episode.house, direction=direction.id, text=direction.text,
        start=episode.start, reached=list(final["reached"][b]), path=path, shortest=shortest,
        bumps=int(final["bumps"][b]), return_=float(final["return"][b]), agent=name, version=version, seed=int(seed),
        reference=reference,
    )
    if record["outcome"] != str(final["outcome"][b]) or record["steps"] != int(final["steps"][b]):
        raise RuntimeError(f"env and record disagree on episode {episode.index}: outcome {final['outcome'][b]!r} vs "
                           f"{record['outcome']!r}, steps {final['steps'][b]} vs {record['steps']}")
    return record


def main(argv: Sequence[str] | None = None) -> int:
    """The ``python -m benchmark.evaluate`` command line."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m benchmark.evaluate", description="Score an agent on a split.")
    parser.add_argument("--agent", required=True, help="registered name, path/to/file.py:Name or package.module:name")
    parser.add_argument("--split", required=True, help="split name (python -m benchmark splits lists them)")
    parser.add_argument("--robots", type=int, default=None, help="robots per house (default: the split's)")
    parser.add_argument("--episodes", type=int, default=None,
                        help="play only the split's first N episodes, N at most the split's count (default: all)")
    parser.add_argument("--seed", type=int, default=0, help="evaluation seed (given to the env and seeded agents)")
    parser.add_argument("--houses", type=int, default=None, help=f"houses stepped at once (default min(rounds, {MAX_HOUSES}))")
    parser.add_argument("--out", default=None, help="output folder (default results/runs/<agent>/<split>/, or <split>-language-<control>/)")
    parser.add_argument("--resume", action="store_true",
                        help="keep the finished episodes in --out (every one of this agent, split, seed, robots and "
                             "language) and play the rest")
    parser.add_argument("--overwrite", action="store_true",
                        help="delete the finished episodes in --out and play afresh (without --resume or --overwrite, "
                             "an --out holding finished episodes is refused)")
    parser.add_argument("--language", default="given", choices=LANGUAGE_CONTROLS,
                        help="what the agent is shown: its direction (given), another direction of the house whose "
                             "goal is elsewhere (swap), or its direction's words shuffled (shuffle); see benchmark.controls")
    parser.add_argument("--step-timeout", type=float, default=DEFAULT_STEP_TIMEOUT, metavar="SECONDS",
                        help=f"longest a reset or act call of the agent may take (default {DEFAULT_STEP_TIMEOUT:g}; 0: no limit)")
    parser.add_argument("--isolation", default="auto", choices=ISOLATION,
                        help="where the agent plays: auto (a file, module or checkpoint in a child process of its own, "
                             "a registered agent in this one), process or in-process (your own code, trusted; its "
                             "records say isolation: in-process)")
    parser.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True,
                        help="show a progress bar on stderr (default: shown; --no-progress hides it)")
    args = parser.parse_args(argv)
    from agents.registry import AgentSpecError
    from envs.tasks.splits import UnknownSplitError

    if args.resume and args.overwrite:
        parser.error("--resume and --overwrite exclude each other: --resume keeps the finished episodes in --out, "
                     "--overwrite deletes them")
    try:
        report = evaluate(args.agent, args.split, robots=args.robots, episodes=args.episodes, seed=args.seed,
                          out=args.out, resume=args.resume, houses=args.houses, progress=args.progress,
                          language=args.language, overwrite=args.overwrite, step_timeout=args.step_timeout,
                          isolation=args.isolation)
    except AgentError as error:
        kept = getattr(error, "kept", 0)
        hint = f" [{kept} finished episodes kept in {error.log}; --resume continues]" if hasattr(error, "log") else ""
        print(f"error: {_one_line(str(error))}{hint}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as error:
        where = f"{getattr(error, 'kept', 0)} finished episodes kept in {error.log}" if hasattr(error, "log") else \
            "nothing played yet"
        print(f"interrupted: {where}; --resume continues", file=sys.stderr)
        return 130
    except (AgentSpecError, ControlError, EvaluateArgumentError, RecordError, RunExistsError, RunInUseError,
            UnknownSplitError, OSError) as error:
        # Bad arguments, agent specs and logs, a folder that cannot be written: the message is the
        # useful part. Anything else is a bug and keeps its traceback.
        print(f"error: {_one_line(str(error))}", file=sys.stderr)
        return 2
    print(report.table())
    return 0


class _CallableModule(types.ModuleType):
    """Lets ``benchmark.evaluate(...)`` call :func:`evaluate` although ``benchmark.evaluate`` is this module.

    ``import benchmark.evaluate`` binds the package attribute ``evaluate`` to the module, which would
    shadow the function; making the module callable keeps both spellings working.
    """

    def __call__(self, *args: Any, **kwargs: Any) -> Report:
        return evaluate(*args, **kwargs)


if __name__ == "__main__":
    sys.exit(main())
else:
    sys.modules[__name__].__class__ = _CallableModule
