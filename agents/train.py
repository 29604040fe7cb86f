"""DQN training of FollowNet and the no-attention baseline, in the spirit of CleanRL's ``dqn.py``.

    python -m agents.train --agent follownet --split paper-train-v0 --seed 0
    python -m agents.train --agent no-attention --split paper-train-v0 --seed 0 --total-steps 500000

One file, top to bottom: arguments, replay buffer, evaluation, checkpointing, the training loop.

- **Env steps are robot-steps**: one transition of one robot. The batched env steps ``houses x
  robots`` robots at once, so one vector step adds up to ``houses * robots`` env steps; the schedules
  (epsilon, learning starts, one update per ``train_frequency`` env steps, target copies, evaluation,
  checkpoints) all count env steps.
- **Replay** stores what the env returned, compactly: semantic uint8, depth float16, the direction
  as an index into a table of the distinct token rows seen, action, reward, terminated. The next
  observation of a transition is the observation of the same robot's next transition (stored once),
  or, when the episode was truncated, an entry of a small ring of final observations.
- **Exact resume**: a checkpoint (``<out>/state.pt`` + ``<out>/replay.npz``) holds the networks, the
  optimiser, the replay buffer, the numpy Generator's state, the counters and the CSV length. The
  replay file stores each distinct view once, compressed (about 1 MB for a full buffer of the paper
  houses, where the raw arrays take 340 MB), so a stopped run's folder (about 5 MB) can be carried to
  another machine and resumed there. The
  env's internal state is not saved; instead, at every checkpoint boundary -- in a straight run as
  in a resumed one -- the unfinished transitions are closed with their true next observation and the
  env is reset with a seed drawn from the trainer's Generator. A run stopped after a checkpoint and
  resumed therefore continues bit for bit as if it had not stopped (tested). The price: every
  ``checkpoint_every`` env steps the robots' current episodes are cut (their transitions are kept,
  bootstrapped like a time-limit truncation) and not counted in the episode statistics.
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

import argparse
import copy
import csv
import dataclasses
import os
import sys
import time
from concurrent.futures import Executor, ThreadPoolExecutor
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.nn import functional as F

from agents.base import REFERENCE_AGENTS
from agents.follownet import FollowNet, LanguageCache, encode_instructions, save_checkpoint

AGENTS = REFERENCE_AGENTS  # name -> attention
HELD_OUT = {"paper-train-v0": "paper-novel-v0", "gen-train-v0": "gen-novel-v0"}
STATE_FORMAT = "follownet-train-state-v1"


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
    step_limit: int = field(default=0, metadata={"help": "training episodes' step limit (0: twice the split's longest route)"})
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
    n_step: int = field(default=3, metadata={"help": "steps of the multi-step return (1: one-step DQN as in the paper)"})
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
    compiled_loops: bool = field(default=True, metadata={"help": "GRU loops compiled with torch's cpp_extension when a compiler exists"})
    threads: int = field(default=1, metadata={
        "help": "cores to use; 2 or more run each update as two branches on two threads of threads // 2 torch threads each"})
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


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """``--help`` shows each option's default: the flag itself for a boolean (``--resume`` or
    ``--no-resume``), none for an empty string, whose help says what it stands for."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if action.default == "" or action.help is None:
            return action.help
        if isinstance(action, argparse.BooleanOptionalAction):
            return f"{action.help} (default: {action.option_strings[0 if action.default else 1]})"
        return super()._get_help_string(action)


def dataclass_parser(cls: type, prog: str, description: str) -> argparse.ArgumentParser:
    """An argparse parser with one flag per field of the dataclass ``cls`` (``--total-steps`` for
    ``total_steps``; help from each field's ``metadata["help"]``; booleans as ``--x`` / ``--no-x``)."""
    parser = argparse.ArgumentParser(prog=prog, description=description, formatter_class=HelpFormatter)
    for f in fields(cls):
        flag = "--" + f.name.replace("_", "-")
        if f.type in ("bool", bool):
            parser.add_argument(flag, action=argparse.BooleanOptionalAction, default=f.default, help=f.metadata["help"])
        else:
            kind = {"int": int, "float": float, "str": str}[f.type if isinstance(f.type, str) else f.type.__name__]
            parser.add_argument(flag, type=kind, default=f.default, help=f.metadata["help"])
    return parser


def parse_args(argv: list[str] | None = None) -> Args:
    """Build an argparse parser from :class:`Args` (help text from each field's metadata).

    A malformed flag exits with argparse's usage message (exit code 2); a value that
    :class:`Args` refuses raises its ``ValueError`` (:func:`main` prints it as ``error: ...``).
    """
    parser = dataclass_parser(Args, "python -m agents.train", __doc__.split("\n\n")[0])
    return Args(**vars(parser.parse_args(argv)))


def augmentation_suffix(args: Args) -> str:
    """What ``--generated`` / ``--prefixes`` add to a training split's name (``+generated60+prefixes``)."""
    return (f"+generated{args.generated}" if args.generated else "") + ("+prefixes" if args.prefixes else "")


def training_split(args: Args, split: Any) -> Any:
    """The split the training env plays: ``split`` with ``--generated`` directions, then with
    ``--prefixes``, and the training step limit of ``split`` itself (:func:`training_step_limit`), so
    that an augmentation never changes how long the split's own episodes may run."""
    from envs.tasks.splits import with_generated, with_prefixes

    limit = training_step_limit(split, args.step_limit)
    out = split
    if args.generated:
        from envs.world.paths import route_lengths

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
    from envs.world.paths import route_lengths

    return int(min(split.step_limit, max(2 * max(route_lengths(split)), 1)))


def linear_schedule(start_e: float, end_e: float, duration: float, t: int) -> float:
    """Epsilon falling linearly from ``start_e`` to ``end_e`` over ``duration`` env steps."""
    slope = (end_e - start_e) / max(duration, 1.0)
    return max(slope * t + start_e, end_e)


