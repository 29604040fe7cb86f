"""What the tests share: the fixture house and split (no shipped data needed), the registered splits
loaded once per process, the explicit per-split mark, and a made-up episode record.

Tests import these as ``from helpers import ...`` (pytest puts ``tests/`` on ``sys.path``; it is not a
package). ``conftest.py`` holds only pytest's hooks and fixtures.
"""

from __future__ import annotations

import functools

import pytest

from envs.language.directions import Direction, Step
from envs.tasks.episodes import Episode, Split
from envs.world.house import House

#: What the Gymnasium and PettingZoo envs' reset infos hold (``info="full"``); the evaluator gives an
#: agent less (contract 2, agents/base.py: the direction and an opaque seed).
RESET_KEYS = {"direction", "direction_id", "episode_id", "house", "split"}

# 3 x 6 nodes. Room A (columns 0-3) and room B (columns 4-5) share a door between (1, 3) and (1, 4).
# The lamp covers node (2, 0), which is not walkable.
FIXTURE_HOUSE = {
    "schema_version": 1,
    "name": "fixture-house",
    "grid_shape": [3, 6],
    "rooms": [{"key": "A", "name": "kitchen", "type": "kitchen"}, {"key": "B", "name": "hall", "type": "hallway"}],
    "room_map": ["AAAABB", "AAAABB", "AAAABB"],
    "doors": [{"cells": [[1, 3], [1, 4]]}],
    "furniture": [{"kind": "lamp", "footprint": [0.1, 2.1, 0.9, 2.9], "height": 1.6}],
}


def fixture_house() -> House:
    """The 3 x 6 fixture house (see ``FIXTURE_HOUSE``)."""
    return House.from_dict(FIXTURE_HOUSE)


def fixture_split(house: House | None = None, step_limit: int = 12, robots: int = 3) -> Split:
    """A split over the fixture house: three directions, six episodes with distinct-enough starts."""
    house = fixture_house() if house is None else house
    d0 = Direction("d0", house.name, (
        Step("walk to the door.", frozenset({(1, 3)})),
        Step("go into the hall.", frozenset({(1, 4)})),
        Step("stop at the end.", frozenset({(1, 5), (0, 5)})),
    ), start_region=((1, 0, 1),))
    d1 = Direction("d1", house.name, (Step("go to the corner.", frozenset({(0, 0)})),), start_region=((1, 1, 0),))
    d2 = Direction("d2", house.name, (
        Step("turn around.", frozenset({(2, 2)})),
        Step("now go up.", frozenset({(0, 2)})),
    ), start_region=((2, 2, 0),))
    episodes = (
        Episode(0, house.name, "d0", (1, 0, 1)),
        Episode(1, house.name, "d1", (1, 1, 0)),
        Episode(2, house.name, "d2", (2, 3, 3)),
        Episode(3, house.name, "d0", (0, 1, 1)),
        Episode(4, house.name, "d1", (2, 4, 0)),
        Episode(5, house.name, "d2", (0, 3, 2)),
    )
    return Split(name="fixture-v0", houses={house.name: house}, directions={"d0": d0, "d1": d1, "d2": d2},
                 episodes=episodes, step_limit=step_limit, robots=robots, seed=7)


# ------------------------------------------------------------------------------- registered splits
def split_names() -> list[str]:
    """Every registered split, in table order."""
    from envs.tasks.splits import list_splits

    return list_splits()


@functools.cache
def registered(name: str) -> Split:
    """The registered split ``name``, loaded once per test process (its data ships with the package)."""
    from envs.tasks.splits import load_split

    return load_split(name)


def per_split(names: list[str] | None = None) -> list:
    """Parameters for a test run once per registered split: each split name carries the mark
    ``per_split(name)``, which ``tox -e <split>`` selects (``pytest -m per_split --split <split>``)."""
    return [pytest.param(name, marks=pytest.mark.per_split(name), id=name)
            for name in (split_names() if names is None else names)]


# ------------------------------------------------------------------------------- records
def rec(split, agent, episode, outcome, seed=0, **extra):
    """A made-up episode record of a 2-step direction: ``outcome`` is ``full``, ``partial`` or ``none``."""
    from benchmark.records import make_record

    reached = {"full": [1, 2], "partial": [1, None], "none": [None, None]}[outcome]
    path = [[0, c, 1] for c in range(3)]
    return dict(make_record(
        split=split, episode=episode, house="h", direction="d", text="turn left, then exit.", start=path[0],
        reached=reached, path=path, shortest=2, bumps=0, return_=0.0, agent=agent, version="0", seed=seed,
        reference=[[0, 0], [0, 1], [0, 2]],
    ), **extra)
