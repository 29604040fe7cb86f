"""A CleanRL-style PPO loop on the batched env: every robot of K houses is one of PPO's parallel envs.

    python examples/cleanrl_ppo_batched.py --houses 16 --updates 50

One file, top to bottom as CleanRL's ``ppo.py``: rollouts of ``--rollout`` steps from
``envs.batched_env(..., mode="train")``, GAE, the clipped objective. What the batched env asks of such
a loop, and nothing else differs:

- autoreset is ``SAME_STEP``: after an episode ends, ``obs[b]`` is already the next episode's first
  observation (the last one is ``infos["final_obs"]``), so ``done = terminated | truncated`` cuts the
  return there, as CleanRL's ``next_done`` does;
- a robot waiting for a free start is idle (``infos["active"]`` False): its action is ignored and its
  step is left out of the loss by the ``live`` mask.

The network reads the Dict observation: the semantic image one-hot and the depth image through a small
convolution, the direction's tokens embedded and averaged over its words.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch
from torch import nn

import envs
from envs.world.catalog import NUM_CLASSES


class Agent(nn.Module):
    def __init__(self, vocabulary: int, actions: int = 3, hidden: int = 64) -> None:
        super().__init__()
        self.tower = nn.Sequential(
            nn.Conv2d(NUM_CLASSES + 1, 16, 4, stride=2), nn.ReLU(),
            nn.Conv2d(16, 32, 4, stride=2), nn.ReLU(), nn.AdaptiveAvgPool2d(3), nn.Flatten(),
            nn.Linear(32 * 9, hidden), nn.ReLU())
        self.embed = nn.EmbeddingBag(vocabulary, hidden, mode="mean", padding_idx=0)
        self.actor = nn.Linear(2 * hidden, actions)
        self.critic = nn.Linear(2 * hidden, 1)

    def features(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        semantic = nn.functional.one_hot(obs["semantic"].long(), NUM_CLASSES).permute(0, 3, 1, 2).float()
        image = torch.cat([semantic, obs["depth"].unsqueeze(1)], dim=1)
        return torch.cat([self.tower(image), self.embed(obs["instruction"])], dim=1)

    def value(self, obs):
        return self.critic(self.features(obs)).squeeze(-1)

    def action_and_value(self, obs, action=None):
        x = self.features(obs)
        dist = torch.distributions.Categorical(logits=self.actor(x))
        if action is None:
            action = dist.sample()
        return action, dist.log_prob(action), dist.entropy(), self.critic(x).squeeze(-1)


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--split", default="gen-train-v0")
    parser.add_argument("--houses", type=int, default=8)
    parser.add_argument("--rollout", type=int, default=32, help="steps per rollout")
    parser.add_argument("--updates", type=int, default=20)
    parser.add_argument("--epochs", type=int, default=2)
    parser.add_argument("--minibatches", type=int, default=4)
    parser.add_argument("--lr", type=float, default=2.5e-4)
    parser.add_argument("--gamma", type=float, default=0.99)
    parser.add_argument("--gae-lambda", type=float, default=0.95)
    parser.add_argument("--clip", type=float, default=0.2)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    torch.manual_seed(args.seed)
    env = envs.batched_env(args.split, houses=args.houses, seed=args.seed, mode="train")
    B, T = env.num_envs, args.rollout
    agent = Agent(int(env.single_observation_space["instruction"].high.max()) + 1)
    optimizer = torch.optim.Adam(agent.parameters(), lr=args.lr, eps=1e-5)

    obs_np, infos = env.reset(seed=args.seed)
    keys = list(obs_np)
    buffers = {k: torch.zeros((T, B, *env.single_observation_space[k].shape),
                              dtype=torch.from_numpy(obs_np[k][:1]).dtype) for k in keys}
    actions, logprobs, rewards, dones, values, live = (torch.zeros((T, B)) for _ in range(6))
    next_obs = {k: torch.from_numpy(v.copy()) for k, v in obs_np.items()}
    next_done, next_live = torch.zeros(B), torch.from_numpy(infos["active"].astype(np.float32))
    episodes, returns, losses = 0, [], []
    for _ in range(args.updates):
        for t in range(T):  # rollout
            for k in keys:
                buffers[k][t] = next_obs[k]
            dones[t], live[t] = next_done, next_live
            with torch.no_grad():
                action, logprob, _, value = agent.action_and_value(next_obs)
            actions[t], logprobs[t], values[t] = action.float(), logprob, value
            obs_np, reward, terminated, truncated, infos = env.step(action.numpy())
            rewards[t] = torch.from_numpy(reward).float()
            next_obs = {k: torch.from_numpy(v.copy()) for k, v in obs_np.items()}
            next_done = torch.from_numpy((terminated | truncated).astype(np.float32))
            next_live = torch.from_numpy(infos["active"].astype(np.float32))
            ended = infos["_final_info"]
            episodes += int(ended.sum())
            returns += infos["final_info"]["return"][ended].tolist()
        with torch.no_grad():  # GAE
            next_value = agent.value(next_obs)
            advantages = torch.zeros_like(rewards)
            last = torch.zeros(B)
            for t in reversed(range(T)):
                nonterminal = 1.0 - (next_done if t == T - 1 else dones[t + 1])
                following = next_value if t == T - 1 else values[t + 1]
                delta = rewards[t] + args.gamma * following * nonterminal - values[t]
                advantages[t] = last = delta + args.gamma * args.gae_lambda * nonterminal * last
            targets = advantages + values
        flat = {k: v.reshape(T * B, *v.shape[2:]) for k, v in buffers.items()}
        mask = live.reshape(-1) > 0
        index = torch.nonzero(mask).squeeze(1)
        b_actions, b_logprobs = actions.reshape(-1)[index].long(), logprobs.reshape(-1)[index]
        b_adv, b_targets = advantages.reshape(-1)[index], targets.reshape(-1)[index]
        for _ in range(args.epochs):  # the clipped objective over minibatches of live robot-steps
            for chunk in torch.randperm(index.numel()).chunk(args.minibatches):
                obs_mb = {k: v[index[chunk]] for k, v in flat.items()}
                _, logprob, entropy, value = agent.action_and_value(obs_mb, b_actions[chunk])
                ratio = (logprob - b_logprobs[chunk]).exp()
                adv = b_adv[chunk]
                adv = (adv - adv.mean()) / (adv.std() + 1e-8)
                policy_loss = torch.max(-adv * ratio, -adv * ratio.clamp(1 - args.clip, 1 + args.clip)).mean()
                value_loss = 0.5 * (value - b_targets[chunk]).pow(2).mean()
                loss = policy_loss + 0.5 * value_loss - 0.01 * entropy.mean()
                optimizer.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(agent.parameters(), 0.5)
                optimizer.step()
                losses.append(loss.item())
    env.close()
    result = {"robot_steps": args.updates * T * B, "episodes": episodes,
              "mean_return": float(np.mean(returns)) if returns else float("nan"), "last_loss": losses[-1]}
    print(result)
    return result


if __name__ == "__main__":
    main()
