"""pytest's hooks and the shared fixtures; the helpers themselves are in ``helpers.py``."""

from __future__ import annotations

import os

os.environ.setdefault("MPLBACKEND", "Agg")

import pytest

from envs.tasks.episodes import Split
from envs.world.house import House
from helpers import fixture_house, fixture_split


@pytest.fixture
def house() -> House:
    return fixture_house()


@pytest.fixture
def split() -> Split:
    return fixture_split()


# ------------------------------------------------------------------------------- per-split runs
# A test parametrized with ``helpers.per_split()`` carries ``pytest.mark.per_split(name)``: it is that
# split's conformance test. ``--split NAME`` (repeatable) keeps only those of the named splits.
# ``tox -e <split>`` runs ``pytest -m per_split --split <split>``.


def pytest_addoption(parser):
    parser.addoption("--split", action="append", default=[], metavar="NAME",
                     help="run the per-split conformance tests of this split only (repeatable)")


def pytest_configure(config):
    config.addinivalue_line("markers", "per_split(name): a conformance test of the registered split name")


def _marked_split(item) -> str | None:
    mark = item.get_closest_marker("per_split")
    if mark is None:
        return None
    if len(mark.args) != 1 or not isinstance(mark.args[0], str):
        raise pytest.UsageError(f"{item.nodeid}: per_split takes the split's name (use helpers.per_split())")
    return mark.args[0]


def pytest_collection_modifyitems(config, items):
    wanted = config.getoption("--split")
    if wanted:
        from envs.tasks.splits import list_splits

        unknown = sorted(set(wanted) - set(list_splits()))
        if unknown:
            raise pytest.UsageError(f"--split: unknown split(s) {unknown}; known: {', '.join(list_splits())}")
    keep, drop = [], []
    for item in items:
        split = _marked_split(item)
        (drop if wanted and split not in wanted else keep).append(item)
    if drop:
        config.hook.pytest_deselected(items=drop)
        items[:] = keep
