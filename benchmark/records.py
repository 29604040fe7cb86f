"""Episode records: the schema, and reading and writing ``episodes.jsonl`` logs safely.

One record is one robot episode, a flat JSON object (this docstring is the record schema)::

    split, episode (int index), house, direction (id), text, start [r, c, h],
    waypoints (number of steps), reached ([step at which waypoint k was reached, or null]),
    path ([[r, c, h], ...] one pose per step, start included), steps, shortest (oracle's
    shortest number of actions), bumps, return, outcome ("full" | "partial" | "none"),
    agent, version, seed

and, optionally, ``reference``: the oracle's shortest node path ``[[r, c], ...]`` (start node
included), which nDTW compares the robot's path with; and, in runs under a language control
(:mod:`benchmark.controls`), ``language`` (``"swap"`` or ``"shuffle"``) and ``shown``, the text the
agent was shown instead of ``text``. A record without ``language`` was played with its own direction.

Two more optional fields are written only when they differ from the usual, so that the logs of
ordinary runs (the hundreds under ``results/logs/``) stay byte-identical: ``robots``, the number
of robots that shared a house, only when it is not the split's default (``split.robots``; a
record without it was played with the split's default), and ``privileged: true`` only for an
agent that declared ``privileged = True`` and was given the house, its start pose, the waypoints
and every robot's pose (a record without it was played from the observations alone). An agent
loaded from a file, a module or a checkpoint (``--agent path/to/file.py:Name``, ``package.module:name``,
``path/to/model.pt``) adds ``fingerprint``, ``sha256:<16 hex>`` of that file
(:func:`agents.registry.agent_fingerprint`): a resume refuses records of another fingerprint.
``isolation: "in-process"`` marks the records of an agent that is not the project's and played in
the evaluator's own process (an agent object handed to ``benchmark.evaluate``, or
``--isolation in-process``), where it could reach the evaluator's objects; a record without it was
played by the project's own code or in a process of its own (:mod:`benchmark.isolation`), and the
same agent gives the same records either way.

The schema did not change with version 2 of the agent contract (:data:`agents.base.CONTRACT_VERSION`,
which gives an agent less at reset): records say what was played, not what the agent was told, and
``summary.json`` names the contract (``contract``) and where the agent played (``isolation``).

Writing: :func:`append_record` appends one line and fsyncs it, so a crash loses at most the
episode being written; :func:`write_atomic` and :func:`write_records` write a whole file through a
temporary file and ``os.replace``, so a reader never sees half a file; :func:`write_or_remove`
writes a generated file so, or removes it when there is nothing left to generate it from. Records serialise with a
fixed key order and fixed separators, so the same records always give the same bytes. A ``.gz``
path is gzip-compressed with a zero timestamp and no file name (byte-identical too).

Reading: :func:`read_records` raises :class:`RecordError` naming the file and the line.
"""

from __future__ import annotations

import gzip
import io
import itertools
import json
import math
import os
import secrets
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

__all__ = [
    "FIELDS",
    "OPTIONAL_FIELDS",
    "OUTCOMES",
    "RecordError",
    "append_record",
    "dumps_record",
    "make_record",
    "outcome_of",
    "read_records",
    "robots_of",
    "validate_record",
    "write_atomic",
    "write_or_remove",
    "write_records",
]

#: Required fields, in the order they are written.
FIELDS: tuple[str, ...] = (
    "split", "episode", "house", "direction", "text", "start", "waypoints", "reached", "path",
    "steps", "shortest", "bumps", "return", "outcome", "agent", "version", "seed",
)
#: Optional fields, written after the required ones when present.
#: ``robots`` and ``privileged`` are written only when not the usual (see the module docstring).
OPTIONAL_FIELDS: tuple[str, ...] = ("reference", "language", "shown", "robots", "privileged", "fingerprint",
                                    "isolation")
OUTCOMES: tuple[str, ...] = ("full", "partial", "none")


class RecordError(ValueError):
    """A malformed episode record or log; the message names the file, the line and the field."""


def outcome_of(reached: Iterable[int | None], waypoints: int) -> str:
    """``"full"`` when every waypoint was reached, ``"partial"`` for some, ``"none"`` for none."""
    count = sum(1 for r in reached if r is not None)
    if waypoints > 0 and count >= waypoints:
        return "full"
    return "partial" if count > 0 else "none"