# ------------------------------------------------------------------------------------------ replay
class ReplayBuffer:
    """Ring buffer of transitions, each observation stored once.

    Record ``j`` holds one robot's observation, the action taken, the reward and ``terminated``. Its
    next observation is record ``next[j]`` (the robot's following record), or final entry
    ``final[j]`` when the episode was truncated or cut, or irrelevant when it terminated. A record is
    sampled only once its next observation is known (``valid``).
    """

    ARRAYS = ("semantic", "depth", "instr", "action", "reward", "terminated", "next", "final", "valid",
              "f_semantic", "f_depth", "f_owner", "pending")

    def __init__(self, capacity: int, slots: int, image_shape: tuple[int, int], final_capacity: int) -> None:
        if capacity < 2 * slots:
            raise ValueError(f"replay capacity {capacity} must be at least twice the env's {slots} slots")
        h, w = image_shape
        self.capacity, self.final_capacity = int(capacity), int(final_capacity)
        self.semantic = np.zeros((capacity, h, w), np.uint8)
        self.depth = np.zeros((capacity, h, w), np.float16)
        self.instr = np.zeros(capacity, np.int32)
        self.action = np.zeros(capacity, np.int64)
        self.reward = np.zeros(capacity, np.float32)
        self.terminated = np.zeros(capacity, bool)
        self.next = np.full(capacity, -1, np.int64)
        self.final = np.full(capacity, -1, np.int64)
        self.valid = np.zeros(capacity, bool)
        self.f_semantic = np.zeros((final_capacity, h, w), np.uint8)
        self.f_depth = np.zeros((final_capacity, h, w), np.float16)
        self.f_owner = np.full(final_capacity, -1, np.int64)
        self.pending = np.full(slots, -1, np.int64)  # per env slot: its record awaiting a successor
        self.pos = self.size = self.f_pos = 0
        # Distinct token rows; ``instr`` indexes them.
        self.tokens: list[np.ndarray] = []
        self._token_index: dict[bytes, int] = {}

    def token_ids(self, instruction: np.ndarray) -> np.ndarray:
        """Index of each token row [n, L] in the table of distinct rows (new rows are added)."""
        out = np.empty(len(instruction), np.int32)
        for i, row in enumerate(instruction):
            key = row.tobytes()
            idx = self._token_index.get(key)
            if idx is None:
                idx = self._token_index[key] = len(self.tokens)
                self.tokens.append(row.copy())
            out[i] = idx
        return out

    def add_observations(self, slots: np.ndarray, obs: dict[str, np.ndarray], actions: np.ndarray) -> np.ndarray:
        """Store the observations (and chosen actions) of env ``slots``; returns their record ids."""
        n = len(slots)
        rec = (self.pos + np.arange(n)) % self.capacity
        self.valid[rec] = False
        # Link each slot's previous record (same episode) to this one: it is its next observation.
        prev = self.pending[slots]
        linked = prev >= 0
        self.next[prev[linked]] = rec[linked]
        self.valid[prev[linked]] = True
        self.semantic[rec] = obs["semantic"][slots]
        self.depth[rec] = obs["depth"][slots]
        self.instr[rec] = self.token_ids(obs["instruction"][slots])
        self.action[rec] = actions[slots]
        self.next[rec] = -1
        self.final[rec] = -1
        self.pending[slots] = rec
        self.pos = int((self.pos + n) % self.capacity)
        self.size = min(self.size + n, self.capacity)
        return rec

    def _store_final(self, rec: np.ndarray, semantic: np.ndarray, depth: np.ndarray) -> None:
        n = len(rec)
        if n == 0:
            return
        f = (self.f_pos + np.arange(n)) % self.final_capacity
        owner = self.f_owner[f]
        stale = owner >= 0
        stale[stale] = self.final[owner[stale]] == f[stale]
        self.valid[owner[stale]] = False  # their next observation is being overwritten
        self.final[owner[stale]] = -1
        self.f_semantic[f] = semantic
        self.f_depth[f] = depth
        self.f_owner[f] = rec
        self.final[rec] = f
        self.valid[rec] = True
        self.f_pos = int((self.f_pos + n) % self.final_capacity)

    def add_outcomes(self, slots: np.ndarray, rec: np.ndarray, reward: np.ndarray, terminated: np.ndarray,
                     truncated: np.ndarray, final_obs: dict[str, np.ndarray]) -> None:
        """Rewards and ends of the step taken from records ``rec`` (of env ``slots``)."""
        self.reward[rec] = reward[slots]
        term = terminated[slots]
        trunc = truncated[slots] & ~term
        self.terminated[rec] = term
        done = rec[term]
        self.next[done] = done  # never used: no bootstrap after a terminal state
        self.valid[done] = True
        cut = slots[trunc]
        self._store_final(rec[trunc], final_obs["semantic"][cut], final_obs["depth"][cut])
        self.pending[slots[term | trunc]] = -1

    def close_pending(self, obs: dict[str, np.ndarray]) -> None:
        """Cut every unfinished episode: ``obs`` (the env's current observations) are the next observations."""
        slots = np.nonzero(self.pending >= 0)[0]
        self._store_final(self.pending[slots], obs["semantic"][slots], obs["depth"][slots])
        self.pending[:] = -1

    def sample(self, rng: np.random.Generator, batch: int) -> np.ndarray:
        """``batch`` record ids drawn uniformly among the valid ones (with replacement)."""
        if not self.valid[: self.size].any():
            raise ValueError("replay buffer holds no complete transition yet")
        out = np.empty(0, np.int64)
        while out.size < batch:
            idx = rng.integers(0, self.size, size=batch)
            out = np.concatenate([out, idx[self.valid[idx]]])
        return out[:batch]

    def returns(self, idx: np.ndarray, gamma: float, n_step: int) -> tuple[np.ndarray, ...]:
        """n-step returns of records ``idx``: (return, discount, bootstrap record, bootstrap final).

        The return sums ``gamma^k r_(t+k)`` along the robot's own records for up to ``n_step`` steps,
        stopping early at the episode's end (terminated: ``discount`` 0; truncated or cut: bootstrap
        from its final observation) or at a record whose own successor is not known yet. The target
        is ``return + discount * max_a Q(s')`` with ``discount = gamma^m`` for the ``m`` steps taken;
        ``s'`` is record ``boot`` (or final entry ``boot_final`` where that is >= 0).
        """
        idx = np.asarray(idx, np.int64)
        ret = np.zeros(len(idx), np.float64)
        disc = np.ones(len(idx), np.float64)
        cur = idx.copy()
        boot = np.zeros(len(idx), np.int64)
        boot_final = np.full(len(idx), -1, np.int64)
        live = np.ones(len(idx), bool)
        for k in range(n_step):
            i = np.nonzero(live)[0]
            c = cur[i]
            ret[i] += disc[i] * self.reward[c]
            disc[i] *= gamma
            term = self.terminated[c]
            fin = self.final[c]
            ended = term | (fin >= 0)
            disc[i[term]] = 0.0
            cut = ~term & (fin >= 0)
            boot_final[i[cut]] = fin[cut]
            go_on = ~ended
            nxt = self.next[c]
            boot[i[go_on]] = nxt[go_on]
            cont = np.zeros(len(i), bool)
            if k + 1 < n_step:
                cont[go_on] = self.valid[nxt[go_on]]
            live[i[~cont]] = False
            cur[i[cont]] = nxt[cont]
            if not live.any():
                break
        return ret.astype(np.float32), disc.astype(np.float32), boot, boot_final

    def gather(self, idx: np.ndarray, gamma: float = 0.99, n_step: int = 1) -> dict[str, Any]:
        """Tensors of the sampled transitions; directions as distinct rows plus an inverse index.

        ``reward`` is the ``n_step`` return and ``discount`` the factor of the bootstrap value (see
        :meth:`returns`); with ``n_step=1`` they are ``r`` and ``gamma (1 - terminated)``.
        """
        ret, disc, boot, finals = self.returns(idx, gamma, n_step)
        has_final = finals >= 0
        nxt = np.where(has_final, 0, boot)
        next_sem = self.semantic[nxt]
        next_depth = self.depth[nxt]
        if has_final.any():
            next_sem[has_final] = self.f_semantic[finals[has_final]]
            next_depth[has_final] = self.f_depth[finals[has_final]]
        ids, inverse = np.unique(self.instr[idx], return_inverse=True)
        return {
            "semantic": torch.from_numpy(self.semantic[idx]),
            "depth": torch.from_numpy(self.depth[idx].astype(np.float32)),
            "next_semantic": torch.from_numpy(next_sem),
            "next_depth": torch.from_numpy(next_depth.astype(np.float32)),
            "tokens": torch.from_numpy(np.stack([self.tokens[i] for i in ids])),
            "token_ids": torch.from_numpy(ids.astype(np.int64)),
            "inverse": torch.from_numpy(inverse.reshape(-1).astype(np.int64)),
            "action": torch.from_numpy(self.action[idx]),
            "reward": torch.from_numpy(ret),
            "discount": torch.from_numpy(disc),
            "terminated": torch.from_numpy(self.terminated[idx].astype(np.float32)),
        }

    #: each index array of the compact file and the (semantic, depth) arrays it restores
    VIEW_INDEX = {"view": ("semantic", "depth"), "f_view": ("f_semantic", "f_depth")}
    IMAGES = tuple(name for pair in VIEW_INDEX.values() for name in pair)

    def state(self) -> dict[str, np.ndarray]:
        """Arrays that restore the buffer exactly (for ``np.savez_compressed``).

        The images are stored once per distinct view: robots see the same views over and over (a
        paper house has about 1,300 poses; other robots in sight add some), so ``views_semantic`` /
        ``views_depth`` hold each distinct (semantic, depth) pair once, in order of first appearance
        (records, then the final ring), and ``view`` / ``f_view`` index them for every record and
        final entry. A full buffer of 100,000 paper-train-v0 transitions holds about 4,000 distinct
        views: 12 MB instead of 340 MB, about 1 MB compressed, which is what lets a stopped run move
        to another machine. Views are matched by their bytes, so the restored arrays are identical.
        """
        out = {name: getattr(self, name) for name in self.ARRAYS if name not in self.IMAGES}
        index: dict[bytes, int] = {}
        picks: list[tuple[np.ndarray, np.ndarray]] = []  # per distinct view: its (semantic, depth) rows
        for name, (sem_name, depth_name) in self.VIEW_INDEX.items():
            semantic, depth = getattr(self, sem_name), getattr(self, depth_name)
            ids = np.empty(len(semantic), np.int32)
            for i in range(len(semantic)):
                key = semantic[i].tobytes() + depth[i].tobytes()
                j = index.get(key)
                if j is None:
                    j = index[key] = len(picks)
                    picks.append((semantic[i], depth[i]))
                ids[i] = j
            out[name] = ids
        out["views_semantic"] = np.stack([s for s, _ in picks])
        out["views_depth"] = np.stack([d for _, d in picks])
        out["counters"] = np.asarray([self.pos, self.size, self.f_pos], np.int64)
        width = self.tokens[0].shape[0] if self.tokens else 0
        out["tokens"] = np.stack(self.tokens) if self.tokens else np.zeros((0, width), np.int64)
        return out

    def load_state(self, data: Any) -> None:
        """Inverse of :meth:`state` (also reads the older files that stored every record's images).

        Raises ``ValueError`` naming the arrays that are missing, or the first whose shape or
        indices do not fit this buffer; the buffer is changed only once every array is known to fit."""
        compact = "views_semantic" in data  # a dict or an npz file
        needed = [name for name in self.ARRAYS if name not in self.IMAGES] + ["counters", "tokens"]
        needed += ["views_semantic", "views_depth", *self.VIEW_INDEX] if compact else list(self.IMAGES)
        missing = [name for name in needed if name not in data]
        if missing:
            raise ValueError(f"replay arrays missing: {', '.join(map(repr, missing))}")
        arrays = {name: data[name] for name in self.ARRAYS if name not in self.IMAGES}
        if compact:
            views_semantic, views_depth = data["views_semantic"], data["views_depth"]
            if views_depth.shape != views_semantic.shape:
                raise ValueError(f"replay arrays 'views_semantic' {views_semantic.shape} and 'views_depth' "
                                 f"{views_depth.shape} must have the same shape")
            for name, (sem_name, depth_name) in self.VIEW_INDEX.items():
                idx, rows = data[name], len(getattr(self, sem_name))
                if not np.issubdtype(idx.dtype, np.integer) or idx.shape != (rows,):
                    raise ValueError(f"replay array {name!r} must be {rows} integers, got {idx.dtype} {idx.shape}")
                if idx.size and (idx.min() < 0 or idx.max() >= len(views_semantic)):
                    raise ValueError(f"replay array {name!r} indexes views outside 0..{len(views_semantic) - 1}")
                arrays[sem_name], arrays[depth_name] = views_semantic[idx], views_depth[idx]
        else:
            arrays.update({name: data[name] for name in self.IMAGES})
        for name in self.ARRAYS:
            if arrays[name].shape != getattr(self, name).shape:
                raise ValueError(f"replay array {name!r} has shape {arrays[name].shape}, expected "
                                 f"{getattr(self, name).shape}")
        counters = np.asarray(data["counters"])
        if counters.shape != (3,) or not np.issubdtype(counters.dtype, np.integer):
            raise ValueError(f"replay array 'counters' must be 3 integers, got {counters.dtype} {counters.shape}")
        for name in self.ARRAYS:
            getattr(self, name)[...] = arrays[name]
        self.pos, self.size, self.f_pos = (int(v) for v in counters)
        self.tokens = [row.copy() for row in data["tokens"]]
        self._token_index = {row.tobytes(): i for i, row in enumerate(self.tokens)}


