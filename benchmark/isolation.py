"""A submitted agent in a child process of its own: it sees what the contract gives and nothing else.

:class:`IsolatedAgent` starts ``python -m benchmark.agent_host`` (the same interpreter, working
directory, environment (plus :data:`CHILD_MALLOC`) and ``sys.path``), which loads the agent spec there with
:func:`agents.registry.load_agent`. The evaluator then talks to it through two pipes and one shared
buffer:

- **To the child** (pickled, the child trusts its parent): ``load``, ``reset`` with the reset infos
  of contract 2 (``direction`` and ``seed``; a privileged agent's infos too), ``act`` with the robot
  ids of the step, and ``observe_privileged``. The observations of an ``act`` are written into a
  shared memory file (``memfd``) as three blocks, semantic ``uint8 [n, H, W]``, depth
  ``float32 [n, H, W]`` and instruction ``int64 [n, L]``. The child maps it writable and hands the
  agent views of the blocks, as the evaluator hands an in-process agent views of its batch buffers
  (writable, overwritten at the next step): one copy, no pickle, per step. The evaluator only ever
  writes that file, never reads it, so what the child writes there reaches nothing but its own
  next views; and on Linux the file is sealed against shrinking (a file cut short under the
  evaluator's mapping would kill it with SIGBUS) and against further seals (one against growing
  would stop the evaluator's next, larger step); see :func:`_shared_file`.
- **From the child** (never unpickled: a hostile child could run code in the evaluator through a
  pickle): the actions as ``n`` bytes in the order of the ids when they are all valid, else JSON
  describing what the agent returned (keys and values as ints, strings or their ``repr`` and type),
  so that the evaluator's checks give the same one-line errors as in-process. Errors are JSON too:
  what the agent raised (type, ``file:line``, message) or its ``sys.exit`` code.

Every request is written and its reply read within ``timeout`` seconds (``--step-timeout``; loading
the agent gets at least :data:`LOAD_TIMEOUT`); then the child is killed,
and so it is when it sends a malformed reply, dies, or the run ends. The child ignores SIGINT, so a
Ctrl-C reaches the evaluator alone, which stops the child.

This isolates Python objects, not an operating system user: the child runs with the evaluator's
user, files and network. It cannot reach the evaluator's split, env or engine (they are not in its
process), and it is given no episode index, house or split name; but houses and directions are
public files. A maintainer who needs a hidden test set builds one with ``build_split`` from files
the agent's user cannot read (docs/evaluation.md, "Rules for submissions").
"""

from __future__ import annotations

import json
import mmap
import os
import pickle
import select
import struct
import subprocess
import sys
import tempfile
import time
import types
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from agents.registry import AgentSpecError, agent_name
from benchmark.agent_host import layout

__all__ = ["AgentTimeout", "Foreign", "IsolatedAgent", "RemoteFailure", "agent_failure", "describe_value"]

#: The largest reply accepted from the child (bytes): far above any honest one.
MAX_REPLY = 16 << 20
#: Seconds a closing child gets to exit before it is killed.
CLOSE_GRACE = 2.0
#: Seconds the child may take to start and load the agent (importing torch and a checkpoint is slow on a
#: busy machine), or ``timeout`` when that is longer.
LOAD_TIMEOUT = 300.0
_STEP = object()  # IsolatedAgent._request's default wait: the step timeout


class AgentTimeout(BaseException):
    """An agent's call did not return in time (a BaseException: an agent's ``except Exception`` in
    an in-process call does not swallow it)."""


class RemoteFailure(Exception):
    """What went wrong in the agent's process, formatted by the evaluator with where it happened:
    ``what`` is e.g. ``"raised ValueError"``, ``at`` the agent's ``file:line`` (or ``""``) and
    ``message`` the agent's own message (or ``""``)."""

    def __init__(self, what: str, at: str = "", message: str = "") -> None:
        super().__init__(what)
        self.what, self.at, self.message = what, at, message


def agent_failure(name: str, method: str, what: str, at: str, where: str, message: str = "") -> str:
    """The one line of an agent's failure, the same for in-process and isolated agents:
    ``agent 'x' raised ValueError in act() at file.py:3 while acting for ...: message``."""
    text = f"agent {name!r} {what} in {method}()"
    if at:
        text += f" at {at}"
    text += f" {where}"
    return f"{text}: {message}" if message else text


class Foreign:
    """A value the agent returned from its process, kept as its ``repr`` and type name: the evaluator's
    checks name it as they would name the value itself."""

    __slots__ = ("text", "type_name")

    def __init__(self, text: str, type_name: str) -> None:
        self.text, self.type_name = str(text), str(type_name)

    def __repr__(self) -> str:
        return self.text

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Foreign) and (self.text, self.type_name) == (other.text, other.type_name)

    def __hash__(self) -> int:
        return hash((self.text, self.type_name))


