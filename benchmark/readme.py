"""README's two results tables, rebuilt from ``results/leaderboard.md`` so that they cannot go stale.

    python -m benchmark readme            # rewrite the tables in README.md in place
    python -m benchmark readme --check    # exit 1, naming each stale row, if README.md is out of date

README.md holds two generated tables, each between a pair of markers::

    <!-- begin baselines table: python -m benchmark readme -->
    ...
    <!-- end baselines table -->

- ``baselines``: the oracle and the simple baselines, plus the paper's published figures;
- ``reference``: the headline reference agents (:data:`REFERENCE`: the imitation agents and the DQN
  ones trained on each training split for the full budget), with their seed counts. Their variants
  (``-greedy``, ``-norule``, ``-200k``, ``-gen-150k``) are in ``results/leaderboard.md`` only, so
  that README stays short.

Both show full success in percent on :data:`README_SPLITS` and the IQM over all the leaderboard's
splits, copied cell for cell from ``results/leaderboard.md`` (which ``python -m benchmark tables``
builds from the logs): a row of one seed shows its value; a row of several seeds the mean and the
95% t interval across seeds. The leaderboard's marks are kept: an agent shown as ``<agent>
(privileged)`` there is so here, and a cell of a run that is not the split's standard one (marked †
in the split's table, left out of the IQM; :mod:`benchmark.tables`) ends in †. Only the text
between the markers is touched, and the file is replaced atomically. The chain logs -> leaderboard.md -> README is checked by the test suite.
"""

from __future__ import annotations

import argparse
import difflib
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from benchmark.records import write_atomic
from benchmark.tables import PRIVILEGED

__all__ = ["BASELINES", "README_SPLITS", "REFERENCE", "TABLES", "Leaderboard", "ReadmeError", "parse_leaderboard", "render", "update_readme"]

#: The splits README's tables show, in this order (the leaderboard has all of them).
README_SPLITS: tuple[str, ...] = (
    "paper-novel-v0", "paper-newstart-v0", "paper-train-v0", "paper-table1-v0",
    "gen-newstart-v0", "gen-novel-v0", "gen-unseen-v0",
)
BASELINES: tuple[str, ...] = ("oracle", "turn-at-wall", "random", "forward")
#: The reference agents README shows, in this order (every other row is in results/leaderboard.md).
REFERENCE: tuple[str, ...] = (
    "follownet-il", "no-attention-il", "follownet", "no-attention", "follownet-gen", "no-attention-gen",
)
#: table name -> the leaderboard agents it shows, in order
TABLES: dict[str, tuple[str, ...]] = {
    "baselines": BASELINES,
    "reference": REFERENCE,
}


class ReadmeError(ValueError):
    """README or leaderboard text that this module cannot read; the message says which file and where."""


@dataclass
class Leaderboard:
    """What README's tables need from leaderboard.md."""

    splits: list[str]
    iqm: dict[str, str] = field(default_factory=dict)  # agent -> the IQM cell, "5.4 [4.5, 6.6] (13 splits)"
    paper: dict[str, dict[str, str]] = field(default_factory=dict)  # agent -> split -> "52.0"
    full: dict[str, dict[str, str]] = field(default_factory=dict)  # agent -> split -> "15.0 [2.3, 27.7]"
    seeds: dict[str, dict[str, int]] = field(default_factory=dict)  # agent -> split -> seeds
    privileged: set[str] = field(default_factory=set)  # agents shown as "<agent> (privileged)"


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def _agent(cell: str) -> tuple[str, bool, bool]:
    """``(agent, privileged, marked)`` of a leaderboard row's first cell, ``follownet (privileged) †``."""
    marked = cell.endswith(" †")
    cell = cell.removesuffix(" †")
    return cell.removesuffix(PRIVILEGED), cell.endswith(PRIVILEGED), marked


