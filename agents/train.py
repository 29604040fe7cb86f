"""DQN training of FollowNet and the no-attention baseline, shaped like CleanRL's ``dqn.py``.

    python -m agents.train --agent follownet --split paper-train-v0 --seed 0
    python -m agents.train --agent no-attention --split paper-train-v0 --seed 0 --total-steps 500000

Top to bottom: the arguments, the env, the TD update, evaluation, then :func:`train`, the loop (act,
store, update, copy the target, log, evaluate, checkpoint), and what a resume may change. The replay
buffer is :mod:`agents.replay`; the flags, the log and the saving and checking of the resumable state
are :mod:`agents.runs`, shared with the imitation trainer.

- **Env steps are robot-steps**: one transition of one robot. The batched env steps ``houses x
  robots`` robots at once, so one vector step adds up to ``houses * robots`` env steps; the schedules
  (epsilon, learning starts, one update per ``train_frequency`` env steps, target copies, evaluation,
  checkpoints) all count env steps.
- **Replay** (:class:`agents.replay.ReplayBuffer`) stores what the env returned, each observation
  once; an update samples uniformly and learns from ``n_step`` returns along each robot's records.
- **Exact resume**: a checkpoint (``<out>/state.pt`` + ``<out>/replay.npz``) holds the networks, the
  optimiser, the replay buffer, the numpy Generator's state, the counters and the CSV length; the
  replay file stores each distinct view once, so a stopped run's folder (about 5 MB) can be carried
  to another machine and resumed there. The env's internal state is not saved; instead, at every
  checkpoint boundary -- in a straight run as in a resumed one -- the unfinished transitions are
  closed with their true next observation and the env is reset with a seed drawn from the trainer's
  Generator. A run stopped after a checkpoint and resumed therefore continues bit for bit as if it
  had not stopped (tested). The price: every ``checkpoint_every`` env steps the robots' current
  episodes are cut (their transitions are kept, bootstrapped like a time-limit truncation) and not
  counted in the episode statistics.
- **Logs**: ``<out>/metrics.csv`` (long format: ``env_step, updates, wall_time, key, value``) with
  namespaced keys (``charts/episodic_return``, ``charts/full_success``, ``losses/td_loss``,
  ``charts/SPS``, ``eval/full_success``, ...), TensorBoard too when it is installed.
- **Speed** (see agents/bench_train.py): acting is one forward pass over all robots; an update encodes
  each distinct direction once, runs the online network's two GRU directions as one recurrence with a
  hand-written backward, evaluates the one-hot 1x1 convolution as a lookup, and caches the target
  network's direction encodings between target copies (the target weights are fixed meanwhile).
  With ``--threads 2`` an update runs as two branches on two threads (language tower and target
  pass on one, image towers on the other; the same numbers, bit for bit).
"""

from __future__ import annotations

import copy
import dataclasses
import sys
import time
from concurrent.futures import Executor, ThreadPoolExecutor
from contextlib import nullcontext
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.nn import functional as F

from agents.base import REFERENCE_AGENTS
from agents.follownet import FollowNet, LanguageCache, encode_instructions, save_checkpoint
from agents.replay import ReplayBuffer
from agents.runs import (
    Logger,
    ResumeRefused,
    check_options,
    check_replay_pair,
    dataclass_parser,
    load_training_state,
    progress_bar,
    restore,
    restore_replay,
    rng_state,
    save_state,
    saved_options,
)
from envs.faces.batched import batched_env
from envs.tasks.splits import UnknownSplitError, resolve_split, split_digest, with_generated, with_prefixes
from envs.world.catalog import NUM_CLASSES
from envs.world.paths import route_lengths

AGENTS = REFERENCE_AGENTS  # name -> attention
HELD_OUT = {"paper-train-v0": "paper-novel-v0", "gen-train-v0": "gen-novel-v0"}


