"""Training data for imitation: the stream of houses and directions, oracle labels, recorded episodes.

- :func:`training_stream`: a training split far beyond ``gen-train-v0``: freshly generated houses with
  grounded directions (:mod:`envs.language.grounded`), more generated directions in the training
  houses (the paper houses and gen-train-v0's), and the two training splits' own episodes. It never
  holds an evaluation split's house (checked by geometry, not only by name), nor the text or the
  route of an evaluation direction (:func:`check_training_stream`).
- :class:`OracleLabels`: for every active robot of a :class:`envs.faces.batched.BatchedEnv`, the action
  the giving-way :class:`agents.oracle.OracleAgent` takes from its current state, given where every
  robot of its house stands. Training only: it reads the env's engine (poses, waypoints), which no
  evaluated agent is ever handed.
- :func:`collect`: play every episode of a split once (eval mode: rounds with companions, drawn as
  sprites) with the oracle or a learner at the wheel, and record each robot-episode's views, the
  oracle's label at every step, the action taken and the bump flag the agent computes
  (:func:`agents.imitation.bumped`), as :class:`Episodes`.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from functools import cache
from types import MappingProxyType
from typing import Any, NamedTuple

import numpy as np

from agents.base import episode_seed
from agents.oracle import OracleAgent, privileged_info

__all__ = ["Episodes", "OracleLabels", "StreamLeak", "check_training_stream", "collect", "house_digest",
           "training_stream"]


class StreamLeak(ValueError):
    """A training stream holds an evaluation house, direction text or route."""


def house_digest(house: Any) -> str:
    """A digest of a house's geometry (grid, walls, walkable nodes), independent of its name."""
    h = hashlib.sha256()
    h.update(np.asarray(house.grid_shape, dtype=np.int64).tobytes())
    h.update(np.ascontiguousarray(house.blocked).tobytes())
    h.update(np.ascontiguousarray(house.walkable).tobytes())
    return h.hexdigest()[:16]


class _Registered(NamedTuple):
    eval_only: frozenset[str]  # digests of evaluation houses that no training split has
    train_houses: frozenset[str]  # digests of every training split's houses
    texts: frozenset[str]  # tokens of every evaluation direction, joined by spaces
    routes: frozenset[tuple[str, Any]]  # (house digest, waypoints) of every evaluation direction
    own: frozenset[tuple[str, str]]  # (house digest, text) of every training split's direction


@cache
def _registered() -> _Registered:
    """What the registered splits hold, once per process (they are fixed): the sets the leak rule
    compares a stream with."""
    from envs.language import tokenize
    from envs.tasks.splits import list_splits, load_split

    train_houses: set[str] = set()
    eval_houses: set[str] = set()
    texts: set[str] = set()
    routes: set[tuple[str, Any]] = set()
    own: set[tuple[str, str]] = set()
    for name in list_splits():
        split = load_split(name)
        digests = {h_name: house_digest(h) for h_name, h in split.houses.items()}
        if split.metadata.get("role") == "eval":
            eval_houses |= set(digests.values())
            for d in split.directions.values():
                texts.add(" ".join(tokenize(d.text)))
                routes.add((digests[d.house], d.waypoints))
        else:
            train_houses |= set(digests.values())
            own |= {(digests[d.house], d.text) for d in split.directions.values()}
    return _Registered(frozenset(eval_houses - train_houses), frozenset(train_houses), frozenset(texts),
                       frozenset(routes), frozenset(own))


