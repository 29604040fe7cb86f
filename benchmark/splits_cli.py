"""``python -m benchmark splits [NAME]``: list the registered splits, or describe one.

Maintenance flags (also ``python -m benchmark.splits_cli ...``):
``--oracle [NAME...]`` prints the oracle's longest episode and load time per split;
``--build-generated`` rewrites ``envs/data/generated/*.json.gz`` (the frozen generated splits) from
the table and the generator; ``--check-generated`` exits 1 when a shipped file is stale. After
rebuilding, run ``python -m envs.language build-vocab`` as well.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    """List split names one per line; with a name, describe that split (``--json`` for JSON)."""
    import argparse

    from envs import splits

    parser = argparse.ArgumentParser(prog="python -m benchmark splits", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("names", nargs="*", metavar="NAME", help="a split to describe")
    parser.add_argument("--json", action="store_true", help="print the description as JSON")
    parser.add_argument("--oracle", action="store_true", help="oracle's longest episode, load time, step limit")
    parser.add_argument("--build-generated", action="store_true", help="rewrite the shipped generated splits")
    parser.add_argument("--check-generated", action="store_true", help="exit 1 if a shipped generated split is stale")
    args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    try:
        if args.build_generated:
            for name, size in splits.build_generated_files(args.names or None).items():
                print(f"{splits.generated_file(name)}: {size} bytes")
            return 0
        if args.check_generated:
            stale = splits.stale_generated_files()
            print("stale: " + ", ".join(stale) if stale else "every shipped generated split is up to date")
            return 1 if stale else 0
        if args.oracle:
            for name in args.names or splits.list_splits():
                r = splits.oracle_report(name)
                print(f"{name}: load {r['load_seconds']:.2f} s, {r['episodes']} episodes, oracle longest {r['longest']} "
                      f"(mean {r['mean']:.1f}), infeasible {r['infeasible']}, step limit {r['step_limit']} "
                      f"(at least {r['suggested_step_limit']})")
            return 0
        if not args.names:
            for name in splits.list_splits():
                print(name)
            return 0
        for name in args.names:
            info = splits.describe_split(name)
            if args.json:
                print(json.dumps(info, indent=1))
                continue
            width = max(len(key) for key in info)
            for key, value in info.items():
                if isinstance(value, dict):
                    value = ", ".join(f"{k}: {v}" for k, v in value.items()) or "-"
                elif isinstance(value, list):
                    value = ", ".join(map(str, value)) or "-"
                print(f"{key.replace('_', ' '):<{width}}  {value}")
    except splits.UnknownSplitError as error:
        print(error, file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
