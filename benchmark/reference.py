"""``python -m benchmark reference``: score the shipped reference checkpoints on every split.

Each trained seed ``s`` of a reference agent ships as ``agents/checkpoints/<agent>-<family>-s<s>.pt``
(``follownet-paper-s0.pt``, ``no-attention-paper-s2.pt``, ...). Every such checkpoint is evaluated on
every split with evaluation seed ``s`` (so the records' ``seed`` is the training seed) and its
records are stored compressed as ``results/logs/<name>/<split>/s<s>/episodes.jsonl.gz``. The
leaderboard then shows, per split, the mean over training seeds with the interval across them.
The agents act epsilon-greedy (epsilon 0.05, the DQN evaluation protocol); ``--epsilon 0`` scores
the greedy policy, the paper's protocol, and logs it as ``<name>-greedy``.
``<name>`` is the agent (``follownet``, ``no-attention``) for the checkpoints trained on
``paper-train-v0`` for the trainer's full budget (2,500,000 env steps), ``<agent>-200k`` for the
shorter paper-train-v0 runs of 200,000 steps (``follownet-paper-200k-s0.pt``; the first reference
agents, kept as a budget comparison), ``<agent>-gen`` for those trained on ``gen-train-v0`` for the
full budget and ``<agent>-gen-150k`` for the gen-train-v0 runs of 150,000 steps
(``follownet-gen-150k-s0.pt``), and ``<agent>-il`` for the recurrent networks trained by imitation of
the oracle (``agents.imitate``; ``follownet-il-s0.pt``, greedy, ``-norule`` without the deadlock rule),
so the families sit on the leaderboard side by side. Scratch output goes to ``results/runs/<name>-s<s>/<split>/``.
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from agents.base import REFERENCE_AGENTS

#: training family of a checkpoint -> suffix of its leaderboard name. ``paper``: trained on
#: paper-train-v0 for the full budget (the registered ``follownet`` / ``no-attention`` are its seed
#: 0); ``paper-200k``: paper-train-v0 runs of 200,000 steps (kept apart so that a row never
#: averages seeds of different budgets); ``gen``: gen-train-v0 for the full budget; ``gen-150k``:
#: gen-train-v0 runs of 150,000 steps.
FAMILIES = {"paper": "", "paper-200k": "-200k", "gen": "-gen", "gen-150k": "-gen-150k", "il": "-il"}
#: Families trained by imitation (agents.imitate): recurrent, greedy, no ``-greedy`` rows.
IL_FAMILIES = ("il",)
#: training family -> the split its checkpoints were trained on.
#: ``il`` trains on a stream over both training splits' houses (and new ones): its value names both,
#: joined by ``+``.
FAMILY_SPLITS = {"paper": "paper-train-v0", "paper-200k": "paper-train-v0", "gen": "gen-train-v0",
                 "gen-150k": "gen-train-v0", "il": "paper-train-v0+gen-train-v0"}
#: training family -> the budget tag of its training logs' names (benchmark.learning:
#: ``<agent><tag>-<split>-s<seed>.csv``); the full-budget families have none.
FAMILY_LOG_TAGS = {"paper": "", "paper-200k": "-200k", "gen": "", "gen-150k": "-150k", "il": ""}
CHECKPOINT = re.compile(r"^(?P<agent>%s)-(?P<family>%s)-s(?P<seed>\d+)\.pt$"
                        % ("|".join(map(re.escape, REFERENCE_AGENTS)),
                           "|".join(sorted(FAMILIES, key=len, reverse=True))))  # longest first: paper-200k before paper


def reference_checkpoints(directory: str | Path | None = None, family: str = "paper") -> list[tuple[str, int, Path]]:
    """``(agent, seed, path)`` of every per-seed reference checkpoint of ``family``, sorted."""
    from agents.follownet import CHECKPOINT_DIR

    folder = Path(directory) if directory is not None else CHECKPOINT_DIR
    found = []
    for path in sorted(folder.glob("*.pt")):
        match = CHECKPOINT.match(path.name)
        if match and match["family"] == family:
            found.append((match["agent"], int(match["seed"]), path))
    return sorted(found)


def reference_name(agent: str, family: str, greedy: bool = False) -> str:
    """Leaderboard name of a reference checkpoint: ``follownet`` (paper family), ``follownet-200k``,
    ``follownet-gen``, ``follownet-gen-150k``; with ``greedy`` (evaluated with epsilon 0, the paper's protocol) ``-greedy``
    is appended."""
    return agent + FAMILIES[family] + ("-greedy" if greedy else "")


def trained_on(name: str) -> str | None:
    """The training split of the reference agent called ``name`` on the leaderboard (``follownet``,
    ``no-attention-gen-greedy``, ...), or None for any other agent (baselines, users' agents)."""
    for family in FAMILIES:
        for agent in REFERENCE_AGENTS:
            if name in (reference_name(agent, family), reference_name(agent, family, greedy=True)):
                return FAMILY_SPLITS[family]
            if family in IL_FAMILIES and name == reference_name(agent, family) + "-norule":
                return FAMILY_SPLITS[family]
    return None


def run_reference(results: str | Path = "results", splits: Sequence[str] | None = None, family: str = "paper",
                  progress: bool = False, directory: str | Path | None = None, agents: Sequence[str] | None = None,
                  seeds: Sequence[int] | None = None, epsilon: float | None = None, language: str = "given",
                  deadlock_rule: bool = True) -> Iterator[tuple[str, int, str, dict, float]]:
    """Evaluate every per-seed checkpoint (of ``agents`` and ``seeds``, default all) on ``splits``
    (default: all), yielding ``(name, seed, split, summary, seconds)`` as each log is written.

    The agents act epsilon-greedy with ``epsilon`` (default :data:`agents.follownet.EVAL_EPSILON`);
    ``epsilon=0`` is the paper's greedy protocol and logs under ``<name>-greedy``. The imitation
    family (``il``) acts greedily and takes no ``epsilon``; ``deadlock_rule=False`` scores its network
    without the deadlock rule, logged as ``<name>-norule``. ``language`` is
    what they are shown (:mod:`benchmark.controls`); a control's logs go to
    ``results/logs/controls/<control>/``, apart from the leaderboard's. The arguments are checked
    (and a ``ValueError`` or ``FileNotFoundError`` raised) when this is called, before anything is played.
    """
    from agents.follownet import EVAL_EPSILON
    from benchmark.controls import check_control
    from envs.tasks.splits import list_splits

    language = check_control(language)
    if family in IL_FAMILIES and epsilon is not None:
        raise ValueError(f"family {family!r} is imitation-trained and acts greedily: epsilon does not apply "
                         f"(got {epsilon!r})")
    known = list_splits()
    splits = known if splits is None else list(splits)
    unknown = [s for s in splits if s not in known]
    if unknown:  # before anything is played
        raise ValueError(f"unknown split {unknown[0]!r}; python -m benchmark splits lists them")
    results = Path(results)
    eps = (0.0 if family in IL_FAMILIES else EVAL_EPSILON) if epsilon is None else float(epsilon)
    if family not in IL_FAMILIES and eps not in (0.0, EVAL_EPSILON):
        # The logs' names say the protocol (<name> or <name>-greedy); a third epsilon would mix with one.
        raise ValueError(f"epsilon must be {EVAL_EPSILON} (the leaderboard's protocol) or 0 (greedy), got {epsilon!r}")
    checkpoints = [(agent, seed, path) for agent, seed, path in reference_checkpoints(directory, family=family)
                   if (agents is None or agent in agents) and (seeds is None or seed in seeds)]
    if not checkpoints:
        from agents.follownet import CHECKPOINT_DIR

        raise FileNotFoundError(
            f"no per-seed reference checkpoints (<agent>-{family}-s<seed>.pt) in {directory or CHECKPOINT_DIR} of agents "
            f"{'any' if agents is None else list(agents)} and seeds {'any' if seeds is None else list(seeds)}")
    if not deadlock_rule and family not in IL_FAMILIES:
        raise ValueError(f"deadlock_rule=False applies to the imitation family only, not {family!r}")
    return _play(results, splits, family, progress, checkpoints, eps, language, deadlock_rule)


def _policy(agent: str, family: str, seed: int, path: Path, eps: float, deadlock_rule: bool) -> Any:
    """The agent of one reference checkpoint, named as its leaderboard rows are."""
    if family in IL_FAMILIES:
        from agents.imitation import RecurrentAgent

        policy = RecurrentAgent(path, deadlock_rule=deadlock_rule, shipped_vocabulary=True)
        policy.name = reference_name(agent, family) + ("" if deadlock_rule else "-norule")
        return policy
    from agents.follownet import FollowNetAgent

    policy = FollowNetAgent(path, attention=REFERENCE_AGENTS[agent], shipped_vocabulary=True, seed=seed, epsilon=eps)
    policy.name = reference_name(agent, family, greedy=eps == 0.0)
    return policy


def _play(results: Path, splits: list[str], family: str, progress: bool, checkpoints: list[tuple[str, int, Path]],
          eps: float, language: str, deadlock_rule: bool) -> Iterator[tuple[str, int, str, dict, float]]:
    from benchmark.controls import controlled_out, reference_log
    from benchmark.evaluate import evaluate
    from benchmark.records import write_records

    for agent, seed, path in checkpoints:
        policy = _policy(agent, family, seed, path, eps, deadlock_rule)
        name = policy.name
        for split in splits:
            start = time.perf_counter()
            report = evaluate(policy, split, seed=seed, out=results / "runs" / f"{name}-s{seed}" /
                              controlled_out(split, language), progress=progress, language=language,
                              overwrite=True)  # scratch: a rerun replaces it
            write_records(reference_log(results, language, name, split, seed), report.records)
            yield name, seed, split, report.summary, time.perf_counter() - start


def main(argv: Sequence[str] | None = None) -> int:
    """The command line (``--splits``, ``--family``, ``--results``)."""
    from benchmark.evaluate import summary_row

    parser = argparse.ArgumentParser(prog="python -m benchmark reference", description=__doc__.split("\n\n")[0])
    parser.add_argument("--splits", nargs="+", default=None, help="default: every split")
    parser.add_argument("--family", default="paper", choices=tuple(FAMILIES), help="training family of the checkpoints")
    parser.add_argument("--agents", nargs="+", default=None, choices=tuple(REFERENCE_AGENTS),
                        help="default: both")
    parser.add_argument("--seeds", nargs="+", type=int, default=None, help="training seeds (default: every one shipped)")
    parser.add_argument("--epsilon", type=float, default=None,
                        help="exploration when acting: 0.05 (default) or 0 (greedy, the paper's protocol, logged as <name>-greedy)")
    parser.add_argument("--no-deadlock-rule", dest="deadlock_rule", action="store_false",
                        help="the imitation family's network without its deadlock rule (logged as <name>-norule)")
    parser.add_argument("--results", default="results")
    parser.add_argument("--progress", action=argparse.BooleanOptionalAction, default=False,
                        help="show a progress bar on stderr (default: hidden; --progress shows it)")
    args = parser.parse_args(argv)
    try:  # only the arguments' checks: an error while playing keeps its traceback
        rows = run_reference(args.results, args.splits, args.family, args.progress, agents=args.agents,
                             seeds=args.seeds, epsilon=args.epsilon, deadlock_rule=args.deadlock_rule)
    except (FileNotFoundError, ValueError) as error:  # no checkpoint of the family / agents / seeds, a bad split
        print(f"error: {error}", file=sys.stderr)
        return 1
    for agent, seed, split, summary, seconds in rows:
        print(summary_row(split, f"{agent} s{seed}", summary, seconds), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