def check_training_stream(split: Any) -> None:
    """Raise :class:`StreamLeak` naming the first house, text or route of an evaluation split in ``split``.

    Houses are compared by geometry (:func:`house_digest`); texts by their tokens (so case and
    punctuation do not hide a copy); routes by house geometry and waypoint regions. Directions that
    are a registered *training* split's own (its text in its house) are allowed even where an
    evaluation split reuses the text (``gen-newstart-v0`` and ``paper-newstart-v0`` play the training
    directions from new starts, which is their point).
    """
    from envs.language import tokenize

    registered = _registered()
    eval_only, texts, routes, own = registered.eval_only, registered.texts, registered.routes, registered.own
    digests = {name: house_digest(h) for name, h in split.houses.items()}
    for name, digest in digests.items():
        if digest in eval_only:
            raise StreamLeak(f"training stream {split.name!r}: house {name!r} is an evaluation split's house "
                             f"(geometry {digest})")
    for d in split.directions.values():
        key = (digests[d.house], d.text)
        if key in own:
            continue
        if " ".join(tokenize(d.text)) in texts:
            raise StreamLeak(f"training stream {split.name!r}: direction {d.id!r} has the text of an evaluation "
                             f"direction: {d.text!r}")
        if (digests[d.house], d.waypoints) in routes:
            raise StreamLeak(f"training stream {split.name!r}: direction {d.id!r} has the route (house and "
                             "waypoints) of an evaluation direction")


def training_stream(seed: int = 0, new_houses: int = 48, per_new_house: int = 60, per_train_house: int = 60,
                    per_paper_house: int = 400, paper_repeats: int = 3, starts: tuple[int, int] = (2, 4),
                    steps: tuple[int, int] = (1, 5), family: str = "all", phrasing: str = "v1",
                    robots: int | None = None) -> Any:
    """The imitation training split (see the module docstring), built from ``seed`` alone.

    ``family``: ``"gen"`` (generated houses: new ones and gen-train-v0's, the splits' 3 robots per
    house), ``"paper"`` (the two paper houses: paper-train-v0 and generated directions there, 2
    robots), or ``"all"`` (both, for a check). Episodes are shuffled so that rounds mix directions,
    as in the evaluation splits; paper-train-v0's episodes are in it ``paper_repeats`` times (its 58
    directions are the only hand-written ones). ``phrasing`` names the generator's lexicon
    (:data:`envs.language.grounded.LEXICONS`: ``"v1"``, the registered splits', or ``"wide"``). The result
    is checked with :func:`check_training_stream`. ``robots``: robots per house when the stream is
    played (default the evaluation splits' 2 in the paper houses, 3 elsewhere).
    """
    from envs.language import load_vocabulary, tokenize
    from envs.language.grounded import LEXICONS, generate_directions
    from envs.tasks.episodes import Episode, Split
    from envs.tasks.splits import train_starts, load_split, start_nodes
    from envs.world.generate import generate_house

    if family not in ("gen", "paper", "all"):
        raise ValueError(f"family must be 'gen', 'paper' or 'all', got {family!r}")
    if phrasing not in LEXICONS:
        raise ValueError(f"phrasing must be one of {sorted(LEXICONS)}, got {phrasing!r}")
    lexicon = LEXICONS[phrasing]
    vocabulary = load_vocabulary()
    registered = _registered()
    eval_only, train_digests = registered.eval_only, registered.train_houses
    eval_texts, eval_routes = registered.texts, registered.routes
    root = np.random.SeedSequence([int(seed), 27_027])
    house_seq, dir_seq, order_seq = root.spawn(3)
    houses: dict[str, Any] = {}
    directions: dict[str, Any] = {}
    pairs: list[tuple[str, str, tuple[int, int, int]]] = []
    wanted = []
    if family in ("gen", "all"):
        wanted.append("gen-train-v0")
    if family in ("paper", "all"):
        wanted.append("paper-train-v0")
    for name in wanted:  # the training splits' own episodes, as they are
        split = load_split(name)
        houses.update(split.houses)
        directions.update(split.directions)
        repeats = paper_repeats if name == "paper-train-v0" else 1
        pairs += [(e.house, e.direction, tuple(e.start)) for e in split.episodes] * repeats
    fresh: list[tuple[Any, int]] = []
    if family in ("gen", "all"):
        known = eval_only | train_digests
        for i, child in enumerate(house_seq.spawn(new_houses)):
            house = generate_house(np.random.default_rng(child), name=f"il-house-{i:03d}")
            if house_digest(house) in known:  # never an evaluation house (nor a copy of a training one)
                continue
            houses[house.name] = house
            fresh.append((house, per_new_house))
        fresh += [(h, per_train_house) for h in load_split("gen-train-v0").houses.values()]
    if family in ("paper", "all"):
        fresh += [(h, per_paper_house) for h in load_split("paper-train-v0").houses.values()]
    taken_texts = set(eval_texts) | {" ".join(tokenize(d.text)) for d in directions.values()}
    for (house, count), child in zip(fresh, dir_seq.spawn(len(fresh))):
        rng = np.random.default_rng(child)
        digest = house_digest(house)
        kept = 0
        for _attempt in range(4):
            for d in generate_directions(house, rng, count - kept, steps=steps, lexicon=lexicon):
                words = " ".join(tokenize(d.text))
                if words in taken_texts or (digest, d.waypoints) in eval_routes or vocabulary.unknown_tokens(d.text):
                    continue
                nodes = start_nodes(d, house)
                if not nodes:
                    continue
                key = f"il/{house.name}/{kept:03d}"
                directions[key] = replace(d, id=key, house=house.name)
                taken_texts.add(words)
                pairs += [(house.name, key, tuple(p)) for p in train_starts(rng, nodes, starts[0], starts[1], 0.0)]
                kept += 1
            if kept >= count:
                break
    order = np.random.default_rng(order_seq).permutation(len(pairs))
    episodes = tuple(Episode(i, pairs[j][0], pairs[j][1], pairs[j][2]) for i, j in enumerate(order))
    used = {e.house for e in episodes}
    kept_houses = MappingProxyType({k: v for k, v in houses.items() if k in used})
    split = Split(name=f"il-stream-{family}-s{seed}", houses=kept_houses,
                  directions=MappingProxyType(directions), episodes=episodes,
                  step_limit=200 if family != "paper" else 120,
                  robots=int(robots) if robots else 2 if family == "paper" else 3, seed=int(seed),
                  description="Imitation training stream (agents.imitation_data.training_stream).",
                  metadata=MappingProxyType({"role": "train"}))
    check_training_stream(split)
    return split


