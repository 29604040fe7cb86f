"""Gymnasium environment: one robot alone in a house, following one direction per episode.

``gymnasium.make("FollowNet/<split>")`` (after ``import envs``) builds :class:`FollowNetEnv` for a
split of the table (``envs.tasks.splits.list_splits()``). Each ``reset`` draws one of the split's
episodes from the env's generator (``reset(seed=s)`` is reproducible; an unseeded env starts from
the split's seed, never from the clock), or plays ``options={"episode": i}`` (an integer index into
``split.episodes``; ``episode`` is the only option: another key raises ``ValueError``). With
``render_mode="human"`` the window is redrawn at every ``reset`` and ``step``.

Observation (``Dict``): ``semantic`` uint8 [H, W] class ids (``envs.world.catalog.SEMANTIC_CLASSES``),
``depth`` float32 [H, W] metres in [0, camera.max_depth], ``instruction`` int64 [64] token ids of the
shipped vocabulary padded with 0. Nothing privileged. Actions ``Discrete(3)``: 0 turn left,
1 forward, 2 turn right. Reward +0.05 per intermediate waypoint, +1.0 at the final one (terminates);
truncated at the split's step limit. ``info`` at reset: ``direction`` (text), ``episode_id`` (split
index), ``split`` (the split's name), ``house``, ``direction_id``; at the end of an episode also
``episode_stats`` (episode_id, return, steps, bumps, reached, path, outcome). No info holds the key
``episode``: Gymnasium's ``RecordEpisodeStatistics`` wrappers (``stats_key="episode"``) add their
own there, and refuse an info that already has it. ``gymnasium.make(id, info="numeric")`` gives
instead, at reset and every step, the same keys with numbers only (``envs.faces.common.NUMERIC_INFO``:
episode_id, direction_index, active, return, steps, bumps, waypoints, waypoints_reached, outcome),
for libraries that batch infos into arrays; the text and the record are then
``env.unwrapped.direction_text()`` and ``env.unwrapped.episode_stats()``.

``benchmark.evaluate`` gives an agent only the direction's text and an opaque per-episode seed (the
agent contract, ``agents/base.py``): training code may use ``episode_id``, ``house``, ``split`` and
``direction_id``, an agent meant for evaluation must not rely on them.

Step limit: the split fixes it, and each id is registered with it (``gymnasium.make(id).spec.max_episode_steps``
is the split's ``step_limit``). ``gymnasium.make(id, step_limit=n)`` truncates inside the env after
``min(n, split.step_limit)`` steps, with ``episode_stats``. ``gymnasium.make(id, max_episode_steps=n)``
is Gymnasium's own :class:`gymnasium.wrappers.TimeLimit` (``make`` consumes the argument, the env never
sees it): a smaller ``n`` truncates from outside the env, without ``episode_stats``; a larger ``n``
changes nothing, the env still truncates at the split's step limit.

Seeding: the generator is seeded with the split's seed when the env is built, so reading ``np_random``
or ``np_random_seed`` before the first reset never seeds it from OS entropy; ``reset(seed=s)`` reseeds it.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding

from envs.faces.common import (
    RENDER_MODES,
    check_count,
    check_info_mode,
    default_camera,
    numeric_info,
    option_index,
    render_house,
    reset_options,
    robot_observation_space,
)
from envs.faces.engine import NUM_ACTIONS, Engine, check_action, stats_dict
from envs.tasks.splits import resolve_split


class FollowNetEnv(gymnasium.Env):
    """One robot alone in a house of ``split`` (a name or a Split); see the module docstring.

    ``step_limit``: truncate episodes after this many steps (default and maximum: the split's step
    limit). The generator starts seeded with ``split.seed`` (``np_random_seed`` is that seed) until
    ``reset(seed=s)`` reseeds it.
    """

    metadata = {"render_modes": RENDER_MODES, "render_fps": 4}

    def __init__(self, split: Any, render_mode: str | None = None, camera: Any = None,
                 vocabulary: Any = None, step_limit: int | None = None, info: str = "full") -> None:
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be one of {RENDER_MODES} or None, got {render_mode!r}")
        self.split = resolve_split(split)
        self.info_mode = check_info_mode("FollowNetEnv", info)
        self.camera = default_camera(camera)
        limit = self.split.step_limit if step_limit is None else \
            min(self.split.step_limit, check_count("FollowNetEnv", "step_limit", step_limit))
        self.engine = Engine.from_split(self.split, 1, 1, step_limit=limit, camera=self.camera, vocabulary=vocabulary)
        self.render_mode = render_mode
        self.observation_space = robot_observation_space(self.camera, len(self.engine.vocabulary), self.engine.max_tokens)
        self.action_space = spaces.Discrete(NUM_ACTIONS)
        self._started = False
        self._figure = None
        self._robots = np.zeros(1, dtype=np.int64)
        # seeded now, not at the first reset: reading np_random(_seed) first must not seed it from OS entropy
        self._np_random, self._np_random_seed = seeding.np_random(int(self.split.seed))

    def _obs(self) -> dict[str, np.ndarray]:
        out = self.engine.observe(self._robots, include_inactive=True)
        return {key: value[0] for key, value in out.items()}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        options = reset_options("FollowNetEnv", options, ("episode",))  # refused before the generator is reseeded
        index = None
        if "episode" in options:
            index = option_index("FollowNetEnv", "episode", options["episode"], len(self.split.episodes),
                                 f"split {self.split.name!r} has {len(self.split.episodes)} episodes")
        super().reset(seed=seed)
        if index is None:
            index = int(self.np_random.integers(len(self.split.episodes)))
        episode = self.split.episodes[index]
        engine = self.engine
        engine.stop(self._robots)
        engine.set_house(0, engine.house_index[episode.house])
        engine.start(self._robots, [engine.direction_index[episode.direction]], [episode.start], [episode.index])
        self._started = True
        if self.render_mode == "human":
            self.render()
        self._episode = episode
        if self.info_mode == "numeric":
            return self._obs(), numeric_info(engine, 0)
        info = {"direction": self.split.directions[episode.direction].text, "direction_id": episode.direction,
                "episode_id": episode.index, "house": episode.house, "split": self.split.name}
        return self._obs(), info

    def direction_text(self) -> str:
        """The text of the current (or last) episode's direction (its info at reset in ``info="full"`` mode)."""
        self._require_started()
        return self.split.directions[self._episode.direction].text

    def episode_stats(self) -> dict[str, Any]:
        """The current (or last) episode's statistics, the ``episode_stats`` dict of ``info="full"`` mode."""
        self._require_started()
        return dict(stats_dict(self.engine.stats(0)))

    def _require_started(self) -> None:
        if not self._started:
            raise ValueError("robot_0: no episode yet; call reset()")

    def step(self, action: Any):
        if not self._started:
            raise ValueError("robot_0: step() before reset()")
        if not self.engine.active[0]:
            raise ValueError(f"robot_0: step() after its episode ended (action {action!r}); call reset()")
        a = check_action("robot_0", action)
        reward, term, trunc = self.engine.step(np.array([a], dtype=np.int64))
        info: dict[str, Any] = {}
        if self.info_mode == "numeric":
            info = numeric_info(self.engine, 0)
        elif term[0] or trunc[0]:
            info["episode_stats"] = dict(stats_dict(self.engine.stats(0)))
        if self.render_mode == "human":
            self.render()
        return self._obs(), float(reward[0]), bool(term[0]), bool(trunc[0]), info

    def render(self):
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        if not self._started:
            self.engine.set_house(0, 0)
        image, self._figure = render_house(self.engine, 0, self._robots, self.render_mode, self._figure,
                                            include_inactive=True)
        return image

    def close(self) -> None:
        if self._figure is not None:
            import matplotlib.pyplot as plt

            plt.close(self._figure)
            self._figure = None
