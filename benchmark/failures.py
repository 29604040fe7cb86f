"""``python -m benchmark failures``: how the failed episodes of a log end.

A record's path holds the pose after every step, so a step whose pose is the one before it was a
forward that did not move: a bump (a turn changes the heading). A bump where the house has no wall or
furniture ahead was caused by another robot (it held or claimed the node). Each episode that did not
reach its goal is put in one class by its last :data:`WINDOW` steps:

- ``robots``: at least :data:`ROBOT_BUMPS` bumps into other robots (two robots that block each
  other, or a queue behind one);
- ``walls``: at least that many bumps into walls or furniture;
- ``turning``: the robot did not leave its node (it turned in place);
- ``wandering``: it moved on but never reached the goal.

Pure over the records and the split's houses (no env is run).
"""

from __future__ import annotations

import argparse
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

__all__ = ["KINDS", "failure_kind", "failure_shares"]

WINDOW = 20
ROBOT_BUMPS = 3
KINDS = ("robots", "walls", "turning", "wandering")


def failure_kind(record: Mapping[str, Any], house: Any) -> str | None:
    """The class of a failed episode (see the module docstring), or None for a full success."""
    if record["outcome"] == "full":
        return None
    path = [tuple(p) for p in record["path"]][-(WINDOW + 1):]
    robots = walls = 0
    for before, after in zip(path, path[1:]):
        if before != after:
            continue
        r, c, h = before
        if house.blocked[r, c, h]:
            walls += 1
        else:
            robots += 1
    if robots >= ROBOT_BUMPS:
        return "robots"
    if walls >= ROBOT_BUMPS:
        return "walls"
    if len({p[:2] for p in path}) == 1:
        return "turning"
    return "wandering"


def failure_shares(records: Iterable[Mapping[str, Any]], houses: Mapping[str, Any]) -> dict[str, Any]:
    """``{"episodes": n, "failed": f, <kind>: count, ...}`` over ``records`` (houses by name)."""
    counts: Counter[str] = Counter()
    n = 0
    for record in records:
        n += 1
        kind = failure_kind(record, houses[record["house"]])
        if kind is not None:
            counts[kind] += 1
    return {"episodes": n, "failed": sum(counts.values()), **{k: counts[k] for k in KINDS}}


def main(argv: Sequence[str] | None = None) -> int:
    from pathlib import Path

    from benchmark.records import read_records
    from envs.tasks.splits import load_split

    parser = argparse.ArgumentParser(prog="python -m benchmark failures", description=__doc__.split("\n\n")[0])
    parser.add_argument("--agents", nargs="+", required=True,
                        help="leaderboard names: every seed's log in results/logs/<agent>/")
    parser.add_argument("--splits", nargs="+", default=None, help="default: every split with a log")
    parser.add_argument("--results", default="results")
    args = parser.parse_args(argv)
    print("| agent | split | episodes | failed | " + " | ".join(KINDS) + " |")
    print("|---|---|---|---|" + "---|" * len(KINDS))
    for agent in args.agents:
        paths = sorted((Path(args.results) / "logs" / agent).rglob("episodes.jsonl.gz"))  # the given language only
        by_split: dict[str, list] = {}
        for path in paths:
            for record in read_records(path):
                by_split.setdefault(record["split"], []).append(record)
        for split_name in sorted(by_split):
            if args.splits and split_name not in args.splits:
                continue
            shares = failure_shares(by_split[split_name], load_split(split_name).houses)
            failed = max(shares["failed"], 1)
            cells = " | ".join(f"{shares[k]} ({100 * shares[k] / failed:.0f}%)" for k in KINDS)
            print(f"| {agent} | {split_name} | {shares['episodes']} | {shares['failed']} | {cells} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
