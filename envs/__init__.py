"""FollowNet-bench worlds: houses, first-person views, directions, splits and environments.

``import envs`` registers every split with Gymnasium (``gymnasium.make("FollowNet/<split>")``) and
PettingZoo. Heavy modules load lazily.
"""

from __future__ import annotations

from envs.catalog import NUM_CLASSES, SEMANTIC_CLASSES
from envs.house import House, HouseFormatError, load_house

__all__ = ["House", "HouseFormatError", "NUM_CLASSES", "SEMANTIC_CLASSES", "generate_house", "load_house"]


def generate_house(rng, **params) -> House:
    """A procedural house drawn from ``rng`` (a ``numpy.random.Generator``); see :mod:`envs.generate`."""
    from envs.generate import generate_house as _generate

    return _generate(rng, **params)
