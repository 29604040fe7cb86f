"""PettingZoo environment: N robots share one house, each following its own direction.

(The table of splits below is generated from ``envs/data/splits.json`` when this module is imported.)
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils import wrappers
from pettingzoo.utils.conversions import parallel_to_aec_wrapper

from envs.faces.common import (
    RENDER_MODES,
    check_count,
    check_info_mode,
    check_seed,
    default_camera,
    numeric_info,
    option_index,
    render_house,
    reset_options,
    robot_observation_space,
)
from envs.faces.engine import NUM_ACTIONS, Engine, check_action, stats_dict
from envs.tasks.splits import resolve_split
from envs.world.catalog import ROOM_TYPES

_DOC = """PettingZoo environment: N robots share one house, each following its own direction.

``envs.parallel_env(split, robots=N)`` or ``pettingzoo.make("parallel", "FollowNet/<split>", robots=N)``
(after ``import envs``); ``envs.faces.parallel.env(split)`` / ``pettingzoo.make("aec", "FollowNet/<split>")``
for the AEC version.

| | |
|---|---|
| Import | ``from envs.faces.parallel import parallel_env`` |
| Actions | Discrete |
| Parallel API | Yes |
| Manual control | No |
| Agents | ``agents = ["robot_0", ..., "robot_{N-1}"]`` (N = ``robots``, default: the split's) |
| Agents count | N after ``reset()``; 1 to N after ``reset(options={"round": i})`` (a round may be short) |
| Action shape | ``()`` |
| Action values | ``Discrete(3)``: 0 turn left, 1 forward, 2 turn right |
| Observation shape | ``Dict(semantic: (H, W), depth: (H, W), instruction: (64,))``, H = W = 32 by default |
| Observation values | ``semantic`` uint8 class ids in [0, NUM_CLASSES - 1]; ``depth`` float32 metres in [0, camera.max_depth]; ``instruction`` int64 token ids in [0, vocabulary size - 1] |
| State shape | ``(rows, cols, 6)`` uint8 (largest house of the split) |

## Description

Robots live on a grid of nodes 1 m apart in a house (rooms, thin walls, doors, furniture). The
split's episodes are grouped into rounds (``split.rounds(N)``: up to N episodes of one house with
distinct start nodes, in split order); ``env.num_rounds`` is how many. ``reset()`` draws, from the
env's seeded generator, one of the *full* rounds only (N episodes; the longest rounds, should no
round of the split reach N), so every random reset has the same N agents, which vectorising
wrappers need (SuperSuit's vector env wants a fixed agent set). The price: an episode that falls in
a short round is never drawn, e.g. 8 of paper-novel-v0's 100 episodes with 4 robots (2 with its
default 2). ``reset(options={"round": i})`` plays round ``i``, full or short; ``for i in
range(env.num_rounds): env.reset(options={"round": i})`` plays every episode exactly once.
``round`` (an integer) is the only option: any other key (except ``options``, which PettingZoo's
``api_test`` passes to probe the signature: it is ignored), or a value that is not an integer in
range, raises ``ValueError``. Each robot follows its own natural-language direction. A robot whose
episode ends (terminated or truncated) leaves the house: it no longer blocks anyone nor appears in
views. What it does in ``agents`` is the ``finished`` argument's:

- ``finished="leave"`` (default): it leaves ``agents`` at the step its done flag is set, PettingZoo's
  own convention.
- ``finished="stay"``, for libraries that need a fixed agent set (SuperSuit's vector envs, TorchRL,
  Tianshou): it stays in ``agents`` until every robot of the round has finished, with a zero
  observation, reward 0.0, info ``{}`` (or its numeric info, ``active`` 0) and its actions ignored;
  the done flags of all robots are set together at the round's last step (each robot's own
  ``terminated`` / ``truncated``), and ``agents`` is then emptied. This is SuperSuit's
  ``black_death`` convention: PettingZoo's ``parallel_api_test`` wants a robot whose flag is set gone
  from ``agents``, so a robot that stays cannot carry its flag early; its ``active`` info (numeric
  mode) or ``env.finished(agent)`` says it has finished.