# ---------------------------------------------------------------------------------------- the update
def make_optimizer(model: torch.nn.Module, lr: float) -> torch.optim.Optimizer:
    """Adam; the fused CPU kernel (same algorithm, one pass over all parameters) when available."""
    try:
        return torch.optim.Adam(model.parameters(), lr=lr, fused=True)
    except (RuntimeError, TypeError, ValueError):
        return torch.optim.Adam(model.parameters(), lr=lr)


def td_update(online: FollowNet, target: FollowNet, optimizer: torch.optim.Optimizer, batch: dict[str, Any],
              gamma: float, max_grad_norm: float, cache: LanguageCache | None = None,
              double_q: bool = False, compiled: bool = True, side: Executor | None = None) -> tuple[float, float]:
    """One DQN step: Huber loss on the TD error against ``r + discount * Q_target(s', a*)``.

    ``a*`` is ``argmax_a Q_target(s', a)`` (DQN), or ``argmax_a Q_online(s', a)`` with ``double_q``
    (Double DQN, van Hasselt et al. 2016). ``discount`` is the batch's (``gamma^m (1 - terminated)``
    for an ``m``-step return), else ``gamma (1 - terminated)``. Returns (loss, mean Q of the taken
    actions). With ``cache`` the target network's direction encodings come from it (the same
    numbers: the target weights do not change between copies). ``compiled=False`` runs the online
    GRU's loops in torch rather than the compiled extension.

    ``side`` (an executor with one worker thread) runs the update as two branches on two cores, with
    the same numbers: the online GRU and the target network's whole pass over ``s'`` on the side
    thread while the online image towers run here (over ``s``, and with ``double_q`` over ``s'``
    without gradients); after the Q heads' backward, the language tower's backward there and both
    image towers' here. The branches touch disjoint parameters, and every op sees the same inputs
    as in the serial update.
    """
    if side is not None:
        return _two_branch_update(online, target, optimizer, batch, gamma, max_grad_norm, cache, double_q, compiled,
                                  side)
    tokens, inverse = batch["tokens"], batch["inverse"]
    length = tokens.shape[1]
    lang = encode_instructions([online], tokens, compiled=compiled)[0]
    with torch.no_grad():
        lang_target = _target_language(target, batch, cache)
        v_s = target.encode_semantic(batch["next_semantic"])
        v_d = target.encode_depth(batch["next_depth"])
        q_next, _ = target.head(v_s, v_d, lang_target, inverse, length)
        chooser = None
        if double_q:
            detached = tuple(t.detach() for t in lang)
            chooser, _ = online.head(online.encode_semantic(batch["next_semantic"]),
                                     online.encode_depth(batch["next_depth"]), detached, inverse, length)
        td_target = _td_target(batch, q_next, gamma, chooser)
    q_all, _ = online.head(online.encode_semantic(batch["semantic"]), online.encode_depth(batch["depth"]),
                           lang, inverse, length)
    return _gradient_step(online, optimizer, q_all, batch["action"], td_target, max_grad_norm)


