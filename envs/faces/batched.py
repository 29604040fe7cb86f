"""Batched environment: a ``gymnasium.vector.VectorEnv`` over K houses x N robots (the trainer's and the
evaluator's environment). This docstring is its contract; ``docs/environments.md`` compares the faces.

```python
env = envs.batched_env(split, houses=K, robots=N, seed=0, mode="train" | "eval", camera=None)
obs, infos = env.reset()
#   obs: {"semantic": uint8 [B, H, W], "depth": float32 [B, H, W], "instruction": int64 [B, L]}, B = K * N
obs, reward, terminated, truncated, infos = env.step(actions)   # int64 [B]
```

Slot ``b = k * N + i`` is robot ``i`` of house slot ``k``. Autoreset is ``SAME_STEP``
(``metadata["autoreset_mode"]``): when an episode ends, ``obs[b]`` is already the first observation
of the slot's next episode (or blank when the slot goes idle) and ``infos["final_obs"]`` /
``infos["final_info"]`` (valid where ``infos["_final_obs"]`` / ``infos["_final_info"]``) hold the
last observation and the episode's record. These four keys are in every step's infos (masks all
False when no episode ended), so consumers never need a key test. ``infos["final_obs"]`` is a dict of
batched arrays laid out as ``obs`` (key first, then slot), not the object array of per-env
observations that Gymnasium's ``SyncVectorEnv`` gives: slot ``b``'s last view is
``infos["final_obs"]["depth"][b]`` (``infos["final_obs"][b]`` is a ``KeyError``); ``final_info`` is,
as in Gymnasium, a dict of arrays (``infos["final_info"]["return"][b]``).

``reset`` takes no options (a key raises ``ValueError``), not even Gymnasium's ``reset_mask``: slots
restart themselves in the step their episode ends, so a partial reset is not offered. ``step``
takes an int array [K * N] in slot order (``infos["robot_id"]``), not a PettingZoo dict.

``infos`` (per-slot arrays [B]): ``active`` bool (the slot holds a robot in an episode; actions of
inactive slots are ignored), ``episode_start`` bool (this obs is the first of an episode),
``episode_id`` int64 (the split episode index, -1 when idle), ``robot_id`` str (``"h{k}/robot_{i}"``),
``direction`` object (the current episode's direction text), ``split`` str (the split's name);
``infos["final_info"]`` holds ``episode_id`` int64, ``return`` float64, ``steps`` and ``bumps`` int64,
``outcome`` object (``"full"``, ``"partial"``, ``"none"``), ``reached`` object (per waypoint the step
it was reached at, or None) and ``path`` object (an int16 array [steps + 1, 3] of the ``[r, c, h]``
poses, start included; the caller's to keep: the env never writes it again). No key is ``episode``: that is
the default ``stats_key`` of ``gymnasium.wrappers.vector.RecordEpisodeStatistics``, which adds
``infos["episode"]`` (``r``, ``l``, ``t``) and refuses infos that already hold it.

``info="numeric"``, for libraries that stack infos (TorchRL's ``GymWrapper``, Tianshou): the same
keys at every step, numbers only. ``infos`` holds ``active``, ``episode_start``, ``episode_id`` and
``direction_index`` (the direction's index in ``split.directions``, -1 when idle; its text is
``env.direction_text(b)``); ``infos["final_info"]`` holds ``episode_id``, ``return``, ``steps``,
``bumps``, ``waypoints``, ``waypoints_reached`` and ``outcome`` (0 none, 1 partial, 2 full; -1 where
no episode ended), with no per-pose path.

Idle slots. A slot is idle (``infos["active"]`` False) when it holds no episode: in eval mode the
unfilled slots of a short round, a robot whose episode ended before its round's companions (its house
slot takes the next round only when all its robots are done), and every slot once the rounds run out;
in train mode a robot waiting for a free start. An idle slot's action is ignored and its step returns
reward 0, ``terminated`` and ``truncated`` False. A generic episode-statistics wrapper therefore
counts an idle slot's steps into the slot's next episode: its recorded return (``r``) is still right,
its length (``l``) and time (``t``) are too large. The true per-episode figures are in
``infos["final_info"]`` (``steps``, ``return``, ...) at the step the episode ends.

``mode="train"``: house slot ``k`` holds house ``perm[k % H]`` of the split's ``H`` houses (``perm``
drawn from the generator at each reset); each robot plays episodes of its house sampled from the
env's generator, forever, restarting at once from a start node no robot holds (if every start of
the house is taken, the robot waits idle and tries again the next step). ``mode="eval"``: house
slots take ``split.rounds(robots)`` in order, each episode is played exactly once, ``env.done`` is
True when all rounds are finished.

Observations are fresh arrays at every call (safe to keep); pass ``copy=False`` to get views of
the env's own buffers instead, overwritten by the next step (faster; copy what you keep).

Randomness: one generator, seeded with ``seed`` (``seed=None``: the split's seed, never the clock) and
reseeded by ``reset(seed=s)``; ``env.np_random_seed`` is the seed in use. Assigning ``env.np_random =
rng`` replaces it for every later draw (train mode's house permutation and episode sampling; eval
mode draws nothing) and sets ``np_random_seed`` to -1, as Gymnasium does.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Mapping
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from envs.faces.common import (
    OUTCOME_CODE,
    check_count,
    check_info_mode,
    check_seed,
    default_camera,
    reset_options,
    robot_observation_space,
)
from envs.faces.engine import NUM_ACTIONS, Engine, check_action_array
from envs.tasks.splits import resolve_split

MODES = ("train", "eval")
_START_TRIES = 16
_OUTCOME_NAMES = np.asarray(sorted(OUTCOME_CODE, key=OUTCOME_CODE.get), dtype=object)  # code -> "none" | ...
RESET_MASK_REFUSAL = (
    "autoreset is SAME_STEP (metadata['autoreset_mode']): in the step a slot's episode ends, the slot starts "
    "its next episode (train mode) or goes idle until its house slot takes the next round (eval mode, every "
    "episode played once), so no slot ever waits to be reset and a partial reset is not offered; "
    "reset() without options restarts every slot")
"""Why ``reset(options={"reset_mask": ...})`` is refused (the ``ValueError``'s reason)."""


def _refcounts(arrays: dict[str, np.ndarray]) -> list[int]:
    return [sys.getrefcount(value) for value in arrays.values()]


class _BufferPool:
    """Observation arrays recycled once nobody else holds them (CPython reference counts).

    Fresh 20 MB arrays at every step cost page faults that are as slow as the gather itself; an
    array the caller dropped (the usual ``obs = env.step(...)[0]`` loop) can be reused safely, and
    one the caller still holds (directly, through a view, a dict or ``torch.from_numpy``) never is.
    ``zero_rows``: sets are kept zero except the rows the last user wrote (``final_obs``).
    """

    def __init__(self, factory: Callable[[], dict[str, np.ndarray]], size: int = 4, zeroed: bool = False) -> None:
        self._factory = factory
        self._size = size
        self._zeroed = zeroed
        self._sets: list[dict[str, np.ndarray]] = []
        self._dirty: list[np.ndarray | None] = []
        probe = factory()
        self._free = _refcounts(probe)  # what an unreferenced set in our list counts

    def get(self, dirty_rows: np.ndarray | None = None, reuse: bool = False) -> dict[str, np.ndarray]:
        """A set of arrays nobody else holds (``reuse``: the first set, held or not); ``dirty_rows``
        are the rows the caller will write."""
        for i, arrays in enumerate(self._sets):
            if reuse or _refcounts(arrays) == self._free:
                if self._zeroed and self._dirty[i] is not None and self._dirty[i].size:
                    for value in arrays.values():
                        value[self._dirty[i]] = 0
                self._dirty[i] = dirty_rows
                return arrays
        arrays = self._factory()
        if len(self._sets) < self._size:
            self._sets.append(arrays)
            self._dirty.append(dirty_rows)
        return arrays


class BatchedEnv(gymnasium.vector.VectorEnv):
    """K house slots x N robots of one split; see the module docstring (the contract)."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    @property
    def autoreset_mode(self) -> AutoresetMode:
        """``AutoresetMode.SAME_STEP``, as Gymnasium's own vector envs name theirs (TorchRL reads it)."""
        return self.metadata["autoreset_mode"]

    def __init__(self, split: Any, houses: int = 1, robots: int | None = None, seed: int | None = 0,
                 mode: str = "train", camera: Any = None, vocabulary: Any = None, copy: bool = True,
                 info: str = "full") -> None:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        self.info_mode = check_info_mode("batched_env", info)
        self.split = resolve_split(split)
        self.mode = mode
        self.camera = default_camera(camera)
        K = check_count("batched_env", "houses", houses)
        N = check_count("batched_env", "robots", self.split.robots if robots is None else robots)
        seed = check_seed("batched_env", seed)
        self.houses, self.robots = K, N
        self.num_envs = B = K * N
        self.copy = bool(copy)
        self.engine = e = Engine.from_split(self.split, K, N, camera=self.camera, vocabulary=vocabulary)
        self.single_observation_space = robot_observation_space(self.camera, len(e.vocabulary), e.max_tokens)
        self.single_action_space = spaces.Discrete(NUM_ACTIONS)
        self.observation_space = batch_space(self.single_observation_space, B)
        self.action_space = spaces.MultiDiscrete(np.full(B, NUM_ACTIONS))
        used = int(self.split.seed) if seed is None else seed  # seed=None: the split's seed, never the clock
        self._np_random = np.random.default_rng(used)  # Gymnasium's VectorEnv attribute names
        self._np_random_seed = used
        self.robot_ids = np.asarray([f"h{b // N}/robot_{b % N}" for b in range(B)])
        self._split_names = np.full(B, self.split.name)  # the faces' info["split"], per slot like robot_id
        for shared in (self.robot_ids, self._split_names):  # the same arrays in every step's infos: read-only
            shared.setflags(write=False)

        # episodes as arrays (engine indices)
        eps = self.split.episodes
        self._ep_dir = np.asarray([e.direction_index[ep.direction] for ep in eps], dtype=np.int64)
        self._ep_house = np.asarray([e.house_index[ep.house] for ep in eps], dtype=np.int64)
        self._ep_start = np.asarray([ep.start for ep in eps], dtype=np.int64).reshape(-1, 3)
        self._ep_id = np.asarray([ep.index for ep in eps], dtype=np.int64)
        self._ep_pos = {ep.index: i for i, ep in enumerate(eps)}
        self._dir_text = np.asarray([d.text for d in e.directions] + [""], dtype=object)
        self._wp = e.num_waypoints
        # train: episodes per house, flattened
        order = np.argsort(self._ep_house, kind="stable")
        counts = np.bincount(self._ep_house, minlength=len(e.houses))
        self._eph_flat = order
        self._eph_count = counts
        self._eph_first = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
        self._train_houses = np.nonzero(counts)[0]
        if mode == "train" and self._train_houses.size == 0:
            raise ValueError(f"split {self.split.name!r} has no episodes")
        # eval: rounds in order
        self.rounds = self.split.rounds(N) if mode == "eval" else []
        self._slot_dir = np.full(B, len(e.directions), dtype=np.int64)  # index into _dir_text ("" when idle)
        self._pending = np.zeros(B, dtype=bool)  # train: waiting for a free start
        self._ready = False
        self._next_round = 0
        self._slot_round = np.full(K, -1, dtype=np.int64)
        self.rounds_played = 0
        self._obs_pool = _BufferPool(lambda: self._empty(np.empty), size=4 if self.copy else 1)
        self._final_pool = _BufferPool(lambda: self._empty(np.zeros), size=4 if self.copy else 1, zeroed=True)

    def _empty(self, make: Callable[..., np.ndarray]) -> dict[str, np.ndarray]:
        return {key: make(space.shape, dtype=space.dtype) for key, space in self.observation_space.items()}

    # ---------------------------------------------------------------------------- properties
    @property
    def done(self) -> bool:
        """Eval mode: every round has been played to its end. Train mode: always False."""
        if self.mode != "eval":
            return False
        return self._ready and self._next_round >= len(self.rounds) and not self.engine.active.any()

    @property
    def np_random(self) -> np.random.Generator:
        """The generator of every draw: train mode's house permutation at each reset and the episode (and
        start) of every robot at reset and autoreset. Eval mode draws nothing from it (rounds are in order)."""
        return self._np_random

    @np_random.setter
    def np_random(self, value: np.random.Generator) -> None:
        """Replace the generator: every later draw (see the getter) comes from ``value``, including the next
        reset's unless it passes a seed. ``np_random_seed`` becomes -1 (unknown), as in Gymnasium."""
        if not isinstance(value, np.random.Generator):
            raise TypeError(f"BatchedEnv.np_random must be a numpy.random.Generator, got {type(value).__name__} {value!r}")
        self._np_random = value
        self._np_random_seed = -1

    @property
    def np_random_seed(self) -> int:
        """The seed of ``np_random``: the constructor's ``seed`` (the split's seed for ``seed=None``), the
        last ``reset(seed=s)``, or -1 once a generator was assigned to ``np_random``."""
        return self._np_random_seed

    # ---------------------------------------------------------------------------- episodes
    def _start(self, robots: np.ndarray, episodes: np.ndarray) -> None:
        """Start split episodes (positions in ``split.episodes``) on robot slots."""
        if robots.size == 0:
            return
        self.engine.start(robots, self._ep_dir[episodes], self._ep_start[episodes], self._ep_id[episodes])
        self._slot_dir[robots] = self._ep_dir[episodes]
        self._started[robots] = True

    def _sample_starts(self, robots: np.ndarray) -> None:
        """Train mode: start a sampled episode of its house on each robot slot, from a free start."""
        e = self.engine
        todo = robots
        for _ in range(_START_TRIES):
            if todo.size == 0:
                break
            h = e.slot_house[todo // self.robots]
            pick = self._np_random.integers(0, self._eph_count[h])
            ep = self._eph_flat[self._eph_first[h] + pick]
            keys, free = e.start_keys(todo, self._ep_start[ep, :2])
            # one robot per key among those starting now: the first in slot order
            _, first = np.unique(keys, return_index=True)
            unique = np.zeros(todo.size, dtype=bool)
            unique[first] = True
            ok = free & unique
            self._start(todo[ok], ep[ok])
            todo = todo[~ok]
        self._pending[:] = False
        self._pending[todo] = True

    def _fill_idle_slots(self) -> None:
        """Eval mode: every house slot whose robots are all done takes the next unplayed round."""
        e = self.engine
        idle = ~e.active.reshape(self.houses, self.robots).any(axis=1)
        for k in np.nonzero(idle)[0]:
            if self._slot_round[k] >= 0:
                self.rounds_played += 1
                self._slot_round[k] = -1
            if self._next_round >= len(self.rounds):
                continue
            rnd = self.rounds[self._next_round]
            self._slot_round[k] = self._next_round
            self._next_round += 1
            e.set_house(int(k), e.house_index[rnd[0].house])
            robots = k * self.robots + np.arange(len(rnd))
            self._start(robots, np.asarray([self._ep_pos[ep.index] for ep in rnd], dtype=np.int64))

    # ---------------------------------------------------------------------------- API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start over, every slot: train mode samples fresh episodes, eval mode restarts the rounds from
        the first. There are no options (``ValueError`` naming any key given), and in particular no
        partial reset (Gymnasium's ``options["reset_mask"]``): see :data:`RESET_MASK_REFUSAL`."""
        reset_options("BatchedEnv", options, (), refused={"reset_mask": RESET_MASK_REFUSAL})
        seed = check_seed("BatchedEnv.reset()", seed)
        if seed is not None:
            self._np_random = np.random.default_rng(seed)
            self._np_random_seed = seed
        e = self.engine
        e.stop(np.arange(self.num_envs))
        self._slot_dir[:] = len(e.directions)
        self._started = np.zeros(self.num_envs, dtype=bool)
        self._pending[:] = False
        if self.mode == "train":
            perm = self._np_random.permutation(self._train_houses)
            for k in range(self.houses):
                e.set_house(k, int(perm[k % perm.size]))
            self._sample_starts(np.arange(self.num_envs))
        else:
            self._next_round = 0
            self._slot_round[:] = -1
            self.rounds_played = 0
            self._fill_idle_slots()
        self._ready = True
        return self._observe(), self._infos()

    def step(self, actions: Any):
        if not self._ready:
            raise ValueError("step() before reset(): call reset() first")
        if isinstance(actions, Mapping):
            keys = ", ".join(repr(key) for key in list(actions)[:3]) + (", ..." if len(actions) > 3 else "")
            raise ValueError(f"actions must be an int array [{self.num_envs}] in slot order (slot b is robot "
                             f"infos['robot_id'][b]: slot 0 is {str(self.robot_ids[0])!r}), not a dict robot id -> "
                             f"action as the PettingZoo face takes; got a {type(actions).__name__} with keys {keys}")
        e = self.engine
        act = check_action_array(actions, self.num_envs, active=e.active, names=self.robot_ids)
        reward, term, trunc = e.step(act)
        self._started = np.zeros(self.num_envs, dtype=bool)
        ended = np.nonzero(term | trunc)[0]
        extra = self._final(ended)
        if ended.size:
            self._slot_dir[ended] = len(e.directions)
        if self.mode == "train":
            retry = np.nonzero(self._pending)[0]
            todo = np.concatenate([retry, ended]) if retry.size else ended
            if todo.size:
                self._sample_starts(np.sort(todo))
        elif ended.size:
            self._fill_idle_slots()
        obs = self._observe()
        infos = self._infos()
        infos.update(extra)
        return obs, reward, term, trunc, infos

    def _observe(self) -> dict[str, np.ndarray]:
        return dict(self.engine.observe(out=self._obs_pool.get(reuse=not self.copy)))

    def direction_text(self, b: int) -> str:
        """The text of the direction slot ``b`` follows now ("" when idle): ``infos["direction"][b]`` of
        ``info="full"`` mode."""
        return str(self._dir_text[self._slot_dir[int(b)]])

    def _infos(self) -> dict[str, Any]:
        e = self.engine
        active = e.active.copy()
        if self.info_mode == "numeric":
            index = np.where(active, self._slot_dir, -1)
            return {"active": active, "episode_start": self._started.copy(),
                    "episode_id": np.where(active, e.episode, -1), "direction_index": index}
        return {
            "active": active,
            "episode_start": self._started.copy(),
            "episode_id": np.where(active, e.episode, -1),
            "robot_id": self.robot_ids,
            "direction": self._dir_text[self._slot_dir],
            "split": self._split_names,
        }

    def _final(self, ended: np.ndarray) -> dict[str, Any]:
        """``final_obs`` / ``final_info`` (full-batch arrays valid at ``ended``) for the episodes that ended."""
        e = self.engine
        B = self.num_envs
        final_obs = dict(self._final_pool.get(ended, reuse=not self.copy))
        if ended.size:
            last = e.observe(ended, include_inactive=True)
            for key, value in last.items():
                final_obs[key][ended] = value
        mask = np.zeros(B, dtype=bool)
        mask[ended] = True
        episode = np.full(B, -1, dtype=np.int64)
        episode[ended] = e.episode[ended]
        ret = np.zeros(B, dtype=np.float64)
        ret[ended] = e.ret[ended]
        steps = np.zeros(B, dtype=np.int64)
        steps[ended] = e.steps[ended]
        bumps = np.zeros(B, dtype=np.int64)
        bumps[ended] = e.bumps[ended]
        # the records of the episodes that ended, as arrays over them (no Python work per pose)
        nw = self._wp[e.direction[ended]]
        reached_at = e.reached[ended]  # [E, max waypoints], -1 where not reached
        hit = ((reached_at >= 0) & (np.arange(reached_at.shape[1]) < nw[:, None])).sum(axis=1)
        # engine.outcome_of's rule, over the ended episodes at once
        code = np.where(hit >= nw, OUTCOME_CODE["full"], np.where(hit > 0, OUTCOME_CODE["partial"], OUTCOME_CODE["none"]))
        if self.info_mode == "numeric":
            waypoints = np.zeros(B, dtype=np.int64)
            waypoints[ended] = nw
            reached_count = np.zeros(B, dtype=np.int64)
            reached_count[ended] = hit
            outcome_code = np.full(B, -1, dtype=np.int64)
            outcome_code[ended] = code
            final_info = {"episode_id": episode, "return": ret, "steps": steps, "bumps": bumps,
                          "waypoints": waypoints, "waypoints_reached": reached_count, "outcome": outcome_code}
            return {"final_obs": final_obs, "_final_obs": mask, "final_info": final_info, "_final_info": mask.copy()}
        outcome = np.full(B, None, dtype=object)
        reached = np.full(B, None, dtype=object)
        path = np.full(B, None, dtype=object)
        if ended.size:
            outcome[ended] = _OUTCOME_NAMES[code]
            poses = e.path[ended, : int(steps[ended].max()) + 1]  # one copy; each record is a view of it
            for i, (b, n, row, length) in enumerate(zip(ended.tolist(), nw.tolist(), reached_at.tolist(),
                                                        (steps[ended] + 1).tolist())):
                reached[b] = [x if x >= 0 else None for x in row[:n]]
                path[b] = poses[i, :length]
        final_info = {"episode_id": episode, "return": ret, "steps": steps, "bumps": bumps, "outcome": outcome,
                      "reached": reached, "path": path}
        return {"final_obs": final_obs, "_final_obs": mask, "final_info": final_info, "_final_info": mask.copy()}

    def close(self, **kwargs: Any) -> None:
        self.closed = True


def batched_env(split: Any, houses: int = 1, robots: int | None = None, seed: int | None = 0,
                mode: str = "train", camera: Any = None, **kwargs: Any) -> BatchedEnv:
    """The batched environment of ``split`` (name or Split); see the module docstring (the contract)."""
    return BatchedEnv(split, houses=houses, robots=robots, seed=seed, mode=mode, camera=camera, **kwargs)
