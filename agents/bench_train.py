"""Training speed benchmark: env steps per second, updates per second, naive vs optimised update.

    python -m agents.bench_train [--split gen-train-v0] [--threads 1] [--updates 200]

Prints, measured in this process on this machine:

- env steps (robot-steps) per second of the batched env alone (random actions) and with batched
  greedy acting (one forward pass for all robots);
- the time of one DQN update on a batch of 32 from a real replay buffer, naive (one-hot image,
  ``nn.GRU`` per row, separate online/target passes) and optimised (the trainer's update), and
  whether both give the same numbers; with ``--threads 2`` or more also the optimised update run as
  two branches on two threads (what the trainer does then), timed in blocks interleaved with the
  serial one so that the machine's drift falls on both alike;
- where the time of one (serial) optimised update goes: each phase of it timed alone (the online
  language tower, the image towers with and without gradients, the heads and loss, clipping,
  Adam), against the whole update;
- updates per second and env steps per second of the real training loop (a short run), and the
  projected wall time of a 2,500,000-step run;
- that projection scaled to the machine of the speed target (issue 6: "a naive FollowNet DQN update
  on a batch of 32 at 32 x 32 images takes about 22 ms", a 2.5M-step run to fit in 2 hours) by the
  ratio of the naive update timed in this run to those 22 ms: the machines this runs on differ
  several-fold (the naive update has taken 48.6 ms on one and 178 ms on another), so the hours
  alone say more about the machine than about the trainer.
"""

from __future__ import annotations

import argparse
import copy
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import torch

from agents.base import REFERENCE_AGENTS
from agents.follownet import FollowNet, LanguageCache, encode_instructions
from agents.replay import ReplayBuffer
from agents.train import AGENTS, Args, act, naive_td_update, target_language, td_update, train
from envs.faces.batched import batched_env
from envs.tasks.splits import load_split
from envs.world.catalog import NUM_CLASSES

#: The speed target's reference (issue 6): a naive update took about this long on its machine.
ISSUE_NAIVE_SECONDS = 0.022


def _time(fn, repeats: int) -> float:
    """Median seconds of ``fn()`` over ``repeats`` calls (after two warm-up calls)."""
    fn()
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def update_phases(online, target, optimizer, batches: list[dict], cache, double_q: bool, repeats: int
                  ) -> dict[str, float]:
    """Median seconds of each phase of the serial optimised update (``agents.train.td_update``),
    each timed alone over ``batches``: what a speed-up of one phase can win at most."""
    it = iter(range(10**9))

    def batch():
        return batches[next(it) % len(batches)]

    def language():
        outputs, final, _ = encode_instructions([online], batch()["tokens"])[0]
        (outputs.sum() + final.sum()).backward()

    def towers_with_gradients():
        b = batch()
        (online.encode_semantic(b["semantic"]).sum() + online.encode_depth(b["depth"]).sum()).backward()

    def towers_without_gradients():
        b = batch()
        with torch.no_grad():
            for net in (target, online) if double_q else (target,):
                net.encode_semantic(b["next_semantic"]), net.encode_depth(b["next_depth"])

    with torch.no_grad():  # the heads' inputs, computed before the timing
        encoded = [(b, online.encode_semantic(b["semantic"]), online.encode_depth(b["depth"]),
                    encode_instructions([online], b["tokens"])[0]) for b in batches]
    heads_it = iter(range(10**9))

    def heads_and_loss():
        b, v_s, v_d, (outputs, final, mask) = encoded[next(heads_it) % len(encoded)]
        inverse, length = b["inverse"], b["tokens"].shape[1]
        leaves = [t.detach().requires_grad_() for t in (v_s, v_d, outputs, final)]
        with torch.no_grad():
            target.head(v_s, v_d, target_language(target, b, cache), inverse, length)
            if double_q:
                online.head(v_s, v_d, (outputs, final, mask), inverse, length)
        q, _ = online.head(leaves[0], leaves[1], (leaves[2], leaves[3], mask), inverse, length)
        torch.nn.functional.smooth_l1_loss(q.gather(1, b["action"].unsqueeze(1)).squeeze(1), b["reward"]).backward()

    def clipping():
        torch.nn.utils.clip_grad_norm_(online.parameters(), 10.0, foreach=True)

    optimizer.zero_grad(set_to_none=False)
    for p in online.parameters():  # gradients to clip and step with
        p.grad = torch.zeros_like(p)
    phases = {"online language tower, forward + backward": language,
              "online image towers over s, forward + backward": towers_with_gradients,
              "image towers over s' without gradients (target" + (", online" if double_q else "") + ")":
                  towers_without_gradients,
              "heads, loss and the heads' backward (target encodings cached)": heads_and_loss,
              "gradient clipping": clipping, "Adam step": optimizer.step}
    snapshot = [p.detach().clone() for p in online.parameters()]
    out = {name: _time(fn, repeats) for name, fn in phases.items()}
    with torch.no_grad():  # the timed Adam steps moved the weights: put them back
        for p, saved in zip(online.parameters(), snapshot):
            p.copy_(saved)
    return out