def _target_language(target: FollowNet, batch: dict[str, Any],
                     cache: LanguageCache | None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The target network's encoding of the batch's distinct directions (from ``cache`` when given)."""
    if cache is not None:
        return cache.get(target, batch["tokens"], batch["token_ids"])
    return encode_instructions([target], batch["tokens"], grad=[False])[0]


def _two_branch_update(online: FollowNet, target: FollowNet, optimizer: torch.optim.Optimizer, batch: dict[str, Any],
                       gamma: float, max_grad_norm: float, cache: LanguageCache | None, double_q: bool,
                       compiled: bool, side: Executor) -> tuple[float, float]:
    """:func:`td_update` split over this thread and ``side`` (see there)."""
    tokens, inverse = batch["tokens"], batch["inverse"]
    length = tokens.shape[1]

    def side_forward():
        with torch.enable_grad():  # grad mode is per thread
            lang = encode_instructions([online], tokens, compiled=compiled)[0]
        with torch.no_grad():
            q_next, _ = target.head(target.encode_semantic(batch["next_semantic"]),
                                    target.encode_depth(batch["next_depth"]),
                                    _target_language(target, batch, cache), inverse, length)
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
        td_target = _td_target(batch, q_next, gamma, chooser)
    # The heads' graph starts from detached copies of the towers' outputs, so that its backward stops
    # there and the language tower's backward can run on the side thread while the image towers' runs here.
    outputs, final, mask = lang
    leaves = [t.detach().requires_grad_() for t in (v_s, v_d, outputs, final)]
    q_all, _ = online.head(leaves[0], leaves[1], (leaves[2], leaves[3], mask), inverse, length)
    loss, q = _loss_backward(optimizer, q_all, batch["action"], td_target)
    reached = [(tower, leaf.grad) for tower, leaf in zip((outputs, final), leaves[2:]) if leaf.grad is not None]
    pending = side.submit(torch.autograd.backward, *map(list, zip(*reached)))
    try:
        torch.autograd.backward([v_s, v_d], [leaves[0].grad, leaves[1].grad])
    finally:
        pending.result()
    return _clip_and_step(online, optimizer, loss, q, max_grad_norm)


def _td_target(batch: dict[str, Any], q_next: torch.Tensor, gamma: float, chooser: torch.Tensor | None) -> torch.Tensor:
    """``reward + discount * q_next[a*]`` with ``a*`` the argmax of ``chooser`` (default: of ``q_next``)."""
    if chooser is None:
        value = q_next.max(1).values
    else:
        value = q_next.gather(1, chooser.argmax(1, keepdim=True)).squeeze(1)
    discount = batch.get("discount")
    if discount is None:
        discount = gamma * (1.0 - batch["terminated"])
    return batch["reward"] + discount * value


def _gradient_step(online: FollowNet, optimizer: torch.optim.Optimizer, q_all: torch.Tensor, action: torch.Tensor,
                   td_target: torch.Tensor, max_grad_norm: float) -> tuple[float, float]:
    """Huber loss of the taken actions' Q against the TD target, one clipped Adam step; (loss, mean Q)."""
    loss, q = _loss_backward(optimizer, q_all, action, td_target)
    return _clip_and_step(online, optimizer, loss, q, max_grad_norm)


def _loss_backward(optimizer: torch.optim.Optimizer, q_all: torch.Tensor, action: torch.Tensor,
                   td_target: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Huber loss of the taken actions' Q against the TD target, back-propagated into fresh gradients;
    (loss, Q of the taken actions)."""
    q = q_all.gather(1, action.unsqueeze(1)).squeeze(1)
    loss = F.smooth_l1_loss(q, td_target)
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    return loss, q


def _clip_and_step(online: FollowNet, optimizer: torch.optim.Optimizer, loss: torch.Tensor, q: torch.Tensor,
                   max_grad_norm: float) -> tuple[float, float]:
    """Clip the gradients' global norm, one Adam step; (loss, mean Q)."""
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
        td_target = _td_target(batch, q_next, gamma, chooser)
    q_all = online(batch["semantic"], batch["depth"], instruction, naive=True)
    return _gradient_step(online, optimizer, q_all, batch["action"], td_target, max_grad_norm)


def act(model: FollowNet, obs: dict[str, np.ndarray]) -> np.ndarray:
    """Greedy actions [B] for a batch of observations (one forward pass)."""
    with torch.inference_mode():
        q = model(torch.from_numpy(obs["semantic"]), torch.from_numpy(obs["depth"]),
                  torch.from_numpy(obs["instruction"]))
    return q.argmax(1).numpy()


# --------------------------------------------------------------------------------------- evaluation
def eval_subset(split: Any, episodes: int, seed: int = 0) -> Any:
    """The fixed evaluation set: ``episodes`` of ``split``'s episodes chosen by a seeded Generator
    (kept in split order), or the whole split when it has no more."""
    if episodes <= 0 or episodes >= len(split.episodes):
        return split
    rng = np.random.default_rng(seed)
    keep = np.sort(rng.choice(len(split.episodes), size=episodes, replace=False))
    return dataclasses.replace(split, episodes=tuple(split.episodes[i] for i in keep))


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


# ---------------------------------------------------------------------------------------- logging
class Logger:
    """CSV (long format) plus optional TensorBoard; the CSV can be cut back to a checkpoint's length."""

    COLUMNS = ("env_step", "updates", "wall_time", "key", "value")

    def __init__(self, out: Path, truncate_to: int | None, tensorboard: bool) -> None:
        self.path = out / "metrics.csv"
        if self.path.exists():  # resumed: cut back to the checkpoint's rows; a fresh run starts a fresh file
            with open(self.path, "r+b") as fh:
                fh.truncate(truncate_to or 0)
        new = not self.path.exists() or self.path.stat().st_size == 0
        self.file = open(self.path, "a", newline="")
        self.writer = csv.writer(self.file)
        if new:
            self.writer.writerow(self.COLUMNS)
            self.file.flush()
        self.tb = None
        if tensorboard:
            try:
                from torch.utils.tensorboard import SummaryWriter

                self.tb = SummaryWriter(str(out / "tb"))
            except Exception:  # TensorBoard is optional
                self.tb = None

    def log(self, env_step: int, updates: int, values: dict[str, float]) -> None:
        now = time.time()
        for key, value in values.items():
            self.writer.writerow((env_step, updates, f"{now:.3f}", key, f"{value:.6g}"))
            if self.tb is not None:
                self.tb.add_scalar(key, value, env_step)
        self.file.flush()

    def tell(self) -> int:
        self.file.flush()
        return self.file.tell()

    def close(self) -> None:
        self.file.close()
        if self.tb is not None:
            self.tb.close()


# ------------------------------------------------------------------------------------- checkpoints
class ResumeRefused(ValueError):
    """The run saved in ``--out`` is not one this run can continue. :func:`train` raises it before
    anything in ``--out`` is written, so that :func:`main` can print it as one ``error:`` line."""


def load_training_state(path: Path) -> dict[str, Any]:
    """The training state saved at ``path`` (an ``<out>/state.pt``); :class:`ResumeRefused` naming
    the file when it cannot be read as one or is not one."""
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except OSError as error:
        raise ResumeRefused(f"cannot read {path}: {error.strerror or error}") from error
    except Exception as error:  # noqa: BLE001  (other bytes fail in many ways: EOFError, struct.error, ...)
        raise ResumeRefused(f"{path} is not a training state (torch.load cannot read it: {_first_line(error)})") from error
    if not isinstance(state, dict):
        raise ResumeRefused(f"{path} is not a training state (it holds a {type(state).__name__})")
    if state.get("format") != STATE_FORMAT:
        raise ResumeRefused(f"{path} is not a training state (format {state.get('format')!r})")
    wrong = [f"{key!r} ({'missing' if key not in state else type(state[key]).__name__ + ', not ' + kind.__name__})"
             for key, kind in STATE_KEYS.items()
             if not isinstance(state.get(key), kind) or (kind is int and isinstance(state[key], bool))]
    if wrong:
        raise ResumeRefused(f"{path} is not a whole training state: {', '.join(wrong)}; restore it from the run's "
                            "last checkpoint, or start afresh")
    return state


#: What :func:`_train` restores from every training state, and the type each must have.
STATE_KEYS: dict[str, type] = {"online": dict, "target": dict, "optimizer": dict, "rng": dict,
                               "torch_rng": torch.Tensor, "env_step": int, "updates": int, "stats": dict,
                               "csv_bytes": int}


def _first_line(error: BaseException) -> str:
    """``TypeName: its message's first sentence``, for a one-line refusal (not the advice of torch's
    weights-only refusal to load the file with ``weights_only=False``)."""
    kind = type(error).__name__
    kind = f"{type(error).__module__}.{kind}" if kind == "error" else kind  # struct.error, zlib.error
    text = str(error).strip().split("\n")[0].split(". ")[0].rstrip(".")
    return f"{kind}: {text}" if text else kind


def _brief(error: BaseException, limit: int = 300) -> str:
    """``TypeName: message`` on one line, cut to about ``limit`` characters (torch's state-dict errors
    list every mismatched tensor over many lines)."""
    text = " ".join(str(error).split())
    text = text if len(text) <= limit else text[:limit].rsplit(" ", 1)[0] + " ..."
    return f"{type(error).__name__}: {text}" if text else type(error).__name__


def rng_state(rng: np.random.Generator) -> dict[str, Any]:
    state = rng.bit_generator.state
    return {"bit_generator": state["bit_generator"], "state": {k: int(v) for k, v in state["state"].items()},
            "has_uint32": int(state["has_uint32"]), "uinteger": int(state["uinteger"])}


#: Options a resumed run may change: how long it runs and its epsilon schedule, how often it
#: checkpoints and evaluates, and how it is executed and shown. Every other option is what the saved
#: state was built with (the replay's shape, the update schedule, the optimiser, the held-out
#: curve, the experiment itself), so resuming with another value is refused.
#: How a run is executed and shown: never worth a line in the resume message.
EXECUTION_ARGS = ("out", "threads", "compiled_loops", "resume", "progress", "tensorboard")
RESUMABLE_ARGS = ("total_steps", "exploration_fraction", "start_e", "end_e", "checkpoint_every", "eval_every",
                  "log_every", "eval_houses") + EXECUTION_ARGS


def _flag(name: str, value: Any) -> str:
    flag = "--" + name.replace("_", "-")
    if isinstance(value, bool):
        return flag if value else "--no-" + name.replace("_", "-")
    return f"{flag} {value!r}"


def resolved_sizes(values: dict[str, Any], split: Any, step_limit: int | None = None) -> dict[str, int]:
    """The values that ``houses``, ``robots`` and ``step_limit`` of 0 ("the default") stand for on
    ``split`` (the training split before any augmentation), as the training env is built with them.
    ``step_limit``, when given, is the already resolved limit (resolving it plans every episode's route)."""
    robots = int(values["robots"] or split.robots)
    limit = step_limit if step_limit is not None else training_step_limit(split, values["step_limit"])
    return {"robots": robots, "houses": int(values["houses"] or max(1, round(32 / robots))), "step_limit": limit}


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
    defaults = {f.name: f.default for f in fields(Args)}
    old_of = {f.name: saved.get(f.name, defaults[f.name]) for f in fields(Args)}
    new_of = {f.name: getattr(args, f.name) for f in fields(Args)}
    differs = {name: old_of[name] != new_of[name] for name in old_of}
    shown: dict[str, dict[str, str]] = {"old": {}, "new": {}}  # "--houses 0" is shown as "--houses 0 (= 16)"
    if split is not None and old_of["split"] == new_of["split"]:  # else refused on --split anyway
        new_sizes = sizes if sizes is not None else resolved_sizes(new_of, split)
        same_limit = old_of["step_limit"] == new_of["step_limit"]  # then it resolves the same: plan once
        old_sizes = resolved_sizes(old_of, split, new_sizes["step_limit"] if same_limit else None)
        for name in old_sizes:
            differs[name] = old_sizes[name] != new_sizes[name]  # the same env either way is not a change
            for side, values, resolved in (("old", old_of, old_sizes), ("new", new_of, new_sizes)):
                if values[name] == 0:
                    shown[side][name] = f" (= {resolved[name]})"
    refused = [f"{_flag(f.name, old_of[f.name])}{shown['old'].get(f.name, '')} (this run: "
               f"{_flag(f.name, new_of[f.name])}{shown['new'].get(f.name, '')})"
               for f in fields(Args) if f.name not in RESUMABLE_ARGS and differs[f.name]]
    if refused:
        raise ResumeRefused(f"{state_path} was trained with {', '.join(refused)}: resuming it with other values "
                            "would not continue that run; pass its values, or another --out for a new run")
    changed = [f"{f.name}: {old_of[f.name]!r} -> {new_of[f.name]!r}" for f in fields(Args)
               if f.name not in EXECUTION_ARGS and differs[f.name]]
    if not changed:
        return ""

    def epsilon(a: Any) -> float:
        return linear_schedule(a["start_e"], a["end_e"], a["exploration_fraction"] * a["total_steps"], env_step)

    before, after = epsilon(old_of), epsilon(new_of)
    moved = f" (epsilon at this step: {before:.3f} -> {after:.3f})" if abs(before - after) > 1e-9 else ""
    return f"resuming {state_path} at env step {env_step} with changed options: {'; '.join(changed)}{moved}"


def resumable_state(args: Args, split: Any, sizes: dict[str, int],
                    played: dict[str, str]) -> tuple[dict[str, Any] | None, str]:
    """The state in ``<out>/state.pt`` that this run continues (None when it starts afresh), and the
    note to print about its changed resumable options ("" when none changed).

    ``split`` is the training split before any augmentation, ``sizes`` its :func:`resolved_sizes`
    and ``played`` the name and digest of the split the env will play. Raises
    :class:`ResumeRefused` naming the file when the state cannot be continued: not a training state
    (:func:`load_training_state`), trained with options that cannot change
    (:func:`check_resumed_args`), trained on other episodes than the same options now give, or
    beside a ``replay.npz`` of another env step (the run was stopped between the two renames of
    :func:`save_state`). Reads only and prints nothing: :func:`_train` prints the note once the
    state and the replay are restored, since either can still be refused then.
    """
    out = Path(args.out)
    state_path, replay_path = out / "state.pt", out / "replay.npz"
    if not (args.resume and state_path.exists()):
        return None, ""
    state = load_training_state(state_path)
    env_step = int(state["env_step"])
    note = check_resumed_args(state.get("args", {}), args, state_path, env_step, split, sizes)
    saved_digest = state.get("train_split_digest", played["train_split_digest"])  # older states lack it
    if saved_digest != played["train_split_digest"]:
        raise ResumeRefused(f"{state_path} was trained on {state.get('train_split')!r} with digest {saved_digest[:16]}, "
                            f"but the same options now give digest {played['train_split_digest'][:16]} (the generator, "
                            "the vocabulary or the registered splits changed): resuming would train on other episodes")
    if not replay_path.exists():
        raise ResumeRefused(f"{state_path} has no {replay_path} beside it: restore the pair, or start afresh")
    try:
        with np.load(replay_path) as data:
            replay_step = int(data["env_step"]) if "env_step" in data.files else env_step  # older runs lack the field
    except Exception as error:  # noqa: BLE001  (a torn copy fails in many ways: BadZipFile, EOFError, ...)
        raise ResumeRefused(f"{replay_path} is not a replay buffer (numpy cannot read it: {_first_line(error)}): "
                            "restore it from the run's last checkpoint, or start afresh") from error
    if replay_step != env_step:
        raise ResumeRefused(f"{replay_path} holds the replay of env step {replay_step} but {state_path} is at env "
                            f"step {env_step}: the run was stopped while checkpointing; restore a matching pair or "
                            "start afresh")
    return state, note


def save_state(path: Path, payload: dict[str, Any], replay: ReplayBuffer) -> None:
    """Write ``state.pt`` (weights_only-loadable) and ``replay.npz`` atomically (temp file, rename).

    The replay file records the env step of its state, so a run killed between the two renames
    (new replay, old state) is refused on resume instead of continuing from a mismatched pair.
    """
    tmp = path / "state.pt.tmp"
    torch.save(payload, tmp)
    buf = path / "replay.npz.tmp"
    with open(buf, "wb") as fh:
        np.savez_compressed(fh, **replay.state(), env_step=np.int64(payload["env_step"]))
    os.replace(buf, path / "replay.npz")
    os.replace(tmp, path / "state.pt")


def model_metadata(args: Args, env_step: int, updates: int, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """Training metadata stored in the small model checkpoints."""
    meta = {"agent": args.agent, "split": args.split, "eval_split": args.eval_split, "seed": args.seed,
            "env_steps": env_step, "updates": updates, "total_steps": args.total_steps,
            "args": {f.name: getattr(args, f.name) for f in fields(Args) if f.name != "out"}}  # no local paths
    meta.update(extra or {})
    return meta


# ------------------------------------------------------------------------------------------- train
def train(args: Args, split: Any = None, eval_split: Any = None, stop_at: int | None = None) -> dict[str, Any]:
    """Train one agent; returns a summary. ``split`` / ``eval_split`` may be Split objects (tests);
    ``stop_at`` stops right after the first checkpoint at or past that many env steps, as a killed
    run would (tests of resuming)."""
    torch.set_num_threads(max(1, args.threads // 2))  # per branch when the update runs as two
    side = ThreadPoolExecutor(1, thread_name_prefix="update-branch") if args.threads >= 2 else None
    try:
        return _train(args, split, eval_split, stop_at, side)
    finally:
        if side is not None:
            side.shutdown()


def _train(args: Args, split: Any, eval_split: Any, stop_at: int | None, side: Executor | None) -> dict[str, Any]:
    """:func:`train` with the update's side thread (or None)."""
    import envs  # noqa: F401  (registers the splits)
    from envs.faces.batched import batched_env
    from envs.tasks.splits import resolve_split, split_digest

    out = Path(args.out)
    base_split = resolve_split(split if split is not None else args.split)
    train_split = training_split(args, base_split)
    sizes = resolved_sizes(vars(args), base_split, train_split.step_limit)  # its limit is the resolved one
    # What the env plays, so a resumed run can tell if an augmentation would now give other episodes.
    played = {"train_split": train_split.name, "train_split_digest": split_digest(train_split)}
    state, note = resumable_state(args, base_split, sizes, played)  # refused before anything is built
    held_out = resolve_split(eval_split if eval_split is not None else args.eval_split)
    robots, houses = sizes["robots"], sizes["houses"]
    env = batched_env(train_split, houses=houses, robots=robots, seed=args.seed, mode="train", copy=False)
    eval_env = batched_env(eval_subset(held_out, args.eval_episodes, seed=0), houses=args.eval_houses,
                           robots=held_out.robots, seed=0, mode="eval", copy=False)
    vocabulary = list(env.engine.vocabulary.tokens)
    B = env.num_envs
    image_shape = tuple(env.single_observation_space["semantic"].shape)

    from envs.world.catalog import NUM_CLASSES

    with torch.random.fork_rng():  # the networks' initial weights come from the seed, globally untouched
        torch.manual_seed(args.seed)
        online = FollowNet(len(vocabulary), NUM_CLASSES, attention=AGENTS[args.agent], image_shape=image_shape,
                           max_depth=float(env.camera.max_depth))
    target = copy.deepcopy(online)
    for p in target.parameters():
        p.requires_grad_(False)
    optimizer = make_optimizer(online, args.learning_rate)
    final_capacity = max(args.buffer_size // 10, 4 * B)
    replay = ReplayBuffer(args.buffer_size, B, image_shape, final_capacity)
    cache = LanguageCache()
    rng = np.random.default_rng(args.seed)

    env_step = updates = 0
    stats = {"episodes": 0, "return": 0.0, "length": 0, "full": 0, "partial": 0, "loss": 0.0, "q": 0.0, "n_loss": 0}
    csv_len = None
    if state is not None:  # still refused, naming the file, if its contents do not fit this run
        try:
            online.load_state_dict(state["online"])
            target.load_state_dict(state["target"])
            optimizer.load_state_dict(state["optimizer"])
            rng.bit_generator.state = state["rng"]
            torch.set_rng_state(state["torch_rng"])
        except (RuntimeError, ValueError, KeyError, TypeError) as error:
            raise ResumeRefused(f"{out / 'state.pt'} does not fit this run's networks or random state "
                                f"({_brief(error)}): restore it from the run's last checkpoint, or start afresh") from error
        env_step, updates = int(state["env_step"]), int(state["updates"])
        stats = dict(state["stats"])
        csv_len = int(state["csv_bytes"])
        try:
            with np.load(out / "replay.npz") as data:
                replay.load_state(data)
        except (ValueError, TypeError, KeyError) as error:
            raise ResumeRefused(f"{out / 'replay.npz'} does not fit this run's replay buffer ({_brief(error)}): "
                                "restore it from the run's last checkpoint, or start afresh") from error
        if note:
            print(note, file=sys.stderr)
    out.mkdir(parents=True, exist_ok=True)
    logger = Logger(out, csv_len, args.tensorboard)

    def boundary():
        """Checkpoint boundary (and the start): re-seed the env, clear the cache (open transitions are
        closed before the checkpoint is written)."""
        cache.clear()
        return env.reset(seed=int(rng.integers(2**63)))

    def checkpoint() -> None:
        payload = {
            "format": STATE_FORMAT, "online": online.state_dict(), "target": target.state_dict(),
            "optimizer": optimizer.state_dict(), "rng": rng_state(rng), "torch_rng": torch.get_rng_state(),
            "env_step": env_step, "updates": updates, "stats": stats, "csv_bytes": logger.tell(),
            "args": {f.name: getattr(args, f.name) for f in fields(Args)}, **played,
        }
        save_state(out, payload, replay)
        save_checkpoint(out / "model.pt", online, vocabulary, model_metadata(args, env_step, updates, played))

    obs, infos = boundary()
    t0 = time.time()
    window = (t0, env_step, updates)  # SPS and updates/s are measured over each log window
    bar = None
    if args.progress:
        from tqdm import tqdm

        bar = tqdm(total=args.total_steps, initial=env_step, unit="step", dynamic_ncols=True, mininterval=2.0)
    last_eval: dict[str, float] = {}
    duration = args.exploration_fraction * args.total_steps
    while env_step < args.total_steps:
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
        if bar is not None:
            bar.update(env_step - before)
        crossed = lambda every: env_step // every > before // every or env_step >= args.total_steps  # noqa: E731
        if crossed(args.log_every):
            now = time.time()
            elapsed = max(now - window[0], 1e-9)
            row = {"charts/epsilon": epsilon, "charts/SPS": (env_step - window[1]) / elapsed,
                   "charts/updates_per_second": (updates - window[2]) / elapsed}
            window = (now, env_step, updates)
            if stats["episodes"]:
                n = stats["episodes"]
                row.update({"charts/episodic_return": stats["return"] / n, "charts/episodic_length": stats["length"] / n,
                            "charts/full_success": stats["full"] / n, "charts/partial_success": stats["partial"] / n,
                            "charts/episodes": float(n)})
            if stats["n_loss"]:
                row.update({"losses/td_loss": stats["loss"] / stats["n_loss"], "losses/q_values": stats["q"] / stats["n_loss"]})
            logger.log(env_step, updates, row)
            stats = {k: 0 if isinstance(v, int) else 0.0 for k, v in stats.items()}
            if bar is not None:
                bar.set_postfix(eps=f"{epsilon:.2f}", full=f"{row.get('charts/full_success', 0):.2f}",
                                eval=f"{last_eval.get('eval/full_success', float('nan')):.2f}")
        if crossed(args.eval_every):
            last_eval = evaluate(online, eval_env)
            logger.log(env_step, updates, last_eval)
        if crossed(args.checkpoint_every):
            replay.close_pending(obs)  # cut the open episodes first: the checkpoint holds them closed
            checkpoint()
            if stop_at is not None and env_step >= stop_at:
                break
            if env_step < args.total_steps:
                obs, infos = boundary()
    if bar is not None:
        bar.close()
    final_eval = last_eval or evaluate(online, eval_env)
    save_checkpoint(out / "model.pt", online, vocabulary, model_metadata(args, env_step, updates, {**played, **final_eval}))
    logger.close()
    return {"env_steps": env_step, "updates": updates, "wall_time": time.time() - t0, **final_eval,
            "online": online, "out": str(out)}


def check_cli_args(args: Args) -> None:
    """Refuse, before anything is built or written, what :func:`train` would refuse about ``args``.

    Raises ``ValueError`` naming the flag: an unknown ``--split`` or ``--eval-split`` (with the
    registered names), or, when ``--resume`` would continue ``<out>/state.pt``, a state that is not a
    training state (:func:`load_training_state`) or was trained with options that cannot change
    (:func:`check_resumed_args`; its note about changed resumable options is left for :func:`train`
    to print once it has checked the rest). What needs the training split built (its digest) or the replay read is left to
    :func:`train`, which refuses it with :class:`ResumeRefused` before writing anything.
    """
    from envs.tasks.splits import UnknownSplitError, load_split

    for flag, name in (("--split", args.split), ("--eval-split", args.eval_split)):
        try:
            load_split(name)
        except UnknownSplitError as error:
            raise ValueError(f"{flag}: {error}") from None
    state_path = Path(args.out) / "state.pt"
    if not (args.resume and state_path.exists()):
        return
    try:
        state = load_training_state(state_path)
    except ResumeRefused as error:
        raise ResumeRefused(f"--out {args.out}: {error}; pass another --out, or --no-resume to start afresh over "
                            "it") from None
    check_resumed_args(state.get("args", {}), args, state_path, int(state["env_step"]), load_split(args.split))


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