def describe_value(value: Any) -> tuple[str, str]:
    """``(repr, type name)`` of a value the agent returned, for a :class:`Foreign` as for any other."""
    if isinstance(value, Foreign):
        return value.text, value.type_name
    return repr(value), type(value).__name__


def _shared_file() -> int:
    """A file descriptor of anonymous shared memory (memfd on Linux, an unlinked temporary file elsewhere).

    On Linux the file is sealed against shrinking (a file cut short under the parent's mapping would
    kill the parent with SIGBUS at its next write, and the child is not trusted) and against further
    seals (the child's ``F_SEAL_GROW`` would make the parent's next growth fail). Either side can
    grow it; the parent grows it with ``posix_fallocate``, which never shrinks a file the child made
    larger. Elsewhere the temporary file has no seal: a hostile child can cut it short and kill the
    evaluator with SIGBUS (it stops the run; it cannot change a score).
    """
    if hasattr(os, "memfd_create"):
        fd = os.memfd_create("follownet-observations", getattr(os, "MFD_ALLOW_SEALING", 0))
        import fcntl

        if hasattr(fcntl, "F_ADD_SEALS"):
            fcntl.fcntl(fd, fcntl.F_ADD_SEALS, fcntl.F_SEAL_SHRINK | fcntl.F_SEAL_SEAL)
        return fd
    handle = tempfile.TemporaryFile()
    fd = os.dup(handle.fileno())
    handle.close()
    return fd


class _Deadline:
    """Seconds left until a moment (None: no limit), for the reads and writes of one request."""

    def __init__(self, seconds: float | None) -> None:
        self.end = None if seconds is None else time.monotonic() + seconds

    def left(self) -> float | None:
        return None if self.end is None else max(0.0, self.end - time.monotonic())


def _write_frame(fd: int, payload: bytes, deadline: _Deadline) -> None:
    """``payload`` framed as ``multiprocessing.connection`` frames it (what the child reads), written by
    the deadline: a child that stops reading cannot block the evaluator."""
    header = struct.pack("!i", len(payload)) if len(payload) < 0x7FFFFFFF else struct.pack("!iQ", -1, len(payload))
    view = memoryview(header + payload)
    while view:
        _, ready, _ = select.select([], [fd], [], deadline.left())
        if not ready:
            raise AgentTimeout()
        view = view[os.write(fd, view[: 1 << 16]):]


def _read_exactly(fd: int, n: int, deadline: _Deadline) -> bytes:
    parts, got = [], 0
    while got < n:
        ready, _, _ = select.select([fd], [], [], deadline.left())
        if not ready:
            raise AgentTimeout()
        chunk = os.read(fd, min(n - got, 1 << 20))
        if not chunk:
            raise EOFError
        parts.append(chunk)
        got += len(chunk)
    return b"".join(parts)


def _read_frame(fd: int, deadline: _Deadline) -> bytes:
    """One frame the child sent, whole, by the deadline (a reply that starts and stalls times out too)."""
    (size,) = struct.unpack("!i", _read_exactly(fd, 4, deadline))
    if size == -1:
        (size,) = struct.unpack("!Q", _read_exactly(fd, 8, deadline))
    if not 0 <= size <= MAX_REPLY:
        raise ValueError(f"a reply of {size} bytes")
    return _read_exactly(fd, size, deadline)


#: glibc malloc settings for the child, unless the environment sets them: keep freed memory for reuse
#: instead of handing each step's large buffers back to the system and faulting them in again. A young
#: process otherwise does so at every step (a network agent's act ran 15-30% slower than in the
#: evaluator's long-lived process); the evaluator's own heap has grown past that long before.
CHILD_MALLOC = {"MALLOC_MMAP_THRESHOLD_": str(64 << 20), "MALLOC_TRIM_THRESHOLD_": str(256 << 20),
                "MALLOC_TOP_PAD_": str(64 << 20)}


def child_environment() -> dict[str, str]:
    """The agent's process environment: the evaluator's, with :data:`CHILD_MALLOC` where it sets none."""
    return {**CHILD_MALLOC, **os.environ}


