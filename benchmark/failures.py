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

``--by-direction N`` also says how the failures of each split fall over its directions (records of
every seed and start of one direction together): in how many directions, the fewest directions that
hold half of them, how many directions failed in every episode and how many in none, and the ``N``
directions that failed most, with their text.

Pure over the records and the split's houses (no env is run).
"""

from __future__ import annotations

import argparse
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

__all__ = ["KINDS", "by_direction", "failure_kind", "failure_shares"]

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


def by_direction(records: Iterable[Mapping[str, Any]]) -> dict[str, Any]:
    """How the failed episodes of ``records`` fall over their directions (``record["direction"]``):
    ``{"directions": d, "failed": f, "half": k, "always": a, "never": v, "worst": [(direction, text,
    failed, episodes), ...]}``, where ``half`` is the fewest directions holding at least half of the
    failures, ``always`` the directions failed in every episode and ``never`` those failed in none;
    ``worst`` is every direction with a failure, the most failed first (ties by name).

    With records of several seeds (``record["seed"]``), also ``"agree"``: of the directions one
    seed fails at least once, the share another seed fails too, and ``"base"``: the share of all
    directions a seed fails, both averaged over the ordered pairs of seeds (None with one seed)."""
    episodes: Counter[str] = Counter()
    failed: Counter[str] = Counter()
    text: dict[str, str] = {}
    by_seed: dict[Any, set[str]] = {}
    for record in records:
        direction = record["direction"]
        episodes[direction] += 1
        text.setdefault(direction, record.get("text", ""))
        failures = by_seed.setdefault(record.get("seed"), set())
        if record["outcome"] != "full":
            failed[direction] += 1
            failures.add(direction)
    pairs = [(a, b) for a in by_seed for b in by_seed if a != b and by_seed[a]]
    agree = sum(len(by_seed[a] & by_seed[b]) / len(by_seed[a]) for a, b in pairs) / len(pairs) if pairs else None
    base = sum(len(by_seed[b]) / len(episodes) for _, b in pairs) / len(pairs) if pairs else None
    worst = sorted(failed, key=lambda d: (-failed[d], d))
    total, held, half = sum(failed.values()), 0, 0
    for direction in worst:
        if 2 * held >= total:
            break
        held += failed[direction]
        half += 1
    return {"directions": len(episodes), "failed": total, "half": half,
            "always": sum(failed[d] == episodes[d] for d in episodes),
            "never": sum(failed[d] == 0 for d in episodes), "agree": agree, "base": base,
            "worst": [(d, text[d], failed[d], episodes[d]) for d in worst]}


def main(argv: Sequence[str] | None = None) -> int:
    from pathlib import Path

    from benchmark.records import read_records
    from envs.tasks.splits import load_split

    parser = argparse.ArgumentParser(prog="python -m benchmark failures", description=__doc__.split("\n\n")[0])
    parser.add_argument("--agents", nargs="+", required=True,
                        help="leaderboard names: every seed's log in results/logs/<agent>/")
    parser.add_argument("--splits", nargs="+", default=None, help="default: every split with a log")
    parser.add_argument("--results", default="results")
    parser.add_argument("--by-direction", type=int, default=0, metavar="N",
                        help="also how each split's failures fall over its directions, and its N most failed ones")
    args = parser.parse_args(argv)
    if args.by_direction < 0:
        parser.error(f"--by-direction must be at least 0, got {args.by_direction}")
    spread: list[tuple[str, str, dict[str, Any]]] = []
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
            if args.by_direction:
                spread.append((agent, split_name, by_direction(by_split[split_name])))
    for agent, split_name, d in spread:
        print(f"\n{agent} on {split_name}: {d['failed']} failed episodes in {d['directions'] - d['never']} of its "
              f"{d['directions']} directions, half of them in {d['half']}; {d['always']} directions failed in every "
              f"episode, {d['never']} in none."
              + ("" if d["agree"] is None else
                 f" Of the directions one seed fails, another fails {100 * d['agree']:.0f}% (of all directions: "
                 f"{100 * d['base']:.0f}%).") + " The most failed:")
        for direction, text, failed, episodes in d["worst"][:args.by_direction]:
            print(f"  {failed}/{episodes}  {direction}: {text}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
