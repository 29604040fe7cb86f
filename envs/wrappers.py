"""Observation wrappers for libraries that want images with a channel axis, one-hot classes or flat vectors.

Each transform exists for both faces: a Gymnasium ``ObservationWrapper`` for the single-robot env
(``gymnasium.make("FollowNet/<split>")``) and a PettingZoo parallel wrapper for ``envs.parallel_env``
(every robot's observation transformed alike). They change the observation only: actions, rewards,
infos and the ``finished`` / ``info`` modes of the env underneath are untouched.

- :class:`ChannelAxis` / :class:`ParallelChannelAxis`: ``semantic`` and ``depth`` as ``[1, H, W]``
  (channel first, as PyTorch convolutions and SB3 take images).
- :class:`OneHotSemantic` / :class:`ParallelOneHotSemantic`: ``semantic`` as ``[C, H, W]`` uint8
  one-hot over the ``C = NUM_CLASSES`` semantic classes, so that a class id is not read as a
  magnitude; ``depth`` gets its channel axis too.
- :class:`FlatObservation` / :class:`ParallelFlatObservation`: one float32 ``Box`` vector (the
  semantic ids, the depth in metres and the token ids, in that order, each flattened), for the paths
  that want a flat Box (SuperSuit's ``black_death``, ``FlattenObservation``-style MLP policies).
  :func:`unflatten` gives the three arrays back.

    import gymnasium, envs
    from envs.wrappers import OneHotSemantic
    env = OneHotSemantic(gymnasium.make("FollowNet/paper-train-v0"))

    from envs.wrappers import ParallelFlatObservation
    robots = ParallelFlatObservation(envs.parallel_env("gen-train-v0", finished="stay"))

For Stable-Baselines3, ``envs.wrappers.SB3VecEnv`` (the batched env's robots as SB3's vectorised envs)
and ``envs.wrappers.FollowNetExtractor`` (a features extractor for the Dict observation) live in
:mod:`envs.sb3`, imported only when asked for (it needs ``stable-baselines3``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from pettingzoo.utils.wrappers import BaseParallelWrapper

from envs.world.catalog import NUM_CLASSES

__all__ = [
    "ChannelAxis",
    "FollowNetExtractor",
    "FlatObservation",
    "OneHotSemantic",
    "ParallelChannelAxis",
    "ParallelFlatObservation",
    "ParallelOneHotSemantic",
    "SB3VecEnv",
    "unflatten",
]


def __getattr__(name: str) -> Any:
    if name in ("SB3VecEnv", "FollowNetExtractor"):  # they need stable-baselines3: imported when asked for
        from envs import sb3

        return getattr(sb3, name)
    raise AttributeError(f"module 'envs.wrappers' has no attribute {name!r}")

_KEYS = ("semantic", "depth", "instruction")


def _check(space: Any, who: str) -> spaces.Dict:
    if not (isinstance(space, spaces.Dict) and set(space.spaces) == set(_KEYS)):
        raise TypeError(f"{who} wraps a FollowNet env (a Dict observation of {', '.join(_KEYS)}), got {space}")
    return space


# ------------------------------------------------------------------------------------ transforms
def _channel_space(space: spaces.Dict) -> spaces.Dict:
    s, d = space["semantic"], space["depth"]
    return spaces.Dict({
        "semantic": spaces.Box(s.low[None], s.high[None], (1, *s.shape), dtype=s.dtype),
        "depth": spaces.Box(d.low[None], d.high[None], (1, *d.shape), dtype=d.dtype),
        "instruction": space["instruction"],
    })


def _channel(obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {"semantic": obs["semantic"][None], "depth": obs["depth"][None], "instruction": obs["instruction"]}


def _one_hot_space(space: spaces.Dict) -> spaces.Dict:
    h, w = space["semantic"].shape
    d = space["depth"]
    return spaces.Dict({
        "semantic": spaces.Box(0, 1, (NUM_CLASSES, h, w), dtype=np.uint8),
        "depth": spaces.Box(d.low[None], d.high[None], (1, *d.shape), dtype=d.dtype),
        "instruction": space["instruction"],
    })


def _one_hot(obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    classes = np.arange(NUM_CLASSES, dtype=obs["semantic"].dtype)[:, None, None]
    return {"semantic": (obs["semantic"][None] == classes).astype(np.uint8), "depth": obs["depth"][None],
            "instruction": obs["instruction"]}


def _flat_space(space: spaces.Dict) -> spaces.Box:
    parts = [space[key] for key in _KEYS]
    low = np.concatenate([p.low.reshape(-1).astype(np.float32) for p in parts])
    high = np.concatenate([p.high.reshape(-1).astype(np.float32) for p in parts])
    return spaces.Box(low, high, dtype=np.float32)


def _flat(obs: dict[str, np.ndarray]) -> np.ndarray:
    return np.concatenate([np.asarray(obs[key], dtype=np.float32).reshape(-1) for key in _KEYS])


def unflatten(vector: np.ndarray, space: spaces.Dict) -> dict[str, np.ndarray]:
    """The ``semantic``, ``depth`` and ``instruction`` arrays of a :class:`FlatObservation` vector, given the
    wrapped env's Dict observation space (``wrapper.env.observation_space``, or the parallel env's per robot)."""
    out, at = {}, 0
    for key in _KEYS:
        part = space[key]
        n = int(np.prod(part.shape))
        out[key] = np.asarray(vector[at: at + n]).reshape(part.shape).astype(part.dtype)
        at += n
    return out


# ------------------------------------------------------------------------------------ Gymnasium
class _Observation(gymnasium.ObservationWrapper):
    _space: Callable[[spaces.Dict], spaces.Space]
    _transform: Callable[[dict[str, np.ndarray]], Any]

    def __init__(self, env: gymnasium.Env) -> None:
        super().__init__(env)
        self.observation_space = type(self)._space(_check(env.observation_space, type(self).__name__))

    def observation(self, observation: dict[str, np.ndarray]) -> Any:
        return type(self)._transform(observation)


class ChannelAxis(_Observation):
    """``semantic`` and ``depth`` as ``[1, H, W]`` (see the module docstring)."""

    _space = staticmethod(_channel_space)
    _transform = staticmethod(_channel)


class OneHotSemantic(_Observation):
    """``semantic`` as a ``[NUM_CLASSES, H, W]`` uint8 one-hot image, ``depth`` as ``[1, H, W]``."""

    _space = staticmethod(_one_hot_space)
    _transform = staticmethod(_one_hot)


class FlatObservation(_Observation):
    """One float32 Box vector: semantic ids, depth, token ids (see :func:`unflatten`)."""

    _space = staticmethod(_flat_space)
    _transform = staticmethod(_flat)


# ------------------------------------------------------------------------------------ PettingZoo
class _ParallelObservation(BaseParallelWrapper):
    _space: Callable[[spaces.Dict], spaces.Space]
    _transform: Callable[[dict[str, np.ndarray]], Any]

    def __init__(self, env: Any) -> None:
        super().__init__(env)
        # one space object per robot, built once (PettingZoo wants the same object at every call)
        self._spaces = {a: type(self)._space(_check(env.observation_space(a), type(self).__name__))
                        for a in env.possible_agents}

    def observation_space(self, agent: str) -> spaces.Space:
        return self._spaces[agent]

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, infos = self.env.reset(seed=seed, options=options)
        return {a: type(self)._transform(o) for a, o in obs.items()}, infos

    def step(self, actions: dict[str, Any]):
        obs, rewards, terms, truncs, infos = self.env.step(actions)
        return {a: type(self)._transform(o) for a, o in obs.items()}, rewards, terms, truncs, infos


class ParallelChannelAxis(_ParallelObservation):
    """:class:`ChannelAxis` for every robot of a PettingZoo parallel env."""

    _space = staticmethod(_channel_space)
    _transform = staticmethod(_channel)


class ParallelOneHotSemantic(_ParallelObservation):
    """:class:`OneHotSemantic` for every robot of a PettingZoo parallel env."""

    _space = staticmethod(_one_hot_space)
    _transform = staticmethod(_one_hot)


class ParallelFlatObservation(_ParallelObservation):
    """:class:`FlatObservation` for every robot of a PettingZoo parallel env."""

    _space = staticmethod(_flat_space)
    _transform = staticmethod(_flat)
