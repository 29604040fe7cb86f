"""``python -m benchmark phrasing``: how much of people's phrasing the grounded generator can say.

A step text's *pattern* is in the generator's reach when the text, lower-cased and stripped of
punctuation, is a sequence of the generator's clauses (:data:`envs.language.grounded.LEXICON`, each
optionally after "turn left and" / "turn right and", with its slots filled by any verb, side,
ordinal, room or furniture word it uses), joined by "then", "and" or nothing, optionally opened by
"then" or "and". This is a statement about wording, not truth: the generator says a phrase only
where it is true of the route, so a pattern in reach can be learnt from generated directions.

Prints the share of ``paper-train-v0``'s step texts (distinct texts, and all step occurrences) whose
pattern is in reach, and lists the others (``--missing``): the phrasing a wider generator would add.
"""

from __future__ import annotations

import argparse
import re
from collections.abc import Iterable, Sequence
from functools import cache

__all__ = ["in_reach", "normalise", "phrasing_share"]


def normalise(text: str) -> str:
    """Lower case, words only, single spaces."""
    return " ".join(re.findall(r"[a-z]+", text.lower()))


@cache
def _pattern(lexicon: str = "v1") -> re.Pattern[str]:
    from envs.language.grounded import GO_WORDS, LEXICONS, ORDINALS, SIDE_WORDS, room_word, thing_word
    from envs.world.catalog import FURNITURE, ROOM_TYPES

    LEXICON = LEXICONS[lexicon]

    def alternatives(words: Iterable[str]) -> str:
        return "(?:" + "|".join(sorted({re.escape(normalise(w)) for w in words}, key=len, reverse=True)) + ")"

    slots = {"go": alternatives(GO_WORDS), "side": alternatives(SIDE_WORDS.values()), "ordinal": alternatives(ORDINALS),
             "room": alternatives(room_word(r) for r in ROOM_TYPES),
             "room2": alternatives(room_word(r) for r in ROOM_TYPES),
             "thing": alternatives(thing_word(k.name) for k in FURNITURE)}

    def template(text: str) -> str:
        parts = re.split(r"(\{[a-z0-9]+\})", text)
        out = []
        for part in parts:
            if part.startswith("{"):
                out.append(slots[part[1:-1]])
            else:
                out.append(re.escape(normalise(part)).replace(r"\ ", " ") if normalise(part) else "")
        return " ".join(p for p in out if p)

    clauses = [template(t) for kind, templates in LEXICON.items() if kind != "turn_prefix" for t in templates]
    prefix = "(?:" + "|".join(template(t) for t in LEXICON["turn_prefix"]) + " )?"
    clause = prefix + "(?:" + "|".join(sorted(clauses, key=len, reverse=True)) + ")"
    return re.compile(rf"(?:(?:then|and) )?{clause}(?: (?:(?:then|and) )?{clause})*")


def in_reach(text: str, lexicon: str = "v1") -> bool:
    """Whether the step text's pattern is one the generator can say with ``lexicon`` (``"v1"``, the
    registered splits' :data:`~envs.language.grounded.LEXICON`, or ``"wide"``; see the module docstring)."""
    return _pattern(lexicon).fullmatch(normalise(text)) is not None


def phrasing_share(texts: Sequence[str], lexicon: str = "v1") -> tuple[float, float, list[str]]:
    """(share of distinct texts in reach, share of all texts in reach, the distinct texts out of reach)."""
    distinct = sorted(set(texts))
    missing = [t for t in distinct if not in_reach(t, lexicon)]
    out = set(missing)
    return (1 - len(missing) / len(distinct), sum(t not in out for t in texts) / len(texts), missing)


def main(argv: Sequence[str] | None = None) -> int:
    from envs.tasks.splits import load_split

    parser = argparse.ArgumentParser(prog="python -m benchmark phrasing", description=__doc__.split("\n\n")[0])
    parser.add_argument("--split", default="paper-train-v0", help="split whose step texts are measured")
    parser.add_argument("--lexicon", default="v1", choices=("v1", "wide"),
                        help="v1: the registered splits' templates; wide: envs.language.grounded.WIDE_LEXICON")
    parser.add_argument("--missing", action="store_true", help="list the step texts out of the generator's reach")
    args = parser.parse_args(argv)
    split = load_split(args.split)
    texts = [step.text for d in split.directions.values() for step in d.steps]
    distinct, occurrences, missing = phrasing_share(texts, args.lexicon)
    print(f"{args.split} ({args.lexicon} lexicon): {100 * distinct:.1f}% of its {len(set(texts))} distinct step texts and "
          f"{100 * occurrences:.1f}% of its {len(texts)} steps have a pattern the grounded generator can say")
    if args.missing:
        print("\n".join(f"  {t}" for t in missing))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
