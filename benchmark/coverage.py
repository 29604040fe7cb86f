"""Route coverage: how much of an evaluation episode's route the training episodes already drive.

A *move* is one decision along a reference route (the oracle's shortest node path through the
waypoints, the records' ``reference``): leaving node ``b`` for node ``c`` having come from node
``a``, the triple ``(a, b, c)``, so that at a junction going straight and turning are different
moves. The first move of a route has no ``a`` (the robot may turn in place to any heading at its
start): ``(None, b, c)``, which a training route makes if it leaves ``b`` for ``c`` at all. The
coverage of an evaluation episode is the share of its route's moves that some training episode's
route in the same house also makes (a training episode: a record of a split whose role is
``train``, :func:`envs.tasks.splits.training_splits`). At coverage 1 every turn and every step of the
route is one some training route makes where it makes it: an agent that fails there has driven
each piece of the way and misses the reading of the words. At low coverage the route itself is
new, and failing it says less about language.

``tables/route_coverage.md`` (written by ``python -m benchmark tables`` with the other tables, from
the logs alone) gives, for every evaluation split whose houses have training routes in the logs,
full success per agent by coverage band, and for splits of at most :data:`DETAIL_MAX` directions,
one row per direction. Coverage is measured against the training split of the episode's houses
(``paper-train-v0`` for the paper houses, ``gen-train-v0`` for the generated training houses), so it
describes an agent trained on that split; an agent trained elsewhere never drove those routes, and
its row is marked (``trained_on`` names each agent's training split; by default the reference
agents', :meth:`benchmark.experiments.Experiments.trained_on`).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

from benchmark.experiments import load_experiments
from envs.tasks.splits import training_splits

__all__ = ["BANDS", "DETAIL_MAX", "coverage", "coverage_table", "training_moves"]

Node = tuple[int, int]
Move = tuple[Node | None, Node, Node]
Groups = Mapping[tuple[str, str], Mapping[int, Sequence[Mapping[str, Any]]]]

#: Titles and lower bounds of the coverage bands, best first: all moves trained, at least 80%, less.
BANDS: tuple[tuple[str, float], ...] = (("100%", 1.0), ("80% to <100%", 0.8), ("under 80%", 0.0))
#: Splits with at most this many directions also get one row per direction.
DETAIL_MAX = 20
#: The agents of the per-direction rows, when present: the word-blind baseline and the references.
DETAIL_AGENTS: tuple[str, ...] = ("turn-at-wall", "follownet", "no-attention")


def _moves(route: Sequence[Sequence[int]]) -> list[Move]:
    """The route's moves: ``(None, n0, n1)``, then ``(n0, n1, n2)``, ``(n1, n2, n3)``, ..."""
    nodes = [(int(n[0]), int(n[1])) for n in route]
    return list(zip([None, *nodes], nodes, nodes[1:]))


def training_moves(records: Iterable[Mapping[str, Any]]) -> dict[str, set[Move]]:
    """Every move of the reference routes of ``records`` (training episodes), keyed by house.
    Records without a ``reference`` contribute nothing."""
    moves: dict[str, set[Move]] = defaultdict(set)
    for record in records:
        if record.get("reference"):
            own = _moves(record["reference"])
            # Leaving b for c at all is what a route's first move asks of training.
            moves[record["house"]].update(own + [(None, b, c) for _, b, c in own])
    return dict(moves)


def coverage(record: Mapping[str, Any], moves: Mapping[str, set[Move]]) -> float | None:
    """Share of the moves of ``record``'s reference route that are in ``moves[record's house]``;
    None when the record has no reference or its house has no training moves. A route of one node
    (start on the goal) has no move and counts as covered."""
    route = record.get("reference")
    trained = moves.get(record["house"])
    if not route or not trained:
        return None
    own = _moves(route)
    return 1.0 if not own else sum(m in trained for m in own) / len(own)


def _band(value: float) -> int:
    """Index in :data:`BANDS` of a coverage (a share of a route's moves: 1.0 exactly when all are)."""
    return next(i for i, (_, lo) in enumerate(BANDS) if value >= lo)


def _house_splits(records: Iterable[Mapping[str, Any]]) -> dict[str, set[str]]:
    """The training splits each house has records in."""
    out: dict[str, set[str]] = defaultdict(set)
    for record in records:
        out[record["house"]].add(record["split"])
    return dict(out)


def _training_records(groups: Groups, train: set[str]) -> list[Mapping[str, Any]]:
    return [r for (split, _), by_seed in sorted(groups.items()) if split in train
            for recs in by_seed.values() for r in recs]


def _reference_routes(groups: Groups) -> dict[str, dict[int, Mapping[str, Any]]]:
    """Per split, one record per episode that carries its reference route (any agent's: the route
    is the episode's, not the agent's)."""
    out: dict[str, dict[int, Mapping[str, Any]]] = defaultdict(dict)
    for (split, _), by_seed in sorted(groups.items()):
        for recs in by_seed.values():
            for r in recs:
                if r.get("reference"):
                    out[split].setdefault(r["episode"], r)
    return out


