"""The agent contract: what an agent must do to be scored by ``benchmark.evaluate``.

Writing an agent
================

An agent is any Python object with two methods. One agent drives many robots at once (robots of
many houses are stepped together), so both methods take dictionaries keyed by *robot id*::

    class MyAgent:
        name = "my-agent"            # optional: used in the records and the default output folder

        def reset(self, infos):
            # Called with {robot_id: info} for the robots whose episode begins now.
            # info["direction"] is the direction's text, info["episode_id"] its index in the split,
            # info["house"] the house's name, info["split"] the split's name. Nothing privileged:
            # no pose, map or waypoint, and no direction id (under a language control the text
            # shown is another direction's, and an id would give the true one away).
            ...

        def act(self, observations):
            # Called every step with {robot_id: obs} for every robot that is in an episode.
            # obs["semantic"]    uint8   [H, W]  semantic class id per pixel (envs.SEMANTIC_CLASSES)
            # obs["depth"]       float32 [H, W]  metres along the optical axis
            # obs["instruction"] int64   [L]     the direction's token ids, padded with 0
            # Return {robot_id: action} for exactly those robots, action an int:
            # 0 = turn left 90 degrees, 1 = forward one node (1 m), 2 = turn right 90 degrees.
            return {robot_id: 1 for robot_id in observations}

Rules and guarantees:

- Robot ids look like ``"h3/robot_1"`` (house slot 3, robot 1) and are unique within one
  evaluation; an id is reused for the robot's next episode, and ``reset`` is called again for it
  before its first ``act``. Robots with the same ``h<k>/`` prefix share a house at that moment.
- An episode ends when the robot reaches the final waypoint or hits the split's step limit; the
  robot then simply stops appearing in ``act`` until its id is ``reset`` again.
- The observation arrays are views into the evaluator's batch buffers and are overwritten at the
  next step: copy what you want to keep.
- An action outside {0, 1, 2}, a non-integer, a missing or an unknown robot id stops the
  evaluation with one line naming the robot, the value and the episode; an exception raised by the
  agent stops it with the agent's own message. Finished episodes are kept and ``--resume``
  continues.
- To be deterministic (byte-identical logs for one seed), draw randomness from a
  ``numpy.random.Generator`` you seed yourself (for example per episode from ``info["episode_id"]``).

Score it with ``python -m benchmark.evaluate --agent path/to/my_agent.py:MyAgent --split
paper-novel-v0`` (``MyAgent`` is a class built with no arguments, or a function returning an
agent). A class whose constructor takes a ``seed`` keyword gets the evaluation's seed.

Privileged agents (the oracle only) set ``privileged = True``; the evaluator then adds the house
itself (``house_map``), start pose and waypoints to their infos (``agents.oracle.privileged_info``) and reports every
robot's pose through ``observe_privileged(poses)`` after each step. Such a run is not a
submission: its records and ``summary.json`` say ``privileged``, and ``benchmark tables`` shows it as
``<agent> (privileged)``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = ["ACTIONS", "FORWARD", "LEFT", "REFERENCE_AGENTS", "RIGHT", "Agent", "Observation", "episode_rng"]

LEFT, FORWARD, RIGHT = 0, 1, 2
#: Action id -> meaning.
ACTIONS: dict[int, str] = {LEFT: "turn left", FORWARD: "forward", RIGHT: "turn right"}

Observation = Mapping[str, np.ndarray]
#: The trained reference agents: name -> whether the network attends over the words. Their
#: checkpoints, training logs and leaderboard rows are all named after these (see agents/follownet.py).
REFERENCE_AGENTS: dict[str, bool] = {"follownet": True, "no-attention": False}


@runtime_checkable
class Agent(Protocol):
    """Anything with ``reset`` and ``act`` as described in this module's docstring."""

    def reset(self, infos: Mapping[str, Mapping[str, Any]]) -> None:
        """Begin episodes for the robots in ``infos`` (robot id -> info: direction, episode_id, house, split)."""
        ...

    def act(self, observations: Mapping[str, Observation]) -> Mapping[str, int]:
        """One action in {0, 1, 2} for every robot id in ``observations``."""
        ...


def episode_rng(seed: int, info: Mapping[str, Any], robot_id: str) -> np.random.Generator:
    """A generator for one episode, seeded by ``(seed, info["episode_id"])``: the same draws for an
    episode however the robots are batched. Without an episode index (outside the evaluator) it is
    seeded by the robot id instead."""
    episode = info.get("episode_id")
    if episode is None:
        return np.random.default_rng([int(seed), *robot_id.encode()])
    return np.random.default_rng([int(seed), int(episode)])
