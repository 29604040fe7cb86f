"""``python -m benchmark reference``: score the shipped reference checkpoints on every split.

Each trained seed ``s`` of a reference agent ships as ``agents/checkpoints/<agent>-<family>-s<s>.pt``
(``follownet-paper-s0.pt``, ``no-attention-paper-s2.pt``, ...). Every such checkpoint is evaluated on
every split with evaluation seed ``s`` (so the records' ``seed`` is the training seed) and its
records are stored compressed as ``results/logs/<name>/<split>/s<s>/episodes.jsonl.gz``. The
leaderboard then shows, per split, the mean over training seeds with the interval across them.
How a family's checkpoints are played and named is data, ``results/experiments.json``
(:mod:`benchmark.experiments`): a DQN family acts epsilon-greedy (epsilon 0.05, the DQN evaluation
protocol) and ``--epsilon 0`` scores the greedy policy, the paper's protocol, logged as
``<name>-greedy``; an imitation family acts greedily and ``--no-deadlock-rule`` logs the network
alone as ``<name>-norule``. ``<name>`` is ``<agent><suffix>`` (``follownet``, ``follownet-gen``,
``no-attention-il``). Scratch output goes to ``results/runs/<name>-s<s>/<split>/``.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from agents.base import REFERENCE_AGENTS
from benchmark.controls import check_control, controlled_out, reference_log
from benchmark.experiments import DEFAULT, Experiments, load_experiments
from benchmark.grid import add_grid_arguments, check_jobs

def reference_checkpoints(directory: str | Path | None = None, family: str = "paper",
                          experiments: Experiments | None = None) -> list[tuple[str, int, Path]]:
    """``(agent, seed, path)`` of every per-seed reference checkpoint of ``family``, sorted
    (``experiments``: the families, default ``results/experiments.json``)."""
    from agents.follownet import CHECKPOINT_DIR

    experiments = load_experiments() if experiments is None else experiments
    experiments.family(family)
    pattern = experiments.checkpoint_pattern()
    folder = Path(directory) if directory is not None else CHECKPOINT_DIR
    found = []
    for path in sorted(folder.glob("*.pt")):
        match = pattern.match(path.name)
        if match and match["family"] == family:
            found.append((match["agent"], int(match["seed"]), path))
    return sorted(found)


def run_reference(results: str | Path = "results", splits: Sequence[str] | None = None, family: str = "paper",
                  progress: bool = False, directory: str | Path | None = None, agents: Sequence[str] | None = None,
                  seeds: Sequence[int] | None = None, epsilon: float | None = None, language: str = "given",
                  deadlock_rule: bool = True, experiments: Experiments | str | Path | None = None,
                  jobs: int = 1, ray: str | None = None) -> Iterator[tuple[str, int, str, dict, float]]:
    """Evaluate every per-seed checkpoint (of ``agents`` and ``seeds``, default all) on ``splits``
    (default: all), yielding ``(name, seed, split, summary, seconds)`` as each log is written.

    The agents act epsilon-greedy with ``epsilon`` (default :data:`agents.follownet.EVAL_EPSILON`);
    ``epsilon=0`` is the paper's greedy protocol and logs under ``<name>-greedy``. The imitation
    family (``il``) acts greedily and takes no ``epsilon``; ``deadlock_rule=False`` scores its network
    without the deadlock rule, logged as ``<name>-norule``. ``language`` is
    what they are shown (:mod:`benchmark.controls`); a control's logs go to
    ``results/logs/controls/<control>/``, apart from the leaderboard's. The arguments are checked
    (and a ``ValueError`` or ``FileNotFoundError`` raised) when this is called, before anything is played.
    ``jobs`` > 1 or ``ray`` plays each (checkpoint, split) as a task of :func:`benchmark.grid.run_grid`
    (local processes, or Ray tasks), without progress bars; the logs are the same as one by one.
    """
    from agents.follownet import EVAL_EPSILON
    from envs.tasks.splits import list_splits

    language = check_control(language)
    experiments = experiments if isinstance(experiments, Experiments) else load_experiments(experiments)
    imitation = experiments.family(family).imitation
    if imitation and epsilon is not None:
        raise ValueError(f"family {family!r} is imitation-trained and acts greedily: epsilon does not apply "
                         f"(got {epsilon!r})")
    known = list_splits()
    splits = known if splits is None else list(splits)
    unknown = [s for s in splits if s not in known]
    if unknown:  # before anything is played
        raise ValueError(f"unknown split {unknown[0]!r}; python -m benchmark splits lists them")
    results = Path(results)
    eps = (0.0 if imitation else EVAL_EPSILON) if epsilon is None else float(epsilon)
    if not imitation and eps not in (0.0, EVAL_EPSILON):
        # The logs' names say the protocol (<name> or <name>-greedy); a third epsilon would mix with one.
        raise ValueError(f"epsilon must be {EVAL_EPSILON} (the leaderboard's protocol) or 0 (greedy), got {epsilon!r}")
    checkpoints = [(agent, seed, path) for agent, seed, path in reference_checkpoints(directory, family, experiments)
                   if (agents is None or agent in agents) and (seeds is None or seed in seeds)]
    if not checkpoints:
        from agents.follownet import CHECKPOINT_DIR

        raise FileNotFoundError(
            f"no per-seed reference checkpoints (<agent>-{family}-s<seed>.pt) in {directory or CHECKPOINT_DIR} of agents "
            f"{'any' if agents is None else list(agents)} and seeds {'any' if seeds is None else list(seeds)}")
    if not deadlock_rule and not imitation:
        raise ValueError(f"deadlock_rule=False applies to the imitation family only, not {family!r}")
    check_jobs(jobs)
    if jobs > 1 or ray is not None:
        return _play_grid(results, splits, experiments, family, checkpoints, eps, language, deadlock_rule, jobs, ray)
    return _play(results, splits, experiments, family, progress, checkpoints, eps, language, deadlock_rule)


def _policy(experiments: Experiments, agent: str, family: str, seed: int, path: Path, eps: float,
            deadlock_rule: bool) -> Any:
    """The agent of one reference checkpoint, named as its leaderboard rows are."""
    reference_name = experiments.reference_name
    if experiments.family(family).imitation:
        from agents.imitation import RecurrentAgent

        policy = RecurrentAgent(path, deadlock_rule=deadlock_rule, shipped_vocabulary=True)
        policy.name = reference_name(agent, family) + ("" if deadlock_rule else "-norule")
        return policy
    from agents.follownet import FollowNetAgent

    policy = FollowNetAgent(path, attention=REFERENCE_AGENTS[agent], shipped_vocabulary=True, seed=seed, epsilon=eps)
    policy.name = reference_name(agent, family, greedy=eps == 0.0)
    return policy


def _play(results: Path, splits: list[str], experiments: Experiments, family: str, progress: bool,
          checkpoints: list[tuple[str, int, Path]], eps: float, language: str,
          deadlock_rule: bool) -> Iterator[tuple[str, int, str, dict, float]]:
    for agent, seed, path in checkpoints:
        policy = _policy(experiments, agent, family, seed, path, eps, deadlock_rule)
        for split in splits:
            yield _play_split(results, policy, seed, split, language, progress)


def _play_split(results: Path, policy: Any, seed: int, split: str, language: str,
                progress: bool) -> tuple[str, int, str, dict, float]:
    """``policy`` (one checkpoint's agent) on ``split``, its log stored: ``(name, seed, split, summary, seconds)``."""
    from benchmark.evaluate import evaluate
    from benchmark.records import write_records

    name = policy.name
    start = time.perf_counter()
    report = evaluate(policy, split, seed=seed, out=results / "runs" / f"{name}-s{seed}" /
                      controlled_out(split, language), progress=progress, language=language,
                      overwrite=True)  # scratch: a rerun replaces it
    write_records(reference_log(results, language, name, split, seed), report.records)
    return name, seed, split, report.summary, time.perf_counter() - start


def _play_one(results: Path, experiments: Experiments, family: str, agent: str, seed: int, path: Path, eps: float,
              language: str, deadlock_rule: bool, split: str) -> tuple[str, int, str, dict, float]:
    """One checkpoint on one split, as :func:`_play` plays it (a grid task: importable, its own policy)."""
    policy = _policy(experiments, agent, family, seed, path, eps, deadlock_rule)
    return _play_split(results, policy, seed, split, language, False)


def _play_grid(results: Path, splits: list[str], experiments: Experiments, family: str,
               checkpoints: list[tuple[str, int, Path]], eps: float, language: str, deadlock_rule: bool, jobs: int,
               ray: str | None) -> Iterator[tuple[str, int, str, dict, float]]:
    from benchmark.grid import run_grid

    tasks = [(_play_one, (results, experiments, family, agent, seed, path, eps, language, deadlock_rule, split))
             for agent, seed, path in checkpoints for split in splits]
    yield from run_grid(tasks, jobs=jobs, ray=ray)


def main(argv: Sequence[str] | None = None) -> int:
    """The command line (``--splits``, ``--family``, ``--results``)."""
    from benchmark.evaluate import summary_row

    parser = argparse.ArgumentParser(prog="python -m benchmark reference", description=__doc__.split("\n\n")[0])
    parser.add_argument("--splits", nargs="+", default=None, help="default: every split")
    parser.add_argument("--family", default="paper",
                        help="training family of the checkpoints (the experiments file lists them; default: paper)")
    parser.add_argument("--experiments", default=None, help=f"the experiment families (default: {DEFAULT})")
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
    add_grid_arguments(parser)
    args = parser.parse_args(argv)
    try:  # only the arguments' checks: an error while playing keeps its traceback
        rows = run_reference(args.results, args.splits, args.family, args.progress, agents=args.agents,
                             seeds=args.seeds, epsilon=args.epsilon, deadlock_rule=args.deadlock_rule,
                             experiments=args.experiments, jobs=args.jobs, ray=args.ray)
    except (FileNotFoundError, ValueError, KeyError) as error:  # no checkpoint / family / experiments file, a bad split
        message = error.args[0] if isinstance(error, KeyError) and error.args else error
        print(f"error: {message}", file=sys.stderr)
        return 1
    from benchmark.grid import GRID_FAILURES, report_grid_failure

    try:
        for agent, seed, split, summary, seconds in rows:
            print(summary_row(split, f"{agent} s{seed}", summary, seconds), flush=True)
    except GRID_FAILURES as error:
        return report_grid_failure(error)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