def coverage_table(groups: Groups, sort_key: Callable[[str], Any] = str,
                   trained_on: Callable[[str], str | None] | None = None) -> str | None:
    """``tables/route_coverage.md``'s text, or None when no evaluation split has covered episodes.

    ``groups`` is :func:`benchmark.tables.group_records`'s ``{(split, agent): {seed: records}}``;
    ``sort_key`` orders the agents' rows (the leaderboard passes :func:`benchmark.tables.agent_sort_key`).
    A cell is full success in percent: the mean over the agent's seeds of each seed's rate over the
    band's episodes (the band's episode count is in the header). ``trained_on(agent)`` is the split
    an agent was trained on (None: unknown or untrained); an agent trained on a split other than the
    one of the episodes' houses is marked with a dagger and named below the table (a split whose
    houses lie in several training splits marks no agent trained on any of them). In the
    per-direction rows such an agent gives way to its variant trained on these houses, when the
    logs have one (``follownet-gen`` for ``follownet`` on the generated houses).
    """
    if trained_on is None:
        trained_on = load_experiments().trained_on
    train = set(training_splits())
    records = _training_records(groups, train)
    moves = training_moves(records)
    house_splits = _house_splits(records)
    if not moves:
        return None
    lines = [
        "# Route coverage",
        "",
        "<!-- Generated by `python -m benchmark tables` from results/logs/; do not edit by hand. -->",
        "",
        "Coverage of an episode: the share of the moves of its shortest route (leaving a node for the"
        " next having come from the one before, so turning and going straight at a junction differ; the"
        " first move from any heading) that some training episode's shortest route in the same house"
        " also makes (`benchmark/coverage.py`). At 100% every turn and step of the route is one a"
        " training route makes where it makes it, so an agent that fails it fails on the words, not on"
        " the way. Coverage is against the training"
        " split of the episode's houses (paper-train-v0 for the paper houses, gen-train-v0 for the"
        " generated training houses): it describes the agents trained there; † marks an agent trained on"
        " other houses, which never drove these routes. Cells: full success in percent (several seeds:"
        " the mean of the seeds' rates).",
    ]
    routes_of = _reference_routes(groups)
    splits = sorted({s for s, _ in groups if s not in train})
    wrote = False
    for split in splits:
        routes = routes_of.get(split, {})
        cover = {ep: c for ep, r in routes.items() if (c := coverage(r, moves)) is not None}
        if not cover:
            continue
        wrote = True
        band_of = {ep: _band(c) for ep, c in cover.items()}
        counts = [sum(1 for b in band_of.values() if b == i) for i in range(len(BANDS))]
        agents = sorted({a for s, a in groups if s == split}, key=sort_key)
        own = set().union(*(house_splits.get(routes[ep]["house"], set()) for ep in cover))
        trained = {a: t for a in agents if (t := trained_on(a)) is not None}
        elsewhere = {a: t for a, t in trained.items() if not set(t.split("+")) & own}  # il: several
        here = [a for a in agents if a in trained and a not in elsewhere]
        lines += ["", f"## {split}", "",
                  f"{len(cover)} episodes with a reference route; mean coverage"
                  f" {100 * sum(cover.values()) / len(cover):.1f}%.", "",
                  "| agent | " + " | ".join(f"{t} ({n} ep.)" for (t, _), n in zip(BANDS, counts)) + " |",
                  "|" + "---|" * (1 + len(BANDS))]
        for agent in agents:
            by_seed = groups[(split, agent)]
            cells = [_band_rate(by_seed, lambda ep, i=i: band_of.get(ep) == i) for i in range(len(BANDS))]
            lines.append(f"| {agent}{' †' if agent in elsewhere else ''} | " + " | ".join(cells) + " |")
        if elsewhere:
            lines += ["", f"† trained on {' or '.join(sorted(set(elsewhere.values())))}, not on these houses."]
        directions = sorted({r["direction"] for r in routes.values()})
        if len(directions) <= DETAIL_MAX:
            shown = [_detail_agent(a, here, elsewhere) for a in DETAIL_AGENTS if (split, a) in groups]
            heads = [a + (" †" if a in elsewhere else "") for a in shown]
            lines += ["", "| direction | text | episodes | coverage | " + " | ".join(heads) + " |",
                      "|" + "---|" * (4 + len(shown))]
            for direction in directions:
                eps = sorted(ep for ep, r in routes.items() if r["direction"] == direction and ep in cover)
                if not eps:
                    continue
                text = routes[eps[0]]["text"].replace("|", "/")
                mean_cov = sum(cover[ep] for ep in eps) / len(eps)
                wanted = set(eps)
                cells = [_band_rate(groups[(split, a)], lambda ep: ep in wanted) for a in shown]
                lines.append(f"| {direction} | {text} | {len(eps)} | {100 * mean_cov:.0f}% | "
                             + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n" if wrote else None


def _detail_agent(agent: str, here: Sequence[str], elsewhere: Mapping[str, str]) -> str:
    """The per-direction column for ``agent``: itself, or when it was trained on other houses the
    first of its variants trained on these (``here``; ``follownet-gen`` for ``follownet``)."""
    if agent not in elsewhere:
        return agent
    return next((a for a in here if a.startswith(agent + "-") and not a.endswith("-greedy")), agent)


def _band_rate(by_seed: Mapping[int, Sequence[Mapping[str, Any]]], keep: Callable[[int], bool]) -> str:
    """Mean over seeds of each seed's full-success rate over its records whose episode ``keep``s."""
    rates = []
    for recs in by_seed.values():
        kept = [r for r in recs if keep(r["episode"])]
        if kept:
            rates.append(sum(r["outcome"] == "full" for r in kept) / len(kept))
    return f"{100 * sum(rates) / len(rates):.1f}" if rates else "—"
