"""Tokenizer, vocabulary and encoding."""

from __future__ import annotations

import numpy as np
import pytest

from envs.language import MAX_TOKENS, PAD_ID, UNK_ID, Vocabulary, tokenize


@pytest.mark.parametrize("text, tokens", [
    ("Exit the room, then turn left.", ["exit", "the", "room", ",", "then", "turn", "left", "."]),
    ("Go straight until you reach a doorway.Turn RIGHT",
     ["go", "straight", "until", "you", "reach", "a", "doorway", ".", "turn", "right"]),
    ("Where's the TV? Stop!", ["where's", "the", "tv", "?", "stop", "!"]),
    ("Don\u2019t stop; keep going: 2nd left", ["don't", "stop", ";", "keep", "going", ":", "2nd", "left"]),
    ("  'the kids' bedroom'  ", ["the", "kids", "bedroom"]),
    ("(go) \"through\" the door -- then left", ["go", "through", "the", "door", "then", "left"]),
    ("", []),
])
def test_tokenize(text, tokens):
    assert tokenize(text) == tokens


def small_vocab() -> Vocabulary:
    return Vocabulary.from_corpus(["Exit the room, then turn left.", "Turn right."])


def test_vocabulary_layout_and_encoding():
    vocab = small_vocab()
    assert vocab.tokens == ("<pad>", "<unk>", ",", ".", "exit", "left", "right", "room", "the", "then", "turn")
    ids = vocab.encode("Turn left, exit.")
    assert ids.dtype == np.int64 and ids.shape == (MAX_TOKENS,)
    assert ids[:5].tolist() == [10, 5, 2, 4, 3] and (ids[5:] == PAD_ID).all()
    assert vocab.decode(ids) == ["turn", "left", ",", "exit", "."]


def test_unknown_words_are_counted_not_fatal():
    vocab = small_vocab()
    ids, missing = vocab.encode("turn left at the piano, then the piano again", return_unknown=True)
    assert missing == 4  # at, piano, piano, again
    assert ids[2] == UNK_ID and ids[4] == UNK_ID
    assert vocab.unknown == {"piano": 2, "at": 1, "again": 1}
    assert vocab.unknown_tokens("the sofa") == ["sofa"]


def test_too_long_direction_names_itself():
    vocab = small_vocab()
    with pytest.raises(ValueError, match=r"direction 'd7' has 65 tokens, more than max_tokens=64"):
        vocab.encode("left " * 65, name="d7")
    assert vocab.encode("left " * 64).tolist() == [5] * 64


def test_save_load_round_trip(tmp_path):
    vocab = small_vocab()
    vocab.save(tmp_path / "v.txt")
    assert Vocabulary.load(tmp_path / "v.txt").tokens == vocab.tokens
    (tmp_path / "bad.txt").write_text("left\nright\n")
    with pytest.raises(ValueError, match="must start with '<pad>', '<unk>'"):
        Vocabulary.load(tmp_path / "bad.txt")
