"""Stable-Baselines3 PPO on FollowNet: one robot (Gymnasium env) or every robot of a batched env.

    python examples/sb3_ppo.py --face single --steps 20000
    python examples/sb3_ppo.py --face batched --houses 16 --steps 200000

Needs ``stable-baselines3`` (in the ``dev`` extra). The policy reads the Dict observation through
``envs.wrappers.FollowNetExtractor`` (one-hot semantic image and depth through a small CNN, the
direction's tokens embedded), so no observation wrapper is needed.
"""

from __future__ import annotations

import argparse

import gymnasium
from stable_baselines3 import PPO

import envs  # noqa: F401  (registers FollowNet/<split>)
from envs.wrappers import FollowNetExtractor, SB3VecEnv


def main(argv: list[str] | None = None) -> PPO:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--face", choices=("single", "batched"), default="single")
    parser.add_argument("--split", default="paper-train-v0")
    parser.add_argument("--houses", type=int, default=8, help="house slots of the batched env")
    parser.add_argument("--steps", type=int, default=20_000, help="env steps (robot-steps for the batched env)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.face == "single":
        env = gymnasium.make(f"FollowNet/{args.split}")
        n_steps = 128
    else:
        env = SB3VecEnv(envs.batched_env(args.split, houses=args.houses, seed=args.seed, mode="train"))
        n_steps = 32
    model = PPO("MultiInputPolicy", env, n_steps=n_steps, batch_size=64, seed=args.seed, verbose=0,
                policy_kwargs={"features_extractor_class": FollowNetExtractor})
    model.learn(total_timesteps=args.steps)
    return model


if __name__ == "__main__":
    main()
