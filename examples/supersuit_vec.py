"""SuperSuit's vector env on the PettingZoo env: every robot of several houses as one Gymnasium vector env.

    python examples/supersuit_vec.py --copies 4 --steps 1000
    python examples/supersuit_vec.py --sb3 --steps 2000      # SB3 PPO on every robot of the copies

``finished="stay"`` keeps the agent set fixed, which SuperSuit's ``MarkovVectorEnv`` needs (with the
default, robots leave as they finish and it stops); the Dict observations go through as they are.
``--flat`` takes the other path: ``envs.wrappers.ParallelFlatObservation`` and SuperSuit's own
``black_death_v3``, which wants a Box observation. ``--sb3`` trains Stable-Baselines3's PPO on the
vector env instead of stepping it with random actions (``base_class="stable_baselines3"``; the Dict
observations through ``envs.wrappers.FollowNetExtractor``, or the flat vector through an MLP).
"""

from __future__ import annotations

import argparse

import numpy as np
import supersuit as ss

import envs
from envs.wrappers import ParallelFlatObservation


def make_vector_env(split: str, robots: int, copies: int, flat: bool, base_class: str = "gymnasium"):
    if flat:
        env = ss.black_death_v3(ParallelFlatObservation(envs.parallel_env(split, robots=robots)))
    else:
        env = envs.parallel_env(split, robots=robots, finished="stay", info="numeric")
    vector = ss.pettingzoo_env_to_vec_env_v1(env)
    return ss.concat_vec_envs_v1(vector, copies, num_cpus=0, base_class=base_class)


def train_sb3(vector, steps: int, flat: bool):
    """SB3's PPO on SuperSuit's vector env (its robots as SB3's envs). No ``seed=``: SuperSuit's SB3 wrapper has
    no ``seed()`` for SB3 to call."""
    from stable_baselines3 import PPO

    from envs.wrappers import FollowNetExtractor

    if flat:
        model = PPO("MlpPolicy", vector, n_steps=32, batch_size=48, verbose=0)
    else:
        model = PPO("MultiInputPolicy", vector, n_steps=32, batch_size=48, verbose=0,
                    policy_kwargs={"features_extractor_class": FollowNetExtractor})
    model.learn(total_timesteps=steps)
    return model


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--split", default="gen-steps1-v0")
    parser.add_argument("--robots", type=int, default=3)
    parser.add_argument("--copies", type=int, default=2)
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--flat", action="store_true")
    parser.add_argument("--sb3", action="store_true", help="train SB3's PPO for --steps robot-steps")
    args = parser.parse_args(argv)
    if args.sb3:
        vector = make_vector_env(args.split, args.robots, args.copies, args.flat, base_class="stable_baselines3")
        model = train_sb3(vector, args.steps, args.flat)
        vector.close()
        result = {"envs": vector.num_envs, "steps": int(model.num_timesteps), "reward": float("nan")}
        print(result)
        return result
    vector = make_vector_env(args.split, args.robots, args.copies, args.flat)
    vector.reset(seed=0)
    rng = np.random.default_rng(0)
    total = 0.0
    for _ in range(args.steps):
        _, rewards, terminated, truncated, _ = vector.step(rng.integers(0, 3, size=vector.num_envs))
        total += float(np.sum(rewards))
    vector.close()
    result = {"envs": vector.num_envs, "steps": args.steps, "reward": total}
    print(result)
    return result


if __name__ == "__main__":
    main()
