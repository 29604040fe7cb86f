"""TorchRL on the PettingZoo env (``PettingZooWrapper``) or the batched env (``GymWrapper``): specs
checked, then a rollout.

    python examples/torchrl_pettingzoo.py --steps 300
    python examples/torchrl_pettingzoo.py --face batched --houses 4 --steps 300

``info="numeric"`` gives TorchRL infos it can put in a TensorDict (the same numeric keys at every
step); ``finished="stay"`` keeps the agent set fixed, and with ``use_mask=True`` TorchRL's mask says
which robots still play. Actions TorchRL sends for finished robots are ignored, as PettingZoo's own
wrappers ignore them. The batched env's ``info="numeric"`` does the same for ``GymWrapper``, whose
batch is every robot of every house. Needs ``torchrl`` (the ``integrations`` tox environment installs it).
"""

from __future__ import annotations

import argparse

from torchrl.envs.libs.gym import GymWrapper
from torchrl.envs.libs.pettingzoo import PettingZooWrapper
from torchrl.envs.utils import check_env_specs

import envs


def make_env(split: str, robots: int, finished: str = "stay", use_mask: bool = True) -> PettingZooWrapper:
    return PettingZooWrapper(envs.parallel_env(split, robots=robots, finished=finished, info="numeric"),
                             use_mask=use_mask, categorical_actions=True, done_on_any=False)


def main(argv: list[str] | None = None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--face", choices=("pettingzoo", "batched"), default="pettingzoo")
    parser.add_argument("--houses", type=int, default=2, help="house slots of the batched env")
    parser.add_argument("--split", default="gen-steps1-v0")
    parser.add_argument("--robots", type=int, default=3)
    parser.add_argument("--finished", choices=("stay", "leave"), default="stay")
    parser.add_argument("--steps", type=int, default=300)
    args = parser.parse_args(argv)
    if args.face == "batched":
        env = GymWrapper(envs.batched_env(args.split, houses=args.houses, robots=args.robots, mode="train",
                                          info="numeric"))
    else:
        env = make_env(args.split, args.robots, args.finished)
    check_env_specs(env)
    rollout = env.rollout(args.steps, break_when_any_done=False)
    print(rollout)
    return rollout


if __name__ == "__main__":
    main()
