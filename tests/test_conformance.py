"""envs.testing: the conformance checks users run on their own splits, on every registered split, and
on broken splits that each check must refuse."""

from __future__ import annotations

import dataclasses

import pytest

from envs import testing
from envs.language import Vocabulary
from envs.tasks.episodes import Episode
from helpers import fixture_split, per_split, registered

# The fixture split's d0 and d1, one episode each from its direction's start region (the fixture's own
# episodes start anywhere, and d2 inside its first waypoint, to test the envs).
_FIXTURE = fixture_split()
SPLIT = dataclasses.replace(
    _FIXTURE, directions={k: _FIXTURE.directions[k] for k in ("d0", "d1")},
    episodes=tuple(Episode(i, _FIXTURE.directions[k].house, k, _FIXTURE.directions[k].start_region[0])
                   for i, k in enumerate(("d0", "d1"))))
VOCAB = Vocabulary.from_corpus(d.text for d in SPLIT.directions.values())


@pytest.mark.parametrize("name", per_split())
def test_every_registered_split_passes_the_data_checks(name):
    split = registered(name)
    report = testing.check_split(split)
    assert report["episodes"] == len(split.episodes) and 0 < report["longest"] <= split.step_limit / 3


@pytest.mark.slow
@pytest.mark.parametrize("name", per_split())
def test_every_registered_split_passes_the_gymnasium_and_pettingzoo_batteries(name):
    testing.check_env(registered(name), robots=(1, 3), cycles=200)


def test_the_fixture_split_passes():
    assert testing.check_split(SPLIT, vocabulary=VOCAB, step_ratio=2) == {
        "episodes": 2, "directions": 2, "houses": 1, "longest": 5, "rounds": 1}


def _with_episode(split, **change):
    episodes = list(split.episodes)
    episodes[1] = dataclasses.replace(episodes[1], **change)
    return dataclasses.replace(split, episodes=tuple(episodes))


@pytest.mark.parametrize("broken, message", [
    (lambda s: _with_episode(s, start=(1, 3, 0), direction="d0"), "episode 1: start pose (1, 3, 0) is outside"),
    (lambda s: _with_episode(s, start=(2, 0, 0)), "episode 1: start pose (2, 0, 0) is not a walkable node"),
    (lambda s: _with_episode(s, direction="nope"), "episode 1: no direction 'nope'"),
    (lambda s: dataclasses.replace(s, step_limit=5), "the oracle needs"),
    (lambda s: dataclasses.replace(s, episodes=s.episodes[1:]), "episode indices must be 0..0 in order, got [1]"),
    (lambda s: dataclasses.replace(s, episodes=()), "has no episodes"),
])
def test_a_broken_split_is_refused_naming_what_is_wrong(broken, message):
    with pytest.raises(testing.ConformanceError, match="split 'fixture-v0'") as error:
        testing.check_split(broken(SPLIT), vocabulary=VOCAB, step_ratio=2)
    assert message in str(error.value) and "\n" not in str(error.value)


def test_a_start_inside_the_first_waypoint_and_an_unknown_word_are_refused():
    d0 = SPLIT.directions["d0"]
    inside = dataclasses.replace(d0, start_region=(*d0.start_region, (1, 3, 1)))
    split = dataclasses.replace(SPLIT, directions={**SPLIT.directions, "d0": inside})
    with pytest.raises(testing.ConformanceError, match="episode 0: starts inside the first waypoint of direction 'd0'"):
        testing.check_split(dataclasses.replace(split, episodes=(Episode(0, d0.house, "d0", (1, 3, 1)),)),
                            vocabulary=VOCAB, step_ratio=2)
    small = Vocabulary.from_corpus(["walk to the door."])
    with pytest.raises(testing.ConformanceError, match="direction 'd0' has words outside the vocabulary"):
        testing.check_split(SPLIT, vocabulary=small, step_ratio=2)


def test_a_round_that_starts_two_robots_on_one_node_is_refused(monkeypatch):
    first = SPLIT.rounds()[0]
    monkeypatch.setattr(type(SPLIT), "rounds", lambda self, robots=None: [(first[0], first[0])])
    with pytest.raises(testing.ConformanceError, match="does not start its robots on distinct nodes"):
        testing.check_split(SPLIT, vocabulary=VOCAB, step_ratio=2)