@dataclass
class Args:
    """Training options; every field is a command-line flag (``--total-steps`` for ``total_steps``)."""

    agent: str = field(default="follownet", metadata={"help": f"network: {' or '.join(REFERENCE_AGENTS)}"})
    split: str = field(default="paper-train-v0", metadata={"help": "training split"})
    eval_split: str = field(default="", metadata={"help": "held-out split (default: the split's held-out pair)"})
    seed: int = field(default=0, metadata={"help": "seed of the networks, exploration, replay and env"})
    total_steps: int = field(default=2_500_000, metadata={"help": "env steps (robot-steps) to train for"})
    houses: int = field(default=0, metadata={"help": "house slots in the training env (0: enough for ~32 robots)"})
    robots: int = field(default=0, metadata={"help": "robots per house slot (0: the split's default)"})
    step_limit: int = field(default=0, metadata={
        "help": "training episodes' step limit (0: twice the split's longest route)"})
    generated: int = field(default=0, metadata={
        "help": "also train on this many generated directions per house (about half the episodes, routes no longer "
                "than the split's; envs.tasks.splits.with_generated; not in the paper)"})
    prefixes: bool = field(default=False, metadata={
        "help": "also train on each direction's first k < n steps as directions of their own, from the same starts "
                "(half the episodes; envs.tasks.splits.with_prefixes; not in the paper)"})
    buffer_size: int = field(default=100_000, metadata={"help": "replay capacity (transitions)"})
    learning_rate: float = field(default=1.70974e-4, metadata={"help": "Adam learning rate (the paper's)"})
    gamma: float = field(default=0.990022, metadata={"help": "discount (the paper's)"})
    batch_size: int = field(default=32, metadata={"help": "transitions per update"})
    n_step: int = field(default=3, metadata={
        "help": "steps of the multi-step return (1: one-step DQN as in the paper)"})
    double_q: bool = field(default=True, metadata={"help": "Double DQN targets (the online net picks the next action)"})
    learning_starts: int = field(default=10_000, metadata={"help": "env steps before the first update"})
    train_frequency: int = field(default=4, metadata={"help": "env steps per update"})
    target_network_frequency: int = field(default=4_000, metadata={"help": "env steps between target copies"})
    tau: float = field(default=1.0, metadata={"help": "target update rate (1: hard copy)"})
    start_e: float = field(default=1.0, metadata={"help": "initial exploration epsilon"})
    end_e: float = field(default=0.05, metadata={"help": "final exploration epsilon"})
    exploration_fraction: float = field(default=0.016, metadata={
        "help": "fraction of total_steps to anneal epsilon (0.016: the first 40,000 of the default 2.5M)"})
    max_grad_norm: float = field(default=10.0, metadata={"help": "gradient clipping (global L2 norm)"})
    eval_every: int = field(default=10_000, metadata={"help": "env steps between held-out evaluations"})
    eval_episodes: int = field(default=100, metadata={"help": "held-out episodes per evaluation (fixed, seeded)"})
    eval_houses: int = field(default=8, metadata={"help": "house slots of the evaluation env"})
    log_every: int = field(default=10_000, metadata={"help": "env steps between training log rows"})
    checkpoint_every: int = field(default=30_000, metadata={
        "help": "env steps between resumable checkpoints (each cuts the robots' open episodes and re-seeds the env)"})
    out: str = field(default="", metadata={
        "help": "run directory (default runs/<agent>-<split>[+generatedN][+prefixes]-s<seed>)"})
    compiled_loops: bool = field(default=True, metadata={
        "help": "GRU loops compiled with torch's cpp_extension when a compiler exists"})
    threads: int = field(default=1, metadata={
        "help": "cores to use; 2 or more run each update as two branches on two threads of threads // 2 torch threads "
                "each"})
    resume: bool = field(default=True, metadata={"help": "continue from <out>/state.pt when it exists"})
    progress: bool = field(default=True, metadata={"help": "show a tqdm progress bar"})
    tensorboard: bool = field(default=True, metadata={"help": "also log to TensorBoard when installed"})

    def __post_init__(self) -> None:
        if self.agent not in AGENTS:
            raise ValueError(f"--agent must be one of {sorted(AGENTS)}, got {self.agent!r}")
        if not self.eval_split:
            self.eval_split = HELD_OUT.get(self.split, self.split)
        if not self.out:
            self.out = f"runs/{self.agent}-{self.split}{augmentation_suffix(self)}-s{self.seed}"
        if self.generated < 0:
            raise ValueError(f"--generated must be >= 0, got {self.generated}")
        for name in ("total_steps", "buffer_size", "batch_size", "n_step", "train_frequency", "checkpoint_every",
                     "eval_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"--{name.replace('_', '-')} must be positive, got {getattr(self, name)}")


def parse_args(argv: list[str] | None = None) -> Args:
    """The :class:`Args` of a command line (one flag per field, help from each field's metadata).

    A malformed flag exits with argparse's usage message (exit code 2); a value that
    :class:`Args` refuses raises its ``ValueError`` (:func:`main` prints it as ``error: ...``).
    """
    parser = dataclass_parser(Args, "python -m agents.train", __doc__.split("\n\n")[0])
    return Args(**vars(parser.parse_args(argv)))


# --------------------------------------------------------------------------------------------- env
def augmentation_suffix(args: Args) -> str:
    """What ``--generated`` / ``--prefixes`` add to a training split's name (``+generated60+prefixes``)."""
    return (f"+generated{args.generated}" if args.generated else "") + ("+prefixes" if args.prefixes else "")


def training_split(args: Args, split: Any) -> Any:
    """The split the training env plays: ``split`` with ``--generated`` directions, then with
    ``--prefixes``, and the training step limit of ``split`` itself (:func:`training_step_limit`), so
    that an augmentation never changes how long the split's own episodes may run."""
    limit = training_step_limit(split, args.step_limit)
    out = split
    if args.generated:
        out = with_generated(out, args.generated, seed=args.seed, max_route=max(route_lengths(split)))
    if args.prefixes:
        out = with_prefixes(out)
    return dataclasses.replace(out, step_limit=limit)


def training_step_limit(split: Any, requested: int = 0) -> int:
    """Step limit of the training episodes: ``requested`` if positive, else twice the longest shortest
    route of the split's episodes (the oracle's), never above the split's own limit.

    A failed episode is mostly a robot turning in place; cutting it at twice the longest route
    (paper-train-v0: 66 steps instead of 120) spends the env steps on more starts instead. Truncated
    transitions are bootstrapped, so the values learnt do not depend on the limit; evaluation always
    uses the split's limit.
    """
    if requested > 0:
        return int(requested)
    return int(min(split.step_limit, max(2 * max(route_lengths(split)), 1)))


def resolved_sizes(values: dict[str, Any], split: Any, step_limit: int | None = None) -> dict[str, int]:
    """The values that ``houses``, ``robots`` and ``step_limit`` of 0 ("the default") stand for on
    ``split`` (the training split before any augmentation), as the training env is built with them.
    ``step_limit``, when given, is the already resolved limit (resolving it plans every episode's route)."""
    robots = int(values["robots"] or split.robots)
    limit = step_limit if step_limit is not None else training_step_limit(split, values["step_limit"])
    return {"robots": robots, "houses": int(values["houses"] or max(1, round(32 / robots))), "step_limit": limit}


def eval_subset(split: Any, episodes: int, seed: int = 0) -> Any:
    """The fixed evaluation set: ``episodes`` of ``split``'s episodes chosen by a seeded Generator
    (kept in split order), or the whole split when it has no more."""
    if episodes <= 0 or episodes >= len(split.episodes):
        return split
    rng = np.random.default_rng(seed)
    keep = np.sort(rng.choice(len(split.episodes), size=episodes, replace=False))
    return dataclasses.replace(split, episodes=tuple(split.episodes[i] for i in keep))


def linear_schedule(start_e: float, end_e: float, duration: float, t: int) -> float:
    """Epsilon falling linearly from ``start_e`` to ``end_e`` over ``duration`` env steps."""
    slope = (end_e - start_e) / max(duration, 1.0)
    return max(slope * t + start_e, end_e)


# ------------------------------------------------------------------------------- acting and the update
def act(model: FollowNet, obs: dict[str, np.ndarray]) -> np.ndarray:
    """Greedy actions [B] for a batch of observations (one forward pass)."""
    with torch.inference_mode():
        q = model(torch.from_numpy(obs["semantic"]), torch.from_numpy(obs["depth"]),
                  torch.from_numpy(obs["instruction"]))
    return q.argmax(1).numpy()


def make_optimizer(model: torch.nn.Module, lr: float) -> torch.optim.Optimizer:
    """Adam; the fused CPU kernel (same algorithm, one pass over all parameters) when available."""
    try:
        return torch.optim.Adam(model.parameters(), lr=lr, fused=True)
    except (RuntimeError, TypeError, ValueError):
        return torch.optim.Adam(model.parameters(), lr=lr)


def td_target(batch: dict[str, Any], q_next: torch.Tensor, gamma: float, chooser: torch.Tensor | None) -> torch.Tensor:
    """``reward + discount * q_next[a*]`` with ``a*`` the argmax of ``chooser`` (default: of ``q_next``);
    ``discount`` is the batch's (``gamma^m (1 - terminated)`` for an ``m``-step return), else
    ``gamma (1 - terminated)``."""
    if chooser is None:
        value = q_next.max(1).values
    else:
        value = q_next.gather(1, chooser.argmax(1, keepdim=True)).squeeze(1)
    discount = batch.get("discount")
    if discount is None:
        discount = gamma * (1.0 - batch["terminated"])
    return batch["reward"] + discount * value


def target_language(target: FollowNet, batch: dict[str, Any],
                    cache: LanguageCache | None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The target network's encoding of the batch's distinct directions (from ``cache`` when given)."""
    if cache is not None:
        return cache.get(target, batch["tokens"], batch["token_ids"])
    return encode_instructions([target], batch["tokens"], grad=[False])[0]


def td_update(online: FollowNet, target: FollowNet, optimizer: torch.optim.Optimizer, batch: dict[str, Any],
              gamma: float, max_grad_norm: float, cache: LanguageCache | None = None,
              double_q: bool = False, compiled: bool = True, side: Executor | None = None) -> tuple[float, float]:
    """One DQN step: Huber loss on the TD error against :func:`td_target`, one clipped Adam step;
    returns (loss, mean Q of the taken actions).

    ``a*`` is ``argmax_a Q_target(s', a)`` (DQN), or ``argmax_a Q_online(s', a)`` with ``double_q``
    (Double DQN, van Hasselt et al. 2016). The batch's directions are encoded once per distinct row
    (``tokens``) and spread to the transitions by ``inverse``. With ``cache`` the target network's
    direction encodings come from it (the same numbers: the target weights do not change between
    copies). ``compiled=False`` runs the online GRU's loops in torch rather than the compiled
    extension. ``side`` (an executor with one worker thread) runs the same step on two cores, with
    the same numbers (:func:`two_branch_td_update`).
    """
    if side is not None:
        return two_branch_td_update(online, target, optimizer, batch, gamma, max_grad_norm, cache, double_q,
                                    compiled, side)
    tokens, inverse = batch["tokens"], batch["inverse"]
    length = tokens.shape[1]
    lang = encode_instructions([online], tokens, compiled=compiled)[0]
    with torch.no_grad():
        lang_target = target_language(target, batch, cache)
        v_s = target.encode_semantic(batch["next_semantic"])
        v_d = target.encode_depth(batch["next_depth"])
        q_next, _ = target.head(v_s, v_d, lang_target, inverse, length)
        chooser = None
        if double_q:  # the online net picks a*, the target net values it
            detached = tuple(t.detach() for t in lang)
            chooser, _ = online.head(online.encode_semantic(batch["next_semantic"]),
                                     online.encode_depth(batch["next_depth"]), detached, inverse, length)
        y = td_target(batch, q_next, gamma, chooser)
    q_all, _ = online.head(online.encode_semantic(batch["semantic"]), online.encode_depth(batch["depth"]),
                           lang, inverse, length)
    q = q_all.gather(1, batch["action"].unsqueeze(1)).squeeze(1)
    loss = F.smooth_l1_loss(q, y)
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    if max_grad_norm > 0:
        torch.nn.utils.clip_grad_norm_(online.parameters(), max_grad_norm, foreach=True)
    optimizer.step()
    return float(loss.detach()), float(q.detach().mean())


def two_branch_td_update(online: FollowNet, target: FollowNet, optimizer: torch.optim.Optimizer,
                         batch: dict[str, Any], gamma: float, max_grad_norm: float, cache: LanguageCache | None,
                         double_q: bool, compiled: bool, side: Executor) -> tuple[float, float]:
    """:func:`td_update` as two branches, this thread and ``side``, with the same numbers bit for bit.

    The online GRU and the target network's whole pass over ``s'`` run on the side thread while the
    online image towers run here (over ``s``, and with ``double_q`` over ``s'`` without gradients);
    after the Q heads' backward, the language tower's backward runs there and both image towers'
    here. The branches touch disjoint parameters, and every op sees the same inputs as in the
    serial update.
    """
    tokens, inverse = batch["tokens"], batch["inverse"]
    length = tokens.shape[1]

    def side_forward():
        with torch.enable_grad():  # grad mode is per thread
            lang = encode_instructions([online], tokens, compiled=compiled)[0]
        with torch.no_grad():
            q_next, _ = target.head(target.encode_semantic(batch["next_semantic"]),
                                    target.encode_depth(batch["next_depth"]),
                                    target_language(target, batch, cache), inverse, length)
        return lang, q_next

    pending = side.submit(side_forward)
    try:
        v_s = online.encode_semantic(batch["semantic"])
        v_d = online.encode_depth(batch["depth"])
        if double_q:
            with torch.no_grad():
                online_next = online.encode_semantic(batch["next_semantic"]), online.encode_depth(batch["next_depth"])
    finally:
        lang, q_next = pending.result()
    with torch.no_grad():
        chooser = None
        if double_q:
            chooser, _ = online.head(*online_next, tuple(t.detach() for t in lang), inverse, length)
        y = td_target(batch, q_next, gamma, chooser)
    # The heads' graph starts from detached copies of the towers' outputs, so that its backward stops
    # there and the language tower's backward can run on the side thread while the image towers' runs here.
    outputs, final, mask = lang
    leaves = [t.detach().requires_grad_() for t in (v_s, v_d, outputs, final)]
    q_all, _ = online.head(leaves[0], leaves[1], (leaves[2], leaves[3], mask), inverse, length)
    q = q_all.gather(1, batch["action"].unsqueeze(1)).squeeze(1)
    loss = F.smooth_l1_loss(q, y)
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    reached = [(tower, leaf.grad) for tower, leaf in zip((outputs, final), leaves[2:]) if leaf.grad is not None]
    pending = side.submit(torch.autograd.backward, *map(list, zip(*reached)))
    try:
        torch.autograd.backward([v_s, v_d], [leaves[0].grad, leaves[1].grad])
    finally:
        pending.result()
    if max_grad_norm > 0:
        torch.nn.utils.clip_grad_norm_(online.parameters(), max_grad_norm, foreach=True)
    optimizer.step()
    return float(loss.detach()), float(q.detach().mean())


def naive_td_update(online: FollowNet, target: FollowNet, optimizer: torch.optim.Optimizer, batch: dict[str, Any],
                    gamma: float, max_grad_norm: float, double_q: bool = False) -> tuple[float, float]:
    """The textbook update (one-hot image, ``nn.GRU`` per row, separate passes); for timing and tests."""
    instruction = batch["tokens"][batch["inverse"]]
    with torch.no_grad():
        q_next = target(batch["next_semantic"], batch["next_depth"], instruction, naive=True)
        chooser = online(batch["next_semantic"], batch["next_depth"], instruction, naive=True) if double_q else None
        y = td_target(batch, q_next, gamma, chooser)
    q_all = online(batch["semantic"], batch["depth"], instruction, naive=True)
    q = q_all.gather(1, batch["action"].unsqueeze(1)).squeeze(1)
    loss = F.smooth_l1_loss(q, y)
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    if max_grad_norm > 0:
        torch.nn.utils.clip_grad_norm_(online.parameters(), max_grad_norm, foreach=True)
    optimizer.step()
    return float(loss.detach()), float(q.detach().mean())


# -------------------------------------------------------------------------------------- evaluation
def evaluate(model: FollowNet, env: Any) -> dict[str, float]:
    """Greedy episodes of an eval-mode batched env, each played once; summary statistics."""
    obs, infos = env.reset()
    outcomes, returns, steps, fractions = [], [], [], []
    while not env.done:
        actions = act(model, obs)
        obs, _, _, _, infos = env.step(actions)
        ended = np.nonzero(infos["_final_info"])[0]
        fi = infos["final_info"]
        for b in ended:
            outcomes.append(fi["outcome"][b])
            returns.append(float(fi["return"][b]))
            steps.append(int(fi["steps"][b]))
            reached = fi["reached"][b]
            fractions.append(sum(r is not None for r in reached) / max(len(reached), 1))
    n = max(len(outcomes), 1)
    return {
        "eval/full_success": sum(o == "full" for o in outcomes) / n,
        "eval/partial_success": sum(o == "partial" for o in outcomes) / n,
        "eval/waypoint_fraction": float(np.mean(fractions)) if fractions else 0.0,
        "eval/episodic_return": float(np.mean(returns)) if returns else 0.0,
        "eval/episode_length": float(np.mean(steps)) if steps else 0.0,
        "eval/episodes": float(len(outcomes)),
    }


# ------------------------------------------------------------------------------------------- train
def window_means(stats: dict[str, Any]) -> dict[str, float]:
    """The log row of a window's episode and update statistics (nothing for what it had none of)."""
    row = {}
    if stats["episodes"]:
        n = stats["episodes"]
        row.update({"charts/episodic_return": stats["return"] / n, "charts/episodic_length": stats["length"] / n,
                    "charts/full_success": stats["full"] / n, "charts/partial_success": stats["partial"] / n,
                    "charts/episodes": float(n)})
    if stats["n_loss"]:
        row.update({"losses/td_loss": stats["loss"] / stats["n_loss"], "losses/q_values": stats["q"] / stats["n_loss"]})
    return row


def train(args: Args, split: Any = None, eval_split: Any = None, stop_at: int | None = None) -> dict[str, Any]:
    """Train one agent; returns a summary. ``split`` / ``eval_split`` may be Split objects (tests);
    ``stop_at`` stops right after the first checkpoint at or past that many env steps, as a killed
    run would (tests of resuming)."""
    torch.set_num_threads(max(1, args.threads // 2))  # per branch when the update runs as two
    out = Path(args.out)

    # The env: the training split with its augmentations, and the fixed held-out set.
    base_split = resolve_split(split if split is not None else args.split)
    train_split = training_split(args, base_split)
    sizes = resolved_sizes(vars(args), base_split, train_split.step_limit)  # its limit is the resolved one
    # What the env plays, so a resumed run can tell if an augmentation would now give other episodes.
    played = {"train_split": train_split.name, "train_split_digest": split_digest(train_split)}
    state, note = resumable_state(args, base_split, sizes, played)  # refused before anything is built
    held_out = resolve_split(eval_split if eval_split is not None else args.eval_split)
    env = batched_env(train_split, houses=sizes["houses"], robots=sizes["robots"], seed=args.seed, mode="train",
                      copy=False)
    eval_env = batched_env(eval_subset(held_out, args.eval_episodes, seed=0), houses=args.eval_houses,
                           robots=held_out.robots, seed=0, mode="eval", copy=False)
    vocabulary = list(env.engine.vocabulary.tokens)
    B = env.num_envs
    image_shape = tuple(env.single_observation_space["semantic"].shape)

    # The networks (initial weights from the seed, torch's global state untouched), the replay, and
    # the one Generator of exploration, sampling and env seeds.
    with torch.random.fork_rng():
        torch.manual_seed(args.seed)
        online = FollowNet(len(vocabulary), NUM_CLASSES, attention=AGENTS[args.agent], image_shape=image_shape,
                           max_depth=float(env.camera.max_depth))
    target = copy.deepcopy(online)
    for p in target.parameters():
        p.requires_grad_(False)
    optimizer = make_optimizer(online, args.learning_rate)
    replay = ReplayBuffer(args.buffer_size, B, image_shape, final_capacity=max(args.buffer_size // 10, 4 * B))
    cache = LanguageCache()  # the target net's direction encodings, until the next target copy
    rng = np.random.default_rng(args.seed)
    env_step = updates = 0
    stats = {"episodes": 0, "return": 0.0, "length": 0, "full": 0, "partial": 0, "loss": 0.0, "q": 0.0, "n_loss": 0}
    csv_len = None
    if state is not None:  # still refused, naming the file, if its contents do not fit this run
        restore(state, out / "state.pt", rng, online=online, target=target, optimizer=optimizer)
        env_step, updates, stats, csv_len = (int(state["env_step"]), int(state["updates"]), dict(state["stats"]),
                                             int(state["csv_bytes"]))
        restore_replay(replay, out / "replay.npz")
        if note:
            print(note, file=sys.stderr)
    out.mkdir(parents=True, exist_ok=True)
    logger = Logger(out, csv_len, args.tensorboard)

    def boundary():
        """A checkpoint boundary (and the start): the env re-seeded from the Generator, the cache cleared."""
        cache.clear()
        return env.reset(seed=int(rng.integers(2**63)))

    obs, infos = boundary()
    t0 = time.time()
    window = (t0, env_step, updates)  # SPS and updates/s are measured over each log window
    bar = progress_bar(args.progress, total=args.total_steps, initial=env_step, unit="step", dynamic_ncols=True,
                       mininterval=2.0)
    last_eval: dict[str, float] = {}
    duration = args.exploration_fraction * args.total_steps
    with ThreadPoolExecutor(1, thread_name_prefix="update-branch") if args.threads >= 2 else nullcontext() as side:
        while env_step < args.total_steps:
            # Act epsilon-greedily, every robot at once; store the observations, then what came of them.
            epsilon = linear_schedule(args.start_e, args.end_e, duration, env_step)
            slots = np.nonzero(infos["active"])[0]
            actions = act(online, obs)
            explore = rng.random(B) < epsilon
            actions = np.where(explore, rng.integers(0, 3, size=B), actions)
            rec = replay.add_observations(slots, obs, actions)
            obs, reward, terminated, truncated, infos = env.step(actions)
            replay.add_outcomes(slots, rec, reward, terminated, truncated, infos["final_obs"])
            fi = infos["final_info"]
            for b in np.nonzero(infos["_final_info"])[0]:
                stats["episodes"] += 1
                stats["return"] += float(fi["return"][b])
                stats["length"] += int(fi["steps"][b])
                stats["full"] += fi["outcome"][b] == "full"
                stats["partial"] += fi["outcome"][b] == "partial"
            before = env_step
            env_step += len(slots)
            bar.update(env_step - before)

            # Learn: one TD update per train_frequency env steps, the target copied every target_network_frequency.
            if env_step > args.learning_starts:
                due = (env_step - args.learning_starts) // args.train_frequency
                while updates < due:
                    batch = replay.gather(replay.sample(rng, args.batch_size), args.gamma, args.n_step)
                    loss, q = td_update(online, target, optimizer, batch, args.gamma, args.max_grad_norm, cache,
                                        args.double_q, args.compiled_loops, side)
                    updates += 1
                    stats["loss"] += loss
                    stats["q"] += q
                    stats["n_loss"] += 1
                if env_step // args.target_network_frequency > before // args.target_network_frequency:
                    with torch.no_grad():
                        for tp, op in zip(target.parameters(), online.parameters()):
                            tp.copy_(args.tau * op + (1.0 - args.tau) * tp)
                    cache.clear()

            # Log, evaluate on the held-out set, checkpoint: each when this step passed a multiple of its interval.
            log_now, eval_now, save_now = (env_step // every > before // every or env_step >= args.total_steps
                                           for every in (args.log_every, args.eval_every, args.checkpoint_every))
            if log_now:
                now = time.time()
                elapsed = max(now - window[0], 1e-9)
                row = {"charts/epsilon": epsilon, "charts/SPS": (env_step - window[1]) / elapsed,
                       "charts/updates_per_second": (updates - window[2]) / elapsed, **window_means(stats)}
                window = (now, env_step, updates)
                logger.log(env_step, updates, row)
                stats = {k: 0 if isinstance(v, int) else 0.0 for k, v in stats.items()}
                bar.set_postfix(eps=f"{epsilon:.2f}", full=f"{row.get('charts/full_success', 0):.2f}",
                                eval=f"{last_eval.get('eval/full_success', float('nan')):.2f}")
            if eval_now:
                last_eval = evaluate(online, eval_env)
                logger.log(env_step, updates, last_eval)
            if save_now:
                replay.close_pending(obs)  # cut the open episodes first: the checkpoint holds them closed
                save_state(out, {
                    "format": STATE_FORMAT, "online": online.state_dict(), "target": target.state_dict(),
                    "optimizer": optimizer.state_dict(), "rng": rng_state(rng), "torch_rng": torch.get_rng_state(),
                    "env_step": env_step, "updates": updates, "stats": stats, "csv_bytes": logger.tell(),
                    "args": {f.name: getattr(args, f.name) for f in fields(Args)}, **played,
                }, replay)
                save_checkpoint(out / "model.pt", online, vocabulary, model_metadata(args, env_step, updates, played))
                if stop_at is not None and env_step >= stop_at:
                    break
                if env_step < args.total_steps:
                    obs, infos = boundary()
    bar.close()
    final_eval = last_eval or evaluate(online, eval_env)
    save_checkpoint(out / "model.pt", online, vocabulary,
                    model_metadata(args, env_step, updates, {**played, **final_eval}))
    logger.close()
    return {"env_steps": env_step, "updates": updates, "wall_time": time.time() - t0, **final_eval,
            "online": online, "out": str(out)}


def model_metadata(args: Args, env_step: int, updates: int, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """Training metadata stored in the small model checkpoints."""
    meta = {"agent": args.agent, "split": args.split, "eval_split": args.eval_split, "seed": args.seed,
            "env_steps": env_step, "updates": updates, "total_steps": args.total_steps,
            "args": {f.name: getattr(args, f.name) for f in fields(Args) if f.name != "out"}}  # no local paths
    meta.update(extra or {})
    return meta


# ------------------------------------------------------------------------------------------ resume
STATE_FORMAT = "follownet-train-state-v1"
#: What :func:`train` restores from every training state, and the type each must have.
STATE_KEYS: dict[str, type] = {"online": dict, "target": dict, "optimizer": dict, "rng": dict,
                               "torch_rng": torch.Tensor, "env_step": int, "updates": int, "stats": dict,
                               "csv_bytes": int}
#: How a run is executed and shown: never worth a line in the resume message.
EXECUTION_ARGS = ("out", "threads", "compiled_loops", "resume", "progress", "tensorboard")
#: Options a resumed run may change: how long it runs and its epsilon schedule, how often it
#: checkpoints and evaluates, and how it is executed and shown. Every other option is what the saved
#: state was built with (the replay's shape, the update schedule, the optimiser, the held-out
#: curve, the experiment itself), so resuming with another value is refused.
RESUMABLE_ARGS = ("total_steps", "exploration_fraction", "start_e", "end_e", "checkpoint_every", "eval_every",
                  "log_every", "eval_houses") + EXECUTION_ARGS


def check_resumed_args(saved: dict[str, Any], args: Args, state_path: Path, env_step: int,
                       split: Any = None, sizes: dict[str, int] | None = None) -> str:
    """Compare the options a state was written with to this run's; returns the note to print about
    the changed resumable options ("" when none changed).

    An option outside :data:`RESUMABLE_ARGS` with another value is refused (:class:`ResumeRefused`
    naming every such option, old and new: use the old values, or another ``--out``). The note names
    each changed resumable option (``name: old -> new``) and the epsilon they give at ``env_step``
    when the schedule moves; it is returned rather than printed so that a resume refused by a later
    check prints nothing else. Options missing from an older state count as their defaults. With
    ``split`` (the training split), ``--houses``, ``--robots`` and ``--step-limit`` are compared by
    what they resolve to (:func:`resolved_sizes`), so that 0 and the value 0 stands for agree;
    ``sizes`` are this run's, when already resolved.
    """
    old, new = saved_options(saved, Args), {f.name: getattr(args, f.name) for f in fields(Args)}
    resolved = {}
    if split is not None and old["split"] == new["split"]:  # else refused on --split anyway
        new_sizes = sizes if sizes is not None else resolved_sizes(new, split)
        same_limit = old["step_limit"] == new["step_limit"]  # then it resolves the same: plan once
        old_sizes = resolved_sizes(old, split, new_sizes["step_limit"] if same_limit else None)
        resolved = {name: (old_sizes[name], new_sizes[name]) for name in old_sizes}
    changed = check_options(old, new, state_path, RESUMABLE_ARGS, EXECUTION_ARGS, resolved)
    if not changed:
        return ""

    def epsilon(a: Any) -> float:
        return linear_schedule(a["start_e"], a["end_e"], a["exploration_fraction"] * a["total_steps"], env_step)

    before, after = epsilon(old), epsilon(new)
    moved = f" (epsilon at this step: {before:.3f} -> {after:.3f})" if abs(before - after) > 1e-9 else ""
    return f"resuming {state_path} at env step {env_step} with changed options: {'; '.join(changed)}{moved}"


def resumable_state(args: Args, split: Any, sizes: dict[str, int],
                    played: dict[str, str]) -> tuple[dict[str, Any] | None, str]:
    """The state in ``<out>/state.pt`` that this run continues (None when it starts afresh), and the
    note to print about its changed resumable options ("" when none changed).

    ``split`` is the training split before any augmentation, ``sizes`` its :func:`resolved_sizes`
    and ``played`` the name and digest of the split the env will play. Raises
    :class:`ResumeRefused` naming the file when the state cannot be continued: not a training state
    (:func:`agents.runs.load_training_state`), trained with options that cannot change
    (:func:`check_resumed_args`), trained on other episodes than the same options now give, or
    beside a ``replay.npz`` that is missing or of another env step (:func:`agents.runs.check_replay_pair`).
    Reads only and prints nothing: :func:`train` prints the note once the state and the replay are
    restored, since either can still be refused then.
    """
    out = Path(args.out)
    state_path = out / "state.pt"
    if not (args.resume and state_path.exists()):
        return None, ""
    state = load_training_state(state_path, STATE_FORMAT, STATE_KEYS)
    env_step = int(state["env_step"])
    note = check_resumed_args(state.get("args", {}), args, state_path, env_step, split, sizes)
    saved_digest = state.get("train_split_digest", played["train_split_digest"])  # older states lack it
    if saved_digest != played["train_split_digest"]:
        raise ResumeRefused(f"{state_path} was trained on {state.get('train_split')!r} with digest "
                            f"{saved_digest[:16]}, but the same options now give digest "
                            f"{played['train_split_digest'][:16]} (the generator, the vocabulary or the registered "
                            "splits changed): resuming would train on other episodes")
    check_replay_pair(state_path, out / "replay.npz", env_step)
    return state, note


# ------------------------------------------------------------------------------------ command line
def check_cli_args(args: Args) -> None:
    """Refuse, before anything is built or written, what :func:`train` would refuse about ``args``.

    Raises ``ValueError`` naming the flag: an unknown ``--split`` or ``--eval-split`` (with the
    registered names), or, when ``--resume`` would continue ``<out>/state.pt``, a state that is not a
    training state (:func:`agents.runs.load_training_state`) or was trained with options that cannot
    change (:func:`check_resumed_args`; its note about changed resumable options is left for
    :func:`train` to print once it has checked the rest). What needs the training split built (its
    digest) or the replay read is left to :func:`train`, which refuses it with :class:`ResumeRefused`
    before writing anything.
    """
    for flag, name in (("--split", args.split), ("--eval-split", args.eval_split)):
        try:
            resolve_split(name)
        except UnknownSplitError as error:
            raise ValueError(f"{flag}: {error}") from None
    state_path = Path(args.out) / "state.pt"
    if not (args.resume and state_path.exists()):
        return
    try:
        state = load_training_state(state_path, STATE_FORMAT, STATE_KEYS)
    except ResumeRefused as error:
        raise ResumeRefused(f"--out {args.out}: {error}; pass another --out, or --no-resume to start afresh over "
                            "it") from None
    check_resumed_args(state.get("args", {}), args, state_path, int(state["env_step"]), resolve_split(args.split))


def _refuse(error: ValueError) -> int:
    """Print ``error`` as one ``error: ...`` line; the exit code of bad arguments."""
    print(f"error: {' '.join(str(error).split())}", file=sys.stderr)
    return 2


def main(argv: list[str] | None = None) -> int:
    """CLI entry point: ``python -m agents.train --help``.

    Bad arguments (a value :class:`Args` refuses, an unknown split, a resume that would not continue
    the run in ``--out``) print one ``error: ...`` line and return 2 before ``--out`` is created or
    touched; an error while training keeps its traceback.
    """
    try:
        args = parse_args(argv)
        check_cli_args(args)
    except ValueError as error:
        return _refuse(error)
    try:
        result = train(args)
    except ResumeRefused as error:  # found once the training split is built, before --out is written
        return _refuse(error)
    print(f"trained {args.agent} on {args.split} for {result['env_steps']} env steps ({result['updates']} updates) "
          f"in {result['wall_time'] / 60:.1f} min; held-out full success {result.get('eval/full_success', 0):.3f}; "
          f"model at {Path(args.out) / 'model.pt'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
