"""Gymnasium environment: one robot alone in a house, following one direction per episode.

``gymnasium.make("FollowNet/<split>")`` (after ``import envs``) builds :class:`FollowNetEnv` for a
split of the table (``envs.splits.list_splits()``). Each ``reset`` draws one of the split's
episodes from the env's generator (``reset(seed=s)`` is reproducible; an unseeded env starts from
the split's seed, never from the clock), or plays ``options={"episode": i}`` (an integer index into
``split.episodes``; ``episode`` is the only option: another key raises ``ValueError``). With
``render_mode="human"`` the window is redrawn at every ``reset`` and ``step``.

Observation (``Dict``): ``semantic`` uint8 [H, W] class ids (``envs.catalog.SEMANTIC_CLASSES``),
``depth`` float32 [H, W] metres in [0, camera.max_depth], ``instruction`` int64 [64] token ids of the
shipped vocabulary padded with 0. Nothing privileged. Actions ``Discrete(3)``: 0 turn left,
1 forward, 2 turn right. Reward +0.05 per intermediate waypoint, +1.0 at the final one (terminates);
truncated at the split's step limit. ``info`` at reset: ``direction`` (text), ``episode_id`` (split
index), ``split`` (the split's name), ``house``, ``direction_id``; at the end of an episode also
``episode_stats`` (return, steps, bumps, reached, path, outcome). No info holds the key
``episode``: Gymnasium's ``RecordEpisodeStatistics`` wrappers (``stats_key="episode"``) add their
own there, and refuse an info that already has it.

``benchmark.evaluate`` gives an agent ``direction``, ``episode_id``, ``house`` and ``split`` too (the agent
contract, ``agents/base.py``), but never ``direction_id`` (under its language controls the text
shown is not that direction's): training code may use ``direction_id``, an agent meant for
evaluation must not rely on it.

Step limit: the split fixes it, and each id is registered with it (``gymnasium.make(id).spec.max_episode_steps``
is the split's ``step_limit``). ``gymnasium.make(id, step_limit=n)`` truncates inside the env after
``min(n, split.step_limit)`` steps, with ``episode_stats``. ``gymnasium.make(id, max_episode_steps=n)``
is Gymnasium's own :class:`gymnasium.wrappers.TimeLimit` (``make`` consumes the argument, the env never
sees it): a smaller ``n`` truncates from outside the env, without ``episode_stats``; a larger ``n``
changes nothing, the env still truncates at the split's step limit.

Seeding: the generator is seeded with the split's seed when the env is built, so reading ``np_random``
or ``np_random_seed`` before the first reset never seeds it from OS entropy; ``reset(seed=s)`` reseeds it.

The helpers :func:`resolve_split`, :func:`robot_observation_space`, :func:`reset_options` and
:func:`option_index` are shared by the other faces.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding

from envs.catalog import NUM_CLASSES
from envs.engine import NUM_ACTIONS, Engine, check_action, stats_dict

RENDER_MODES = ["rgb_array", "human"]


def resolve_split(split: Any) -> Any:
    """A :class:`envs.directions.Split` from a split object or a split name."""
    if isinstance(split, str):
        from envs.splits import load_split

        return load_split(split)
    if not hasattr(split, "episodes") or not hasattr(split, "houses"):
        raise TypeError(f"split must be a split name or a Split, got {type(split).__name__} {split!r}")
    return split


def reset_options(face: str, options: Any, accepted: tuple[str, ...], refused: Mapping[str, str] | None = None,
                  ignored: tuple[str, ...] = ()) -> dict[str, Any]:
    """``options`` of ``face``'s ``reset`` as a dict (``{}`` for None) of the keys of ``accepted`` given.

    ``ValueError`` naming the unknown keys and the accepted ones, or, for a key of ``refused``, that
    key with its reason: a mistyped option must not silently play something else. Keys of
    ``ignored`` are dropped without a word (the PettingZoo face's: see its ``reset``).
    """
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ValueError(f"{face}.reset(): options must be a dict or None, got {type(options).__name__} {options!r}")
    for key, reason in (refused or {}).items():
        if key in options:
            raise ValueError(f"{face}.reset(): options[{key!r}] is not supported: {reason}")
    unknown = [key for key in options if key not in accepted and key not in ignored]
    if unknown:
        known = ", ".join(repr(key) for key in accepted) if accepted else "none (call reset() without options)"
        raise ValueError(f"{face}.reset(): unknown option(s) {', '.join(repr(key) for key in unknown)}; "
                         f"accepted: {known}")
    return {key: value for key, value in options.items() if key in accepted}


def option_index(face: str, key: str, value: Any, count: int, holds: str) -> int:
    """``options[key]`` of ``face``'s ``reset`` as an index in [0, ``count``); ``ValueError`` naming the
    key and the value for a non-integer (bools, floats, strings, ...) or an index out of range
    (``holds`` says what there is, e.g. "split 'x' has 5 episodes")."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{face}.reset(): options[{key!r}] must be an integer in [0, {count}), "
                         f"got {type(value).__name__} {value!r}")
    index = int(value)
    if not 0 <= index < count:
        raise ValueError(f"{face}.reset(): options[{key!r}] = {index} is out of range: {holds} "
                         f"(valid: 0 to {count - 1})")
    return index


