"""The agent contract: what an agent must do to be scored by ``benchmark.evaluate``.

Writing an agent
================

An agent is any Python object with two methods. One agent drives many robots at once (robots of
many houses are stepped together), so both methods take dictionaries keyed by *robot id*::

    class MyAgent:
        name = "my-agent"            # optional: used in the records and the default output folder

        def reset(self, infos):
            # Called with {robot_id: info} for the robots whose episode begins now.
            # info["direction"] is the direction's text and info["seed"] an opaque per-episode seed
            # (a non-negative int). That is all: nothing names the split, the house or the episode,
            # and nothing privileged (no pose, map or waypoint).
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
- To be deterministic (byte-identical logs for one seed), draw randomness from generators seeded
  per episode by ``info["seed"]``: :func:`episode_rng` gives a numpy ``Generator``, and
  ``numpy.random.default_rng(info["seed"])`` works too (take ``info["seed"] % 2**63`` for
  libraries that want 64 bits, such as ``torch.manual_seed``). The seed is the same for an episode
  however the robots are batched and whether the agent plays isolated or in-process.

This is contract version 2 (:data:`CONTRACT_VERSION`). Version 1 also gave ``episode_id``,
``house`` and ``split`` in the reset info, which let an agent look its episode's waypoints up in
the public split files; version 2 gives only what the task gives a robot, the words and a seed.
The records are the same under both (the contract changes what the agent is told, not what is
recorded), and every registered agent draws the same numbers under both (:func:`episode_rng`).

Isolation. An agent given to ``python -m benchmark.evaluate`` as a file, a module or a checkpoint
plays in a child process of its own (:mod:`benchmark.isolation`): it receives the reset infos and
the observations, it returns actions, and nothing of the evaluator's is in its process. Registered
agents (the project's own code) and agent objects handed to ``benchmark.evaluate`` play in-process;
the records of an in-process agent that is not the project's say ``"isolation": "in-process"``
and the leaderboard marks its rows.

Score it with ``python -m benchmark.evaluate --agent path/to/my_agent.py:MyAgent --split
paper-novel-v0`` (``MyAgent`` is a class built with no arguments, or a function returning an
agent). A class whose constructor takes a ``seed`` keyword gets the evaluation's seed.
``benchmark.testing.check_agent`` checks an agent against this contract before you submit it.

Privileged agents (the oracle only) set ``privileged = True``; the evaluator then adds the house
itself (``house_map``, the agent's own copy), start pose and waypoints to their infos (``agents.oracle.privileged_info``) and reports every
robot's pose through ``observe_privileged(poses)`` after each step. Such a run is not a
submission: its records and ``summary.json`` say ``privileged``, and ``benchmark tables`` shows it as
``<agent> (privileged)``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = ["ACTIONS", "CONTRACT_VERSION", "FORWARD", "LEFT", "REFERENCE_AGENTS", "RIGHT", "Agent", "Observation",
           "episode_rng", "episode_seed"]

#: The version of the contract this module describes (what ``reset`` is given; see above).
CONTRACT_VERSION = 2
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
        """Begin episodes for the robots in ``infos`` (robot id -> info: ``direction`` and ``seed``)."""
        ...

    def act(self, observations: Mapping[str, Observation]) -> Mapping[str, int]:
        """One action in {0, 1, 2} for every robot id in ``observations``."""
        ...


def episode_seed(seed: int, episode: int) -> int:
    """The opaque seed the evaluator gives an episode (``info["seed"]``): the 256-bit state of the
    numpy ``SeedSequence([seed, episode])`` as one int. It names no episode, and :func:`episode_rng`
    turns it back into that sequence's generator, so agents draw what they drew under contract 1."""
    words = np.random.SeedSequence([int(seed), int(episode)]).generate_state(4, np.uint64)
    return sum(int(word) << (64 * i) for i, word in enumerate(words))


class _Words(np.random.bit_generator.ISeedSequence):
    """A seed sequence that hands out the words of one int (what :func:`episode_seed` made)."""

    def __init__(self, value: int) -> None:
        self.value = int(value)

    def generate_state(self, n_words: int, dtype: Any = np.uint32) -> np.ndarray:
        bits = np.dtype(dtype).itemsize * 8
        mask = (1 << bits) - 1
        return np.array([(self.value >> (bits * i)) & mask for i in range(n_words)], dtype=dtype)


def episode_rng(seed: int, info: Mapping[str, Any], robot_id: str) -> np.random.Generator:
    """A generator for one episode: from ``info["seed"]`` when the evaluator gave one (the same draws
    for an episode however the robots are batched), else from ``(seed, info["episode_id"])`` (the
    envs' infos), else from ``seed`` and the robot id."""
    given = info.get("seed")
    if given is not None:
        if isinstance(given, bool) or not isinstance(given, (int, np.integer)) or given < 0:
            raise ValueError(f"info['seed'] must be a non-negative int, got {given!r}")
        return np.random.Generator(np.random.PCG64(_Words(int(given))))
    episode = info.get("episode_id")
    if episode is None:
        return np.random.default_rng([int(seed), *robot_id.encode()])
    return np.random.default_rng([int(seed), int(episode)])
