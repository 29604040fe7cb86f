"""FollowNet-bench worlds: houses, first-person views, directions, splits and environments.

``import envs`` registers every split with Gymnasium (``gymnasium.make("FollowNet/<split>")``) and
PettingZoo. Heavy modules load lazily.
"""

from __future__ import annotations

from envs.world.catalog import NUM_CLASSES, SEMANTIC_CLASSES
from envs.world.house import House, HouseFormatError, load_house

__all__ = [
    "NUM_CLASSES",
    "SEMANTIC_CLASSES",
    "House",
    "HouseFormatError",
    "batched_env",
    "generate_house",
    "load_house",
    "make",
    "parallel_env",
]


def generate_house(rng, **params) -> House:
    """A procedural house drawn from ``rng`` (a ``numpy.random.Generator``); see :mod:`envs.world.generate`."""
    from envs.world.generate import generate_house as _generate

    return _generate(rng, **params)


def parallel_env(split, robots=None, render_mode=None, max_cycles=None, camera=None, **options):
    """The PettingZoo ParallelEnv of ``split`` (name or Split); see :mod:`envs.faces.parallel`."""
    from envs.faces.parallel import parallel_env as _parallel_env

    return _parallel_env(split, robots=robots, render_mode=render_mode, max_cycles=max_cycles, camera=camera, **options)


def batched_env(split, houses=1, robots=None, seed=0, mode="train", camera=None, **kwargs):
    """The batched gymnasium VectorEnv of ``split``; see :mod:`envs.faces.batched` and docs/architecture.md."""
    from envs.faces.batched import batched_env as _batched_env

    return _batched_env(split, houses=houses, robots=robots, seed=seed, mode=mode, camera=camera, **kwargs)


def make(env_type, env_id, **kwargs):
    """``make("parallel" | "aec", "FollowNet/<split>")``: PettingZoo's own registry does the work."""
    import pettingzoo

    return pettingzoo.make(env_type, env_id, **kwargs)


from envs.tasks.registration import register_all as _register_all  # noqa: E402

_register_all()