class OracleLabels:
    """The oracle's action for every active robot of a batched env (training only; see the module
    docstring). Call :meth:`labels` after every ``reset`` and ``step`` with that call's infos."""

    def __init__(self, env: Any) -> None:
        self.env = env
        self.split = env.split
        self.oracle = OracleAgent()
        self._episodes = {e.index: e for e in self.split.episodes}
        self.ids = np.asarray(env.robot_ids).astype(str)

    def labels(self, infos: Mapping[str, Any]) -> np.ndarray:
        """int64 [B]: the oracle's action per slot (-1 where the slot is idle)."""
        active = np.asarray(infos["active"], dtype=bool)
        starting = np.flatnonzero(np.asarray(infos["episode_start"]) & active)
        if starting.size:
            resets = {}
            for b in starting:
                episode = self._episodes[int(infos["episode_id"][b])]
                resets[str(self.ids[b])] = privileged_info(self.split, episode)
            self.oracle.reset(resets)
        pose = self.env.engine.pose
        poses = {str(self.ids[b]): tuple(int(v) for v in pose[b]) for b in np.flatnonzero(active)}
        self.oracle.observe_privileged(poses)
        out = np.full(active.size, -1, dtype=np.int64)
        slots = np.flatnonzero(active)
        if slots.size:
            chosen = self.oracle.act({str(self.ids[b]): None for b in slots})
            out[slots] = [chosen[str(self.ids[b])] for b in slots]
        return out


def _drain(arrays: list[np.ndarray]) -> np.ndarray:
    """``np.concatenate(arrays)`` (the same array), emptying the list as it copies: the result is
    allocated untouched and filled part by part, each part let go once copied, so that the peak memory
    is about the result plus one part (where ``np.concatenate`` holds every part and the result)."""
    if not arrays:
        raise ValueError("no arrays to join")
    dtype = np.result_type(*{a.dtype for a in arrays})  # the distinct dtypes: few, however many arrays
    out = np.empty((sum(len(a) for a in arrays),) + arrays[0].shape[1:], dtype=dtype)
    arrays.reverse()
    at = 0
    while arrays:
        part = arrays.pop()
        out[at:at + len(part)] = part
        at += len(part)
        del part
    return out


