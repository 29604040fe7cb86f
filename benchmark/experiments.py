"""The experiment families of the leaderboard, as data: ``results/experiments.json``.

A *family* is one way of training the reference networks (:data:`agents.base.REFERENCE_AGENTS`):
its per-seed checkpoints ship as ``agents/checkpoints/<agent>-<family>-s<seed>.pt`` and its rows are
named ``<agent><suffix>``. A family's ``policy`` says how its checkpoints are played and which row
variants they have: ``"dqn"`` (epsilon-greedy at 0.05; ``-greedy`` rows at epsilon 0) or
``"imitation"`` (greedy; ``-norule`` rows without the deadlock rule). ``trained_on`` names the
training splits (route coverage marks a row trained on other houses); ``log_tag`` the budget tag in
the training logs' names (``results/training/<agent><tag>-<split>-s<seed>.csv``).

The leaderboard code (tables, figures, learning curves, coverage, the reference and control runs)
knows no family but through this file: adding an experiment is adding an entry. The file lists the
baselines too, for the leaderboard's row order: baselines, then each family's rows in file order.
It is read from :data:`DEFAULT`, relative to the working directory as ``--results`` is (run the
commands from the repository); ``benchmark reference`` and ``benchmark controls`` take
``--experiments FILE`` for another one.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cache, cached_property
from pathlib import Path

from agents.base import REFERENCE_AGENTS

__all__ = ["DEFAULT", "POLICIES", "Experiments", "ExperimentsError", "Family", "load_experiments"]

SCHEMA = 1
#: Where the commands look for the experiments by default.
DEFAULT = Path("results") / "experiments.json"
#: policy -> the suffixes of its row variants, the plain row first.
POLICIES: dict[str, tuple[str, ...]] = {"imitation": ("", "-norule"), "dqn": ("", "-greedy")}


class ExperimentsError(ValueError):
    """``experiments.json`` is missing or malformed; the message names the file and the field."""


@dataclass(frozen=True)
class Family:
    name: str
    suffix: str
    trained_on: tuple[str, ...]
    log_tag: str
    policy: str
    about: str = ""

    @property
    def imitation(self) -> bool:
        return self.policy == "imitation"


@dataclass(frozen=True)
class Experiments:
    """The families of one results folder, in file order, and the baselines' row order."""

    families: Mapping[str, Family]
    baselines: tuple[str, ...]
    source: str = "experiments.json"

    def family(self, name: str) -> Family:
        if name not in self.families:
            raise KeyError(f"unknown family {name!r}; {self.source} has {', '.join(self.families)}")
        return self.families[name]

    def reference_name(self, agent: str, family: str, greedy: bool = False) -> str:
        """A checkpoint's leaderboard name: ``<agent><suffix>``, with ``-greedy`` for a DQN family's
        rows at epsilon 0 (``follownet``, ``follownet-greedy``, ``no-attention-gen-150k``, ``follownet-il``)."""
        return agent + self.family(family).suffix + ("-greedy" if greedy else "")

    def rows(self, family: str) -> tuple[str, ...]:
        """Every leaderboard name ``family`` can have: each variant of its policy, for each agent."""
        f = self.family(family)
        return tuple(agent + f.suffix + variant for variant in POLICIES[f.policy] for agent in REFERENCE_AGENTS)

    def family_of(self, name: str) -> Family | None:
        """The family of the reference row ``name`` (``no-attention-gen-greedy`` -> gen), or None for
        any other agent (baselines, users' agents)."""
        for family in self.families:
            if name in self.rows(family):
                return self.families[family]
        return None

    def trained_on(self, name: str) -> str | None:
        """The training split of the reference row ``name``, splits joined by ``+`` when its family
        trained on several (``paper-train-v0+gen-train-v0``); None for any other agent."""
        family = self.family_of(name)
        return None if family is None else "+".join(family.trained_on)

    @cached_property
    def agent_order(self) -> tuple[str, ...]:
        """The leaderboard's row order: the baselines, then every family's rows in file order."""
        return self.baselines + tuple(row for family in self.families for row in self.rows(family))

    def sort_key(self, agent: str) -> tuple[int, str]:
        """Rows in :attr:`agent_order`, then any other agent by name."""
        order = self.agent_order
        return (order.index(agent), "") if agent in order else (len(order), agent)

    def checkpoint_pattern(self) -> re.Pattern[str]:
        """``<agent>-<family>-s<seed>.pt`` with named groups (longest family first: paper-200k before paper)."""
        return re.compile(r"^(?P<agent>%s)-(?P<family>%s)-s(?P<seed>\d+)\.pt$"
                          % ("|".join(map(re.escape, REFERENCE_AGENTS)),
                             "|".join(map(re.escape, sorted(self.families, key=len, reverse=True)))))

    def log_tags(self) -> tuple[str, ...]:
        """The budget tags of the training logs' names (``-150k``, ``-200k``), sorted."""
        return tuple(sorted({f.log_tag for f in self.families.values() if f.log_tag}))


