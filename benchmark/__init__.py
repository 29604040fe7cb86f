"""FollowNet-bench evaluation: score agents on splits, metrics, leaderboard tables and figures.

``benchmark.evaluate(agent, split, ...)`` scores an agent (see :mod:`benchmark.evaluate`);
``python -m benchmark <command>`` runs the tools (``python -m benchmark --help`` lists them).
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["AgentError", "Report", "evaluate"]


def __getattr__(name: str) -> Any:
    # Lazy, so that ``python -m benchmark.evaluate`` does not import the module twice. The module
    # benchmark.evaluate is callable (it forwards to its evaluate() function), so
    # ``benchmark.evaluate(agent, split)`` works whether or not the submodule was imported first.
    if name == "evaluate":
        return importlib.import_module("benchmark.evaluate")
    if name in ("AgentError", "Report"):
        return getattr(importlib.import_module("benchmark.evaluate"), name)
    raise AttributeError(f"module 'benchmark' has no attribute {name!r}")