def make_record(
    *,
    split: str,
    episode: int,
    house: str,
    direction: str,
    text: str,
    start: Sequence[int],
    reached: Sequence[int | None],
    path: Sequence[Sequence[int]],
    shortest: int,
    bumps: int,
    return_: float,
    agent: str,
    version: str,
    seed: int,
    reference: Sequence[Sequence[int]] | None = None,
) -> dict[str, Any]:
    """A record with ``waypoints``, ``steps`` and ``outcome`` derived from ``reached`` and ``path``.

    Values are converted to plain Python ints and floats (numpy scalars do not serialise).
    """
    reached_list = [None if r is None else int(r) for r in reached]
    record: dict[str, Any] = {
        "split": str(split),
        "episode": int(episode),
        "house": str(house),
        "direction": str(direction),
        "text": str(text),
        "start": [int(v) for v in start],
        "waypoints": len(reached_list),
        "reached": reached_list,
        "path": [[int(v) for v in pose] for pose in path],
        "steps": len(path) - 1,
        "shortest": int(shortest),
        "bumps": int(bumps),
        "return": round(float(return_), 6),
        "outcome": outcome_of(reached_list, len(reached_list)),
        "agent": str(agent),
        "version": str(version),
        "seed": int(seed),
    }
    if reference is not None:
        record["reference"] = [[int(v) for v in node[:2]] for node in reference]
    return record


def robots_of(record: dict[str, Any], default: int) -> int:
    """The robots that shared a house in ``record``'s episode: its ``robots`` field, or ``default``
    (the split's ``robots``) when it has none, as records of a run with the split's default do not."""
    return int(record.get("robots", default))


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _check_pose_list(value: Any, width: int) -> bool:
    """``value`` is a list of lists of ``width`` integers (bools excluded)."""
    # Each check first collects the types (or lengths) at C speed, and only if one is not the plain
    # one looks element by element (a subclass of list or int passes, a bool does not): reading the
    # shipped logs spent most of its time here.
    if not isinstance(value, list):
        return False
    if not (set(map(type, value)) <= {list} or all(isinstance(p, list) for p in value)):
        return False
    if not set(map(len, value)) <= {width}:
        return False
    return set(map(type, itertools.chain.from_iterable(value))) <= {int} or all(
        _is_int(v) for p in value for v in p
    )


def validate_record(record: Any, where: str = "record") -> dict[str, Any]:
    """Check one record against the schema and return it; raise :class:`RecordError` otherwise.

    ``where`` (for example ``"runs/x/episodes.jsonl:12"``) starts the error message.
    """
    if not isinstance(record, dict):
        raise RecordError(f"{where}: expected a JSON object, got {type(record).__name__}")
    missing = [k for k in FIELDS if k not in record]
    if missing:
        raise RecordError(f"{where}: missing field(s) {', '.join(missing)}")

    def bad(key: str, want: str) -> RecordError:
        return RecordError(f"{where}: field {key!r} should be {want}, got {record[key]!r}")

    for key in ("split", "house", "direction", "text", "agent", "version"):
        if not isinstance(record[key], str):
            raise bad(key, "a string")
    for key in ("episode", "waypoints", "steps", "shortest", "bumps", "seed"):
        if not _is_int(record[key]) or (key != "seed" and record[key] < 0):
            raise bad(key, "a non-negative integer")
    if not isinstance(record["return"], (int, float)) or isinstance(record["return"], bool) or not math.isfinite(
        record["return"]
    ):
        raise bad("return", "a finite number")
    start = record["start"]
    if not (isinstance(start, list) and len(start) == 3 and all(_is_int(v) for v in start)):
        raise bad("start", "[row, col, heading]")
    reached = record["reached"]
    if not (isinstance(reached, list) and all(r is None or (_is_int(r) and r >= 0) for r in reached)):
        raise bad("reached", "a list of step numbers or nulls")
    if len(reached) != record["waypoints"]:
        raise RecordError(
            f"{where}: 'reached' has {len(reached)} entries but 'waypoints' is {record['waypoints']}"
        )
    if not _check_pose_list(record["path"], 3) or not record["path"]:
        raise bad("path", "a non-empty list of [row, col, heading]")
    if len(record["path"]) != record["steps"] + 1:
        raise RecordError(
            f"{where}: 'path' has {len(record['path'])} poses but 'steps' is {record['steps']} "
            "(expected steps + 1, start included)"
        )
    if record["outcome"] not in OUTCOMES:
        raise bad("outcome", "one of full, partial, none")
    if record["outcome"] != outcome_of(reached, record["waypoints"]):
        raise RecordError(
            f"{where}: 'outcome' is {record['outcome']!r} but 'reached' {reached!r} says "
            f"{outcome_of(reached, record['waypoints'])!r}"
        )
    if "reference" in record and record["reference"] is not None and not _check_pose_list(record["reference"], 2):
        raise bad("reference", "a list of [row, col]")
    if "language" in record:
        from benchmark.controls import LANGUAGE_CONTROLS

        if record["language"] not in LANGUAGE_CONTROLS[1:]:  # a record played with its own direction has none
            raise bad("language", f"one of {', '.join(LANGUAGE_CONTROLS[1:])}")
        if not isinstance(record.get("shown"), str):
            raise RecordError(f"{where}: a record with 'language' needs 'shown', the text the agent was shown")
    if "robots" in record and not (_is_int(record["robots"]) and record["robots"] >= 1):
        raise bad("robots", "a positive integer (robots per house, written only when not the split's default)")
    if "privileged" in record and record["privileged"] is not True:
        raise bad("privileged", "true (written only for a privileged agent, absent otherwise)")
    if "fingerprint" in record and not (isinstance(record["fingerprint"], str) and
                                        record["fingerprint"].startswith("sha256:")):
        raise bad("fingerprint", "'sha256:<hex>' (the hash of the agent's file or checkpoint)")
    if "isolation" in record and record["isolation"] != "in-process":
        raise bad("isolation", "'in-process' (written only for an agent that is not the project's played in the "
                               "evaluator's process, absent otherwise)")
    return record


