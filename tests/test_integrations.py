"""The recipes of docs/integrations.md, run against the real libraries (a few hundred steps each)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from envs.faces.single import FollowNetEnv
from helpers import fixture_split

ROOT = Path(__file__).resolve().parent.parent


def example(name: str):
    spec = importlib.util.spec_from_file_location(f"example_{name}", ROOT / "examples" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_sb3_check_env_passes_on_the_gymnasium_env():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env

    from envs.wrappers import ChannelAxis

    # the raw env warns that its [H, W] images have no channel axis; ChannelAxis gives them one
    check_env(ChannelAxis(FollowNetEnv(fixture_split())), warn=True)


@pytest.mark.parametrize("face", ["single", "batched"])
def test_sb3_ppo_recipe_trains(face):
    pytest.importorskip("stable_baselines3")
    model = example("sb3_ppo").main(["--face", face, "--split", "gen-steps1-v0", "--houses", "2",
                                     "--steps", "256"])
    assert model.num_timesteps >= 256
    if face == "batched":  # SB3's episode buffer is filled from the VecEnv's infos["episode"]
        assert model.env.num_envs == 2 * 3


def test_cleanrl_style_loop_trains_on_the_batched_env():
    """examples/cleanrl_ppo_batched.py: rollouts across episode ends and idle slots, finite losses, and
    its counts of robot-steps and ended episodes are the env's."""
    result = example("cleanrl_ppo_batched").main(["--split", "gen-steps1-v0", "--houses", "2", "--updates", "4",
                                                  "--rollout", "64"])
    assert result["robot_steps"] == 4 * 64 * 2 * 3 and result["episodes"] >= 1
    assert np.isfinite(result["last_loss"]) and 0.0 <= result["mean_return"] <= 1.0


def test_sb3_vec_env_keeps_sb3s_conventions():
    pytest.importorskip("stable_baselines3")
    import envs
    from envs.wrappers import SB3VecEnv

    vec = SB3VecEnv(envs.batched_env(fixture_split(), houses=2, robots=3, seed=0, mode="train"))
    obs = vec.reset()
    assert obs["semantic"].shape[0] == vec.num_envs == 6
    ended = []
    for _ in range(40):  # the fixture's step limit is 12: every robot ends at least once
        obs, rewards, dones, infos = vec.step(np.ones(6, dtype=np.int64))
        for i in np.flatnonzero(dones):
            info = infos[i]
            assert set(info["terminal_observation"]) == {"semantic", "depth", "instruction"}
            assert info["TimeLimit.truncated"] == (info["episode"]["l"] == 12 and info["episode"]["r"] < 1.0)
            ended.append(info["episode"]["l"])
        assert rewards.dtype == np.float32 and dones.dtype == bool
    assert ended and set(ended) <= set(range(1, 13))
    with pytest.raises(ValueError, match="SB3VecEnv needs a batched env in train mode"):
        SB3VecEnv(envs.batched_env(fixture_split(), houses=1, mode="eval"))


@pytest.mark.parametrize("flat", [False, True])
def test_supersuit_recipe_runs_where_robots_finish_apart(flat):
    pytest.importorskip("supersuit")
    result = example("supersuit_vec").main(["--split", "gen-steps1-v0", "--steps", "300"] + (["--flat"] if flat else []))
    assert result["envs"] == 6 and result["steps"] == 300


@pytest.mark.parametrize("flat", [False, True])
def test_sb3_ppo_trains_on_the_pettingzoo_env_through_supersuit(flat):
    """SB3 on the PettingZoo env: SuperSuit's vector env with SB3's base class, past robots' episode ends."""
    pytest.importorskip("supersuit")
    pytest.importorskip("stable_baselines3")
    result = example("supersuit_vec").main(["--split", "gen-steps1-v0", "--steps", "400", "--sb3"]
                                           + (["--flat"] if flat else []))
    assert result["envs"] == 6 and result["steps"] >= 400


@pytest.mark.parametrize("finished", ["stay", "leave"])
def test_torchrl_recipe_checks_specs_and_rolls_out(finished):
    pytest.importorskip("torchrl")
    rollout = example("torchrl_pettingzoo").main(["--steps", "300", "--finished", finished])
    assert rollout.batch_size[0] == 300


def test_torchrl_gym_wrapper_takes_the_numeric_batched_env():
    pytest.importorskip("torchrl")
    rollout = example("torchrl_pettingzoo").main(["--face", "batched", "--houses", "2", "--steps", "100"])
    assert tuple(rollout.batch_size) == (6, 100)  # every robot of two houses, 100 steps


def test_tianshou_recipe_collects_through_episode_ends():
    pytest.importorskip("tianshou")
    stats = example("tianshou_collector").main(["--steps", "600"])
    assert stats.n_collected_steps == 600 and stats.n_collected_episodes >= 2


def test_ids_resolve_in_fresh_worker_processes():
    """``envs:FollowNet/<split>`` imports the package that registers the ids, so a worker started by
    spawn (Gymnasium's AsyncVectorEnv here; RLlib's remote runners likewise) finds them."""
    import os
    import subprocess

    code = ("import gymnasium\n"
            "v = gymnasium.make_vec('envs:FollowNet/gen-steps1-v0', num_envs=2, vectorization_mode='async',"
            " vector_kwargs={'context': 'spawn'}, info='numeric')\n"
            "obs, infos = v.reset(seed=0)\n"
            "print(obs['depth'].shape, sorted(k for k in infos if not k.startswith('_'))[:2])\n"
            "v.close()\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=240,
                         env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "(2, 32, 32) ['active', 'bumps']"
