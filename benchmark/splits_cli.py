"""``python -m benchmark splits [NAME]``: list the registered splits, or describe one.

``--oracle [NAME...]`` prints the oracle's longest episode and load time per split. The shipped data
files (the frozen generated splits, the vocabulary) are rebuilt by ``python tools/build_data.py``.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    """List split names one per line; with a name, describe that split (``--json`` for JSON)."""
    import argparse

    from envs.tasks import splits

    parser = argparse.ArgumentParser(prog="python -m benchmark splits", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("names", nargs="*", metavar="NAME", help="a split to describe")
    parser.add_argument("--json", action="store_true", help="print the description as JSON")
    parser.add_argument("--oracle", action="store_true", help="oracle's longest episode, load time, step limit")
    args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    try:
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
