"""RLlib on the FollowNet PettingZoo env: the robots of one house as an RLlib ``MultiAgentEnv``.

Needs ``ray[rllib]``, which pins ``gymnasium`` 1.2.2 (the core install takes the newest): install it
in an environment of its own, ``pip install -c constraints.txt -e . 'ray[rllib]'`` (``tox -e rllib``
does). The project supports that gymnasium (``gymnasium>=1.0``).

    from ray.rllib.algorithms.ppo import PPOConfig
    import envs.rllib

    envs.rllib.register()                          # the name "follownet", seen by every env runner
    config = (PPOConfig().environment("follownet", env_config={"split": "gen-train-v0", "robots": 3})
              .multi_agent(policies={"shared"}, policy_mapping_fn=lambda agent_id, *args, **kwargs: "shared"))

:class:`RLlibMultiAgentEnv` wraps ``envs.parallel_env(split, ...)``; ``env_config`` holds ``split``
(default ``"paper-train-v0"``), ``flat`` (default True) and any keyword of ``envs.parallel_env``
(``robots``, ``info``, ``camera``, ...). Differences from RLlib's own ``ParallelPettingZooEnv``:

- **The episode ends when every robot's has.** ``ParallelPettingZooEnv`` sets
  ``terminateds["__all__"]`` only when every robot of the step terminated, and
  ``truncateds["__all__"]`` only when every one was truncated, so a round whose last robots end in
  the same step, one at its goal and another out of steps, never ends for RLlib (its agents are
  gone and the next step has nobody to act). Here ``terminateds["__all__"]`` is
  True when the round's last robots all reached their goals, ``truncateds["__all__"]`` when the
  round ended otherwise; each robot's own flags are the env's.
- **Robots leave as they finish**, as RLlib's multi-agent episodes expect (``finished="stay"`` is
  refused: its finished robots would keep acting with zero observations).
- **Flat observations** by default (``envs.wrappers.ParallelFlatObservation``: one float32 vector
  per robot), since RLlib has no default encoder for a ``Dict`` space; ``flat=False`` keeps the
  Dict for a custom RLModule.

Only this module imports ``ray.rllib``; ``import envs`` never does.
"""

from __future__ import annotations

from typing import Any

import gymnasium
from ray.rllib.env.multi_agent_env import MultiAgentEnv

from envs.faces.parallel import parallel_env
from envs.wrappers import ParallelFlatObservation

__all__ = ["ENV_NAME", "RLlibMultiAgentEnv", "register"]

#: The name :func:`register` gives :class:`RLlibMultiAgentEnv` in RLlib's env registry.
ENV_NAME = "follownet"


class RLlibMultiAgentEnv(MultiAgentEnv):
    """The robots of ``envs.parallel_env(env_config["split"], ...)`` as an RLlib ``MultiAgentEnv`` (see
    the module docstring)."""

    def __init__(self, config: dict[str, Any] | None = None) -> None:
        super().__init__()
        options = dict(config or {})
        split = options.pop("split", "paper-train-v0")
        flat = options.pop("flat", True)
        if options.get("finished", "leave") != "leave":
            raise ValueError(f"RLlibMultiAgentEnv: finished={options['finished']!r} is not supported: RLlib's "
                             "multi-agent episodes expect a finished robot to leave (the default, 'leave')")
        parallel = parallel_env(split, **options)
        self.env = ParallelFlatObservation(parallel) if flat else parallel
        self.possible_agents = list(self.env.possible_agents)
        self.agents = []
        self.observation_spaces = {a: self.env.observation_space(a) for a in self.possible_agents}
        self.action_spaces = {a: self.env.action_space(a) for a in self.possible_agents}
        # the old API stack (and RLlib's checker) read these
        self.observation_space = gymnasium.spaces.Dict(self.observation_spaces)
        self.action_space = gymnasium.spaces.Dict(self.action_spaces)
        self._agent_ids = set(self.possible_agents)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, infos = self.env.reset(seed=seed, options=options)
        self.agents = list(self.env.agents)
        return obs, infos

    def step(self, action_dict: dict[str, Any]):
        obs, rewards, terminateds, truncateds, infos = self.env.step(action_dict)
        self.agents = list(self.env.agents)
        over = not self.agents
        all_terminated = over and all(terminateds.values())
        terminateds = {**terminateds, "__all__": all_terminated}
        truncateds = {**truncateds, "__all__": over and not all_terminated}
        return obs, rewards, terminateds, truncateds, infos

    def render(self) -> Any:
        return self.env.render()

    def close(self) -> None:
        self.env.close()


def register(name: str = ENV_NAME) -> str:
    """Register :class:`RLlibMultiAgentEnv` with RLlib (``ray.tune.registry.register_env``) as ``name``,
    so that ``config.environment(name, env_config={...})`` builds it in every env runner; returns ``name``."""
    from ray.tune.registry import register_env

    register_env(name, RLlibMultiAgentEnv)
    return name
