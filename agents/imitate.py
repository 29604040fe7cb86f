"""Imitation of the oracle: recurrent FollowNet by behaviour cloning (and optional DAgger rounds).

    python -m agents.imitate --agent follownet-il --seed 0
    python -m agents.imitate --agent no-attention-il --seed 0 --frames 1000000
    python -m agents.imitate --agent follownet-il --seeds 0 1 2 --ray auto    # one run per seed on a cluster

One file, top to bottom: arguments, data, the update, evaluation, checkpoints, the loop.

- **Data** (:mod:`agents.imitation_data`): a training stream of freshly generated houses and
  grounded directions plus the training splits' houses, directions and episodes (never an
  evaluation house, text or route; checked). Every episode is played once among its companions (3
  robots per generated house, 2 per paper house, the evaluation splits' defaults) with the giving-way
  oracle at the wheel, recording each robot's views, the oracle's action at every step, the action
  taken and the bump flag. ``--passes`` plays the stream that many times; passes after the first
  replace each action by a random one with probability ``--noise`` (the labels stay the oracle's), so
  the policy also sees how to recover from states the oracle never visits.
- **Update**: cross-entropy on the oracle's action, back-propagated through time over whole episodes
  (the memory starts at zero at each episode's first step), ``--batch-episodes`` episodes of many
  houses per update, drawn in length-sorted groups so little of a batch is padding.
- **DAgger** (``--dagger-rounds``, off by default): after each share of the budget the learner drives
  (each robot-episode with probability ``1 - beta``, beta halving every round), the oracle labels
  every state visited, and the data grows.
- **Exact resume**: ``<out>/state.pt`` holds the model, the optimiser, the Generator's state, the
  batch queue, the counters, the open log window and the CSV length; the data is rebuilt from the
  seed (cached in ``<data_dir>/data-bc-*.npz``). A run stopped after a checkpoint continues bit for
  bit, weights and log rows (tested; the rows' wall time and ``charts/SPS`` are timings).
- **Logs**: ``<out>/metrics.csv`` (``env_step`` counts frames trained) with CleanRL's key names
  (``losses/bc_loss``, ``charts/accuracy``, ``charts/SPS``, ``eval/full_success``), TensorBoard too
  when installed; a held-out curve every ``--eval-every`` frames (:func:`play`: the evaluator's
  rounds and companions, without importing :mod:`benchmark`).
"""

from __future__ import annotations

import sys
import time
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.nn import functional as F

from agents.base import episode_seed
from agents.imitation import IL_AGENTS, ILConfig, RecurrentAgent, RecurrentFollowNet, describe, save_il_checkpoint
from agents.imitation_data import Episodes, collect, collect_sharded, training_stream
from agents.runs import Logger, ResumeRefused, dataclass_parser, progress_bar, restore_rng, rng_state
from envs.faces.engine import LEFT, RIGHT

STATE_FORMAT = "follownet-imitate-state-v1"
#: Held-out splits of the curve (their first ``--eval-episodes`` episodes each).
HELD_OUT = ("gen-novel-v0", "paper-novel-v0")


