"""RLlib multi-agent PPO on the PettingZoo env, one policy shared by every robot of the house.

    pip install -c constraints.txt -e . 'ray[rllib]'     # an environment of its own: RLlib pins gymnasium 1.2.2
    python examples/rllib_ppo.py --iterations 2 --env-runners 1

``envs.rllib.register()`` puts ``envs.rllib.RLlibMultiAgentEnv`` in RLlib's registry as
``"follownet"`` (built in every env runner from its ``env_config``); the observations are flat float
vectors (RLlib has no default encoder for a Dict space) and an episode ends when every robot's has.
"""

from __future__ import annotations

import argparse

import ray
from ray.rllib.algorithms.ppo import PPOConfig

import envs.rllib


def shared(agent_id, *args, **kwargs) -> str:
    """Every robot acts with the one policy."""
    return "shared"


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--split", default="gen-steps1-v0")
    parser.add_argument("--robots", type=int, default=3)
    parser.add_argument("--iterations", type=int, default=2)
    parser.add_argument("--env-runners", type=int, default=0, help="remote env runners (0: sample in the driver)")
    parser.add_argument("--batch", type=int, default=400, help="robot-steps per training iteration")
    args = parser.parse_args(argv)
    ray.init(num_cpus=2, include_dashboard=False, ignore_reinit_error=True, log_to_driver=False)
    try:
        name = envs.rllib.register()
        config = (
            PPOConfig()
            .environment(name, env_config={"split": args.split, "robots": args.robots})
            .multi_agent(policies={"shared"}, policy_mapping_fn=shared)
            .env_runners(num_env_runners=args.env_runners, rollout_fragment_length="auto")
            .training(train_batch_size_per_learner=args.batch, minibatch_size=100, num_epochs=1)
            .debugging(seed=0)
        )
        algo = config.build_algo()
        for _ in range(args.iterations):
            result = algo.train()
        runners = result["env_runners"]
        summary = {
            "iterations": args.iterations,
            "env_steps": int(runners["num_env_steps_sampled_lifetime"]),
            "episodes": int(runners.get("num_episodes_lifetime", 0)),
            "episode_return_mean": float(runners.get("episode_return_mean", float("nan"))),
        }
        algo.stop()
    finally:
        ray.shutdown()
    print(summary)
    return summary


if __name__ == "__main__":
    main()