class _Frames:
    """Rows of one shape and dtype, appended episode by episode into blocks of :attr:`BLOCK` rows and
    joined once at the end. The blocks are large, so their memory goes back to the system as the join
    lets each go: joining holds about one copy of the rows plus a block. (Many small per-episode arrays
    return their memory to the allocator's heap instead, so a join of those peaks at two copies.)"""

    BLOCK = 16384

    def __init__(self, shape: tuple[int, ...], dtype: Any) -> None:
        self.shape, self.dtype = tuple(shape), np.dtype(dtype)
        self.blocks: list[np.ndarray] = []
        self.used = self.BLOCK  # rows filled in the last block (a full one: none yet)

    def extend(self, rows: np.ndarray) -> None:
        at = 0
        while at < len(rows):
            if self.used == self.BLOCK:
                self.blocks.append(np.empty((self.BLOCK,) + self.shape, dtype=self.dtype))
                self.used = 0
            n = min(len(rows) - at, self.BLOCK - self.used)
            self.blocks[-1][self.used:self.used + n] = rows[at:at + n]
            self.used += n
            at += n

    def join(self) -> np.ndarray:
        """Every row in order (the store is left empty)."""
        if not self.blocks:
            return np.empty((0,) + self.shape, dtype=self.dtype)
        blocks, self.blocks = self.blocks, []
        blocks[-1] = blocks[-1][: self.used]
        self.used = self.BLOCK
        return _drain(blocks)