@dataclass
class Args:
    """Imitation options; every field is a command-line flag (``--batch-episodes`` for ``batch_episodes``)."""

    agent: str = field(default="follownet-il", metadata={"help": f"network: {' or '.join(IL_AGENTS)}"})
    seed: int = field(default=0, metadata={"help": "seed of the stream, the network, the batches and the noise"})
    new_houses: int = field(default=192, metadata={"help": "freshly generated houses in the stream"})
    per_new_house: int = field(default=60, metadata={"help": "generated directions per new house"})
    per_train_house: int = field(default=60, metadata={"help": "more generated directions per gen-train-v0 house"})
    per_paper_house: int = field(default=1200, metadata={"help": "generated directions per paper house"})
    paper_repeats: int = field(default=9, metadata={
        "help": "times paper-train-v0's episodes are in the stream (its 58 directions are the only hand-written ones)"})
    phrasing: str = field(default="v1", metadata={
        "help": "the grounded generator's lexicon for the stream's directions: v1 (the registered splits') or wide"})
    gen_robots: int = field(default=3, metadata={
        "help": "robots per generated house when the stream is played (the generated splits' 3; more: more "
                "crowded states, where the oracle gives way)"})
    passes: int = field(default=2, metadata={
        "help": "times the stream is played by the oracle (the later ones with --noise)"})
    noise: float = field(default=0.1, metadata={"help": "chance of a random action in passes after the first"})
    dagger_rounds: int = field(default=0, metadata={"help": "DAgger rounds (learner drives, oracle labels) after BC"})
    mirror: float = field(default=0.0, metadata={
        "help": "chance that a batch's episode is seen mirrored: views flipped, left and right swapped in words and actions"})
    frames: int = field(default=15_000_000, metadata={"help": "frames (robot-steps) to train on, repeats included"})
    batch_episodes: int = field(default=48, metadata={"help": "episodes per update"})
    learning_rate: float = field(default=1e-3, metadata={"help": "Adam learning rate"})
    anneal_lr: bool = field(default=False, metadata={
        "help": "anneal the learning rate linearly from --learning-rate to 0 over --frames"})
    max_grad_norm: float = field(default=1.0, metadata={"help": "gradient clipping (global L2 norm)"})
    memory: int = field(default=64, metadata={"help": "size of the recurrent state"})
    view_features: int = field(default=32, metadata={"help": "features of each image tower (d_S = d_D)"})
    policy_hidden: int = field(default=64, metadata={"help": "hidden units of the policy head"})
    class_channels: int = field(default=3, metadata={
        "help": "channels of the semantic tower's first layer, a learnt code of each pixel's class (FollowNet's 3)"})
    tower_width: int = field(default=1, metadata={
        "help": "times FollowNet's channels (8, 16) in both towers' other conv layers"})
    stage_loss: float = field(default=0.0, metadata={
        "help": "weight of an auxiliary loss: the memory tells how many of the direction's waypoints the robot has "
                "reached (0: off)"})
    eval_every: int = field(default=500_000, metadata={"help": "frames between held-out evaluations (0: none)"})
    eval_episodes: int = field(default=60, metadata={"help": "episodes of each held-out split per evaluation"})
    log_every: int = field(default=20_000, metadata={"help": "frames between log rows"})
    checkpoint_every: int = field(default=250_000, metadata={"help": "frames between resumable checkpoints"})
    threads: int = field(default=1, metadata={"help": "torch threads"})
    workers: int = field(default=0, metadata={
        "help": "oracle (and DAgger) collection in this many shards, each in a process of its own or a Ray task "
                "(0: here, in this process; a run is reproducible for a given count)"})
    ray: str = field(default="", metadata={
        "help": "run the --workers shards as Ray tasks: local (a Ray started here), auto (the cluster of `ray start`) "
                "or an address"})
    out: str = field(default="", metadata={"help": "run directory (default runs/<agent>-s<seed>)"})
    data_dir: str = field(default="", metadata={
        "help": "where the oracle data is cached, by a digest of the options it depends on (default: --out); "
                "runs of one seed can share it"})
    resume: bool = field(default=True, metadata={"help": "continue from <out>/state.pt when it exists"})
    progress: bool = field(default=True, metadata={"help": "show a tqdm progress bar"})
    tensorboard: bool = field(default=True, metadata={"help": "also log to TensorBoard when installed"})

    def __post_init__(self) -> None:
        if self.agent not in IL_AGENTS:
            raise ValueError(f"--agent must be one of {sorted(IL_AGENTS)}, got {self.agent!r}")
        if not self.out:
            self.out = f"runs/{self.agent}-s{self.seed}"
        for name in ("frames", "batch_episodes", "passes", "log_every", "checkpoint_every", "threads", "memory", "gen_robots",
                     "view_features", "policy_hidden", "class_channels", "tower_width"):
            if getattr(self, name) < 1:
                raise ValueError(f"--{name.replace('_', '-')} must be positive, got {getattr(self, name)}")
        for name in ("new_houses", "per_new_house", "per_train_house", "per_paper_house", "paper_repeats",
                     "dagger_rounds", "eval_every", "eval_episodes", "workers"):
            if getattr(self, name) < 0:
                raise ValueError(f"--{name.replace('_', '-')} must be >= 0, got {getattr(self, name)}")
        if self.ray and self.workers < 1:
            raise ValueError(f"--ray needs --workers N (the shards to run as Ray tasks), got --workers {self.workers}")
        if self.phrasing not in ("v1", "wide"):
            raise ValueError(f"--phrasing must be v1 or wide, got {self.phrasing!r}")
        if not 0.0 <= self.noise <= 1.0:
            raise ValueError(f"--noise must be in [0, 1], got {self.noise}")
        if not 0.0 <= self.mirror <= 1.0:
            raise ValueError(f"--mirror must be in [0, 1], got {self.mirror}")


def _parser() -> Any:
    parser = dataclass_parser(Args, "python -m agents.imitate", __doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=None, metavar="SEED",
                        help="train one run per seed (instead of --seed), each in its own --out (default "
                             "runs/<agent>-s<seed>; a given --out must hold {seed}) and resumable from it, one after "
                             "the other here, in --jobs local processes, or each as a task on --ray")
    parser.add_argument("--jobs", type=int, default=None,
                        help="with --seeds: the runs in this many local processes at once (default 1)")
    return parser


