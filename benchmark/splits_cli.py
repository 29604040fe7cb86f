"""``python -m benchmark splits [NAME]``: list the registered splits, or describe one."""

from __future__ import annotations

import json
import sys
from typing import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    """List split names one per line; with a name, describe that split (``--json`` for JSON)."""
    import argparse

    from envs.splits import UnknownSplitError, describe_split, list_splits

    parser = argparse.ArgumentParser(prog="python -m benchmark splits", description=__doc__)
    parser.add_argument("name", nargs="?", help="a split to describe")
    parser.add_argument("--json", action="store_true", help="print the description as JSON")
    args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    if args.name is None:
        for name in list_splits():
            print(name)
        return 0
    try:
        info = describe_split(args.name)
    except UnknownSplitError as error:
        print(error, file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(info, indent=1))
        return 0
    width = max(len(key) for key in info)
    for key, value in info.items():
        if isinstance(value, dict):
            value = ", ".join(f"{k}: {v}" for k, v in value.items()) or "-"
        elif isinstance(value, list):
            value = ", ".join(map(str, value)) or "-"
        print(f"{key.replace('_', ' '):<{width}}  {value}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
