"""Conformance checks for a split and its environments, as :mod:`pettingzoo.test` is for PettingZoo envs.

The project's own per-split tests (``tox -e <split>``) call these on every registered split; run
them on your own split before you publish scores on it::

    from envs import build_split, testing
    split = build_split("my-split-v0", houses=[...], directions="my_directions.json", episodes=50)
    testing.check_split(split)          # the data: episodes, starts, waypoints, words, feasibility
    testing.check_env(split)            # Gymnasium's and PettingZoo's API batteries on its envs

Each check raises :class:`ConformanceError` (a ``ValueError``) whose one-line message names the split
and the episode or direction at fault, or returns a small report of what it looked at. An agent is
checked by playing it: ``benchmark.testing.check_agent``.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from types import SimpleNamespace
from typing import Any

from envs.tasks.splits import resolve_split
from envs.world.paths import value_table

__all__ = ["ConformanceError", "check_env", "check_split"]


class ConformanceError(ValueError):
    """A split or an env that breaks the benchmark's rules; the message names which part."""


def check_split(split: Any, vocabulary: Any = None, step_ratio: float = 3.0) -> dict[str, Any]:
    """Check ``split`` (a name or a :class:`envs.tasks.episodes.Split`) as data.

    - Episodes are indexed 0..n-1; each names a house and a direction of the split, of that house.
    - Every start pose is walkable, inside its direction's start region when it has one, and not in
      the direction's first waypoint region (that step would be done before the robot moves).
    - Every waypoint region is non-empty and inside its house.
    - The oracle alone reaches the goal from every start, in at most ``split.step_limit / step_ratio``
      actions (so an agent has room to look around; the registered splits keep a ratio of 3).
    - The rounds of ``split.robots`` robots never start two robots on one node.
    - Every word of every direction is in ``vocabulary`` (default: the shipped one); an unknown word
      would be read as ``<unk>``.

    Returns ``{"episodes", "directions", "houses", "longest", "rounds"}``.
    """
    from envs.language import load_vocabulary, tokenize

    split = resolve_split(split)
    vocabulary = load_vocabulary() if vocabulary is None else vocabulary
    where = f"split {split.name!r}"
    if not split.episodes:
        raise ConformanceError(f"{where} has no episodes")
    indices = [int(e.index) for e in split.episodes]
    if indices != list(range(len(indices))):
        raise ConformanceError(f"{where}: episode indices must be 0..{len(indices) - 1} in order, got {indices[:5]}")
    for d in split.directions.values():
        if d.house not in split.houses:
            raise ConformanceError(f"{where}: direction {d.id!r} is in house {d.house!r}, which the split does not have")
        house = split.houses[d.house]
        for i, region in enumerate(d.waypoints):
            outside = sorted(n for n in region if not house.in_bounds(n))
            if not region or outside:
                raise ConformanceError(f"{where}: direction {d.id!r} step {i}: waypoint region is "
                                       + ("empty" if not region else f"outside house {d.house!r} at {outside[:3]}"))
        unknown = sorted({t for t in tokenize(d.text) if t not in vocabulary})
        if unknown:
            raise ConformanceError(f"{where}: direction {d.id!r} has words outside the vocabulary: {unknown[:5]}")
    longest = 0
    for e in split.episodes:
        at = f"{where} episode {e.index}"
        if e.direction not in split.directions:
            raise ConformanceError(f"{at}: no direction {e.direction!r}")
        d = split.direction_of(e)
        if e.house != d.house:
            raise ConformanceError(f"{at}: house {e.house!r}, but its direction {d.id!r} is in {d.house!r}")
        house = split.house_of(e)
        start = tuple(int(v) for v in e.start)
        if not house.in_bounds(start[:2]) or not house.walkable[start[:2]] or start[2] not in range(4):
            raise ConformanceError(f"{at}: start pose {start} is not a walkable node and heading of {house.name!r}")
        if d.start_region and start not in d.start_region:
            raise ConformanceError(f"{at}: start pose {start} is outside direction {d.id!r}'s start region")
        if start[:2] in d.steps[0].region:
            raise ConformanceError(f"{at}: starts inside the first waypoint of direction {d.id!r}")
        length = value_table(house, d.waypoints).distance(start)
        if length <= 0:
            raise ConformanceError(f"{at}: the goal of direction {d.id!r} cannot be reached from {start}")
        if step_ratio * length > split.step_limit:
            raise ConformanceError(f"{at}: the oracle needs {length} actions; the step limit {split.step_limit} "
                                   f"leaves less than {step_ratio:g} times that")
        longest = max(longest, length)
    rounds = split.rounds()
    for r in rounds:
        nodes = [tuple(e.start[:2]) for e in r]
        if len(set(nodes)) < len(nodes) or len({e.house for e in r}) > 1:
            raise ConformanceError(f"{where}: the round of episodes {[e.index for e in r]} does not start its "
                                   "robots on distinct nodes of one house")
    return {"episodes": len(split.episodes), "directions": len(split.directions), "houses": len(split.houses),
            "longest": longest, "rounds": len(rounds)}


def check_env(split: Any, robots: Sequence[int] = (1, 3), cycles: int = 200, vocabulary: Any = None) -> None:
    """Run Gymnasium's ``check_env`` on the single-robot env of ``split`` and PettingZoo's whole battery
    (``parallel_api_test``, ``api_test``, the seed tests, ``render_test``, ``max_cycles_test``,
    ``state_test``) on its parallel env with each count of ``robots``.

    Needs PettingZoo's test dependencies (the ``dev`` extra). The batteries raise their own
    ``AssertionError``; this adds the split and the robot count to its message.
    """
    from gymnasium.utils.env_checker import check_env as gymnasium_check_env
    from pettingzoo.test import (api_test, max_cycles_test, parallel_api_test, parallel_seed_test, render_test,
                                 seed_test, state_test)

    from envs.faces import parallel
    from envs.faces.single import FollowNetEnv

    split = resolve_split(split)
    options = {} if vocabulary is None else {"vocabulary": vocabulary}
    try:
        gymnasium_check_env(FollowNetEnv(split, **options), skip_render_check=True)
    except AssertionError as error:
        raise AssertionError(f"split {split.name!r}, Gymnasium face: {error}") from error
    for n in robots:
        par = functools.partial(parallel.parallel_env, split, robots=int(n), **options)
        aec = functools.partial(parallel.env, split, robots=int(n), **options)
        try:
            parallel_api_test(par(), num_cycles=cycles)
            api_test(aec(), num_cycles=cycles)
            parallel_seed_test(par, num_cycles=cycles)
            seed_test(aec, num_cycles=cycles)
            render_test(aec)
            max_cycles_test(SimpleNamespace(parallel_env=par, env=aec))
            state_test(aec(), par())
        except AssertionError as error:
            raise AssertionError(f"split {split.name!r}, PettingZoo face with {n} robots: {error}") from error
