"""FollowNet-bench worlds: houses, first-person views, directions, splits and environments.

``import envs`` registers every split with Gymnasium (``gymnasium.make("FollowNet/<split>")``) and
PettingZoo. Heavy modules load lazily. The package is in layers, each importing only those before
it: :mod:`envs.world` (houses, views, shortest paths), :mod:`envs.language` (vocabulary, directions,
the grounded generator), :mod:`envs.tasks` (episodes, splits, registration) and :mod:`envs.faces`
(the engine and the Gymnasium, PettingZoo and batched envs). :mod:`envs.testing` checks a user's own
split, env or agent as the project's tests check the registered ones.
"""

from __future__ import annotations

from envs.world.catalog import NUM_CLASSES, SEMANTIC_CLASSES
from envs.tasks.splits import build_split, list_splits, load_split
from envs.world.house import House, HouseFormatError, load_house

__all__ = [
    "NUM_CLASSES",
    "SEMANTIC_CLASSES",
    "House",
    "HouseFormatError",
    "batched_env",
    "build_split",
    "generate_house",
    "list_splits",
    "load_house",
    "load_split",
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
    """The batched gymnasium VectorEnv of ``split``; its contract is :mod:`envs.faces.batched`'s docstring."""
    from envs.faces.batched import batched_env as _batched_env

    return _batched_env(split, houses=houses, robots=robots, seed=seed, mode=mode, camera=camera, **kwargs)


def make(env_type, env_id, **kwargs):
    """``make("parallel" | "aec", "FollowNet/<split>")``: PettingZoo's own registry does the work."""
    import pettingzoo

    return pettingzoo.make(env_type, env_id, **kwargs)


from envs.tasks.registration import register_all as _register_all  # noqa: E402

_register_all()