def default_camera(camera: Any = None) -> Any:
    """``camera``, or the default :class:`envs.render.Camera` (32 x 32, 90 degrees)."""
    if camera is not None:
        return camera
    from envs.render import Camera

    return Camera()


def robot_observation_space(camera: Any, vocabulary_size: int, max_tokens: int) -> spaces.Dict:
    """The observation space of one robot for ``camera`` and a vocabulary of ``vocabulary_size`` tokens."""
    shape = (camera.height, camera.width)
    return spaces.Dict({
        "semantic": spaces.Box(0, NUM_CLASSES - 1, shape, dtype=np.uint8),
        "depth": spaces.Box(0.0, float(camera.max_depth), shape, dtype=np.float32),
        "instruction": spaces.Box(0, max(int(vocabulary_size) - 1, 1), (int(max_tokens),), dtype=np.int64),
    })


def render_house(engine: Engine, slot: int, robots: np.ndarray, mode: str | None, figure: Any = None,
                 include_inactive: bool = False) -> Any:
    """RGB top-down picture of ``slot`` with ``robots`` (their poses and paths), or a matplotlib window.

    Returns ``(image or None, figure)``; ``mode="human"`` opens (and reuses) a matplotlib figure.
    Robots that left the house are drawn only with ``include_inactive``.
    """
    house = engine.houses[int(engine.slot_house[slot])]
    live = [int(b) for b in robots if engine.active[b] or (include_inactive and engine.direction[b] >= 0)]
    poses = [engine.pose[b].tolist() for b in live]
    paths = [engine.path[b, : engine.steps[b] + 1].tolist() for b in live]
    try:
        from envs.topdown import topdown

        image = topdown(house, robots=poses, paths=paths)
    except ImportError:  # the picture module is optional; draw walkable nodes and robots plainly
        scale = 8
        rows, cols = house.grid_shape
        image = np.full((rows * scale, cols * scale, 3), 255, dtype=np.uint8)
        walk = np.kron(house.walkable, np.ones((scale, scale), dtype=bool))
        image[walk] = (200, 200, 200)
        for r, c, _ in poses:
            image[r * scale:(r + 1) * scale, c * scale:(c + 1) * scale] = (220, 40, 40)
    if mode == "rgb_array":
        return image, figure
    import matplotlib.pyplot as plt

    if figure is None:
        figure = plt.figure("FollowNet")
        figure.add_subplot(1, 1, 1).set_axis_off()
        figure._follownet_image = figure.axes[0].imshow(image)  # type: ignore[attr-defined]
    else:
        figure._follownet_image.set_data(image)  # type: ignore[attr-defined]
    figure.canvas.draw_idle()
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg", "pdf", "svg", "ps", "cairo", "template"):
        plt.pause(0.001)  # let an interactive window repaint; headless backends just draw
    return None, figure


class FollowNetEnv(gymnasium.Env):
    """One robot alone in a house of ``split`` (a name or a Split); see the module docstring.

    ``step_limit``: truncate episodes after this many steps (default and maximum: the split's step
    limit). The generator starts seeded with ``split.seed`` (``np_random_seed`` is that seed) until
    ``reset(seed=s)`` reseeds it.
    """

    metadata = {"render_modes": RENDER_MODES, "render_fps": 4}

    def __init__(self, split: Any, render_mode: str | None = None, camera: Any = None,
                 vocabulary: Any = None, step_limit: int | None = None) -> None:
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be one of {RENDER_MODES} or None, got {render_mode!r}")
        self.split = resolve_split(split)
        self.camera = default_camera(camera)
        limit = self.split.step_limit if step_limit is None else min(self.split.step_limit, int(step_limit))
        if limit < 1:
            raise ValueError(f"step_limit must be at least 1, got {step_limit!r}")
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
        info = {"direction": self.split.directions[episode.direction].text, "direction_id": episode.direction,
                "episode_id": episode.index, "house": episode.house, "split": self.split.name}
        return self._obs(), info

    def step(self, action: Any):
        if not self._started:
            raise ValueError("robot_0: step() before reset()")
        if not self.engine.active[0]:
            raise ValueError(f"robot_0: step() after its episode ended (action {action!r}); call reset()")
        a = check_action("robot_0", action)
        reward, term, trunc = self.engine.step(np.array([a], dtype=np.int64))
        info: dict[str, Any] = {}
        if term[0] or trunc[0]:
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
