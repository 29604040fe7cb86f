"""Tokenizer and frozen vocabulary for direction text.

As in the paper, text is lower-cased and every word and every punctuation mark (commas, periods, and
also ``? ! ; :``) is its own token. Apostrophes inside a word stay part of it (``don't``, ``room's``);
curly apostrophes are normalised to ``'``; other characters (quotes, brackets, dashes between words)
are separators. The vocabulary is a committed file, ``envs/data/vocab.txt``: id 0 is ``<pad>``, id 1
``<unk>``, then the sorted tokens of the training directions of every training split. Regenerate it
with ``python tools/build_data.py vocab`` (a test checks that it is up to date).
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Iterable, Sequence
from functools import lru_cache
from importlib import resources
from pathlib import Path

import numpy as np

MAX_TOKENS = 64
PAD, UNK = "<pad>", "<unk>"
PAD_ID, UNK_ID = 0, 1
PUNCTUATION = ".,?!;:"

# A word is letters/digits, optionally joined by inner apostrophes or hyphens ("don't", "t-shirt");
# each punctuation mark is a token of its own.
_TOKEN = re.compile(r"[a-z0-9]+(?:['\-][a-z0-9]+)*|[.,?!;:]")
_APOSTROPHES = str.maketrans({"\u2019": "'", "\u2018": "'", "`": "'"})


def tokenize(text: str) -> list[str]:
    """Lower-case ``text`` and split it into words and punctuation marks, in order.

    >>> tokenize("Exit the room, then turn LEFT.")
    ['exit', 'the', 'room', ',', 'then', 'turn', 'left', '.']
    """
    return _TOKEN.findall(text.lower().translate(_APOSTROPHES))


def vocab_path() -> Path:
    """Path of the shipped vocabulary file."""
    return Path(str(resources.files("envs") / "data" / "vocab.txt"))


class Vocabulary:
    """A fixed token <-> id table. ``unknown`` counts every out-of-vocabulary token ever encoded."""

    def __init__(self, tokens: Sequence[str]) -> None:
        tokens = list(tokens)
        if tokens[:2] != [PAD, UNK]:
            raise ValueError(f"a vocabulary must start with {PAD!r}, {UNK!r}; got {tokens[:2]!r}")
        if len(set(tokens)) != len(tokens):
            dupes = sorted(t for t, n in Counter(tokens).items() if n > 1)
            raise ValueError(f"vocabulary has duplicate tokens: {dupes}")
        self.tokens: tuple[str, ...] = tuple(tokens)
        self.ids: dict[str, int] = {token: i for i, token in enumerate(self.tokens)}
        self.unknown: Counter[str] = Counter()

    @classmethod
    def from_corpus(cls, texts: Iterable[str]) -> Vocabulary:
        """``<pad>``, ``<unk>``, then the sorted distinct tokens of ``texts``."""
        words = {token for text in texts for token in tokenize(text)}
        return cls([PAD, UNK, *sorted(words - {PAD, UNK})])

    @classmethod
    def load(cls, path: str | Path | None = None) -> Vocabulary:
        """Read a vocabulary file (one token per line); the shipped one by default."""
        path = vocab_path() if path is None else Path(path)
        lines = path.read_text(encoding="utf-8").splitlines()
        return cls([line for line in lines if line])

    def save(self, path: str | Path | None = None) -> None:
        """Write one token per line, atomically."""
        path = vocab_path() if path is None else Path(path)
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text("\n".join(self.tokens) + "\n", encoding="utf-8")
        tmp.replace(path)

    def __len__(self) -> int:
        return len(self.tokens)

    def __contains__(self, token: object) -> bool:
        return token in self.ids

    def unknown_tokens(self, text: str) -> list[str]:
        """Tokens of ``text`` that are not in the vocabulary, in order (with repeats)."""
        return [token for token in tokenize(text) if token not in self.ids]

    def encode(self, text: str, max_tokens: int = MAX_TOKENS, *, name: str | None = None,
               return_unknown: bool = False) -> np.ndarray | tuple[np.ndarray, int]:
        """int64 [max_tokens] token ids padded with 0; unknown tokens map to ``<unk>`` and are counted.

        ``name`` (e.g. the direction id) is used in the error raised when the text has more than
        ``max_tokens`` tokens: our directions must fit, so truncating silently would hide a bug.
        With ``return_unknown=True`` returns ``(ids, number of unknown tokens)``.
        """
        tokens = tokenize(text)
        if len(tokens) > max_tokens:
            label = f"direction {name!r}" if name else f"direction {text[:60]!r}"
            raise ValueError(f"{label} has {len(tokens)} tokens, more than max_tokens={max_tokens}")
        ids = np.zeros(max_tokens, dtype=np.int64)
        missing = 0
        for i, token in enumerate(tokens):
            index = self.ids.get(token)
            if index is None:
                self.unknown[token] += 1
                missing += 1
                index = UNK_ID
            ids[i] = index
        return (ids, missing) if return_unknown else ids

    def decode(self, ids: Iterable[int]) -> list[str]:
        """Tokens of ``ids``, padding dropped."""
        return [self.tokens[int(i)] for i in ids if int(i) != PAD_ID]


@lru_cache(maxsize=1)
def load_vocabulary() -> Vocabulary:
    """The shipped vocabulary (cached; its ``unknown`` counter is shared by every caller)."""
    return Vocabulary.load()


def encode(text: str, max_tokens: int = MAX_TOKENS, *, name: str | None = None) -> np.ndarray:
    """Encode with the shipped vocabulary; see :meth:`Vocabulary.encode`."""
    return load_vocabulary().encode(text, max_tokens, name=name)  # type: ignore[return-value]