def parse_args(argv: list[str] | None = None) -> Args:
    """One run's :class:`Args` from the command line (an argparse parser built from its fields, help from
    each field's metadata); ``--seeds`` is :func:`parse_runs`'s."""
    runs, _, _ = parse_runs(argv)
    if len(runs) != 1:
        raise ValueError("parse_args: --seeds gives several runs; use parse_runs")
    return runs[0]


def parse_runs(argv: list[str] | None = None) -> tuple[list[Args], int, str]:
    """``(runs, jobs, ray)``: one :class:`Args` per ``--seeds`` seed (or the one run), how many local
    processes play them, and the Ray address that places them ("" for none). ``ValueError`` for options
    that do not go together."""
    argv = sys.argv[1:] if argv is None else list(argv)
    options = vars(_parser().parse_args(argv))
    seeds, jobs = options.pop("seeds"), options.pop("jobs")
    if seeds is None:
        if jobs is not None:
            raise ValueError("--jobs needs --seeds (it says how many of the seeds' runs play at once)")
        return [Args(**options)], 1, ""
    if any(a == "--seed" or a.startswith("--seed=") for a in argv):
        raise ValueError("give --seed or --seeds, not both")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds repeat: {seeds}")
    jobs = 1 if jobs is None else jobs
    if jobs < 1:
        raise ValueError(f"--jobs must be positive, got {jobs}")
    del options["seed"]
    template = options.pop("out")
    if template and not _has_seed_field(template, "--out"):
        raise ValueError(f"--out {template!r} would hold every seed's run: put {{seed}} in it (runs/il-s{{seed}})")
    placement = options["ray"]
    if placement and jobs != 1:
        raise ValueError("give --jobs or --ray, not both: --ray places the seeds' runs on the cluster")
    if not options["workers"]:
        options["ray"] = ""  # --ray places the runs; with --workers it also takes each run's collection shards
    progress = options.pop("progress") and jobs == 1 and not placement  # one bar per process would interleave
    data_dir = options.pop("data_dir")
    _has_seed_field(data_dir, "--data-dir")  # may hold {seed}, or be shared (the data's digest holds the seed)
    runs = []
    for seed in seeds:
        out = template.format(seed=seed) if template else f"runs/{options['agent']}-s{seed}"
        data = data_dir.format(seed=seed)
        if placement:  # a Ray task runs in its node's own working directory: give it this one's paths
            out, data = str(Path(out).resolve()), str(Path(data).resolve()) if data else ""
        runs.append(Args(**options, seed=seed, out=out, data_dir=data, progress=progress))
    return runs, jobs, placement


def _has_seed_field(template: str, flag: str) -> bool:
    """Whether ``template`` names ``{seed}`` (with or without a format spec); ``ValueError`` naming ``flag``
    for a malformed template or another field."""
    import string

    try:
        names = {name for _, name, _, _ in string.Formatter().parse(template) if name is not None}
        template.format(seed=0)
    except (ValueError, KeyError, IndexError, AttributeError) as error:
        raise ValueError(f"{flag} {template!r}: only {{seed}} may be filled in ({type(error).__name__}: {error})") from None
    return "seed" in names


#: The options the oracle data depends on (its cache file's digest).
DATA_ARGS = ("seed", "new_houses", "per_new_house", "per_train_house", "per_paper_house", "paper_repeats", "passes",
             "noise", "phrasing", "workers")  # --gen-robots is in the splits' digests (Split.robots)
#: The options a resumed run must share with the saved one (the others may change: logging, threads).
FIXED = ("agent", "seed", "new_houses", "per_new_house", "per_train_house", "per_paper_house", "paper_repeats",
         "phrasing", "passes", "noise", "workers",
         "dagger_rounds", "batch_episodes", "learning_rate", "anneal_lr", "max_grad_norm", "memory", "mirror",
         "stage_loss", "view_features", "policy_hidden", "class_channels", "tower_width", "gen_robots")
#: Classes of the stage head (``--stage-loss``): 0 to STAGES - 2 waypoints reached, and "more".
STAGES = 6


# ------------------------------------------------------------------------------------------- data
def streams(args: Args) -> list[Any]:
    """The training stream's two families (generated houses with 3 robots, paper houses with 2)."""
    common = dict(seed=args.seed, new_houses=args.new_houses, per_new_house=args.per_new_house,
                  per_train_house=args.per_train_house, per_paper_house=args.per_paper_house,
                  paper_repeats=args.paper_repeats, phrasing=args.phrasing)
    return [training_stream(family="gen", robots=args.gen_robots, **common), training_stream(family="paper", **common)]