class IsolatedAgent:
    """The agent named by ``spec`` (:func:`agents.registry.load_agent`), loaded and run in a child process.

    It has the contract's ``reset`` and ``act``, and ``act_slots`` for the evaluator (the step's
    observations as batch arrays and slots, written to shared memory without building a dict per
    robot). ``name`` and ``privileged`` are the agent's; ``observe_privileged`` exists when the
    agent has it. Raises :class:`agents.registry.AgentSpecError` when the spec does not load there.
    Close it (or use it as a context): the child is killed at the latest then.
    """

    def __init__(self, spec: str, seed: int | None = None, timeout: float | None = 60.0) -> None:
        self.spec = spec
        self.timeout = float(timeout) if timeout else None
        self._proc: subprocess.Popen[bytes] | None = None
        self._shm_fd = _shared_file()
        self._shm_size = 0
        self._map: mmap.mmap | None = None
        to_child_r, to_child_w = os.pipe()
        from_child_r, from_child_w = os.pipe()
        child_shm = os.dup(self._shm_fd)
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "benchmark.agent_host", str(to_child_r), str(from_child_w), str(child_shm)],
                pass_fds=(to_child_r, from_child_w, child_shm), close_fds=True, env=child_environment())
        except BaseException:
            for fd in (to_child_w, from_child_r, self._shm_fd):
                os.close(fd)
            self._shm_fd = -1
            raise
        finally:
            for fd in (to_child_r, from_child_w, child_shm):
                os.close(fd)
        self._out, self._in = to_child_w, from_child_r
        self.name = "agent"
        self.privileged = False
        torch_threads = sys.modules["torch"].get_num_threads() if "torch" in sys.modules else None
        load_timeout = None if self.timeout is None else max(self.timeout, LOAD_TIMEOUT)
        try:
            reply = self._request(("load", spec, seed, list(sys.path), torch_threads), "load", timeout=load_timeout)
            if not (isinstance(reply, dict) and isinstance(reply.get("name"), str)
                    and isinstance(reply.get("privileged"), bool) and isinstance(reply.get("observe_privileged"), bool)):
                raise RemoteFailure("sent a malformed reply from its process")
        except AgentTimeout:
            self.close()
            raise AgentSpecError(f"agent spec {spec!r}: loading it took longer than {load_timeout:g} s") from None
        except RemoteFailure as failure:
            self.close()
            raise AgentSpecError(f"agent spec {spec!r}: the agent {failure.what} while loading") from None
        except BaseException:
            self.close()
            raise
        self.name = agent_name(types.SimpleNamespace(name=reply["name"][:200]))
        self.privileged = reply["privileged"]
        if reply["observe_privileged"]:
            self.observe_privileged = self._observe_privileged

    # ------------------------------------------------------------------------------- the contract
    def reset(self, infos: Mapping[str, Mapping[str, Any]]) -> None:
        self._request(("reset", {str(k): dict(v) for k, v in infos.items()}), "reset")

    def act(self, observations: Mapping[str, Mapping[str, np.ndarray]]) -> Any:
        ids = list(observations)
        if not ids:
            return self.act_slots({"semantic": np.zeros((0, 1, 1), np.uint8), "depth": np.zeros((0, 1, 1), np.float32),
                                   "instruction": np.zeros((0, 1), np.int64)}, np.zeros(0, np.int64), [])
        batch = {key: np.stack([observations[i][key] for i in ids]) for key in ("semantic", "depth", "instruction")}
        return self.act_slots(batch, np.arange(len(ids)), ids)

    def act_slots(self, obs: Mapping[str, np.ndarray], slots: np.ndarray, ids: Sequence[str]) -> Any:
        """``act`` for the robots ``ids`` whose observations are ``obs[key][slots]``."""
        n = len(ids)
        _, height, width = obs["semantic"].shape
        tokens = obs["instruction"].shape[1]
        depth_at, instruction_at, size = layout(n, height, width, tokens)
        self._ensure(size)
        assert self._map is not None
        buffer = self._map
        np.take(obs["semantic"], slots, axis=0, out=np.ndarray((n, height, width), np.uint8, buffer, 0))
        np.take(obs["depth"], slots, axis=0, out=np.ndarray((n, height, width), np.float32, buffer, depth_at))
        np.take(obs["instruction"], slots, axis=0, out=np.ndarray((n, tokens), np.int64, buffer, instruction_at))
        reply = self._request(("act", list(ids), self._shm_size, (n, height, width, tokens)), "act", actions=n)
        if isinstance(reply, bytes):
            return dict(zip(ids, reply))
        return reply

    def _observe_privileged(self, poses: Mapping[str, Any]) -> None:
        self._request(("observe_privileged", dict(poses)), "observe_privileged")

    # ------------------------------------------------------------------------------- the channel
    def _ensure(self, size: int) -> None:
        if size <= self._shm_size and self._map is not None:
            return
        size = max(size, 2 * self._shm_size, 1 << 16)
        if hasattr(os, "posix_fallocate"):
            # never shrinks: a child that grew the file past ``size`` cannot make this an EPERM of the seal
            os.posix_fallocate(self._shm_fd, 0, size)
        else:
            os.ftruncate(self._shm_fd, size)
        self._map = mmap.mmap(self._shm_fd, size)
        self._shm_size = size

    def _request(self, message: tuple[Any, ...], method: str, actions: int | None = None,
                 timeout: Any = _STEP) -> Any:
        """Send ``message`` and return the decoded reply, awaited ``timeout`` seconds (default: the step
        timeout; None: no limit)."""
        if self._proc is None:
            raise RemoteFailure("was called after its process was closed")
        deadline = _Deadline(self.timeout if timeout is _STEP else timeout)
        try:
            _write_frame(self._out, pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL), deadline)
            data = _read_frame(self._in, deadline)
        except AgentTimeout:
            self.close()
            raise
        except (EOFError, BrokenPipeError, ConnectionResetError):
            raise self._died() from None
        except (OSError, ValueError) as error:  # a reply longer than MAX_REPLY
            self.close()
            raise RemoteFailure(f"sent a malformed reply from its process ({error})") from None
        return self._decode(data, actions)

    def _died(self) -> RemoteFailure:
        assert self._proc is not None
        try:
            status = self._proc.wait(timeout=CLOSE_GRACE)
        except subprocess.TimeoutExpired:
            status = None
        self.close()
        if status is not None and status < 0:
            return RemoteFailure(f"had its process killed by signal {-status}")
        return RemoteFailure(f"exited its process with status {status}" if status is not None else
                             "stopped answering from its process")

    def _decode(self, data: bytes, actions: int | None) -> Any:
        tag, body = data[:1], data[1:]
        if tag == b"A" and actions is not None and len(body) == actions and max(body, default=0) <= 2:
            return body
        if tag != b"J":
            self.close()
            raise RemoteFailure("sent a malformed reply from its process")
        try:
            reply = json.loads(body.decode("utf-8"))
            if not isinstance(reply, dict) or len(reply) != 1:
                raise ValueError("not one key")
            if "error" in reply:
                error = reply["error"]
                self.close()
                if error["kind"] == "spec":
                    raise AgentSpecError(_text(error["message"]))
                if error["kind"] == "raise":
                    what = f"raised {_text(error['type'])}"
                elif error["kind"] == "exit":
                    what = f"called sys.exit({_text(error['code'])})"
                else:
                    raise ValueError("unknown kind")
                raise RemoteFailure(what, _text(error["where"]), _text(error["message"]))
            result = reply["ok"]
            if actions is None:
                return result
            if "foreign" in result:
                return _foreign(result["foreign"])
            return {_key(k): _value(v) for k, v in result["pairs"]}
        except (RemoteFailure, AgentSpecError):
            raise
        except Exception:  # anything else the child's bytes made json.loads or the checks raise (RecursionError too)
            self.close()
            raise RemoteFailure("sent a malformed reply from its process") from None

    def close(self) -> None:
        """Stop the child (asked to exit, killed after :data:`CLOSE_GRACE` seconds) and free the channel."""
        proc, self._proc = self._proc, None
        if proc is not None:
            try:
                _write_frame(self._out, pickle.dumps(("close",)), _Deadline(CLOSE_GRACE))
            except (OSError, AgentTimeout):
                pass
            try:
                proc.wait(timeout=CLOSE_GRACE)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            for end in (self._out, self._in):
                os.close(end)
        self._map = None  # closed when the last view of it is gone
        if self._shm_fd >= 0:
            os.close(self._shm_fd)
            self._shm_fd = -1

    def __enter__(self) -> IsolatedAgent:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass


def _text(value: Any) -> str:
    if not isinstance(value, str):
        raise TypeError("not a string")
    return " ".join(value.split())[:500]


def _foreign(value: Any) -> Foreign:
    return Foreign(_text(value["repr"]), _text(value["type"]))


def _key(value: Any) -> Any:
    return value if isinstance(value, str) else _foreign(value)


#: numpy integer types a reply may name (anything else stays a :class:`Foreign`).
_NUMPY_INTEGERS = {name: getattr(np, name) for name in
                   ("int8", "int16", "int32", "int64", "uint8", "uint16", "uint32", "uint64", "intc", "uintc")}


def _value(value: Any) -> Any:
    if isinstance(value, bool):
        raise TypeError("a bool is sent as a foreign value")
    if isinstance(value, int):
        return value
    if isinstance(value.get("integer"), int) and value.get("type") in _NUMPY_INTEGERS:
        kind = _NUMPY_INTEGERS[value["type"]]
        info = np.iinfo(kind)
        if info.min <= value["integer"] <= info.max:
            return kind(value["integer"])
    return _foreign(value)
