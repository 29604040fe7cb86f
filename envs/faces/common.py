"""What every face shares: counts, seeds and reset options checked by one rule, the observation space
of one robot, the default camera and the top-down picture of a house with its robots."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces

from envs.faces.engine import Engine, outcome_of
from envs.world.catalog import NUM_CLASSES

RENDER_MODES = ["rgb_array", "human"]


def check_count(face: str, key: str, value: Any, minimum: int = 1, maximum: int = 1 << 20) -> int:
    """``value`` as an int in [``minimum``, ``maximum``]; ``ValueError`` naming ``face`` and ``key`` for a
    bool, a float, a string or a number out of range (``int()`` would turn ``2.5`` into 2 silently)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or not minimum <= value <= maximum:
        raise ValueError(f"{face}: {key} must be an integer in [{minimum}, {maximum:,}], got "
                         f"{type(value).__name__} {value!r}")
    return int(value)


def check_seed(face: str, seed: Any) -> int | None:
    """``seed`` as a non-negative int, or None; ``ValueError`` naming ``face`` otherwise."""
    if seed is None:
        return None
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"{face}: seed must be a non-negative integer or None, got {type(seed).__name__} {seed!r}")
    return int(seed)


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
    """``camera``, or the default :class:`envs.world.render.Camera` (32 x 32, 90 degrees)."""
    if camera is not None:
        return camera
    from envs.world.render import Camera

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
        from envs.world.topdown import topdown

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


#: The keys of every info in ``info="numeric"`` mode (the Gymnasium and PettingZoo envs), in order:
#: the episode's index in the split, its direction's index in ``split.directions``, 1 while the
#: episode runs (0 once it has ended), the return, steps and bumps so far, the waypoints and how many
#: were reached, and the outcome (:data:`OUTCOME_CODE`, -1 while running).
NUMERIC_INFO = ("episode_id", "direction_index", "active", "return", "steps", "bumps", "waypoints",
                "waypoints_reached", "outcome")
OUTCOME_CODE = {"none": 0, "partial": 1, "full": 2}
INFO_MODES = ("full", "numeric")


def check_info_mode(face: str, info: Any) -> str:
    """``info`` if it is one of :data:`INFO_MODES`, else ``ValueError`` naming the face."""
    if info not in INFO_MODES:
        raise ValueError(f"{face}: info must be one of {INFO_MODES}, got {info!r}")
    return info


def numeric_info(engine: Engine, b: int) -> dict[str, int | float]:
    """Robot slot ``b``'s numeric info (:data:`NUMERIC_INFO`): plain ints and a float, the same keys always."""
    d = int(engine.direction[b])
    waypoints = int(engine.num_waypoints[d])
    reached = int((engine.reached[b, :waypoints] >= 0).sum())
    running = bool(engine.active[b])
    outcome = -1 if running else OUTCOME_CODE[outcome_of(reached, waypoints)]
    return {"episode_id": int(engine.episode[b]), "direction_index": d, "active": int(running),
            "return": float(engine.ret[b]), "steps": int(engine.steps[b]), "bumps": int(engine.bumps[b]),
            "waypoints": waypoints, "waypoints_reached": reached, "outcome": outcome}
