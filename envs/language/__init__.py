"""The language layer: the shipped vocabulary and tokenizer, directions as data, direction files, and the
grounded generator that describes routes in a house (:mod:`envs.language.grounded`).

Builds on :mod:`envs.world` only. ``from envs.language import tokenize, load_vocabulary`` is the
short form of :mod:`envs.language.vocabulary`.
"""

from envs.language.vocabulary import (
                                      MAX_TOKENS,
                                      PAD_ID,
                                      UNK_ID,
                                      Vocabulary,
                                      encode,
                                      load_vocabulary,
                                      tokenize,
                                      vocab_path,
)

__all__ = ["MAX_TOKENS", "PAD_ID", "UNK_ID", "Vocabulary", "encode", "load_vocabulary", "tokenize", "vocab_path"]
