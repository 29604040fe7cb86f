"""Stable-Baselines3 on the FollowNet envs: the batched env as an SB3 ``VecEnv``, and a features extractor.

Needs ``stable-baselines3`` (``pip install -c constraints.txt 'follownet-bench[dev]'``); ``envs.wrappers``
re-exports both names, imported only when asked for.

- :class:`SB3VecEnv` turns ``envs.batched_env(split, houses=K, robots=N, mode="train")`` into an SB3
  ``VecEnv`` of ``K * N`` envs, one per robot: SB3's ``PPO("MultiInputPolicy", SB3VecEnv(env))``
  trains on every robot of every house at once. SB3's conventions are kept: ``dones`` is terminated
  or truncated, the last observation of an ended episode is ``infos[i]["terminal_observation"]``,
  ``infos[i]["TimeLimit.truncated"]`` says a truncation, and ``infos[i]["episode"]`` holds
  ``{"r", "l"}`` (the episode's return and steps, as SB3's ``Monitor`` writes them, so its logger
  shows ``rollout/ep_rew_mean``). The batched env's autoreset is the same step's, as SB3's. Only
  ``mode="train"`` is accepted: in eval mode slots go idle, which SB3's buffers cannot represent.
- :class:`FollowNetExtractor` is an SB3 ``BaseFeaturesExtractor`` for the Dict observation: it
  one-hots the semantic image (a class id is no magnitude), stacks it with the depth image for a
  small convolution tower, embeds the direction's tokens and averages them over the direction's
  words (padding left out), and concatenates both: ``policy_kwargs={"features_extractor_class":
  FollowNetExtractor}``. It reads the env's raw observations (no wrapper needed).
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.vec_env.base_vec_env import VecEnv
from torch import nn

from envs.world.catalog import NUM_CLASSES

__all__ = ["FollowNetExtractor", "SB3VecEnv"]


class SB3VecEnv(VecEnv):
    """The robots of a train-mode batched env as SB3's vectorised envs (see the module docstring)."""

    def __init__(self, env: Any) -> None:
        if getattr(env, "mode", None) != "train":
            raise ValueError(f"SB3VecEnv needs a batched env in train mode (envs.batched_env(..., mode='train')), "
                             f"got mode {getattr(env, 'mode', None)!r}: in eval mode slots go idle")
        self.env = env
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)
        self._actions: np.ndarray | None = None
        self._seed: int | None = None

    def reset(self) -> dict[str, np.ndarray]:
        obs, _ = self.env.reset(seed=self._seed)
        self._seed = None
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.int64).reshape(self.num_envs)

    def step_wait(self) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, list[dict[str, Any]]]:
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        obs, reward, terminated, truncated, infos = self.env.step(self._actions)
        self._actions = None
        dones = np.asarray(terminated) | np.asarray(truncated)
        out: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        ended = np.flatnonzero(infos["_final_obs"])
        final_obs, final_info = infos["final_obs"], infos["final_info"]
        for b in ended:
            out[b] = {
                "terminal_observation": {key: np.array(value[b]) for key, value in final_obs.items()},
                "TimeLimit.truncated": bool(truncated[b] and not terminated[b]),
                "episode": {"r": float(final_info["return"][b]), "l": int(final_info["steps"][b])},
            }
        return obs, np.asarray(reward, dtype=np.float32), dones, out

    def close(self) -> None:
        self.env.close()

    def seed(self, seed: int | None = None) -> list[int | None]:
        """The seed of the next ``reset`` (the batched env has one generator for all its robots)."""
        self._seed = seed
        return [seed] * self.num_envs

    # The batched env is one object, not one env per index: attributes and methods are its own.
    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self.env, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self.env, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any) -> list[Any]:
        result = getattr(self.env, method_name)(*method_args, **method_kwargs)
        return [result] * len(self._get_indices(indices))

    def env_is_wrapped(self, wrapper_class: type[gymnasium.Wrapper], indices: Any = None) -> list[bool]:
        return [False] * len(self._get_indices(indices))


class FollowNetExtractor(BaseFeaturesExtractor):
    """Features of the FollowNet Dict observation for SB3 policies (see the module docstring).

    ``image_features`` and ``word_features`` size the two halves of the output; ``vocabulary_size``
    defaults to the observation space's token bound.
    """

    def __init__(self, observation_space: gymnasium.spaces.Dict, image_features: int = 128, word_features: int = 64,
                 vocabulary_size: int | None = None) -> None:
        super().__init__(observation_space, features_dim=image_features + word_features)
        h, w = observation_space["semantic"].shape[-2:]
        vocab = int(observation_space["instruction"].high.max()) + 1 if vocabulary_size is None else int(vocabulary_size)
        self.max_depth = float(observation_space["depth"].high.max())
        self.tower = nn.Sequential(
            nn.Conv2d(NUM_CLASSES + 1, 32, 3, stride=2, padding=1), nn.ReLU(),
            nn.Conv2d(32, 64, 3, stride=2, padding=1), nn.ReLU(),
            nn.Conv2d(64, 64, 3, stride=2, padding=1), nn.ReLU(),
            nn.Flatten(),
        )
        with torch.no_grad():
            n = self.tower(torch.zeros(1, NUM_CLASSES + 1, h, w)).shape[1]
        self.image = nn.Sequential(nn.Linear(n, image_features), nn.ReLU())
        self.embedding = nn.Embedding(vocab, word_features, padding_idx=0)

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        semantic = observations["semantic"].long()
        if semantic.dim() == 4:  # a channel axis (envs.wrappers.ChannelAxis)
            semantic = semantic[:, 0]
        depth = observations["depth"].float()
        depth = (depth if depth.dim() == 4 else depth[:, None]) / self.max_depth
        hot = nn.functional.one_hot(semantic.clamp(0, NUM_CLASSES - 1), NUM_CLASSES).permute(0, 3, 1, 2).float()
        image = self.image(self.tower(torch.cat([hot, depth], dim=1)))
        tokens = observations["instruction"].long()
        mask = (tokens > 0).float()[..., None]
        words = (self.embedding(tokens) * mask).sum(1) / mask.sum(1).clamp(min=1.0)
        return torch.cat([image, words], dim=1)
