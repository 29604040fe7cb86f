"""RLlib on the PettingZoo env (``envs.rllib``), against the real RLlib: ``tox -e rllib`` (RLlib pins
gymnasium 1.2.2, so it has a virtualenv of its own; elsewhere these tests are skipped)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("ray.rllib")

from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv  # noqa: E402
from ray.rllib.utils.pre_checks.env import check_multiagent_environments  # noqa: E402

import envs  # noqa: E402
from envs.rllib import RLlibMultiAgentEnv  # noqa: E402
from helpers import fixture_split  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def test_rllibs_own_checker_passes():
    env = RLlibMultiAgentEnv({"split": "gen-steps1-v0", "robots": 3})
    check_multiagent_environments(env)
    obs, _ = env.reset(seed=0)
    assert set(obs) == set(env.agents) == set(env.possible_agents)
    space = env.get_observation_space("robot_0")
    assert space.dtype == np.float32 and len(space.shape) == 1 and space.contains(obs["robot_0"])


def _play(env, seed: int, steps: int) -> tuple[int | None, dict, dict]:
    """Random actions until ``__all__`` (the step it came, or None) and the last step's flags."""
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    terminateds = truncateds = {}
    for t in range(steps):
        agents = list(env.par_env.agents if isinstance(env, ParallelPettingZooEnv) else env.agents)
        if not agents:
            return None, terminateds, truncateds
        terminateds, truncateds = env.step({a: int(rng.integers(3)) for a in agents})[2:4]
        if terminateds["__all__"] or truncateds["__all__"]:
            return t, terminateds, truncateds
    return None, terminateds, truncateds


def test_a_round_ends_when_its_last_robots_finish_differently():
    """The round's last robots end in one step, one at its goal and one out of steps: RLlib's own
    wrapper says ``__all__`` in neither dict (its agents are gone, the episode never ends), this env
    says it as a truncation; otherwise the two agree."""
    split = fixture_split(step_limit=5)
    mixed = 0
    for seed in range(300):
        ours = _play(RLlibMultiAgentEnv({"split": split, "robots": 3}), seed, 20)
        theirs = _play(ParallelPettingZooEnv(envs.parallel_env(split, robots=3)), seed, 20)
        assert ours[0] is not None and ours[0] < split.step_limit  # always ends, within the step limit
        last = {k: v for k, v in ours[1].items() if k != "__all__"}
        assert ours[1]["__all__"] == all(last.values()) and ours[2]["__all__"] == (not all(last.values()))
        if any(last.values()) and not all(last.values()):
            mixed += 1
            assert theirs[0] is None
        else:
            assert theirs[0] == ours[0] and theirs[1]["__all__"] == ours[1]["__all__"]
    assert mixed >= 3


def test_stay_is_refused_with_the_reason():
    with pytest.raises(ValueError, match="finished='stay' is not supported"):
        RLlibMultiAgentEnv({"split": "gen-steps1-v0", "finished": "stay"})


def test_rllib_ppo_recipe_trains_with_a_remote_env_runner():
    """examples/rllib_ppo.py: the registered name resolves in a remote env runner, one shared policy,
    and the episodes end (robots finish apart on gen-steps1-v0)."""
    spec = importlib.util.spec_from_file_location("example_rllib_ppo", ROOT / "examples" / "rllib_ppo.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    result = module.main(["--iterations", "2", "--env-runners", "1", "--batch", "400"])
    assert result["env_steps"] >= 800 and result["episodes"] >= 1
    assert np.isfinite(result["episode_return_mean"])
