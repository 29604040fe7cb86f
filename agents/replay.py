"""The DQN trainer's replay buffer: compact storage of the robots' transitions, n-step returns, sampling.

- **Storage**: what the env returned, compactly: semantic uint8, depth float16, the direction as an
  index into a table of the distinct token rows seen, action, reward, terminated. The next
  observation of a transition is the observation of the same robot's next transition (stored once),
  or, when the episode was truncated or cut, an entry of a small ring of final observations.
- **Sampling**: uniform over the transitions whose next observation is known; :meth:`ReplayBuffer.gather`
  turns the drawn records into the tensors of one update (n-step returns along each robot's own
  records, directions as distinct rows plus an inverse index).
- **Saving**: :meth:`ReplayBuffer.state` stores each distinct view once (a full buffer of the paper
  houses: about 1 MB compressed instead of 340 MB raw), and :meth:`ReplayBuffer.load_state` restores
  every array exactly.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import torch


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
    VIEW_INDEX: ClassVar[dict[str, tuple[str, str]]] = {"view": ("semantic", "depth"),
                                                         "f_view": ("f_semantic", "f_depth")}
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
