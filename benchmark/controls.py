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
controls`` the reference agents (:mod:`benchmark.tables` writes ``results/tables/language_controls.md``).
A vision-only control (no words at all) is not offered: the reference networks attend over the
direction's tokens and have no meaning for an empty one.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator, Sequence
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
    "main",
    "reference_log",
    "run_controls",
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


def run_controls(results: str | Path = "results", splits: Sequence[str] | None = None, family: str = "paper",
                 languages: Sequence[str] = ("swap", "shuffle"), agents: Sequence[str] | None = None,
                 seeds: Sequence[int] | None = None, progress: bool = False
                 ) -> Iterator[tuple[str, int, str, str, dict, float]]:
    """Evaluate the reference checkpoints of ``family`` (as on the leaderboard: epsilon 0.05, greedy for the
    imitation family) under
    each control of ``languages`` on ``splits`` (default :data:`CONTROL_SPLITS`), storing each log at
    :func:`reference_log`; yields ``(name, seed, split, language, summary, seconds)``. The arguments
    are checked (a ``ValueError``, ``KeyError`` or ``FileNotFoundError``) on the call, before anything is played."""
    from benchmark.reference import run_reference

    languages = [check_control(language) for language in languages]
    if "given" in languages:
        raise ValueError("the given language is the leaderboard's: python -m benchmark reference plays it")
    runs = [(language, run_reference(results, CONTROL_SPLITS if splits is None else splits, family, progress,
                                     agents=agents, seeds=seeds, language=language)) for language in languages]
    return ((name, seed, split, language, summary, seconds)
            for language, rows in runs for name, seed, split, summary, seconds in rows)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m benchmark controls``: the reference agents under the language controls."""
    from agents.base import REFERENCE_AGENTS
    from benchmark.evaluate import summary_row
    from benchmark.reference import FAMILIES

    parser = argparse.ArgumentParser(prog="python -m benchmark controls", description=__doc__.split("\n\n")[0])
    parser.add_argument("--family", default="paper", choices=tuple(FAMILIES),
                        help="training family of the checkpoints (default: paper, the full-budget ones)")
    parser.add_argument("--splits", nargs="+", default=None, help=f"default: {' '.join(CONTROL_SPLITS)}")
    parser.add_argument("--languages", nargs="+", default=["swap", "shuffle"], choices=LANGUAGE_CONTROLS[1:],
                        help="controls to play (default: both)")
    parser.add_argument("--agents", nargs="+", default=None, choices=tuple(REFERENCE_AGENTS), help="default: both")
    parser.add_argument("--seeds", nargs="+", type=int, default=None, help="training seeds (default: every one shipped)")
    parser.add_argument("--results", default="results")
    parser.add_argument("--progress", action=argparse.BooleanOptionalAction, default=False,
                        help="show a progress bar on stderr (default: hidden; --progress shows it)")
    args = parser.parse_args(argv)
    try:  # only the arguments' checks: an error while playing keeps its traceback
        rows = run_controls(args.results, args.splits, args.family, args.languages, args.agents, args.seeds,
                            args.progress)
    except (FileNotFoundError, ValueError, KeyError) as error:
        message = error.args[0] if isinstance(error, KeyError) and error.args else error
        print(f"error: {' '.join(str(message).split())}", file=sys.stderr)
        return 2
    for name, seed, split, language, summary, seconds in rows:
        print(summary_row(split, f"{name} s{seed} {language}", summary, seconds), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