In either mode an action for a robot whose episode has ended is ignored, as PettingZoo's own
conversion wrappers ignore actions for agents that are done; a step after every robot has finished
returns empty dicts (SuperSuit's ``black_death`` makes such steps). ``reset(seed=s)`` is reproducible; an env never seeded starts from the
split's seed (no clock-based seeds).

## Observations

First-person, from cached static views with the other robots drawn in (class ``robot``):
``semantic`` [H, W] semantic class ids (``envs.world.catalog.SEMANTIC_CLASSES``), ``depth`` [H, W] z-depth
in metres, ``instruction`` [64] the direction's tokens (``envs.language``) padded with 0. Nothing
privileged (pose, house, waypoints) is in an observation.

## Infos

``info="full"`` (default): the robot's info at reset holds the direction text (``direction``),
``episode_id`` (its index in the split), ``split`` (the split's name), ``house`` and
``direction_id``; during the episode it is ``{}``, and at its end it holds ``episode_stats``
(episode_id, direction_id, start, waypoints, return, steps, bumps, reached, path, outcome). The
index is ``episode_id``, not ``episode``, in every face's infos: ``episode`` is where Gymnasium's
``RecordEpisodeStatistics`` wrappers put their statistics.

``info="numeric"``, for libraries that batch infos into arrays (TorchRL, Tianshou, RLlib): every
info of every step, reset included, has the same keys (``envs.faces.common.NUMERIC_INFO``) and numbers only:
``episode_id``, ``direction_index`` (the direction's index in ``split.directions``), ``active`` (1
while the robot's episode runs, 0 once it has finished), ``return``, ``steps``, ``bumps``,
``waypoints``, ``waypoints_reached`` and ``outcome`` (-1 while running; 0 none, 1 partial, 2 full).
The text and the whole record are then methods: ``env.direction_text(agent)`` and
``env.episode_stats(agent)`` (the ``episode_stats`` dict above, of the current or last episode).

``benchmark.evaluate`` gives an agent less: only the direction's text and an opaque per-episode
seed (the agent contract, ``agents/base.py``), never ``episode_id``, ``house``, ``split`` or
``direction_id``, which would lead to the episode's waypoints in the public split files (and under
its language controls to the true direction). Training code may use them; an agent meant for
evaluation must not rely on them.

## State (centralised training)

``state()`` is uint8 ``[rows, cols, 6]`` over the split's largest house (smaller houses padded with
zeros): 0 room type + 1 (0 outside), 1 walkable, 2 blocked-move bits (bit h: a forward move along
heading h is impossible), 3 robot index + 1 standing there (0 none), 4 that robot's heading + 1,
5 *privileged*: bit i set where robot i's next waypoint region lies (robots 0 to 7). Channel 5
reveals the waypoints: it is meant for a centralised critic, never for a policy.

## Actions

0 turn left 90 degrees, 1 move forward one node, 2 turn right 90 degrees. A forward move into a
wall, furniture, or a node another robot holds (and does not leave) or also claims this step is
refused (a bump); see ``envs.faces.engine``. Bad actions (outside {0, 1, 2}, non-integral floats, NaN,
bools), unknown robot ids and missing actions of robots whose episode runs raise ``ValueError``
naming the robot and the value; actions for robots whose episode has ended are ignored.

## Rewards

+0.05 for each intermediate waypoint, +1.0 for the final one, each paid once and in order. The
episode terminates at the final waypoint; it is truncated after the split's step limit (or
``max_cycles`` if smaller). The return is at most 1 + 0.05 x (waypoints - 1).

## Arguments

``parallel_env(split, robots=None, render_mode=None, max_cycles=None, camera=None, vocabulary=None,
finished="leave", info="full")``

