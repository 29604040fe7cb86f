"""The child process of an isolated agent (:mod:`benchmark.isolation` describes the protocol).

``python -m benchmark.agent_host READ_FD WRITE_FD SHARED_FD`` is started by
:class:`benchmark.isolation.IsolatedAgent`, never by hand. It loads the agent, then answers one
request at a time until its parent closes the pipe or says ``close``. Only the standard library,
numpy and :mod:`agents.registry` are imported before the agent is loaded: the evaluator's modules
are not, and none of its objects could be.
"""

from __future__ import annotations

import json
import mmap
import os
import pickle
import signal
import sys
from collections.abc import Mapping
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

#: Pairs a reply that is not a plain list of valid actions describes at most: the step's robots first
#: (so that a missing one is named as in-process), then the agent's other keys in its own order (the
#: first of them is the unknown robot the evaluator names, as in-process).
MAX_PAIRS = 4096


def _align(offset: int) -> int:
    return (offset + 7) // 8 * 8


def layout(n: int, height: int, width: int, tokens: int) -> tuple[int, int, int]:
    """Where the blocks of ``n`` robots' observations lie in the shared buffer: the offsets of the
    depth and instruction blocks after the semantic one, and the bytes in all."""
    depth = _align(n * height * width)
    instruction = _align(depth + 4 * n * height * width)
    return depth, instruction, instruction + 8 * n * tokens


def _is_action(value: Any) -> bool:
    return (type(value) is int or isinstance(value, np.integer)) and 0 <= value <= 2


def _describe(value: Any) -> dict[str, str]:
    try:
        text = repr(value)
    except Exception as error:  # an agent's object whose repr raises
        text = f"<{type(value).__name__} whose repr raised {type(error).__name__}>"
    return {"repr": text[:200], "type": type(value).__name__}


def encode_actions(result: Any, ids: list[str]) -> bytes:
    """The reply to ``act``: ``b"A"`` and one byte per robot when every action is valid, else ``b"J"``
    and JSON naming what was returned (:mod:`benchmark.isolation`)."""
    if isinstance(result, Mapping) and len(result) == len(ids):
        values = [result.get(robot_id) for robot_id in ids]
        if all(_is_action(v) for v in values):
            return b"A" + bytes(int(v) for v in values)
    if not isinstance(result, Mapping):
        return b"J" + json.dumps({"ok": {"foreign": _describe(result)}}).encode()
    pairs = []
    keys: list[Any] = [robot_id for robot_id in ids if robot_id in result]
    first = set(keys)
    keys += [key for key in result if not (isinstance(key, str) and key in first)]
    for key in keys[:MAX_PAIRS]:
        value = result[key]
        key_out: Any = key if isinstance(key, str) else _describe(key)
        if type(value) is int:
            value_out: Any = value
        elif isinstance(value, np.integer):  # its numpy type goes along, so that a message names it as in-process
            value_out = dict(_describe(value), integer=int(value))
        else:
            value_out = _describe(value)
        pairs.append([key_out, value_out])
    return b"J" + json.dumps({"ok": {"pairs": pairs}}).encode()


def _error(error: BaseException) -> bytes:
    from agents.registry import where_raised

    where = where_raised(error) or "(no traceback)"
    if isinstance(error, SystemExit):
        body = {"kind": "exit", "code": repr(error.code), "where": where, "message": ""}
    else:
        body = {"kind": "raise", "type": type(error).__name__, "where": where,
                "message": " ".join(str(error).split()) or "(no message)"}
    return b"J" + json.dumps({"error": body}).encode()


def _spec_error(text: str) -> bytes:
    return b"J" + json.dumps({"error": {"kind": "spec", "message": text}}).encode()


def _load(spec: str, seed: Any, path: list[str], torch_threads: Any) -> tuple[Any, bytes]:
    sys.path[:] = [str(p) for p in path]
    if torch_threads is not None:
        import torch

        torch.set_num_threads(int(torch_threads))
    from agents.registry import AgentSpecError, agent_name, load_agent

    try:
        agent = load_agent(spec, seed=seed)
    except AgentSpecError as error:
        return None, _spec_error(str(error))
    except BaseException as error:  # what loading the agent's own code raised (SystemExit included)
        from agents.registry import where_raised

        return None, _spec_error(f"agent spec {spec!r}: loading it raised {type(error).__name__} at "
                                 f"{where_raised(error) or '(no traceback)'}: {' '.join(str(error).split())}")
    reply = {"name": agent_name(agent), "privileged": bool(getattr(agent, "privileged", False)),
             "observe_privileged": callable(getattr(agent, "observe_privileged", None))}
    return agent, b"J" + json.dumps({"ok": reply}).encode()


def serve(inbox: Connection, outbox: Connection, shared_fd: int) -> int:
    """Answer the parent's requests until it closes; 0 when it did."""
    agent = None
    mapped: mmap.mmap | None = None
    while True:
        try:
            message = pickle.loads(inbox.recv_bytes())
        except EOFError:
            return 0
        kind = message[0]
        if kind == "close":
            return 0
        if kind == "load":
            agent, reply = _load(*message[1:])
            outbox.send_bytes(reply)
            if agent is None:
                return 0
            continue
        try:
            if kind == "reset":
                agent.reset(message[1])
                reply = b'J{"ok": null}'
            elif kind == "act":
                ids, size, (n, height, width, tokens) = message[1], message[2], message[3]
                if mapped is None or len(mapped) != size:
                    mapped = mmap.mmap(shared_fd, size)  # the parent grew it (the old one lives on in old views)
                depth_at, instruction_at, _ = layout(n, height, width, tokens)
                # views of the shared buffer, writable and overwritten at the next step, as in-process
                semantic = np.ndarray((n, height, width), np.uint8, mapped, 0)
                depth = np.ndarray((n, height, width), np.float32, mapped, depth_at)
                instruction = np.ndarray((n, tokens), np.int64, mapped, instruction_at)
                observations = {robot_id: {"semantic": semantic[i], "depth": depth[i], "instruction": instruction[i]}
                                for i, robot_id in enumerate(ids)}
                reply = encode_actions(agent.act(observations), ids)
            elif kind == "observe_privileged":
                agent.observe_privileged(message[1])
                reply = b'J{"ok": null}'
            else:
                raise RuntimeError(f"unknown request {kind!r}")
        except BaseException as error:  # the agent's: reported, and the parent stops the run
            outbox.send_bytes(_error(error))
            return 1
        outbox.send_bytes(reply)


def main(argv: list[str] | None = None) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a Ctrl-C is the evaluator's to handle
    read_fd, write_fd, shared_fd = (int(v) for v in (sys.argv[1:] if argv is None else argv))
    inbox, outbox = Connection(read_fd, writable=False), Connection(write_fd, readable=False)
    try:
        return serve(inbox, outbox, shared_fd)
    except (BrokenPipeError, EOFError):  # the parent is gone
        return 0
    finally:
        os.close(shared_fd)


if __name__ == "__main__":
    sys.exit(main())
