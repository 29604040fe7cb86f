"""Simple baselines that read only observations: random, always forward, and turn at walls.

Randomised baselines draw from one ``numpy.random.Generator`` per robot episode, seeded from
``(seed, episode index)``: an episode's actions then depend only on the seed and the episode, not
on which robots were batched with it or on where an interrupted evaluation resumed.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from agents.base import FORWARD, LEFT, RIGHT, Observation, episode_rng

__all__ = ["ForwardAgent", "RandomAgent", "TurnAtWallAgent"]


class RandomAgent:
    """Uniformly random actions from a per-episode generator seeded by ``(seed, episode)``."""

    name = "random"

    def __init__(self, seed: int = 0) -> None:
        self.seed = int(seed)
        self._rngs: dict[str, np.random.Generator] = {}

    def reset(self, infos: Mapping[str, Mapping[str, Any]]) -> None:
        for robot_id, info in infos.items():
            self._rngs[robot_id] = episode_rng(self.seed, info, robot_id)

    def act(self, observations: Mapping[str, Observation]) -> dict[str, int]:
        out = {}
        for robot_id in observations:
            rng = self._rngs.get(robot_id)
            if rng is None:
                rng = self._rngs[robot_id] = episode_rng(self.seed, {}, robot_id)
            out[robot_id] = int(rng.integers(0, 3))
        return out


class ForwardAgent:
    """Always forward (it bumps into the first wall and stays there)."""

    name = "forward"

    def reset(self, infos: Mapping[str, Mapping[str, Any]]) -> None:
        """Nothing to remember."""

    def act(self, observations: Mapping[str, Observation]) -> dict[str, int]:
        return {robot_id: FORWARD for robot_id in observations}


class TurnAtWallAgent:
    """Forward unless something is close in front or the last forward was blocked, then turn.

    "Close in front": the smallest depth over the middle quarter of the image's columns is below
    ``near`` metres. A robot stands at a node centre and walls lie on cell boundaries 0.5 m away,
    while the floor is never seen nearer than the camera's height (1 m at a 90 degree FOV), so
    ``near = 0.9`` sees walls and tall furniture ahead but not the floor. "Blocked": the depth image
    did not change after a forward action (a bump into furniture or another robot). The turn
    direction is drawn, left or right, from the episode's generator seeded by ``(seed, episode)``.
    """

    name = "turn-at-wall"

    def __init__(self, seed: int = 0, near: float = 0.9) -> None:
        self.seed = int(seed)
        self.near = float(near)
        self._rngs: dict[str, np.random.Generator] = {}
        self._last: dict[str, tuple[int, np.ndarray]] = {}

    def reset(self, infos: Mapping[str, Mapping[str, Any]]) -> None:
        for robot_id, info in infos.items():
            self._rngs[robot_id] = episode_rng(self.seed, info, robot_id)
            self._last.pop(robot_id, None)

    def act(self, observations: Mapping[str, Observation]) -> dict[str, int]:
        out = {}
        for robot_id, obs in observations.items():
            depth = np.asarray(obs["depth"])
            width = depth.shape[-1]
            middle = depth[..., 3 * width // 8 : width - 3 * width // 8]
            blocked_ahead = float(middle.min()) < self.near
            last = self._last.get(robot_id)
            bumped = last is not None and last[0] == FORWARD and np.array_equal(last[1], depth)
            if blocked_ahead or bumped:
                rng = self._rngs.get(robot_id)
                if rng is None:
                    rng = self._rngs[robot_id] = episode_rng(self.seed, {}, robot_id)
                action = LEFT if rng.integers(0, 2) == 0 else RIGHT
            else:
                action = FORWARD
            self._last[robot_id] = (action, depth.copy())
            out[robot_id] = action
        return out
