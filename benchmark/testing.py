"""Check an agent before you submit it: it plays by the contract and is deterministic.

:func:`check_agent` plays a few episodes of a split through :func:`benchmark.evaluate.evaluate`
twice with the same seed (the evaluator refuses a bad action, a missing or unknown robot id, and
reports an exception of the agent as one line naming the robot and episode) and compares the two
logs: the same seed must give the same records, byte for byte, or the agent's scores cannot be
reproduced (see the contract, ``agents/base.py``). The split's own checks are :mod:`envs.testing`.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from benchmark.evaluate import evaluate

__all__ = ["AgentCheckError", "check_agent"]


class AgentCheckError(AssertionError):
    """The agent broke the contract or is not deterministic; the message says how."""


def check_agent(agent: Any | Callable[[], Any], split: Any = "paper-novel-v0", episodes: int = 12, seed: int = 0,
                robots: int | None = None) -> dict[str, Any]:
    """Play ``agent`` (an agent object, a class or factory called with no arguments, or a spec such
    as ``"path/to/my_agent.py:MyAgent"``) on the first ``episodes`` episodes of ``split`` twice with
    ``seed``, at the split's robots per house unless ``robots``; raise :class:`AgentCheckError` when
    the agent lacks ``reset``/``act``, when the evaluator stops it (``AgentError``: its one-line
    message), or when the two runs' records differ (the first episode that differs is named).
    An object is played twice as it is, so it must start afresh at every ``reset``.

    Returns the first run's summary (``full_success``, ``spl``, ...).
    """
    from benchmark.evaluate import AgentError

    def fresh() -> Any:
        is_object = hasattr(agent, "reset") or hasattr(agent, "act")
        if isinstance(agent, type) or (callable(agent) and not is_object):  # a class or a factory
            return agent()
        return agent  # an object, or a spec the evaluator loads

    runs = []
    with tempfile.TemporaryDirectory(prefix="check-agent-") as tmp:
        for run in range(2):
            player = fresh()
            if not isinstance(player, str):
                missing = [m for m in ("reset", "act") if not callable(getattr(player, m, None))]
                if missing:
                    raise AgentCheckError(f"agent {type(player).__name__} has no {' and no '.join(missing)} method "
                                          "(the contract: agents/base.py)")
            try:
                runs.append(evaluate(player, split, robots=robots, episodes=episodes, seed=seed,
                                     out=Path(tmp) / f"run{run}", progress=False))
            except AgentError as error:
                raise AgentCheckError(f"run {run + 1} of 2: {error}") from error
    first, second = runs
    for a, b in zip(first.records, second.records):
        if a != b:
            keys = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
            raise AgentCheckError(f"not deterministic: episode {a.get('episode')} differs between two runs with seed "
                                  f"{seed} in {', '.join(keys)}; draw randomness from a generator seeded per episode")
    if len(first.records) != len(second.records):
        raise AgentCheckError(f"not deterministic: {len(first.records)} and {len(second.records)} records")
    return dict(first.summary)