def load_experiments(path: str | Path | None = None) -> Experiments:
    """The experiments of ``path`` (default :data:`DEFAULT`)."""
    path = DEFAULT if path is None else Path(path)
    try:
        return _parse(path.read_text(encoding="utf-8"), str(path))
    except FileNotFoundError:
        raise ExperimentsError(f"{path}: no such file; the experiment families are defined there (the "
                               "repository's results/experiments.json: run from the repository; benchmark reference and "
                               "controls also take --experiments FILE)"
                               ) from None


@cache
def _parse(text: str, source: str) -> Experiments:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as error:
        raise ExperimentsError(f"{source}: not JSON: {error}") from None
    if not isinstance(data, dict) or data.get("schema") != SCHEMA:
        raise ExperimentsError(f"{source}: schema must be {SCHEMA}")
    baselines = data.get("baselines", [])
    if not isinstance(baselines, list) or not all(isinstance(b, str) for b in baselines):
        raise ExperimentsError(f"{source}: baselines must be a list of agent names")
    families: dict[str, Family] = {}
    raw = data.get("families")
    if not isinstance(raw, dict) or not raw:
        raise ExperimentsError(f"{source}: families must be a non-empty object")
    for name, entry in raw.items():
        where = f"{source}: family {name!r}"
        if not re.fullmatch(r"[a-z0-9][a-z0-9-]*", name) or not isinstance(entry, dict):
            raise ExperimentsError(f"{where}: a family is a lower-case name with an object")
        unknown = set(entry) - {"suffix", "trained_on", "log_tag", "policy", "about"}
        if unknown:
            raise ExperimentsError(f"{where}: unknown field(s) {sorted(unknown)}")
        if entry.get("policy") not in POLICIES:
            raise ExperimentsError(f"{where}: policy must be one of {', '.join(POLICIES)}, got {entry.get('policy')!r}")
        trained = entry.get("trained_on")
        if not isinstance(trained, list) or not trained or not all(isinstance(t, str) for t in trained):
            raise ExperimentsError(f"{where}: trained_on must be a non-empty list of split names")
        suffix, tag = entry.get("suffix"), entry.get("log_tag", "")
        if not isinstance(suffix, str) or not isinstance(tag, str):
            raise ExperimentsError(f"{where}: suffix and log_tag must be strings")
        families[name] = Family(name, suffix, tuple(trained), tag, entry["policy"], str(entry.get("about", "")))
    experiments = Experiments(families, tuple(baselines), source)
    rows = [row for family in families for row in experiments.rows(family)]
    clash = sorted({r for r in rows if rows.count(r) > 1} | (set(rows) & set(baselines)))
    if clash:
        raise ExperimentsError(f"{source}: two families (or a family and a baseline) name the same rows: {clash}")
    return experiments
