"""Shared fixtures: a tiny hand-made house, directions and split (no shipped data needed)."""

from __future__ import annotations

import os

os.environ.setdefault("MPLBACKEND", "Agg")

import pytest

from envs.language.directions import Direction, Step
from envs.tasks.episodes import Episode, Split
from envs.world.house import House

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


@pytest.fixture
def house() -> House:
    return fixture_house()


@pytest.fixture
def split() -> Split:
    return fixture_split()


# ------------------------------------------------------------------------------- per-split runs
# Tests parametrized over a registered split name (argument ``name``) are that split's
# conformance tests: they get the ``per_split`` mark, and ``--split NAME`` (repeatable) keeps only
# those of the named splits. ``tox -e <split>`` runs ``pytest -m per_split --split <split>``.


def pytest_addoption(parser):
    parser.addoption("--split", action="append", default=[], metavar="NAME",
                     help="run the per-split conformance tests of this split only (repeatable)")


def pytest_configure(config):
    config.addinivalue_line("markers", "per_split: a conformance test of one registered split")


def _registered_split(item) -> str | None:
    callspec = getattr(item, "callspec", None)
    value = callspec.params.get("name") if callspec is not None else None
    if not isinstance(value, str):
        return None
    from envs.tasks.splits import list_splits

    return value if value in list_splits() else None


def pytest_collection_modifyitems(config, items):
    wanted = config.getoption("--split")
    if wanted:
        from envs.tasks.splits import list_splits

        unknown = sorted(set(wanted) - set(list_splits()))
        if unknown:
            raise pytest.UsageError(f"--split: unknown split(s) {unknown}; known: {', '.join(list_splits())}")
    keep, drop = [], []
    for item in items:
        split = _registered_split(item)
        if split is not None:
            item.add_marker(pytest.mark.per_split)
        (drop if wanted and split not in wanted else keep).append(item)
    if drop:
        config.hook.pytest_deselected(items=drop)
        items[:] = keep