def oracle_data(args: Args, splits: list[Any], progress: bool) -> Episodes:
    """Every pass of every stream played by the oracle, concatenated (see the module docstring)."""
    parts = []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=args.passes * sum(len(s.episodes) for s in splits), desc="oracle episodes", unit="ep",
                   file=sys.stderr, dynamic_ncols=True, mininterval=1.0)
    for p in range(args.passes):
        for i, split in enumerate(splits):
            seed, noise = args.seed * 1000 + 10 * p + i, 0.0 if p == 0 else args.noise
            if args.workers:
                parts.append(collect_sharded(split, args.workers, seed, noise, ray=args.ray or None))
                if bar is not None:
                    bar.update(len(split.episodes))
            else:
                parts.append(collect(split, seed=seed, noise=noise, progress=bar))
    if bar is not None:
        bar.close()
    return Episodes.concatenate(parts, release=True)


def data_path(args: Args, splits: list[Any]) -> Path:
    """``<data_dir>/data-bc-<digest>.npz``: the digest covers :data:`DATA_ARGS` and the splits' contents."""
    import hashlib
    import json

    from envs.tasks.splits import split_digest

    key = {name: getattr(args, name) for name in DATA_ARGS if name != "workers" or args.workers} | {
        "splits": [split_digest(s) for s in splits]}  # workers only when sharded: the one-process digests stay
    if args.stage_loss:  # data that keeps each frame's stage (older caches of the same options do not)
        key["stage"] = True
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:12]
    return Path(args.data_dir or args.out) / f"data-bc-{digest}.npz"