#: Env steps the timed training loop plays before its first update.
LOOP_LEARNING_STARTS = 2_000


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print its numbers."""
    parser = argparse.ArgumentParser(prog="python -m agents.bench_train", description=__doc__.split("\n\n")[0])
    parser.add_argument("--split", default="", help="training split (default: paper-train-v0, else gen-train-v0)")
    parser.add_argument("--threads", type=int, default=1, help="cores (2 or more: the two-branch update)")
    parser.add_argument("--houses", type=int, default=8, help="house slots")
    parser.add_argument("--robots", type=int, default=4, help="robots per house slot")
    parser.add_argument("--updates", type=int, default=100, help="timed updates of each kind")
    parser.add_argument("--loop-steps", type=int, default=20_000, help="env steps of the short training run")
    parser.add_argument("--agent", default="follownet", choices=list(REFERENCE_AGENTS))
    ns = parser.parse_args(argv)
    for key, value, least in (("--loop-steps", ns.loop_steps, LOOP_LEARNING_STARTS + 1), ("--updates", ns.updates, 3),
                              ("--houses", ns.houses, 1), ("--robots", ns.robots, 1), ("--threads", ns.threads, 1)):
        if value < least:  # the loop learns from step LOOP_LEARNING_STARTS: fewer steps time no update
            parser.error(f"{key} must be at least {least:,}, got {value:,}")

    torch.set_num_threads(max(1, ns.threads // 2))  # as the trainer: per branch
    split_name = ns.split
    if not split_name:
        try:
            load_split("paper-train-v0")
            split_name = "paper-train-v0"
        except Exception:
            split_name = "gen-train-v0"
    env = batched_env(split_name, houses=ns.houses, robots=ns.robots, seed=0, mode="train", copy=False)
    B = env.num_envs
    rng = np.random.default_rng(0)
    print(f"split {split_name}, {ns.houses} houses x {ns.robots} robots = {B} robots, {ns.threads} cores "
          f"(torch threads {torch.get_num_threads()})")

    # -- env alone, and env + batched acting
    obs, infos = env.reset(seed=0)
    n_steps = 300
    t0 = time.perf_counter()
    done = 0
    for _ in range(n_steps):
        obs, _, _, _, infos = env.step(rng.integers(0, 3, B))
        done += int(infos["active"].sum())
    env_sps = done / (time.perf_counter() - t0)
    vocab = list(env.engine.vocabulary.tokens)
    torch.manual_seed(0)
    model = FollowNet(len(vocab), NUM_CLASSES, attention=AGENTS[ns.agent], max_depth=float(env.camera.max_depth))
    t0 = time.perf_counter()
    done = 0
    for _ in range(n_steps):
        obs, _, _, _, infos = env.step(act(model, obs))
        done += int(infos["active"].sum())
    act_sps = done / (time.perf_counter() - t0)
    print(f"env alone: {env_sps:,.0f} env steps/s; env + batched greedy acting: {act_sps:,.0f} env steps/s")

    # -- a replay buffer of real transitions (random play)
    rb = ReplayBuffer(20_000, B, tuple(obs["semantic"].shape[1:]), 4_000)
    obs, infos = env.reset(seed=1)
    while rb.size < 10_000:
        slots = np.nonzero(infos["active"])[0]
        actions = rng.integers(0, 3, B)
        rec = rb.add_observations(slots, obs, actions)
        obs, reward, term, trunc, infos = env.step(actions)
        rb.add_outcomes(slots, rec, reward, term, trunc, infos["final_obs"])
    defaults = Args()  # the trainer's update: n-step returns and Double DQN unless turned off
    batches = [rb.gather(rb.sample(rng, defaults.batch_size), defaults.gamma, defaults.n_step) for _ in range(ns.updates)]
    dq = defaults.double_q
    distinct = np.mean([b["tokens"].shape[0] for b in batches])
    longest = np.mean([int((b["tokens"] != 0).sum(1).max()) for b in batches])
    print(f"replay batches of 32: {distinct:.1f} distinct directions, longest {longest:.1f} tokens on average")

    online = model
    target = copy.deepcopy(online)
    twin = copy.deepcopy(online)
    opt_fast = torch.optim.Adam(online.parameters(), lr=defaults.learning_rate)
    opt_naive = torch.optim.Adam(twin.parameters(), lr=defaults.learning_rate)
    cache = LanguageCache()
    # Same numbers: one update of each from identical weights on the same batch.
    check = copy.deepcopy(online), copy.deepcopy(online)
    opts = [torch.optim.Adam(m.parameters(), lr=defaults.learning_rate) for m in check]
    la, _ = td_update(check[0], target, opts[0], batches[0], defaults.gamma, defaults.max_grad_norm, LanguageCache(), dq)
    lb, _ = naive_td_update(check[1], target, opts[1], batches[0], defaults.gamma, defaults.max_grad_norm, dq)
    diff = max(float((a - b).detach().abs().max()) for a, b in zip(check[0].parameters(), check[1].parameters()))

    it = iter(range(10**9))

    def fast():
        i = next(it)
        if i % 1000 == 0:
            cache.clear()  # as at a target copy (every 1000 updates with the default schedule)
        td_update(online, target, opt_fast, batches[i % len(batches)], defaults.gamma, defaults.max_grad_norm, cache, dq)

    def naive():
        naive_td_update(twin, target, opt_naive, batches[next(it) % len(batches)], defaults.gamma, defaults.max_grad_norm, dq)

    t_naive = _time(naive, ns.updates)
    t_fast = _time(fast, ns.updates)
    print(f"one update ({defaults.n_step}-step returns, Double DQN {'on' if dq else 'off'}), batch 32: naive {t_naive * 1e3:.1f} ms, optimised {t_fast * 1e3:.1f} ms "
          f"({t_naive / t_fast:.1f}x); same loss {la:.6f} vs {lb:.6f}, max weight difference after one step {diff:.1e}")
    phases = update_phases(online, target, opt_fast, batches, cache, dq, max(10, ns.updates // 2))
    print(f"where one optimised update goes (each phase timed alone; whole update {t_fast * 1e3:.1f} ms, phases sum "
          f"to {sum(phases.values()) * 1e3:.1f} ms):")
    for name, seconds in sorted(phases.items(), key=lambda kv: -kv[1]):
        print(f"  {seconds * 1e3:6.2f} ms  {100 * seconds / t_fast:4.0f}%  {name}")
    t_update = t_fast
    if ns.threads >= 2:
        with ThreadPoolExecutor(1) as side:
            serial_times, branched_times = [], []
            for block in range(2 + 2 * max(1, ns.updates // 25)):  # alternating blocks of 25; the first two warm up
                times = []
                for _ in range(25):
                    i = next(it)
                    t0 = time.perf_counter()
                    td_update(online, target, opt_fast, batches[i % len(batches)], defaults.gamma,
                              defaults.max_grad_norm, cache, dq, side=side if block % 2 else None)
                    times.append(time.perf_counter() - t0)
                if block >= 2:
                    (branched_times if block % 2 else serial_times).extend(times)
        t_serial, t_update = float(np.median(serial_times)), float(np.median(branched_times))
        print(f"optimised update on {ns.threads} cores, interleaved: serial {t_serial * 1e3:.1f} ms, two branches "
              f"{t_update * 1e3:.1f} ms ({t_serial / t_update:.2f}x)")

    # -- the real loop, briefly
    with tempfile.TemporaryDirectory() as tmp:
        args = Args(agent=ns.agent, split=split_name, eval_split=split_name, seed=0, total_steps=ns.loop_steps,
                    houses=ns.houses, robots=ns.robots, learning_starts=LOOP_LEARNING_STARTS, eval_every=10**9,
                    checkpoint_every=10**9, log_every=10**9, out=tmp, progress=False, tensorboard=False,
                    threads=ns.threads, buffer_size=50_000)
        t0 = time.perf_counter()
        result = train(args)
        wall = time.perf_counter() - t0
    ups = result["updates"] / wall
    sps = result["env_steps"] / wall
    per_update = 1.0 / ups
    projected = 2_500_000 / args.train_frequency * per_update
    print(f"training loop ({result['env_steps']} env steps, {result['updates']} updates, {wall:.0f} s incl. setup): "
          f"{sps:,.0f} env steps/s, {ups:.1f} updates/s")
    print(f"projected 2.5M-step run: {projected / 3600:.2f} h at this loop speed "
          f"(updates alone at the optimised time: {625_000 * t_update / 3600:.2f} h; naive: {625_000 * t_naive / 3600:.2f} h)")
    scaled = projected * ISSUE_NAIVE_SECONDS / t_naive
    print(f"scaled to the issue's machine (naive update about {ISSUE_NAIVE_SECONDS * 1e3:.0f} ms there, "
          f"{t_naive * 1e3:.1f} ms here: {t_naive / ISSUE_NAIVE_SECONDS:.1f}x): {scaled / 3600:.2f} h "
          f"(target 2 h, mark 1 h; assumes the issue timed this naive update and that the whole loop scales "
          f"as it does)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