def parse_leaderboard(text: str, source: str = "results/leaderboard.md") -> Leaderboard:
    """Read the "Full success by split" table and each split's table of a leaderboard.md."""
    lines = text.splitlines()
    try:
        start = lines.index("## Full success by split")
    except ValueError:
        raise ReadmeError(f"{source}: no '## Full success by split' section; rebuild it with "
                          "`python -m benchmark tables`") from None
    head = next((i for i in range(start, len(lines)) if lines[i].startswith("| agent |")), None)
    if head is None:
        raise ReadmeError(f"{source}: the 'Full success by split' section has no table")
    columns = _cells(lines[head])
    board = Leaderboard(splits=columns[1:-1])
    missing = [s for s in README_SPLITS if s not in board.splits]
    if missing:
        raise ReadmeError(f"{source}:{head + 1}: the 'Full success by split' table has no column for "
                          f"{', '.join(missing)}, which README's tables show")
    for i in range(head + 2, len(lines)):
        if not lines[i].startswith("|"):
            break
        cells = _cells(lines[i])
        if len(cells) != len(columns):
            raise ReadmeError(f"{source}:{i + 1}: {len(cells)} cells, the header has {len(columns)}")
        agent, privileged, _ = _agent(cells[0])
        if agent.startswith("paper: "):
            board.paper[agent.removeprefix("paper: ")] = dict(zip(board.splits, cells[1:-1]))
        else:
            board.iqm[agent] = cells[-1]
            if privileged:
                board.privileged.add(agent)
    split, in_table = None, False
    for i, line in enumerate(lines):
        if line.startswith("#"):
            split, in_table = (line[3:] if line.startswith("## ") and line[3:] in board.splits else None), False
        elif split and line.startswith("| agent | seeds | episodes | full |"):
            in_table = True
        elif not line.startswith("|"):
            split = split if not in_table else None  # the split's table ends at its first non-table line
            in_table = False
        elif in_table and line.startswith("| ") and not line.startswith("| paper: "):
            cells = _cells(line)
            if len(cells) < 4:
                raise ReadmeError(f"{source}:{i + 1}: a row of {split}'s table with {len(cells)} cells")
            try:
                seeds = int(cells[1])
            except ValueError:
                raise ReadmeError(f"{source}:{i + 1}: seeds {cells[1]!r} of {cells[0]} on {split} is not a number") from None
            agent, _, marked = _agent(cells[0])
            board.full.setdefault(agent, {})[split] = cells[3] + (" †" if marked else "")
            board.seeds.setdefault(agent, {})[split] = seeds
    return board


def _seeds_label(counts: set[int]) -> str:
    if not counts:
        return "no seeds"
    low, high = min(counts), max(counts)
    if low == high:
        return f"{low} seed" + ("s" if low != 1 else "")
    return f"{low}-{high} seeds"


def render(name: str, board: Leaderboard) -> str:
    """The text of README's table ``name`` (no markers), rows in :data:`TABLES` order; agents not on
    the leaderboard are left out."""
    lines = ["| agent | " + " | ".join(README_SPLITS) + " | IQM over the splits |",
             "|" + "---|" * (len(README_SPLITS) + 2)]
    for agent in TABLES[name]:
        if agent not in board.iqm:
            continue
        seeds = board.seeds.get(agent, {})
        shown = agent + (PRIVILEGED if agent in board.privileged else "")
        label = shown if name == "baselines" else f"{shown} ({_seeds_label(set(seeds.values()))})"
        cells = []
        for split in README_SPLITS:
            cell = board.full.get(agent, {}).get(split, "—")
            if seeds.get(split) == 1:  # one seed: the value alone (its Wilson interval is in leaderboard.md)
                cell = cell.split(" [")[0].removesuffix(" †") + (" †" if cell.endswith(" †") else "")
            cells.append(cell)
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {board.iqm[agent]} |")
    if name == "baselines":
        for agent, by_split in board.paper.items():
            cells = [by_split.get(s, "—") for s in README_SPLITS]
            lines.append(f"| paper: {agent} | " + " | ".join(cells) + " | — |")
    return "\n".join(lines)


def _markers(name: str) -> tuple[str, str]:
    return f"<!-- begin {name} table: python -m benchmark readme -->", f"<!-- end {name} table -->"


def update_readme(readme: str, board: Leaderboard, source: str = "README.md") -> str:
    """``readme`` with the text between each table's markers replaced by :func:`render`."""
    for name in TABLES:
        begin, end = _markers(name)
        counts = readme.count(begin), readme.count(end)
        if counts != (1, 1) or readme.index(begin) > readme.index(end):
            raise ReadmeError(f"{source}: needs exactly one '{begin}' ... '{end}' block, found "
                              f"{counts[0]} begin and {counts[1]} end markers"
                              + (", the end first" if counts == (1, 1) else ""))
        start, stop = readme.index(begin), readme.index(end)
        readme = f"{readme[:start]}{begin}\n{render(name, board)}\n{readme[stop:]}"
    return readme


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmark readme", description=__doc__.splitlines()[0])
    parser.add_argument("--readme", default="README.md", help="the README to update")
    parser.add_argument("--leaderboard", default="results/leaderboard.md", help="the leaderboard to copy from")
    parser.add_argument("--check", action="store_true", help="change nothing; exit 1 if README is out of date")
    args = parser.parse_args(argv)
    try:
        board = parse_leaderboard(Path(args.leaderboard).read_text(encoding="utf-8"), args.leaderboard)
        old = Path(args.readme).read_text(encoding="utf-8")
        new = update_readme(old, board, args.readme)
    except (OSError, ReadmeError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    if new == old:
        print(f"{args.readme}: tables up to date")
        return 0
    if args.check:
        diff = difflib.unified_diff(old.splitlines(), new.splitlines(), args.readme, "from " + args.leaderboard,
                                    lineterm="", n=0)
        print(f"{args.readme} is out of date; run `python -m benchmark readme`:", file=sys.stderr)
        print("\n".join(diff), file=sys.stderr)
        return 1
    write_atomic(Path(args.readme), new)
    print(f"{args.readme}: tables rewritten from {args.leaderboard}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
