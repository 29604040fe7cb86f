"""Language controls: does an agent follow the words, or only the house?

A direction-following score means little until one knows what the score is without the direction.
Unimodal controls are the standard check in vision-and-language navigation (Thomason et al., 2019,
"Shifting the Baseline: Single Modality Performance on Vision-and-Language Navigation"; Zhu et al.,
2022, "Diagnosing Vision-and-Language Navigation: What Really Matters"). The evaluator can play a
split with the agent shown something other than its episode's direction, while the episode, its
waypoints, its rewards and its score stay those of the true direction:

- ``given``: the episode's own direction (the normal evaluation).
- ``swap``: another direction of the same house whose goal region is disjoint from the true one's,
  drawn per episode. An agent that follows its words goes somewhere else and fails; an agent that
  scores as well as with ``given`` reads its route from the start room alone.
- ``shuffle``: the direction's own words in a random order, drawn per episode. The bag of words is
  kept and the order lost: what is left is what an agent gets from the words that name places
  without the order that says which comes first, or which way to turn after what.

Both draws come from a generator seeded by ``(seed, episode index, control)``, so a controlled run
is as reproducible as a normal one and every agent sees the same substitutes. The shown text goes
to the agent's ``reset`` info (``info["direction"]``) and its tokens to every observation's
``instruction``; records get ``language`` (the control) and ``shown`` (the text shown).
``python -m benchmark.evaluate --language swap ...`` runs one; ``python -m benchmark controls`` the
reference agents' table (:mod:`benchmark.tables` writes ``results/tables/language_controls.md``).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np

__all__ = ["CONTROL_SPLITS", "LANGUAGE_CONTROLS", "ShownDirections", "control_log", "run_controls", "main"]

#: The language an agent is shown; ``given`` is the normal evaluation.
LANGUAGE_CONTROLS: tuple[str, ...] = ("given", "swap", "shuffle")
#: The splits ``python -m benchmark controls`` plays: the paper-house ones, where the reference
#: agents learn enough for a control to say something.
CONTROL_SPLITS: tuple[str, ...] = ("paper-train-v0", "paper-newstart-v0", "paper-novel-v0", "paper-table1-v0")
_TAGS = {"swap": 1, "shuffle": 2}


def check_control(language: str) -> str:
    """``language`` if it names a control, else a ValueError listing them."""
    if language not in LANGUAGE_CONTROLS:
        raise ValueError(f"unknown language control {language!r}; choose one of {', '.join(LANGUAGE_CONTROLS)}")
    return language


class ShownDirections:
    """What an agent is shown for each episode of ``split`` under ``language`` (text and tokens).

    ``vocabulary`` encodes the shown texts (the env's: ``env.engine.vocabulary``), ``max_tokens`` is
    the instruction length. ``text(episode)`` and ``tokens(episode)`` are pure functions of the
    split, the control, ``seed`` and the episode.
    """

    def __init__(self, split: Any, language: str, seed: int, vocabulary: Any, max_tokens: int) -> None:
        self.split, self.language, self.seed = split, check_control(language), int(seed)
        self.vocabulary, self.max_tokens = vocabulary, int(max_tokens)
        self._by_house: dict[str, list[Any]] = {}
        for direction in split.directions.values():
            self._by_house.setdefault(direction.house, []).append(direction)
        self._cache: dict[int, tuple[str, np.ndarray]] = {}

    def _rng(self, episode: Any) -> np.random.Generator:
        return np.random.default_rng([self.seed, int(episode.index), _TAGS[self.language]])

    def _shown(self, episode: Any) -> tuple[str, np.ndarray]:
        if episode.index in self._cache:
            return self._cache[episode.index]
        direction = self.split.direction_of(episode)
        encode = self.vocabulary.encode
        if self.language == "given":
            text = direction.text
            tokens = encode(text, self.max_tokens, name=direction.id)
        elif self.language == "swap":
            others = [d for d in self._by_house[direction.house] if not (d.goal & direction.goal)]
            if not others:
                raise ValueError(f"language control 'swap': direction {direction.id!r} of split {self.split.name} has "
                                 f"no other direction in house {direction.house!r} whose goal is elsewhere")
            other = others[int(self._rng(episode).integers(len(others)))]
            text = other.text
            tokens = encode(text, self.max_tokens, name=other.id)
        else:  # shuffle
            tokens = np.asarray(encode(direction.text, self.max_tokens, name=direction.id), dtype=np.int64).copy()
            real = int(np.count_nonzero(tokens))  # padding (id 0) only follows the real tokens
            tokens[:real] = tokens[:real][self._rng(episode).permutation(real)]
            words = self.vocabulary.tokens
            text = " ".join(words[int(t)] for t in tokens[:real])
        shown = (text, np.asarray(tokens, dtype=np.int64))
        self._cache[episode.index] = shown
        return shown

    def text(self, episode: Any) -> str:
        return self._shown(episode)[0]

    def tokens(self, episode: Any) -> np.ndarray:
        return self._shown(episode)[1]


def control_log(results: str | Path, language: str, name: str, split: str, seed: int) -> Path:
    """Where the stored log of a controlled reference run lives."""
    return Path(results) / "logs" / "controls" / language / name / split / f"s{seed}" / "episodes.jsonl.gz"


def run_controls(results: str | Path = "results", splits: Sequence[str] | None = None, family: str = "paper-long",
                 languages: Sequence[str] = ("swap", "shuffle"), agents: Sequence[str] | None = None,
                 seeds: Sequence[int] | None = None, progress: bool = False
                 ) -> Iterator[tuple[str, int, str, str, dict, float]]:
    """Evaluate the reference checkpoints of ``family`` (epsilon 0.05, as on the leaderboard) under
    each control of ``languages`` on ``splits`` (default :data:`CONTROL_SPLITS`), storing each log at
    :func:`control_log`; yields ``(name, seed, split, language, summary, seconds)``."""
    from agents.base import REFERENCE_AGENTS
    from agents.follownet import FollowNetAgent
    from benchmark.evaluate import evaluate
    from benchmark.records import write_records
    from benchmark.reference import reference_checkpoints, reference_name

    for language in languages:
        check_control(language)
    checkpoints = [(agent, seed, path) for agent, seed, path in reference_checkpoints(family=family)
                   if (agents is None or agent in agents) and (seeds is None or seed in seeds)]
    if not checkpoints:
        raise FileNotFoundError(f"no reference checkpoints of family {family!r} (agents {agents}, seeds {seeds})")
    results = Path(results)
    for agent, seed, path in checkpoints:
        policy = FollowNetAgent(path, attention=REFERENCE_AGENTS[agent], shipped_vocabulary=True, seed=seed)
        name = policy.name = reference_name(agent, family)
        for split in CONTROL_SPLITS if splits is None else splits:
            for language in languages:
                start = time.perf_counter()
                report = evaluate(policy, split, seed=seed, language=language, progress=progress,
                                  out=results / "runs" / f"{name}-s{seed}" / f"{split}-language-{language}")
                write_records(control_log(results, language, name, split, seed), report.records)
                yield name, seed, split, language, report.summary, time.perf_counter() - start


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m benchmark controls``: the reference agents under the language controls."""
    from agents.base import REFERENCE_AGENTS
    from benchmark.evaluate import summary_row
    from benchmark.reference import FAMILIES

    parser = argparse.ArgumentParser(prog="python -m benchmark controls", description=__doc__.split("\n\n")[0])
    parser.add_argument("--family", default="paper-long", choices=tuple(FAMILIES), help="training family of the checkpoints")
    parser.add_argument("--splits", nargs="*", default=None, help=f"default: {' '.join(CONTROL_SPLITS)}")
    parser.add_argument("--languages", nargs="*", default=["swap", "shuffle"], choices=LANGUAGE_CONTROLS[1:],
                        help="controls to play (default: both)")
    parser.add_argument("--agents", nargs="*", default=None, choices=tuple(REFERENCE_AGENTS), help="default: both")
    parser.add_argument("--seeds", nargs="*", type=int, default=None, help="training seeds (default: every one shipped)")
    parser.add_argument("--results", default="results")
    parser.add_argument("--progress", action="store_true")
    args = parser.parse_args(argv)
    for name, seed, split, language, summary, seconds in run_controls(
            args.results, args.splits, args.family, args.languages, args.agents, args.seeds, args.progress):
        print(summary_row(split, f"{name} s{seed} {language}", summary, seconds), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
