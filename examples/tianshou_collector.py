"""Tianshou's collector on the Gymnasium env: a vector of envs, a random policy, a replay buffer.

    python examples/tianshou_collector.py --envs 4 --steps 1000

``info="numeric"`` makes every info the same numeric keys, which Tianshou stacks into arrays (the
default infos' episode record holds ragged lists, which it cannot). Needs ``tianshou`` (the
``integrations`` tox environment installs it).
"""

from __future__ import annotations

import argparse

import gymnasium
from tianshou.algorithm.algorithm_base import RandomActionPolicy
from tianshou.data import Collector, VectorReplayBuffer
from tianshou.env import DummyVectorEnv

import envs  # noqa: F401  (registers FollowNet/<split>)


def main(argv: list[str] | None = None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--split", default="gen-steps1-v0")
    parser.add_argument("--envs", type=int, default=2)
    parser.add_argument("--steps", type=int, default=600)
    args = parser.parse_args(argv)
    vector = DummyVectorEnv([lambda: gymnasium.make(f"FollowNet/{args.split}", info="numeric")
                             for _ in range(args.envs)])
    collector = Collector(RandomActionPolicy(action_space=vector.action_space[0]), vector,
                          VectorReplayBuffer(10 * args.steps, args.envs))
    collector.reset()
    stats = collector.collect(n_step=args.steps)
    print(f"{stats.n_collected_steps} steps, {stats.n_collected_episodes} episodes")
    return stats


if __name__ == "__main__":
    main()
