"""Imitation speed benchmark: oracle-labelled robot-steps per second, BC frames per second, projection.

    python -m benchmark bench imitate [--agent follownet-il] [--threads 1] [--episodes 600] [--updates 30]
        [--workers N [--ray ADDRESS]]

Prints, measured in this process on this machine:

- labelled robot-steps per second of :func:`agents.imitation_data.collect` (the batched env in eval
  mode, 3 robots per house, the giving-way oracle labelling and driving every robot) on the first
  ``--episodes`` episodes of gen-train-v0, and the same for the env alone driven by random actions
  (the share of the collection that is the oracle);
- frames per second of behaviour-cloning updates (:func:`agents.imitate.bc_update`, the trainer's
  defaults: 48 episodes per update, back-propagation through whole episodes) on those episodes;
- the size of the default training stream (built, as the trainer builds it) and the projected wall
  time of one default reference run: its oracle passes at the labelling rate plus its frames at the
  update rate, against the issue's mark of 1 hour.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from typing import Any

import numpy as np
import torch


def _timed_shard(split: Any, shard: int, shards: int) -> tuple[int, float]:
    """(labelled robot-steps, seconds) of one shard's collection, timed inside its worker."""
    from agents.imitation_data import collect_shard

    start = time.perf_counter()
    data = collect_shard(split, shard, shards, 0, 0.0, None, 1.0)
    return data.frames, time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    from agents.imitate import Args, Batches, model_config, batch_tensors, bc_update, streams
    from agents.imitation import IL_AGENTS, RecurrentFollowNet
    from agents.imitation_data import collect
    from benchmark.bench_env import batched_rate
    from envs.tasks.splits import load_split

    parser = argparse.ArgumentParser(prog="python -m benchmark bench imitate", description=__doc__.split("\n\n")[0])
    parser.add_argument("--agent", default="follownet-il", choices=list(IL_AGENTS))
    parser.add_argument("--threads", type=int, default=1, help="torch threads of the updates")
    parser.add_argument("--episodes", type=int, default=600, help="gen-train-v0 episodes to collect")
    parser.add_argument("--updates", type=int, default=30, help="BC updates to time")
    parser.add_argument("--workers", type=int, default=0,
                        help="also collect the same episodes in this many shards, each in a process of its own "
                             "(agents.imitation_data.collect_sharded, as --workers of the trainer), and print the "
                             "speed-up over one process (0: skip)")
    parser.add_argument("--shard-episodes", type=int, default=6000,
                        help="episodes of the default stream that --workers collects, alone and in shards")
    parser.add_argument("--ray", default=None, metavar="ADDRESS",
                        help="run those shards as Ray tasks (local, auto or an address) instead of local processes")
    parser.add_argument("--no-stream", dest="stream", action="store_false",
                        help="skip building the default stream (no projection)")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    split = load_split("gen-train-v0")
    part = dataclasses.replace(split, episodes=split.episodes[: args.episodes])
    start = time.perf_counter()
    data = collect(part, robots=3, houses=32, seed=0)
    label_rate = data.frames / (time.perf_counter() - start)
    env_rate = batched_rate(split, houses=32, robots=3, steps=100, repeats=3)
    print(f"collect (oracle labels and drives, 3 robots per house): {data.frames} robot-steps of {len(data)} episodes, "
          f"{label_rate:,.0f} labelled robot-steps/s; the env alone with random actions: {env_rate:,.0f} robot-steps/s "
          f"(the oracle is {100 * (1 - label_rate / env_rate):.0f}% of collection)")
    if args.workers:
        from agents.imitation_data import collect_sharded, training_stream

        # A workload the size of one of the trainer's collections, so that each worker's start-up (its
        # imports, the houses' view tables) weighs as it does in a run: the default stream's generated
        # houses, their first --shard-episodes episodes.
        stream = training_stream(seed=0, family="gen")
        work = dataclasses.replace(stream, episodes=stream.episodes[: args.shard_episodes])
        start = time.perf_counter()
        alone = collect(work, seed=0)
        one = alone.frames / (time.perf_counter() - start)
        start = time.perf_counter()
        sharded = collect_sharded(work, args.workers, seed=0, ray=args.ray)
        rate = sharded.frames / (time.perf_counter() - start)
        # the rollout part alone: the same shards, each timed inside its worker (no start-up, no imports)
        from agents.grid import run_grid
        from agents.imitation_data import shard_rounds

        parts = shard_rounds(work, args.workers)
        timed = run_grid([(_timed_shard, (work, k, args.workers)) for k in range(args.workers) if parts[k]],
                         jobs=args.workers, ray=args.ray)
        rollout = sum(frames for frames, _ in timed) / max(seconds for _, seconds in timed)
        where = f"Ray tasks ({args.ray})" if args.ray else "local processes"
        print(f"collect of {len(work.episodes)} stream episodes ({alone.frames} robot-steps): one process "
              f"{one:,.0f} labelled robot-steps/s; {args.workers} shards in {where}, start-up included, "
              f"{rate:,.0f} = {rate / one:.2f} x one process; the rollouts alone (each shard timed in its worker, "
              f"the slowest counted) {rollout:,.0f} = {rollout / one:.2f} x")
    defaults = Args(agent=args.agent)
    torch.manual_seed(0)
    model = RecurrentFollowNet(model_config(defaults))
    optimizer = torch.optim.Adam(model.parameters(), lr=defaults.learning_rate)
    batches, rng = Batches(data.length, defaults.batch_episodes), np.random.default_rng(0)
    bc_update(model, optimizer, batch_tensors(data, batches.next(rng)), defaults.max_grad_norm)  # warm-up
    frames, times = 0, []
    for _ in range(args.updates):
        batch = batch_tensors(data, batches.next(rng))
        t0 = time.perf_counter()
        bc_update(model, optimizer, batch, defaults.max_grad_norm)
        times.append(time.perf_counter() - t0)
        frames += int(batch["valid"].sum())
    train_rate = frames / sum(times)
    print(f"bc_update ({args.agent}, {defaults.batch_episodes} episodes per update, {args.threads} thread(s)): "
          f"median {1000 * float(np.median(times)):.0f} ms per update, {train_rate:,.0f} frames/s")
    if args.stream:
        start = time.perf_counter()
        built = streams(defaults)
        build_s = time.perf_counter() - start
        episodes = sum(len(s.episodes) for s in built)
        per_episode = data.frames / len(data)
        stream_frames = episodes * per_episode
        collect_s = defaults.passes * stream_frames / label_rate
        train_s = defaults.frames / train_rate
        total = build_s + collect_s + train_s
        print(f"default stream: {sum(len(s.houses) for s in built)} houses, {sum(len(s.directions) for s in built)} "
              f"directions, {episodes} episodes (about {stream_frames:,.0f} frames a pass), built in {build_s:.0f} s")
        print(f"projected default run: build {build_s / 60:.1f} min + {defaults.passes} oracle passes "
              f"{collect_s / 60:.1f} min + {defaults.frames:,} frames {train_s / 60:.1f} min = {total / 3600:.2f} h "
              f"({100 * total / 3600:.0f}% of the 1-hour mark)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
