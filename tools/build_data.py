"""Rebuild the data files the package ships from their sources (an authoring tool; not installed).

``python tools/build_data.py generated [NAME ...] [--check]`` rewrites ``envs/data/generated/*.json.gz``
(the frozen generated splits) from the table of splits and the generator; ``python tools/build_data.py
vocab [--check]`` rewrites ``envs/data/vocab.txt`` from the training splits' directions. With
``--check`` nothing is written and the exit status is 1 when a file is out of date. Rebuild the
generated splits first, then the vocabulary. Tests check that both are up to date.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from envs.language.vocabulary import Vocabulary, vocab_path
from envs.tasks import splits


def build_vocabulary() -> Vocabulary:
    """The vocabulary the training splits imply now (compare with the shipped file)."""
    return Vocabulary.from_corpus([direction.text for direction in splits.training_directions()])


def vocab(check: bool, output: Path | None = None) -> int:
    fresh = build_vocabulary()
    path = output or vocab_path()
    if check:
        current = Vocabulary.load(path) if path.exists() else None
        if current is not None and current.tokens == fresh.tokens:
            print(f"{path}: up to date ({len(fresh)} tokens)")
            return 0
        old = set(current.tokens) if current else set()
        print(f"{path}: out of date; added {sorted(set(fresh.tokens) - old)}, removed {sorted(old - set(fresh.tokens))}")
        return 1
    fresh.save(path)
    print(f"wrote {path}: {len(fresh)} tokens")
    return 0


def generated(names: Sequence[str], check: bool) -> int:
    names = list(names) or splits.generated_splits()
    if check:
        stale = [n for n in splits.stale_generated_files() if n in names]
        print("stale: " + ", ".join(stale) if stale else "every shipped generated split is up to date")
        return 1 if stale else 0
    splits.generated_dir().mkdir(parents=True, exist_ok=True)
    for name in names:
        data = splits.regenerate(name)
        splits.generated_file(name).write_bytes(data)
        print(f"{splits.generated_file(name)}: {len(data)} bytes")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python tools/build_data.py", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    g = sub.add_parser("generated", help="rewrite the frozen generated splits from the table and the generator")
    g.add_argument("names", nargs="*", metavar="NAME", help="splits to rebuild (default: every generated split)")
    g.add_argument("--check", action="store_true", help="only report stale files (exit 1 if any)")
    v = sub.add_parser("vocab", help="rewrite envs/data/vocab.txt from the training splits")
    v.add_argument("--check", action="store_true", help="only report whether the file is up to date (exit 1 if not)")
    v.add_argument("--output", type=Path, default=None, help="write here instead of the package's file")
    args = parser.parse_args(argv)
    if args.command == "generated":
        return generated(args.names, args.check)
    return vocab(args.check, args.output)


if __name__ == "__main__":
    sys.exit(main())