@dataclass
class Episodes:
    """Recorded robot-episodes, frames concatenated in episode order.

    Per frame: ``semantic`` uint8 [F, H, W], ``depth`` float16 [F, H, W] (metres), ``label`` int8 [F]
    (the oracle's action), ``prev`` int8 [F] (the action taken at the step before, -1 at the first),
    ``bump`` bool [F] (:func:`agents.imitation.bumped` of the two views), ``stage`` int8 [F] (the
    direction's waypoints reached before the frame, -1 in data recorded before it was kept). Per episode: ``start``
    int64 [E] (first frame), ``length`` int64 [E], ``tokens`` int64 [E, L], ``outcome`` ("full" /
    "partial" / "none") and ``episode_id`` (the split episode).
    """

    semantic: np.ndarray
    depth: np.ndarray
    label: np.ndarray
    prev: np.ndarray
    bump: np.ndarray
    stage: np.ndarray
    start: np.ndarray
    length: np.ndarray
    tokens: np.ndarray
    outcome: np.ndarray
    episode_id: np.ndarray

    @property
    def frames(self) -> int:
        return int(self.label.size)

    def __len__(self) -> int:
        return int(self.start.size)

    @staticmethod
    def concatenate(parts: Sequence[Episodes], release: bool = False) -> Episodes:
        """The episodes of ``parts``, in order, as one :class:`Episodes`.

        With ``release`` each part's arrays are dropped as they are copied (every part is left with no
        episodes), so that the peak memory is about one copy of the frames plus the largest part, not
        two copies: what lets a stream of millions of frames be gathered on this machine."""
        parts = [p for p in parts if len(p)]
        if not parts:
            raise ValueError("no episodes to concatenate")
        offsets = np.cumsum([0] + [p.frames for p in parts[:-1]])
        joined = {}
        for name in Episodes.__dataclass_fields__:
            arrays = [getattr(p, name) for p in parts]
            if name == "start":
                arrays = [a + o for a, o in zip(arrays, offsets)]
            if release:
                for p in parts:
                    setattr(p, name, getattr(p, name)[:0].copy())
            joined[name] = _drain(arrays)
        return Episodes(**joined)

    def state(self) -> dict[str, np.ndarray]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def collect(split: Any, robots: int | None = None, houses: int = 32, seed: int = 0, noise: float = 0.0,
            learner: Any = None, beta: float = 1.0, progress: Any = None) -> Episodes:
    """Play every episode of ``split`` once among its companions and record it (see :class:`Episodes`).

    The oracle drives, except that with ``learner`` (an agent with ``reset`` / ``act``) each
    robot-episode is driven by the learner with probability ``1 - beta`` (DAgger); ``noise`` is the
    chance that a step of an oracle-driven robot-episode takes a uniformly random action instead (the
    label stays the oracle's; a learner's steps are never replaced, its memory reads its own actions).
    Every draw comes from ``seed``. ``progress`` (a tqdm bar or None) is advanced per finished episode.
    """
    from agents.imitation import bumped
    from envs.faces.batched import batched_env

    robots = int(split.robots if robots is None else robots)
    rounds = split.rounds(robots)
    env = batched_env(split, houses=max(1, min(houses, len(rounds))), robots=robots, seed=seed, mode="eval")
    labeller = OracleLabels(env)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 31_337]))
    B = env.num_envs
    obs, infos = env.reset(seed=seed)
    ids = np.asarray(infos["robot_id"]).astype(str)
    frames: list[list[tuple]] = [[] for _ in range(B)]
    tokens: list[np.ndarray | None] = [None] * B
    by_learner = np.zeros(B, dtype=bool)
    last_action = np.full(B, -1, dtype=np.int64)
    prev_sem = np.zeros_like(obs["semantic"])
    prev_dep = np.zeros_like(obs["depth"])
    sem_store = _Frames(obs["semantic"].shape[1:], obs["semantic"].dtype)
    dep_store = _Frames(obs["depth"].shape[1:], np.float16)
    lab_parts, prev_parts, bump_parts, stage_parts = [], [], [], []
    reached = env.engine.next_waypoint  # per slot: the waypoints its robot has reached
    lengths, toks, outcomes, episode_ids = [], [], [], []
    count = 0
    limit = (len(rounds) + 2) * (split.step_limit + 2) + 10
    for _ in range(limit):
        if env.done:
            break
        active = np.asarray(infos["active"], dtype=bool)
        start_now = np.asarray(infos["episode_start"], dtype=bool) & active
        for b in np.flatnonzero(start_now):
            frames[b] = []
            tokens[b] = obs["instruction"][b].copy()
            last_action[b] = -1
            by_learner[b] = learner is not None and rng.random() >= beta
        if learner is not None:
            starting = np.flatnonzero(start_now & by_learner)
            if starting.size:
                learner.reset({str(ids[b]): {"direction": str(infos["direction"][b]),
                                             "seed": episode_seed(seed, int(infos["episode_id"][b]))} for b in starting})
        labels = labeller.labels(infos)
        bump = bumped(prev_sem, prev_dep, obs["semantic"], obs["depth"], np.where(active, last_action, -1))
        actions = np.where(labels >= 0, labels, 0)
        driven = np.flatnonzero(active & by_learner)
        if driven.size:
            chosen = learner.act({str(ids[b]): {k: obs[k][b] for k in ("semantic", "depth", "instruction")}
                                  for b in driven})
            actions[driven] = [chosen[str(ids[b])] for b in driven]
        if noise > 0.0:  # the oracle's steps only: a learner's own actions are its memory's input
            flip = active & ~by_learner & (rng.random(B) < noise)
            actions[flip] = rng.integers(0, 3, size=int(flip.sum()))
        for b in np.flatnonzero(active):
            frames[b].append((obs["semantic"][b].copy(), obs["depth"][b].astype(np.float16), int(labels[b]),
                              int(last_action[b]), bool(bump[b]), int(reached[b])))
        prev_sem, prev_dep = obs["semantic"].copy(), obs["depth"].copy()
        last_action = np.where(active, actions, -1)
        obs, _, _, _, infos = env.step(actions)
        mask = np.asarray(infos["_final_info"], dtype=bool)
        for b in np.flatnonzero(mask):
            seq = frames[b]
            frames[b] = []
            if not seq:
                continue
            sem_store.extend(np.stack([f[0] for f in seq]))
            dep_store.extend(np.stack([f[1] for f in seq]))
            lab_parts.append(np.asarray([f[2] for f in seq], dtype=np.int8))
            prev_parts.append(np.asarray([f[3] for f in seq], dtype=np.int8))
            bump_parts.append(np.asarray([f[4] for f in seq], dtype=bool))
            stage_parts.append(np.asarray([f[5] for f in seq], dtype=np.int8))
            lengths.append(len(seq))
            toks.append(tokens[b])
            outcomes.append(str(infos["final_info"]["outcome"][b]))
            episode_ids.append(int(infos["final_info"]["episode_id"][b]))
            count += 1
            if progress is not None:
                progress.update(1)
    else:
        raise RuntimeError(f"collect: the env did not finish {len(rounds)} rounds within {limit} steps")
    env.close()
    if not lengths:
        raise ValueError(f"collect: split {split.name!r} gave no episodes")
    length = np.asarray(lengths, dtype=np.int64)
    return Episodes(
        semantic=sem_store.join(), depth=dep_store.join(), label=_drain(lab_parts),
        prev=_drain(prev_parts), bump=_drain(bump_parts), stage=_drain(stage_parts),
        start=np.concatenate([[0], np.cumsum(length)[:-1]]).astype(np.int64), length=length,
        tokens=np.stack(toks).astype(np.int64), outcome=np.asarray(outcomes), episode_id=np.asarray(episode_ids))