- ``split``: a split name (table below) or an ``envs.tasks.episodes.Split``.
- ``robots``: robots per house (default: the split's ``robots``).
- ``render_mode``: ``"rgb_array"`` (top-down picture, ``envs.world.topdown``) or ``"human"`` (opens a
  matplotlib figure and redraws it at every step).
- ``max_cycles``: truncate episodes after this many steps (default: the split's step limit).
- ``camera``: an ``envs.world.render.Camera`` (default 32 x 32 pixels, 90 degrees, 1 m high).
- ``vocabulary``: an ``envs.language.Vocabulary`` (default: the shipped one).
- ``finished``: ``"leave"`` or ``"stay"``, what a finished robot does in ``agents`` (above).
- ``info``: ``"full"`` or ``"numeric"``, what the infos hold (above).

## Splits

{splits}

## Version history

- v0: initial release; ``finished`` and ``info`` added without changing the defaults' behaviour,
  except that an action for a robot whose episode has ended is ignored (it raised ``ValueError``).
"""

FINISHED_MODES = ("leave", "stay")


def _split_table() -> str:
    try:
        from envs.tasks.splits import list_splits, split_row

        rows = ["| Split | Role | Robots | Step limit | Description |", "|---|---|---|---|---|"]
        for name in list_splits():
            row = split_row(name)
            rows.append(f"| ``{name}`` | {row.get('role', '')} | {row.get('robots', 1)} | {row.get('step_limit', '')} | "
                        f"{row.get('description', '')} |")
        return "\n".join(rows)
    except Exception as error:  # the table is documentation only; never break the import for it
        return f"(split table unavailable: {error})"


__doc__ = _DOC.replace("{splits}", _split_table())

STATE_CHANNELS = ("room", "walkable", "blocked", "robot", "heading", "waypoint")


class FollowNetParallelEnv(ParallelEnv):
    """N robots in one house of a split; see the module docstring (the environment's page)."""

    metadata = {"name": "follownet_v0", "render_modes": RENDER_MODES, "render_fps": 4, "is_parallelizable": True}

    def __init__(self, split: Any, robots: int | None = None, render_mode: str | None = None,
                 max_cycles: int | None = None, camera: Any = None, vocabulary: Any = None,
                 finished: str = "leave", info: str = "full") -> None:
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be one of {RENDER_MODES} or None, got {render_mode!r}")
        if finished not in FINISHED_MODES:
            raise ValueError(f"finished must be one of {FINISHED_MODES}, got {finished!r}")
        self.finished_mode, self.info_mode = finished, check_info_mode("parallel_env", info)
        self.split = resolve_split(split)
        N = check_count("parallel_env", "robots", self.split.robots if robots is None else robots)
        self.camera = default_camera(camera)
        limit = self.split.step_limit if max_cycles is None else \
            min(self.split.step_limit, check_count("parallel_env", "max_cycles", max_cycles))
        self.max_cycles = limit
        self.engine = Engine.from_split(self.split, 1, N, step_limit=limit, camera=self.camera, vocabulary=vocabulary)
        self.render_mode = render_mode
        self.possible_agents = [f"robot_{i}" for i in range(N)]
        self.agents: list[str] = []
        self._index = {name: i for i, name in enumerate(self.possible_agents)}
        obs_space = robot_observation_space(self.camera, len(self.engine.vocabulary), self.engine.max_tokens)
        # one space object per robot, built once: PettingZoo requires the same object at every call
        self.observation_spaces = {a: obs_space if i == 0 else _copy_space(obs_space) for i, a in enumerate(self.possible_agents)}
        self.action_spaces = {a: spaces.Discrete(NUM_ACTIONS) for a in self.possible_agents}
        self._rounds = self.split.rounds(N)
        longest = max(len(r) for r in self._rounds)
        self._full_rounds = [i for i, r in enumerate(self._rounds) if len(r) == longest]
        self._ep_pos = {ep.index: ep for ep in self.split.episodes}
        self._rng: np.random.Generator | None = None
        self._figure = None
        self._static_state = self._build_static_state()
        self.state_space = spaces.Box(0, self._state_high, self._static_state.shape, dtype=np.uint8)
        self._episode_infos: dict[str, dict[str, Any]] = {}

    @property
    def num_rounds(self) -> int:
        """How many rounds the split has for this env's N robots (``len(split.rounds(N))``), full and short:
        ``reset(options={"round": i})`` for ``i`` in ``range(num_rounds)`` plays every episode once."""
        return len(self._rounds)

    # ------------------------------------------------------------------------ spaces
    def observation_space(self, agent: str) -> spaces.Space:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        return self.action_spaces[agent]

    # ------------------------------------------------------------------------ state
    def _build_static_state(self) -> np.ndarray:
        houses = self.engine.houses
        rows = max(h.grid_shape[0] for h in houses)
        cols = max(h.grid_shape[1] for h in houses)
        self._state_high = np.zeros((rows, cols, len(STATE_CHANNELS)), dtype=np.uint8)
        self._state_high[..., :] = np.array([len(ROOM_TYPES), 1, 15, len(self.possible_agents), 4, 255], dtype=np.uint8)
        self._house_state = []
        for house in houses:
            r, c = house.grid_shape
            layer = np.zeros((rows, cols, 3), dtype=np.uint8)
            types = np.asarray([ROOM_TYPES.index(room.type) + 1 for room in house.rooms], dtype=np.uint8)
            rm = house.room_map
            layer[:r, :c, 0] = np.where(rm >= 0, types[np.maximum(rm, 0)], 0)
            layer[:r, :c, 1] = house.walkable
            layer[:r, :c, 2] = (house.blocked.astype(np.uint8) << np.arange(4, dtype=np.uint8)).sum(axis=2)
            self._house_state.append(layer)
        return np.zeros((rows, cols, len(STATE_CHANNELS)), dtype=np.uint8)

    def state(self) -> np.ndarray:
        """The global top-down state (see the module docstring; channel 5 is privileged)."""
        e = self.engine
        h = int(e.slot_house[0])
        out = self._static_state.copy()
        out[..., :3] = self._house_state[h]
        for i in np.nonzero(e.active[: e.robots])[0]:
            r, c, hd = (int(x) for x in e.pose[i])
            out[r, c, 3] = i + 1
            out[r, c, 4] = hd + 1
            if i < 8:
                d = int(e.direction[i])
                j = int(e.next_waypoint[i])
                for (wr, wc) in e.directions[d].steps[j].region:
                    out[wr, wc, 5] |= np.uint8(1 << i)
        return out

    # ------------------------------------------------------------------------ API
    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        # PettingZoo's api_test / parallel_api_test probe the signature with options={"options": 1}: that key
        # alone is ignored, so the env passes PettingZoo's own checks; every other unknown key is an error,
        # raised before the generator is reseeded
        options = reset_options("FollowNetParallelEnv", options, ("round",), ignored=("options",))
        index = None
        if "round" in options:
            index = option_index("FollowNetParallelEnv", "round", options["round"], len(self._rounds),
                                 f"split {self.split.name!r} has {len(self._rounds)} rounds of up to "
                                 f"{len(self.possible_agents)} robots")
        seed = check_seed("FollowNetParallelEnv.reset()", seed)
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        elif self._rng is None:
            self._rng = np.random.default_rng(self.split.seed)
        if index is None:
            index = self._full_rounds[int(self._rng.integers(len(self._full_rounds)))]
        rnd = self._rounds[index]
        e = self.engine
        e.stop(np.arange(e.num_robots))
        e.set_house(0, e.house_index[rnd[0].house])
        n = len(rnd)
        e.start(np.arange(n), [e.direction_index[ep.direction] for ep in rnd], [ep.start for ep in rnd],
                [ep.index for ep in rnd])
        self.round = index
        self.agents = self.possible_agents[:n]
        if self.info_mode == "numeric":
            infos = {a: self._numeric_info(a) for a in self.agents}
        else:
            infos = {
                a: {"direction": self.split.directions[ep.direction].text, "direction_id": ep.direction,
                    "episode_id": ep.index, "house": ep.house, "split": self.split.name}
                for a, ep in zip(self.agents, rnd)
            }
        if self.render_mode == "human":
            self.render()
        return self._observations(self.agents), infos

    def _observations(self, agents: list[str]) -> dict[str, dict[str, np.ndarray]]:
        # all N robots in one gather (the engine's precomputed pair path), then the rows wanted
        out = self.engine.observe(include_inactive=True)
        sem, dep, ins = out["semantic"], out["depth"], out["instruction"]
        index = self._index
        return {a: {"semantic": sem[index[a]], "depth": dep[index[a]], "instruction": ins[index[a]]} for a in agents}

    def finished(self, agent: str) -> bool:
        """Whether ``agent``'s episode has ended (it may still be in ``agents`` with ``finished="stay"``)."""
        return not bool(self.engine.active[self._index[agent]])

    def direction_text(self, agent: str) -> str:
        """The text of the direction ``agent`` follows (its info at reset in ``info="full"`` mode)."""
        return self.engine.directions[self._played(agent)].text

    def episode_stats(self, agent: str) -> dict[str, Any]:
        """``agent``'s current or last episode as the ``episode_stats`` dict of ``info="full"`` mode."""
        self._played(agent)
        return dict(stats_dict(self.engine.stats(self._index[agent])))

    def _played(self, agent: str) -> int:
        if agent not in self._index:
            raise ValueError(f"unknown robot id {agent!r}; robots are {self.possible_agents}")
        d = int(self.engine.direction[self._index[agent]])
        if d < 0:
            raise ValueError(f"{agent} has not played an episode yet: call reset()")
        return d

    def _numeric_info(self, agent: str) -> dict[str, int | float]:
        return numeric_info(self.engine, self._index[agent])

    def step(self, actions: dict[str, Any]):
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict robot id -> action, got {type(actions).__name__} {actions!r}")
        e = self.engine
        act = np.zeros(e.num_robots, dtype=np.int64)
        running = {a for a in self.agents if e.active[self._index[a]]}
        for agent, value in actions.items():
            if agent not in self._index:
                raise ValueError(f"unknown robot id {agent!r} (action {value!r}); robots are {self.possible_agents}")
            if agent in running:  # an action for a robot whose episode ended is ignored (PettingZoo's wrappers do so)
                act[self._index[agent]] = check_action(agent, value)
        missing = [a for a in self.agents if a in running and a not in actions]
        if missing:
            raise ValueError(f"missing action for {', '.join(missing)} (every robot whose episode runs acts each step)")
        acting = list(self.agents)
        reward, term, trunc = e.step(act)
        obs = self._observations(acting)
        rewards, terms, truncs, infos = {}, {}, {}, {}
        for a in acting:
            i = self._index[a]
            ended = a in running and bool(term[i] or trunc[i])
            rewards[a] = float(reward[i])  # 0 for a robot that had finished (the engine's rule)
            terms[a] = bool(e.terminated[i])  # its episode's flags, set this step or at its end
            truncs[a] = bool(e.truncated[i])
            if self.info_mode == "numeric":
                infos[a] = self._numeric_info(a)
            else:
                infos[a] = {"episode_stats": dict(stats_dict(e.stats(i)))} if ended else {}
        if self.finished_mode == "stay":
            for a in acting:
                if a not in running:
                    obs[a] = {key: np.zeros_like(value) for key, value in obs[a].items()}
            if any(e.active[self._index[a]] for a in acting):  # the flags wait for the round's last robot
                terms = dict.fromkeys(acting, False)
                truncs = dict.fromkeys(acting, False)
                self.agents = acting
            else:
                self.agents = []
        else:
            self.agents = [a for a in acting if not (terms[a] or truncs[a])]
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terms, truncs, infos

    def render(self):
        if self.render_mode is None:
            import gymnasium

            gymnasium.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        image, self._figure = render_house(self.engine, 0, np.arange(self.engine.robots), self.render_mode, self._figure)
        return image

    def close(self) -> None:
        if self._figure is not None:
            import matplotlib.pyplot as plt

            plt.close(self._figure)
            self._figure = None

    def __str__(self) -> str:
        return f"follownet_v0({self.split.name})"


def _copy_space(space: spaces.Dict) -> spaces.Dict:
    return spaces.Dict({k: spaces.Box(s.low, s.high, s.shape, dtype=s.dtype) for k, s in space.items()})


def parallel_env(split: Any, robots: int | None = None, render_mode: str | None = None, max_cycles: int | None = None,
                 camera: Any = None, **options: Any) -> FollowNetParallelEnv:
    """The PettingZoo ParallelEnv of ``split``; ``options``: ``vocabulary``, ``finished``, ``info``. See the
    module docstring."""
    known = ["finished", "info", "vocabulary"]
    unknown = set(options) - set(known)
    if unknown:
        raise TypeError(f"parallel_env() got unknown options {sorted(unknown)}; known: {known}")
    return FollowNetParallelEnv(split, robots=robots, render_mode=render_mode, max_cycles=max_cycles, camera=camera, **options)


def raw_env(split: Any, **kwargs: Any) -> parallel_to_aec_wrapper:
    """The AEC version (``parallel_to_aec``), without wrappers."""
    return parallel_to_aec_wrapper(parallel_env(split, **kwargs))


def env(split: Any, **kwargs: Any):
    """The AEC version with PettingZoo's standard wrappers (out-of-bounds assertion, order enforcing)."""
    aec = raw_env(split, **kwargs)
    aec = wrappers.AssertOutOfBoundsWrapper(aec)
    return wrappers.OrderEnforcingWrapper(aec)

