"""Episode records checked against their split: what a record claims is what its path did.

:func:`verify_record` refuses (a :class:`benchmark.records.RecordError` naming where) a record
whose episode the split does not have, whose house, direction, text, start or number of waypoints
is not that episode's, whose path is not made of legal moves from the start (each step a turn of
90 degrees on the spot, a move of one node along the heading through no wall, or staying put), or
whose ``steps``, ``bumps``, ``reached``, ``return``, ``outcome`` or ``shortest`` are not what the
path gives by the engine's rules (a waypoint counts after a step that ends in its region once the
earlier ones are reached, several at once if the node lies in each; +0.05 per intermediate one,
+1.0 for the last; the episode ends there, or at the split's step limit).

What one record cannot show: whether a forward that stayed put was blocked by another robot (a
bump into a free node is legal only if a companion held or claimed it), so a record is not
checked against its round's companions. A path that stays put when it could have moved is
therefore accepted; it never helps a score.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Mapping
from typing import Any

from benchmark.records import RecordError

__all__ = ["verify_record"]

INTERMEDIATE, FINAL = 0.05, 1.0


#: id(split) -> (the oracle's shortest length of each episode verified so far, each house's walls as
#: nested lists), kept while the split object lives (a log's records share one split; the tables
#: read thousands of records of each). Splits do not hash (their fields are mappings), hence the id.
_PER_SPLIT: dict[int, tuple[dict[int, int], dict[str, list]]] = {}


def _split_facts(split: Any) -> tuple[dict[int, int], dict[str, list]]:
    key = id(split)
    facts = _PER_SPLIT.get(key)
    if facts is None:
        facts = ({}, {name: house.blocked.tolist() for name, house in split.houses.items()})
        try:
            weakref.finalize(split, _PER_SPLIT.pop, key, None)  # forgotten with the split: ids are reused
            _PER_SPLIT[key] = facts
        except TypeError:  # an object that cannot be weakly referenced: not cached
            pass
    return facts


def _fail(where: str, message: str) -> RecordError:
    return RecordError(f"{where}: {message}")


def verify_record(record: Mapping[str, Any], split: Any, where: str = "record") -> None:
    """Raise :class:`RecordError` (``where``: the record's ``file:line``) if ``record`` is not a true
    episode of ``split`` (see the module docstring); return None when it is."""
    from envs.world.house import DELTAS
    from envs.world.paths import value_table

    index = record["episode"]
    if not 0 <= index < len(split.episodes):
        raise _fail(where, f"episode {index} is not an episode of split {split.name!r} (0 to {len(split.episodes) - 1})")
    episode = split.episodes[index]
    direction = split.direction_of(episode)
    expected = {"house": episode.house, "direction": episode.direction, "text": direction.text,
                "start": [int(v) for v in episode.start], "waypoints": len(direction.steps)}
    for key, value in expected.items():
        if record[key] != value:
            raise _fail(where, f"episode {index}'s {key} is {value!r}, the record says {record[key]!r}")
    house = split.house_of(episode)
    lengths, walls = _split_facts(split)
    blocked = walls[episode.house]
    path = [tuple(p) for p in record["path"]]
    if not path or path[0] != tuple(expected["start"]):
        raise _fail(where, f"the path does not begin at the episode's start {tuple(expected['start'])}")
    steps = len(path) - 1
    if record["steps"] != steps:
        raise _fail(where, f"steps is {record['steps']}, the path has {steps}")
    if steps > split.step_limit:
        raise _fail(where, f"the path has {steps} steps, more than the split's step limit {split.step_limit}")
    regions = [step.region for step in direction.steps]
    reached: list[int | None] = [None] * len(regions)
    k = bumps = 0
    ret = 0.0
    rows, cols = house.grid_shape
    for t, ((r, c, h), (r2, c2, h2)) in enumerate(zip(path, path[1:]), start=1):
        if k == len(regions):
            raise _fail(where, f"the path goes on after the last waypoint was reached at step {t - 1}")
        if not (0 <= r2 < rows and 0 <= c2 < cols and 0 <= h2 < 4):
            raise _fail(where, f"step {t}: pose {(r2, c2, h2)} is outside house {house.name!r}")
        if (r2, c2) == (r, c):
            if h2 == h:
                bumps += 1  # a forward that stayed put
            elif h2 not in ((h + 1) % 4, (h - 1) % 4):
                raise _fail(where, f"step {t}: from heading {h} to {h2} is no single turn")
        else:
            dr, dc = DELTAS[h]
            if h2 != h or (r2, c2) != (r + dr, c + dc) or blocked[r][c][h]:
                raise _fail(where, f"step {t}: {(r, c, h)} -> {(r2, c2, h2)} is not a legal move in house {house.name!r}")
        while k < len(regions) and (r2, c2) in regions[k]:
            reached[k] = t
            ret += FINAL if k == len(regions) - 1 else INTERMEDIATE
            k += 1
    if k < len(regions) and steps < split.step_limit:
        claim = " (the record says full)" if record.get("outcome") == "full" else ""
        raise _fail(where, f"the episode stops at step {steps}, before its last waypoint and the step limit "
                           f"{split.step_limit}{claim}")
    recomputed = {"bumps": bumps, "reached": reached,
                  "outcome": "full" if k == len(regions) else "partial" if k else "none"}
    for key, value in recomputed.items():
        if record[key] != value:
            raise _fail(where, f"{key} is {record[key]!r}, the path gives {value!r}")
    if not math.isclose(float(record["return"]), ret, abs_tol=1e-9):
        raise _fail(where, f"return is {record['return']!r}, the path gives {ret!r}")
    if index not in lengths:
        lengths[index] = value_table(house, direction.waypoints).distance(episode.start)
    shortest = lengths[index]
    if record["shortest"] != shortest:
        raise _fail(where, f"shortest is {record['shortest']!r}, the oracle's is {shortest}")