def shard_rounds(split: Any, shards: int) -> list[list[Any]]:
    """``split``'s rounds dealt to ``shards`` workers in turn (round ``i`` to shard ``i % shards``). Dealing
    by house instead, so that each worker renders only its own houses, measured slower (1.26 against
    1.64 x one process, ``bench imitate --workers 2``). A shard can be empty (fewer rounds than shards)."""
    rounds = split.rounds(split.robots)
    return [list(rounds[k::shards]) for k in range(shards)]


def collect_shard(split: Any, shard: int, shards: int, seed: int, noise: float = 0.0,
                  learner_state: tuple[dict[str, Any], dict[str, Any]] | None = None, beta: float = 1.0) -> Episodes:
    """:func:`collect` of shard ``shard`` of ``shards`` of ``split``'s rounds (:func:`shard_rounds`), seeded by
    ``(seed, shard)``: one worker's part of :func:`collect_sharded` (a module-level function, so that a
    worker process or a Ray task can import it). ``learner_state`` is the DAgger learner as ``(config
    dict, state dict)`` of a :class:`agents.imitation.RecurrentFollowNet`, or None."""
    from agents.imitation import ILConfig, RecurrentAgent, RecurrentFollowNet
    from envs.tasks.episodes import fixed_rounds

    rounds = shard_rounds(split, shards)[shard]
    learner = None
    if learner_state is not None:
        config, weights = learner_state
        model = RecurrentFollowNet(ILConfig.from_dict(config))
        model.load_state_dict(weights)
        learner = RecurrentAgent(model=model.eval())
    part_seed = int(np.random.SeedSequence([int(seed), int(shard), int(shards)]).generate_state(1)[0])
    return collect(fixed_rounds(split, rounds), seed=part_seed, noise=noise, learner=learner, beta=beta)


def collect_sharded(split: Any, shards: int, seed: int, noise: float = 0.0, learner: Any = None, beta: float = 1.0,
                    ray: str | None = None) -> Episodes:
    """:func:`collect` of ``split`` by ``shards`` workers (local processes, or Ray tasks with ``ray``), each
    playing the rounds dealt to it (:func:`shard_rounds`, :func:`collect_shard`), concatenated shard by
    shard.

    A round is played among the same companions wherever it runs, so with no noise and no learner each
    episode's frames are the ones :func:`collect` records (in another order); the draws (noise, who
    drives under DAgger) come from ``(seed, shard)``, so a run is reproducible for a given ``shards``.
    ``learner`` is a :class:`agents.imitation.RecurrentAgent` (its weights go to the workers).
    """
    from agents.grid import run_grid

    state = None
    if learner is not None:
        model = learner.model
        state = (model.config.to_dict(), {k: v.detach().clone() for k, v in model.state_dict().items()})
    parts = shard_rounds(split, shards)
    tasks = [(collect_shard, (split, k, shards, seed, noise, state, beta)) for k in range(shards) if parts[k]]
    return Episodes.concatenate(run_grid(tasks, jobs=shards, ray=ray), release=True)