def dumps_record(record: dict[str, Any]) -> str:
    """One record as one line of JSON (no newline), keys in schema order, compact separators."""
    ordered = {k: record[k] for k in FIELDS}
    for key in OPTIONAL_FIELDS:
        if key in record:
            ordered[key] = record[key]
    # Extra keys are kept (sorted) so nothing a caller added is silently dropped.
    for key in sorted(set(record) - set(ordered)):
        ordered[key] = record[key]
    return json.dumps(ordered, separators=(",", ":"), ensure_ascii=False, allow_nan=False)


def append_record(path: str | Path, record: dict[str, Any]) -> None:
    """Append one record to a JSONL file and fsync it (the file and its folder are created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    line = dumps_record(record) + "\n"
    with open(path, "a", encoding="utf-8") as handle:
        handle.write(line)
        handle.flush()
        os.fsync(handle.fileno())


def _gzip_bytes(data: bytes) -> bytes:
    buffer = io.BytesIO()
    # mtime=0 and an empty file name keep the compressed bytes a function of the content alone.
    with gzip.GzipFile(filename="", mode="wb", fileobj=buffer, mtime=0, compresslevel=9) as handle:
        handle.write(data)
    return buffer.getvalue()


def write_atomic(path: str | Path, data: str | bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and ``os.replace``.

    A ``.gz`` path is gzip-compressed deterministically. The file keeps its permissions; a new one
    gets those of a plain ``open()`` under the umask.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    raw = data.encode("utf-8") if isinstance(data, str) else data
    if path.suffix == ".gz":
        raw = _gzip_bytes(raw)
    # Not tempfile.mkstemp, which makes the file 0600: opened as a plain file is (0666 less the umask).
    # O_BINARY (Windows only) keeps the C runtime from writing each b"\n" as b"\r\n".
    tmp = str(path.parent / f"{path.name}.{os.getpid()}.{secrets.token_hex(6)}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), 0o666)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(raw)
            handle.flush()
            os.fsync(handle.fileno())
        if path.exists():
            os.chmod(tmp, path.stat().st_mode & 0o7777)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_or_remove(path: str | Path, data: str | bytes | None) -> bool:
    """:func:`write_atomic` of ``data`` to ``path``, or, when ``data`` is None, remove the file at ``path``
    if there is one (a generated file left from inputs that are gone). Returns whether it wrote."""
    if data is None:
        Path(path).unlink(missing_ok=True)
        return False
    write_atomic(path, data)
    return True


def write_records(path: str | Path, records: Iterable[dict[str, Any]]) -> None:
    """Write records as a whole JSONL file, atomically (``.gz`` paths compressed)."""
    write_atomic(path, "".join(dumps_record(r) + "\n" for r in records))


def _lines(path: Path) -> Iterator[tuple[int, str]]:
    opener = gzip.open if path.suffix == ".gz" else open
    try:
        with opener(path, "rt", encoding="utf-8") as handle:
            for number, line in enumerate(handle, start=1):
                yield number, line
    except (OSError, EOFError, UnicodeDecodeError) as error:
        raise RecordError(f"{path}: cannot read episode log ({error})") from None


def read_records(path: str | Path, validate: bool = True, allow_partial_last: bool = False) -> list[dict[str, Any]]:
    """All records of a JSONL log (``.jsonl`` or ``.jsonl.gz``), in file order.

    Blank lines are skipped. A line that is not JSON, or a record that fails
    :func:`validate_record`, raises :class:`RecordError` naming ``path:line``. With
    ``allow_partial_last`` a final line without its newline that does not parse (a write cut short
    by a crash) is dropped instead.
    """
    path = Path(path)
    if not path.exists():
        raise RecordError(f"{path}: no such episode log")
    out: list[dict[str, Any]] = []
    lines = list(_lines(path))
    for number, line in lines:
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError as error:
            if allow_partial_last and number == len(lines) and not line.endswith("\n"):
                break
            raise RecordError(f"{path}:{number}: not valid JSON ({error.msg} at column {error.colno})") from None
        out.append(validate_record(record, f"{path}:{number}") if validate else record)
    return out
