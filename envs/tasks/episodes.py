"""Episodes and splits as data: which house, which direction, from which pose; and how a split's
episodes are grouped into the rounds one house plays at once."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from envs.language.directions import Direction, Pose
from envs.world.house import House


@dataclass(frozen=True)
class Episode:
    """One robot episode of a split: which house, which direction, from which pose."""

    index: int
    house: str
    direction: str
    start: Pose


@dataclass(frozen=True)
class Split:
    """A fixed, seeded list of episodes over some houses and directions.

    ``robots`` is the default number of robots that share a house; ``step_limit`` truncates an
    episode. ``rounds(robots)`` groups the episodes into what one house plays at once.
    """

    name: str
    houses: Mapping[str, House]
    directions: Mapping[str, Direction]
    episodes: tuple[Episode, ...]
    step_limit: int
    robots: int = 1
    seed: int = 0
    description: str = ""
    metadata: Mapping[str, object] = field(default_factory=lambda: MappingProxyType({}))

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickled with its read-only mappings as plain dicts, read back as read-only mappings: a split
        (not a :func:`fixed_rounds` copy, whose class is made on the fly) can go to a worker process or a
        Ray task; ``copy.deepcopy`` works on both."""
        fields = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        for key in ("houses", "directions", "metadata"):
            fields[key] = dict(fields[key])
        return (_rebuild_split, (type(self), fields))

    def direction_of(self, episode: Episode) -> Direction:
        return self.directions[episode.direction]

    def house_of(self, episode: Episode) -> House:
        return self.houses[episode.house]

    def rounds(self, robots: int | None = None) -> list[tuple[Episode, ...]]:
        """Episodes grouped, in order, into rounds of up to ``robots`` episodes of one house.

        Episodes are taken in split order; an episode joins the open round of its house unless
        that round is full or another episode of it starts on the same node, in which case the
        round is closed and a new one opened. Rounds are listed in the order they are closed
        (then the still-open ones, by house first seen), so the grouping is a pure function of the
        split and ``robots``: every agent meets the same companions.
        """
        robots = self.robots if robots is None else int(robots)
        if robots < 1:
            raise ValueError(f"robots must be >= 1, got {robots}")
        open_rounds: dict[str, list[Episode]] = {}
        closed: list[tuple[Episode, ...]] = []
        for episode in self.episodes:
            current = open_rounds.setdefault(episode.house, [])
            taken = {e.start[:2] for e in current}
            if len(current) >= robots or episode.start[:2] in taken:
                closed.append(tuple(current))
                current = open_rounds[episode.house] = []
            current.append(episode)
        closed.extend(tuple(r) for r in open_rounds.values() if r)
        return closed


def fixed_rounds(split: Split, rounds: Sequence[Sequence[Episode]]) -> Split:
    """A copy of ``split`` holding only the episodes of ``rounds``, whose ``rounds()`` returns them.

    Regrouping a subset of episodes with the split's rule could merge rounds differently, so the
    copy answers ``rounds(robots)`` with exactly the given rounds (what ``--episodes`` and a resume
    play, and the imitation trainer's held-out curve).
    """
    base = type(split)
    fixed = tuple(tuple(r) for r in rounds)

    class _FixedRounds(base):  # type: ignore[misc, valid-type]
        def rounds(self, robots: int | None = None) -> list[tuple[Episode, ...]]:
            return list(fixed)

    _FixedRounds.__name__ = _FixedRounds.__qualname__ = f"Fixed{base.__name__}"
    values = {f.name: getattr(split, f.name) for f in dataclasses.fields(split)}
    values["episodes"] = tuple(e for r in fixed for e in r)
    return _FixedRounds(**values)


def _rebuild_split(cls: type, fields: dict[str, Any]) -> Split:
    for key in ("houses", "directions", "metadata"):
        fields[key] = MappingProxyType(fields[key])
    return cls(**fields)
