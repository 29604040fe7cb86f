"""Language controls: does an agent follow the words, or only the house?

A direction-following score means little until one knows what the score is without the direction.
Controls that take the language away are the standard check in vision-and-language navigation
(Thomason et al., 2019, "Shifting the Baseline: Single Modality Performance on Vision-and-Language
Navigation", with its wrong-instruction and vision-only agents; Zhu et al., 2022, "Diagnosing
Vision-and-Language Navigation: What Really Matters", with its word-order ablations). The evaluator can play a
split with the agent shown something other than its episode's direction, while the episode, its
waypoints, its rewards and its score stay those of the true direction:

- ``given``: the episode's own direction (the normal evaluation).
- ``swap``: another direction of the same house whose goal region is disjoint from the true one's,
  drawn per episode. An agent that follows its words goes somewhere else and fails; an agent that
  scores as well as with ``given`` reads its route from the start room alone.
- ``shuffle``: the direction's own words (and punctuation marks, as :func:`envs.language.tokenize`
  splits them: lower-cased) in a random order that differs from the true one, drawn per episode.
  The bag of words is kept and the order lost: what is left is what an agent gets from the words
  that name places without the order that says which comes first, or which way to turn after what.

Both draws come from a generator seeded by ``(seed, episode index, control)``, so a controlled run
is as reproducible as a normal one, and every agent evaluated with the same seed sees the same
substitutes. Every episode's substitute is drawn, and checked, before anything is played. The
shown text goes to the agent's ``reset`` info (``info["direction"]``) and its tokens to every
observation's ``instruction``; records get ``language`` (the control) and ``shown`` (the text
shown). ``python -m benchmark.evaluate --language swap ...`` runs one; ``python -m benchmark
controls`` the reference agents (:mod:`benchmark.controls_cli`; :mod:`benchmark.tables` writes
``results/tables/language_controls.md``).
A vision-only control (no words at all) is not offered: the reference networks attend over the
direction's tokens and have no meaning for an empty one.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "CONTROL_SPLITS",
    "LANGUAGE_CONTROLS",
    "ControlError",
    "ShownDirections",
    "check_control",
    "controlled_out",
    "reference_log",
]

#: The language an agent is shown; ``given`` is the normal evaluation.
LANGUAGE_CONTROLS: tuple[str, ...] = ("given", "swap", "shuffle")
#: The splits ``python -m benchmark controls`` plays: the paper-house ones, where the reference
#: agents learn enough for a control to say something.
CONTROL_SPLITS: tuple[str, ...] = ("paper-train-v0", "paper-newstart-v0", "paper-novel-v0", "paper-table1-v0")
_TAGS = {"swap": 1, "shuffle": 2}


class ControlError(ValueError):
    """An unknown language control, or a direction a control has no substitute for; names which."""


def controlled_out(split: str, language: str) -> str:
    """The run folder's name under ``results/runs/<agent>/``: the split's, with ``-language-<control>``."""
    return split if language == "given" else f"{split}-language-{language}"


def check_control(language: str) -> str:
    """``language`` if it names a control, else a :class:`ControlError` listing them."""
    if language not in LANGUAGE_CONTROLS:
        raise ControlError(f"unknown language control {language!r}; choose one of {', '.join(LANGUAGE_CONTROLS)}")
    return language


class ShownDirections:
    """What an agent is shown for each episode of ``split`` under ``language`` (text and tokens).

    ``vocabulary`` encodes the shown texts (the env's: ``env.engine.vocabulary``), ``max_tokens`` is
    the instruction length. ``text(episode)`` and ``tokens(episode)`` are pure functions of the
    split, the control, ``seed`` and the episode; every episode's is drawn at construction, which
    raises :class:`ControlError` naming the direction when one has no substitute. Token arrays are
    read-only: the evaluator copies them into the observation's own ``instruction`` buffer, so an
    agent sees the same writable int64 rows under a control as with its own direction.
    """

    def __init__(self, split: Any, language: str, seed: int, vocabulary: Any, max_tokens: int) -> None:
        self.split, self.language, self.seed = split, check_control(language), int(seed)
        self.vocabulary, self.max_tokens = vocabulary, int(max_tokens)
        self._by_house: dict[str, list[Any]] = {}
        for direction in split.directions.values():
            self._by_house.setdefault(direction.house, []).append(direction)
        self._shown = {int(e.index): self._draw(e) for e in split.episodes}

    def _draw(self, episode: Any) -> tuple[str, np.ndarray]:
        from envs.language import tokenize

        direction = self.split.direction_of(episode)
        rng = np.random.default_rng([self.seed, int(episode.index), _TAGS.get(self.language, 0)])
        name = direction.id
        if self.language == "given":
            text = direction.text
        elif self.language == "swap":
            others = [d for d in self._by_house[direction.house] if not (d.goal & direction.goal)]
            if not others:
                raise ControlError(f"language control 'swap': direction {direction.id!r} of split {self.split.name} has "
                                 f"no other direction in house {direction.house!r} whose goal is elsewhere")
            other = others[int(rng.integers(len(others)))]
            text, name = other.text, other.id
        else:  # shuffle: a different order whenever the words allow one
            words = tokenize(direction.text)
            order = list(words)
            for _ in range(100):
                order = [words[i] for i in rng.permutation(len(words))]
                if order != words or len(set(words)) < 2:
                    break
            text = " ".join(order)
        tokens = np.asarray(self.vocabulary.encode(text, self.max_tokens, name=name), dtype=np.int64)
        tokens.setflags(write=False)
        return text, tokens

    def text(self, episode: Any) -> str:
        return self._shown[int(episode.index)][0]

    def tokens(self, episode: Any) -> np.ndarray:
        return self._shown[int(episode.index)][1]


def reference_log(results: str | Path, language: str, name: str, split: str, seed: int) -> Path:
    """Where the stored log of a reference run lives: ``logs/<name>/<split>/s<seed>/`` for the given
    language (the leaderboard's), ``logs/controls/<control>/<name>/<split>/s<seed>/`` under a control."""
    base = Path(results) / "logs" / ("" if language == "given" else f"controls/{language}")
    return base / name / split / f"s{seed}" / "episodes.jsonl.gz"