def _save_data(path: Path, data: Episodes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    import os

    tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp.npz")  # runs sharing --data-dir never write one file
    np.savez(tmp, **data.state())
    tmp.replace(path)


def _load_data(path: Path) -> Episodes:
    with np.load(path, allow_pickle=False) as f:
        arrays = {k: f[k] for k in Episodes.__dataclass_fields__ if k in f.files}
    if "stage" not in arrays:  # recorded before the stage was kept: unknown
        arrays["stage"] = np.full(arrays["label"].shape, -1, dtype=np.int8)
    return Episodes(**arrays)


def cached(path: Path, make: Any) -> Episodes:
    """``make()``, stored at ``path`` and read back from there when it exists (a resume)."""
    if path.exists():
        return _load_data(path)
    data = make()
    _save_data(path, data)
    return data


# ------------------------------------------------------------------------------------------ batches
class Batches:
    """Episode indices per update, epoch by epoch: each epoch is a permutation of every episode, cut into
    pools of 16 batches' worth; a pool is sorted by length and cut into batches served in random order
    (little padding, each episode once per epoch)."""

    POOL = 16

    def __init__(self, lengths: np.ndarray, batch: int) -> None:
        self.lengths, self.batch = lengths, batch
        self.order = np.zeros(0, dtype=np.int64)  # the epoch's permutation, from ``cursor`` on unserved
        self.cursor = 0
        self.queue: list[np.ndarray] = []

    def next(self, rng: np.random.Generator) -> np.ndarray:
        if not self.queue:
            if self.cursor >= self.order.size:
                self.order, self.cursor = rng.permutation(self.lengths.size).astype(np.int64), 0
            pool = self.order[self.cursor:self.cursor + self.POOL * self.batch]
            self.cursor += pool.size
            pool = pool[np.argsort(self.lengths[pool], kind="stable")]
            chunks = [pool[i:i + self.batch] for i in range(0, pool.size, self.batch)]
            self.queue = [chunks[i] for i in rng.permutation(len(chunks))]
        return self.queue.pop()

    def state(self) -> dict[str, Any]:
        return {"order": torch.from_numpy(self.order), "cursor": self.cursor,
                "queue": [torch.from_numpy(q.astype(np.int64)) for q in self.queue]}

    def load_state(self, state: dict[str, Any]) -> None:
        self.order, self.cursor = state["order"].numpy().astype(np.int64), int(state["cursor"])
        self.queue = [q.numpy().astype(np.int64) for q in state["queue"]]


def batch_tensors(data: Episodes, episodes: np.ndarray, mirrored: np.ndarray | None = None,
                  swap_tokens: tuple[int, int] | None = None) -> dict[str, torch.Tensor]:
    """The padded tensors of ``episodes``: views' frame indices and masks [E, T], labels, previous
    actions (0 none, 1 + action), bumps, token rows.

    ``mirrored`` (bool [E]): those episodes as in the mirror image of their house, which is a house
    too, with the same camera (its pixel columns are symmetric): every view flipped left to right,
    the oracle's and the previous actions' turns swapped, and the direction's ``swap_tokens`` (the
    ids of "left" and "right") swapped, so that it stays true of the mirrored route. A swapped label
    is an optimal action of the mirrored episode, not always the one the oracle would pick there:
    its ties break forward, left, right, so its U-turn (left, left) mirrors to right, right.
    """
    lengths = data.length[episodes]
    T = int(lengths.max())
    steps = np.arange(T)
    valid = steps[None, :] < lengths[:, None]
    frame = np.where(valid, data.start[episodes][:, None] + steps[None, :], 0)
    flat = frame[valid]
    semantic, depth = data.semantic[flat], data.depth[flat].astype(np.float32)
    label = np.where(valid, data.label[frame], 0).astype(np.int64)
    prev = np.where(valid, data.prev[frame] + 1, 0).astype(np.int64)
    tokens = data.tokens[episodes]
    if mirrored is not None and mirrored.any():
        if swap_tokens is None:
            raise ValueError("batch_tensors: mirrored episodes need swap_tokens (the ids of 'left' and 'right')")
        rows = np.broadcast_to(mirrored[:, None], valid.shape)[valid]  # frames of mirrored episodes
        semantic[rows] = semantic[rows, :, ::-1]
        depth[rows] = depth[rows, :, ::-1]
        label[mirrored] = _swapped(label[mirrored], LEFT, RIGHT)
        prev[mirrored] = _swapped(prev[mirrored], LEFT + 1, RIGHT + 1)  # prev is 1 + action (0: none)
        tokens = tokens.copy()
        tokens[mirrored] = _swapped(tokens[mirrored], *swap_tokens)
    return {
        "semantic": torch.from_numpy(np.ascontiguousarray(semantic)),
        "depth": torch.from_numpy(np.ascontiguousarray(depth)),
        "valid": torch.from_numpy(valid),
        "label": torch.from_numpy(label),
        "prev": torch.from_numpy(prev),
        "bump": torch.from_numpy(np.where(valid, data.bump[frame], False).astype(np.float32)),
        "stage": torch.from_numpy(np.where(valid, data.stage[frame], -1).astype(np.int64)),
        "tokens": torch.from_numpy(tokens),
    }


def _swapped(values: np.ndarray, a: int, b: int) -> np.ndarray:
    """``values`` with every ``a`` made ``b`` and every ``b`` made ``a``."""
    return np.where(values == a, b, np.where(values == b, a, values))


def bc_update(model: RecurrentFollowNet, optimizer: torch.optim.Optimizer, batch: dict[str, torch.Tensor],
              max_grad_norm: float, stage_loss: float = 0.0) -> tuple[float, float, float]:
    """One behaviour-cloning step: ``(loss, accuracy, stage loss)`` over the batch's real steps.

    ``loss`` is the cross-entropy on the oracle's action. With ``stage_loss`` (and a model with a
    stage head) the step also minimises that weight times the stage loss: the cross-entropy of the
    stage head's reading of the memory after each step against the waypoints reached by then
    (frames of unknown stage left out); it is reported unweighted (0.0 when off)."""
    valid = batch["valid"]
    views = model.encode_views(batch["semantic"], batch["depth"])
    padded = views.new_zeros(*valid.shape, views.shape[1])
    padded[valid] = views
    staged = bool(stage_loss) and model.stage_head is not None
    out = model.forward_sequences(padded, batch["tokens"], batch["prev"], batch["bump"], memories=staged)
    logits, memories = out if staged else (out, None)
    real_logits, labels = logits[valid], batch["label"][valid]
    bc_term = F.cross_entropy(real_logits, labels)
    loss, aux = bc_term, 0.0
    if memories is not None:
        # the memory after step t has seen the frame at t, taken before its action: the stage of frame t
        stage = batch["stage"][valid].clamp(max=model.config.stages - 1)
        known = stage >= 0
        if bool(known.any()):
            stage_term = F.cross_entropy(model.stage_head(memories[valid][known]), stage[known])
            loss = loss + stage_loss * stage_term
            aux = float(stage_term.detach())
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    torch.nn.utils.clip_grad_norm_(model.parameters(), max_grad_norm)
    optimizer.step()
    accuracy = (real_logits.argmax(1) == labels).float().mean()
    return float(bc_term.detach()), float(accuracy), aux


# --------------------------------------------------------------------------------------- evaluation
def play(agent: Any, split: Any, houses: int = 32) -> list[str]:
    """The outcome of every episode of ``split`` played once by ``agent`` (the agent contract, in
    eval mode with the split's robots per house and rounds, as :func:`benchmark.evaluate` plays
    them), in episode order."""
    from envs.faces.batched import batched_env

    env = batched_env(split, houses=max(1, min(houses, len(split.rounds()))), seed=0, mode="eval", copy=False)
    obs, infos = env.reset(seed=0)
    ids = np.asarray(infos["robot_id"]).astype(str)
    outcomes: dict[int, str] = {}
    while not env.done:
        starting = np.flatnonzero(np.asarray(infos["episode_start"]) & np.asarray(infos["active"]))
        if starting.size:
            agent.reset({ids[b]: {"direction": str(infos["direction"][b]),
                                  "seed": episode_seed(0, int(infos["episode_id"][b]))} for b in starting})
        active = np.flatnonzero(infos["active"])
        chosen = agent.act({ids[b]: {k: obs[k][b] for k in ("semantic", "depth", "instruction")} for b in active})
        actions = np.zeros(env.num_envs, dtype=np.int64)
        actions[active] = [chosen[ids[b]] for b in active]
        obs, _, _, _, infos = env.step(actions)
        for b in np.flatnonzero(infos["_final_info"]):
            outcomes[int(infos["final_info"]["episode_id"][b])] = str(infos["final_info"]["outcome"][b])
    return [outcomes[e.index] for e in split.episodes]


def held_out(model: RecurrentFollowNet, episodes: int, out: Path | None = None) -> dict[str, float]:
    """Full success of the greedy policy (deadlock rule on) on the first ``episodes`` of each
    held-out split, each played in its round of the whole split as the evaluator plays it."""
    import copy

    from envs.tasks.episodes import fixed_rounds
    from envs.tasks.splits import load_split

    agent = RecurrentAgent(model=copy.deepcopy(model).eval())
    values = {}
    for name in HELD_OUT:
        split = load_split(name)
        wanted = {e.index for e in split.episodes[:episodes]}
        # The rounds that hold the wanted episodes, whole (their companions too), as --episodes plays them.
        part = fixed_rounds(split, [r for r in split.rounds() if any(e.index in wanted for e in r)])
        outcome = dict(zip([e.index for e in part.episodes], play(agent, part)))
        values[f"eval/{name}/full_success"] = float(np.mean([outcome[i] == "full" for i in sorted(wanted)]))
    values["eval/full_success"] = float(np.mean(list(values.values())))
    return values


# -------------------------------------------------------------------------------------- checkpoints
def model_config(args: Args) -> ILConfig:
    """The network configuration of a run (its agent, sizes and the shipped vocabulary)."""
    from envs.language import load_vocabulary
    from envs.world.catalog import NUM_CLASSES

    return ILConfig(vocab_size=len(load_vocabulary()), num_classes=NUM_CLASSES, attention=IL_AGENTS[args.agent],
                    memory=args.memory, d_s=args.view_features, d_d=args.view_features,
                    policy_hidden=args.policy_hidden, stages=STAGES if args.stage_loss else 0,
                    class_channels=args.class_channels, conv_channels=(8 * args.tower_width, 16 * args.tower_width))


def _metadata(args: Args, frames: int, updates: int, data: Episodes) -> dict[str, Any]:
    return {"agent": args.agent, "trainer": "agents.imitate", "frames": int(frames), "updates": int(updates),
            "seed": int(args.seed), "episodes": len(data), "unique_frames": data.frames,
            "args": {k: v for k, v in asdict(args).items() if k in FIXED or k == "frames"}}


def _check_resume(saved: dict[str, Any], args: Args, path: Path) -> None:
    mine = asdict(args)
    defaults = {f.name: f.default for f in fields(Args)}  # options newer than the saved run: their default
    # with --anneal-lr the rate follows --frames, so a resume that changed it would not anneal as one run
    for key in FIXED + (("frames",) if args.anneal_lr else ()):
        if saved.get(key, defaults[key]) != mine[key]:
            raise ResumeRefused(f"{path} was trained with --{key.replace('_', '-')} {saved.get(key)!r}, not "
                                f"{mine[key]!r}; pass the same, another --out, or --no-resume")


def saved_state(args: Args) -> dict[str, Any] | None:
    """The state ``--resume`` continues (``<out>/state.pt``), or None; :class:`ResumeRefused` when it is not
    an imitation state or was trained with other :data:`FIXED` options."""
    state_path = Path(args.out) / "state.pt"
    if not (args.resume and state_path.exists()):
        return None
    state = torch.load(state_path, map_location="cpu", weights_only=True)
    if state.get("format") != STATE_FORMAT:
        raise ResumeRefused(f"{state_path} is not an imitation training state (format {state.get('format')!r})")
    _check_resume(state["args"], args, state_path)
    return state


# --------------------------------------------------------------------------------------------- loop
def learning_rate(args: Args, frames: int) -> float:
    """The learning rate of the update after ``frames`` frames: ``--learning-rate``, or with
    ``--anneal-lr`` that rate times the share of ``--frames`` still to train (CleanRL's linear anneal)."""
    if not args.anneal_lr:
        return args.learning_rate
    return args.learning_rate * max(0.0, 1.0 - frames / args.frames)


def train(args: Args, stop_at: int | None = None, splits: list[Any] | None = None) -> dict[str, Any]:
    """Train (or continue) the run in ``args.out``; ``stop_at`` stops after that many frames, and
    ``splits`` replaces the training stream (both for tests and experiments)."""
    from envs.language import load_vocabulary

    torch.set_num_threads(args.threads)
    out = Path(args.out)
    state_path = out / "state.pt"
    state = saved_state(args)
    out.mkdir(parents=True, exist_ok=True)
    splits = streams(args) if splits is None else list(splits)
    data = cached(data_path(args, splits), lambda: oracle_data(args, splits, args.progress))
    for r in range(args.dagger_rounds):  # rounds already played are read back from their cache
        if state is not None and r < int(state["dagger_done"]):
            data = Episodes.concatenate([data, _load_data(out / f"data-dagger{r}.npz")], release=True)

    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    model = RecurrentFollowNet(model_config(args))
    optimizer = torch.optim.Adam(model.parameters(), lr=args.learning_rate)
    batches = Batches(data.length, args.batch_episodes)
    frames = updates = dagger_done = 0
    if state is not None:
        model.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        restore_rng(rng, state["rng"])
        torch.set_rng_state(state["torch_rng"])
        batches.load_state(state["queue"])
        frames, updates, dagger_done = int(state["frames"]), int(state["updates"]), int(state["dagger_done"])
        batches.lengths = data.length
    logger = Logger(out, int(state["csv_bytes"]) if state is not None else None, args.tensorboard)
    vocabulary = list(load_vocabulary().tokens)
    swap_tokens = (vocabulary.index("left"), vocabulary.index("right"))
    total = args.frames if stop_at is None else min(args.frames, stop_at)
    share = args.frames // (args.dagger_rounds + 1)
    bar = progress_bar(args.progress, total=args.frames, initial=frames, desc=f"{args.agent} s{args.seed}",
                       unit="frame", file=sys.stderr, dynamic_ncols=True, mininterval=1.0)
    if args.progress:
        print(f"{describe(model)}; {len(data)} episodes, {data.frames} frames", file=sys.stderr)

    def checkpoint() -> None:
        save_il_checkpoint(out / "model.pt", model, vocabulary, _metadata(args, frames, updates, data))
        payload = {"format": STATE_FORMAT, "args": asdict(args), "model": model.state_dict(),
                   "optimizer": optimizer.state_dict(), "rng": rng_state(rng), "torch_rng": torch.get_rng_state(),
                   "queue": batches.state(), "frames": frames, "updates": updates, "dagger_done": dagger_done,
                   "csv_bytes": logger.tell(),
                   # the log window so far, so that the next row is the one a straight run writes
                   "window": {"loss": torch.tensor(window_loss, dtype=torch.float64),
                              "accuracy": torch.tensor(window_acc, dtype=torch.float64),
                              "stage": torch.tensor(window_stage, dtype=torch.float64), "frames": window_frames}}
        tmp = state_path.with_suffix(".tmp")
        torch.save(payload, tmp)
        tmp.replace(state_path)

    window_loss: list[float] = []
    window_acc: list[float] = []
    window_stage: list[float] = []
    window_frames, window_start = 0, time.perf_counter()
    if state is not None and "window" in state:
        window_loss = state["window"]["loss"].tolist()
        window_acc = state["window"]["accuracy"].tolist()
        window_stage = state["window"]["stage"].tolist() if "stage" in state["window"] else [0.0] * len(window_loss)
        window_frames = int(state["window"]["frames"])
    started = time.perf_counter()
    while frames < total:
        if dagger_done < args.dagger_rounds and frames >= share * (dagger_done + 1):
            learner = RecurrentAgent(model=RecurrentFollowNet(model.config))
            learner.model.load_state_dict(model.state_dict())
            learner.model.eval()
            beta = 0.5 ** (dagger_done + 1)
            seeds = [args.seed * 1000 + 500 + 10 * dagger_done + i for i in range(len(splits))]
            if args.workers:
                new = Episodes.concatenate([collect_sharded(s, args.workers, seed, learner=learner, beta=beta,
                                                            ray=args.ray or None) for s, seed in zip(splits, seeds)],
                                           release=True)
            else:
                new = Episodes.concatenate([collect(s, seed=seed, learner=learner, beta=beta)
                                            for s, seed in zip(splits, seeds)], release=True)
            _save_data(out / f"data-dagger{dagger_done}.npz", new)
            data = Episodes.concatenate([data, new], release=True)
            batches = Batches(data.length, args.batch_episodes)
            dagger_done += 1
            logger.log(frames, updates, {"charts/dagger_round": dagger_done, "charts/dagger_beta": beta,
                                         "charts/episodes": len(data)})
        episodes = batches.next(rng)
        mirrored = rng.random(episodes.size) < args.mirror if args.mirror else None  # no draw by default
        batch = batch_tensors(data, episodes, mirrored, swap_tokens)
        if args.anneal_lr:  # from the frames done alone, so that a resumed run anneals as a straight one
            for group in optimizer.param_groups:
                group["lr"] = learning_rate(args, frames)
        loss, accuracy, stage_term = bc_update(model, optimizer, batch, args.max_grad_norm, args.stage_loss)
        n = int(batch["valid"].sum())
        frames += n
        updates += 1
        window_loss.append(loss)
        window_acc.append(accuracy)
        window_stage.append(stage_term)
        window_frames += n
        bar.update(n)
        if frames // args.log_every != (frames - n) // args.log_every:
            now = time.perf_counter()
            row = {"losses/bc_loss": float(np.mean(window_loss)), "charts/accuracy": float(np.mean(window_acc)),
                   "charts/SPS": window_frames / max(now - window_start, 1e-9)}
            if args.anneal_lr:
                row["charts/learning_rate"] = optimizer.param_groups[0]["lr"]
            if args.stage_loss:
                row["losses/stage_loss"] = float(np.mean(window_stage))
            logger.log(frames, updates, row)
            window_loss, window_acc, window_stage, window_frames, window_start = [], [], [], 0, now
        if args.eval_every and frames // args.eval_every != (frames - n) // args.eval_every:
            values = held_out(model, args.eval_episodes, out)
            logger.log(frames, updates, values)
            bar.set_postfix_str(f"held-out full {values['eval/full_success']:.2f}", refresh=False)
        if frames // args.checkpoint_every != (frames - n) // args.checkpoint_every:
            checkpoint()
    checkpoint()
    logger.close()
    bar.close()
    return {"frames": frames, "updates": updates, "wall_time": time.perf_counter() - started,
            "episodes": len(data), "unique_frames": data.frames}


def train_runs(runs: list[Args], jobs: int = 1, ray: str = "", splits: list[Any] | None = None) -> list[dict[str, Any]]:
    """:func:`train` of every run, one after the other, in ``jobs`` local processes or each as a Ray task
    (``ray`` an address, asking for the run's ``--threads`` CPUs); each writes its own ``--out`` only, so
    each is what it would be alone, and the same command resumes each from its folder (on a cluster,
    put ``--out`` on a file system every node sees). The first run to fail stops the rest
    (:func:`agents.grid.run_grid`)."""
    from agents.grid import run_grid

    tasks = [(_train_run, (args, splits)) for args in runs]
    return run_grid(tasks, jobs=jobs, ray=ray or None, cpus=max(args.threads for args in runs))


def _train_run(args: Args, splits: list[Any] | None) -> dict[str, Any]:
    return {**train(args, splits=splits), "out": args.out, "seed": args.seed, "agent": args.agent}


def main(argv: list[str] | None = None) -> int:
    """CLI entry point: ``python -m agents.imitate --help``. Bad options print one ``error:`` line, exit 2."""
    from agents.grid import GRID_FAILURES, report_grid_failure

    try:
        runs, jobs, placement = parse_runs(argv)
        for args in runs:
            saved_state(args)  # refused before anything is built or written
    except ValueError as error:
        print(f"error: {' '.join(str(error).split())}", file=sys.stderr)
        return 2
    try:
        results = train_runs(runs, jobs, placement)  # one run without --ray plays here, in this process
    except GRID_FAILURES as error:
        return report_grid_failure(error)
    for result in results:
        print(f"trained {result['agent']} s{result['seed']} on {result['frames']} frames ({result['updates']} updates, "
              f"{result['episodes']} episodes of {result['unique_frames']} frames) in {result['wall_time'] / 60:.1f} min; "
              f"model at {Path(result['out']) / 'model.pt'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
