"""FollowNet-bench evaluation: score agents on splits, metrics, leaderboard tables and figures.

``benchmark.evaluate(agent, split, ...)`` scores an agent (see :mod:`benchmark.evaluate`);
``python -m benchmark <command>`` runs the tools (``python -m benchmark --help`` lists them).
"""

from __future__ import annotations

# Importing the function binds the name ``evaluate`` over the submodule attribute of the same name,
# so ``benchmark.evaluate(...)`` is the function; ``from benchmark.evaluate import X`` still works.
from benchmark.evaluate import AgentError, Report, evaluate

__all__ = ["AgentError", "Report", "evaluate"]
