"""Every split of the benchmark, defined by one table of data (``envs/data/splits.json``).

A row names a split (a versioned public id such as ``paper-novel-v0``) and says where its houses and
directions come from, how its episodes are drawn, its step limit, its default number of robots per
house and its seed. A row may name a ``base`` row and override some of its fields (nested objects
merge key by key), as lm-evaluation-harness task configs do; rows marked ``abstract`` only serve as
bases. Each split fixes its list of episodes from its own seed through ``numpy.random.SeedSequence``
children, so the same name always yields the same episodes, in any process.

Row fields (after merging with the base):

* ``role``: ``"train"`` or ``"eval"``. The vocabulary is built from the directions of the training
  rows; evaluation rows must use only that vocabulary, and their seeds never overlap the seeds of
  training rows (checked when the table is read).
* ``houses``: ``{"shipped": [names]}`` or ``{"generate": {"seed", "count", "prefix", "params"}}``
  (``params`` go to :func:`envs.world.generate.generate_house`).
* ``directions``: ``{"source": "paper", "select": {metadata: value}}`` (hand-written directions of
  the paper houses, filtered by their metadata), ``{"source": "split", "split": name}`` (the
  directions of another concrete split, and its houses, as that split ships them: a training
  split's, for new start nodes; the row's own ``houses`` are then unused) or
  ``{"source": "generated", "per_house", "steps":
  [lo, hi], "exclude_texts_of": [split names], "options": {...}}``
  (:func:`envs.language.grounded.generate_directions`, given ``options`` as keyword arguments;
  candidates whose text appears in an excluded split, or that use a word outside the vocabulary when
  the row is an evaluation row, are dropped and more are drawn).
* ``episodes``: ``{"mode": "starts", "per_direction": [lo, hi], "hold_out": f}`` (for each direction,
  lo..hi distinct start nodes, leaving at least a fraction f of its start nodes unused),
  ``{"mode": "held_out", "from": split, "per_direction": [lo, hi]}`` (start nodes the other split
  does not use for that direction) or ``{"mode": "sampled", "count": n}`` (n episodes spread evenly
  over the directions, start poses drawn from the start regions).
* ``step_limit``, ``robots``, ``seed``, ``description``.
* ``expect``: the split's counts, ``{"houses", "directions", "episodes"}``, stated for readers and
  checked when the split is built (not inherited from the base), and ``digest``: the first 16 hex
  digits of :func:`split_digest`, so that no edit to a house, direction file, generator or this
  table can silently change a published split (bump the version instead).

Start nodes are never inside the direction's first waypoint region (the first step would be done
before the robot moves). A direction that no episode plays (a held-out row may find no start node
left for it) is not part of the split.
"""

from __future__ import annotations

import copy
import difflib
import gzip
import hashlib
import json
import math
from collections import Counter
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import replace
from functools import cache, lru_cache
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from envs.language.directions import Direction, Step
from envs.tasks.episodes import Episode, Split
from envs.world.house import House, HouseSource, add_house_source, load_house

Node = tuple[int, int]
Pose = tuple[int, int, int]
TABLE_SCHEMA = 1
#: Bounds of :func:`build_split`'s counts (a split larger than these is a mistake, not a benchmark).
MAX_EPISODES, MAX_ROBOTS, MAX_STEP_LIMIT = 1_000_000, 64, 100_000
ROLES = ("train", "eval")
EPISODE_MODES = ("starts", "held_out", "sampled")
DIRECTION_SOURCES = ("paper", "generated", "split")


class UnknownSplitError(KeyError):
    """No split of that name; the message lists the closest names."""

    def __str__(self) -> str:  # KeyError would print the message in quotes
        return str(self.args[0])


class SplitDataError(ValueError):
    """A house or direction given to :func:`build_split` (or a table row) is unusable; names the entry."""


# ------------------------------------------------------------------------------------------ the table
def table_path() -> Path:
    return Path(str(resources.files("envs") / "data" / "splits.json"))


def generated_dir() -> Path:
    return Path(str(resources.files("envs") / "data" / "generated"))


def _merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(dict(base))
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def resolve_table(raw: Mapping[str, Any], source: str = "splits.json") -> dict[str, dict[str, Any]]:
    """Rows by name, each merged with its chain of bases; checks fields and the seed rule."""
    if raw.get("schema_version") != TABLE_SCHEMA:
        raise SplitDataError(f"{source}: schema_version: expected {TABLE_SCHEMA}, got {raw.get('schema_version')!r}")
    rows_raw: dict[str, dict[str, Any]] = {}
    for i, row in enumerate(raw.get("splits", [])):
        name = row.get("name")
        if not isinstance(name, str) or not name:
            raise SplitDataError(f"{source}: splits[{i}]: missing name")
        if name in rows_raw:
            raise SplitDataError(f"{source}: split {name!r} is defined twice")
        rows_raw[name] = row

    def resolved(name: str, chain: tuple[str, ...] = ()) -> dict[str, Any]:
        if name in chain:
            raise SplitDataError(f"{source}: split {name!r}: base cycle {' -> '.join(chain + (name,))}")
        row = rows_raw[name]
        base = row.get("base")
        if base is None:
            merged = dict(row)
        else:
            if base not in rows_raw:
                raise SplitDataError(f"{source}: split {name!r}: unknown base {base!r}")
            merged = _merge(resolved(base, chain + (name,)), row)
        if row.get("directions", {}).get("source") == "split":  # another split's directions: nothing to merge
            merged["directions"] = dict(row["directions"])
        merged["abstract"] = bool(row.get("abstract", False))  # not inherited
        merged["expect"] = dict(row.get("expect", {}))  # not inherited: the counts of this row only
        merged["name"] = name
        merged["base"] = base
        return merged

    table = {name: resolved(name) for name in rows_raw}
    for name, row in table.items():
        if row["abstract"]:
            continue
        for key in ("role", "houses", "directions", "episodes", "step_limit", "robots", "seed"):
            if key not in row:
                raise SplitDataError(f"{source}: split {name!r}: missing field {key!r}")
        if row["role"] not in ROLES:
            raise SplitDataError(f"{source}: split {name!r}: role must be one of {ROLES}, got {row['role']!r}")
        if row["episodes"].get("mode") not in EPISODE_MODES:
            raise SplitDataError(f"{source}: split {name!r}: episodes.mode must be one of {EPISODE_MODES}, "
                                 f"got {row['episodes'].get('mode')!r}")
        directions = row["directions"]
        if directions.get("source") not in DIRECTION_SOURCES:
            raise SplitDataError(f"{source}: split {name!r}: directions.source must be one of {DIRECTION_SOURCES}, "
                                 f"got {directions.get('source')!r}")
        if directions["source"] == "split":
            target = table.get(directions.get("split"))
            if target is None or target["abstract"] or target["directions"].get("source") == "split":
                raise SplitDataError(f"{source}: split {name!r}: directions.split must name another concrete split "
                                     f"whose directions are its own, got {directions.get('split')!r}")
        for key in ("step_limit", "robots", "seed"):
            if not isinstance(row[key], int) or row[key] < (0 if key == "seed" else 1):
                raise SplitDataError(f"{source}: split {name!r}: {key} must be a positive integer, got {row[key]!r}")
    check_seeds(table)
    return table


def _house_seed(row: Mapping[str, Any]) -> int | None:
    gen = row["houses"].get("generate")
    return None if gen is None else int(gen["seed"])


def check_seeds(table: Mapping[str, Mapping[str, Any]]) -> None:
    """Evaluation seeds never overlap training seeds.

    Every concrete row has its own seed, and no two rows share one. A generated house seed of an
    evaluation row may equal a training row's only when the whole house spec is the same (the
    evaluation then runs *in the training houses*, e.g. gen-novel); otherwise an evaluation house
    seed must differ from every training seed, so unseen houses are never training houses.
    """
    rows = [row for row in table.values() if not row["abstract"]]
    by_seed: dict[int, str] = {}
    for row in rows:
        if row["seed"] in by_seed:
            raise SplitDataError(f"splits {by_seed[row['seed']]!r} and {row['name']!r} share seed {row['seed']}")
        by_seed[row["seed"]] = row["name"]
    train = [row for row in rows if row["role"] == "train"]
    train_seeds = {row["seed"] for row in train} | {s for row in train if (s := _house_seed(row)) is not None}
    train_house_specs = [row["houses"] for row in train]
    for row in rows:
        if row["role"] != "eval":
            continue
        if row["seed"] in train_seeds:
            raise SplitDataError(f"evaluation split {row['name']!r} uses seed {row['seed']}, a training seed")
        hs = _house_seed(row)
        if hs is not None and hs in train_seeds and row["houses"] not in train_house_specs:
            raise SplitDataError(f"evaluation split {row['name']!r} generates new houses from seed {hs}, a training seed")
        if hs is not None and hs in {r["seed"] for r in rows}:
            raise SplitDataError(f"split {row['name']!r}: house seed {hs} equals a split seed")


@lru_cache(maxsize=1)
def _table() -> dict[str, dict[str, Any]]:
    path = table_path()
    return resolve_table(json.loads(path.read_text()), source=path.name)


def split_row(name: str) -> dict[str, Any]:
    """The resolved table row of a split (a copy)."""
    table = _table()
    if name not in table or table[name]["abstract"]:
        known = list_splits()
        close = difflib.get_close_matches(name, known, n=3, cutoff=0.5)
        hint = f"; did you mean {' or '.join(close)}?" if close else ""
        raise UnknownSplitError(f"unknown split {name!r}{hint} (known: {', '.join(known)})")
    return copy.deepcopy(table[name])


def list_splits() -> list[str]:
    """Names of every registered split, in table order."""
    return [name for name, row in _table().items() if not row["abstract"]]


def training_splits() -> list[str]:
    return [name for name in list_splits() if _table()[name]["role"] == "train"]


def training_directions() -> list[Direction]:
    """Every direction of every training split (the vocabulary's corpus), in table order."""
    out: list[Direction] = []
    for name in training_splits():
        out.extend(_directions_of(name).values())
    return out


@cache
def training_texts() -> frozenset[str]:
    return frozenset(d.text for d in training_directions())


# ------------------------------------------------------------------------------------ providers
# The house generator, the paper direction files and the direction generator belong to other
# modules; they are imported lazily so this module (and the paper splits) work without them.
@cache
def _shipped_house(name: str) -> House:
    return load_house(name)


@cache
def _generated_houses(spec_json: str) -> tuple[House, ...]:
    from envs.world.generate import generate_house

    spec = json.loads(spec_json)
    children = np.random.SeedSequence(int(spec["seed"])).spawn(int(spec["count"]))
    prefix = spec.get("prefix", f"gen{spec['seed']}-")
    params = spec.get("params", {})
    return tuple(generate_house(np.random.default_rng(child), name=f"{prefix}{i}", **params)
                 for i, child in enumerate(children))


def _houses_of_row(row: Mapping[str, Any], fresh: bool = False) -> dict[str, House]:
    source = row["directions"].get("split") if row["directions"].get("source") == "split" else None
    if source is not None:  # the houses of the split whose directions it takes (frozen with them)
        of = _build_registered(source, split_row(source), fresh=True) if fresh else load_split(source)
        return dict(of.houses)
    spec = row["houses"]
    if "shipped" in spec:
        return {name: _shipped_house(name) for name in spec["shipped"]}
    if "generate" in spec:
        return {h.name: h for h in _generated_houses(json.dumps(spec["generate"], sort_keys=True))}
    raise SplitDataError(f"split {row['name']!r}: houses must be {{'shipped': [...]}} or {{'generate': {{...}}}}, "
                         f"got {spec!r}")


@cache
def _paper_records() -> tuple[tuple[Direction, Mapping[str, Any]], ...]:
    """(direction, metadata) of every hand-written paper direction, in file order."""
    from envs.language import direction_files

    return tuple(direction_files.paper_directions_with_metadata())


def _select_paper(select: Mapping[str, Any]) -> list[Direction]:
    out = []
    for direction, meta in _paper_records():
        if all(meta.get(key) == value for key, value in select.items()):
            out.append(direction)
    return out


def _generate(house: House, rng: np.random.Generator, count: int, steps: tuple[int, int],
              options: Mapping[str, Any]) -> list[Direction]:
    from envs.language.grounded import generate_directions

    return list(generate_directions(house, rng, count, steps=steps, **options))


# ------------------------------------------------------------------------------------ directions
@cache
def _directions_of(name: str, fresh: bool = False) -> dict[str, Direction]:
    """Directions of a registered split; from its shipped file unless ``fresh`` (rebuild from the row)."""
    if not fresh and generated_file(name).exists():
        return dict(load_split(name).directions)
    row = split_row(name)
    houses = _houses_of_row(row, fresh)
    spec = row["directions"]
    source = spec.get("source")
    if source == "paper":
        directions = [d for d in _select_paper(spec.get("select", {})) if d.house in houses]
    elif source == "generated":
        directions = _generated_directions(row, houses, fresh)
    elif source == "split":  # checked by resolve_table: another concrete split, not itself taking one
        directions = list(_directions_of(spec["split"], fresh).values())
    else:
        raise SplitDataError(f"split {name!r}: directions.source must be one of {DIRECTION_SOURCES}, got {source!r}")
    if "count" in spec and len(directions) != spec["count"]:
        raise SplitDataError(f"split {name!r}: expected {spec['count']} directions, found {len(directions)}")
    out: dict[str, Direction] = {}
    for direction in directions:
        if direction.id in out:
            raise SplitDataError(f"split {name!r}: direction id {direction.id!r} appears twice")
        out[direction.id] = direction
    if row["role"] == "eval":
        from envs.language import load_vocabulary

        vocab = load_vocabulary()
        for direction in out.values():
            unknown = vocab.unknown_tokens(direction.text)
            if unknown:
                raise SplitDataError(f"split {name!r}: direction {direction.id!r} uses words outside the training "
                                     f"vocabulary: {unknown}")
    return out


def _generated_directions(row: Mapping[str, Any], houses: Mapping[str, House], fresh: bool) -> list[Direction]:
    spec = row["directions"]
    per_house = int(spec["per_house"])
    steps = tuple(int(s) for s in spec.get("steps", (1, 5)))
    excluded: set[str] = set()
    for other in spec.get("exclude_texts_of", []):
        excluded |= {d.text for d in _directions_of(other, fresh).values()}
    vocab = None
    if row["role"] == "eval":
        from envs.language import load_vocabulary

        vocab = load_vocabulary()
    children = np.random.SeedSequence(row["seed"]).spawn(2)[0].spawn(len(houses))
    out: list[Direction] = []
    for (house_name, house), child in zip(houses.items(), children):
        rng = np.random.default_rng(child)
        kept: list[Direction] = []
        seen: set[str] = set()
        for _attempt in range(int(spec.get("max_rounds", 8))):
            for direction in _generate(house, rng, per_house, steps, spec.get("options", {})):  # type: ignore[arg-type]
                text = direction.text
                if text in excluded or text in seen or (vocab is not None and vocab.unknown_tokens(text)):
                    continue
                if not steps[0] <= len(direction.steps) <= steps[1]:
                    continue
                seen.add(text)
                kept.append(replace(direction, id=f"{house_name}/{len(kept):03d}", house=house_name))
                if len(kept) == per_house:
                    break
            if len(kept) == per_house:
                break
        out.extend(kept)
    return out


# -------------------------------------------------------------------------------------- episodes
def start_nodes(direction: Direction, house: House) -> dict[Node, tuple[int, ...]]:
    """Usable start nodes of a direction with their headings, sorted.

    A node is usable when it is walkable and not in the first waypoint region.
    """
    first = direction.steps[0].region
    headings: dict[Node, set[int]] = {}
    for r, c, h in direction.start_region:
        node = (int(r), int(c))
        if house.in_bounds(node) and house.walkable[node] and node not in first:
            headings.setdefault(node, set()).add(int(h) % 4)
    return {node: tuple(sorted(hs)) for node, hs in sorted(headings.items())}


def _pose(rng: np.random.Generator, node: Node, headings: Sequence[int]) -> Pose:
    return (node[0], node[1], int(headings[int(rng.integers(len(headings)))]))


def train_starts(rng: np.random.Generator, nodes: Mapping[Node, tuple[int, ...]], lo: int, hi: int,
                  hold_out: float) -> list[Pose]:
    """Between ``lo`` and ``hi`` distinct start poses drawn from ``nodes`` (node -> allowed headings),
    keeping a share ``hold_out`` of the nodes unused for held-out starts (never all of them)."""
    order = list(nodes)
    n = len(order)
    reserve = min(n - 1, max(1, math.ceil(hold_out * n))) if hold_out > 0 and n > 1 else 0
    # Keep the reserve for held-out starts, but give up some of it (never the last node) to reach lo.
    cap = max(n - reserve, min(lo, n - (1 if reserve else 0)))
    k = min(int(rng.integers(lo, hi + 1)), cap)
    picks = rng.permutation(n)[:k]
    return [_pose(rng, order[i], nodes[order[i]]) for i in sorted(picks)]


def _episodes_of(name: str, row: Mapping[str, Any], houses: Mapping[str, House],
                 directions: Mapping[str, Direction]) -> tuple[Episode, ...]:
    spec = row["episodes"]
    mode = spec["mode"]
    rng = np.random.default_rng(np.random.SeedSequence(row["seed"]).spawn(2)[1])
    pairs: list[tuple[str, Pose]] = []
    if mode == "starts":
        lo, hi = spec["per_direction"]
        for d in directions.values():
            nodes = start_nodes(d, houses[d.house])
            pairs.extend((d.id, pose) for pose in train_starts(rng, nodes, lo, hi, float(spec.get("hold_out", 0.0))))
    elif mode == "held_out":
        source = load_split(spec["from"])
        used: dict[str, set[Node]] = {}
        for e in source.episodes:
            used.setdefault(e.direction, set()).add(e.start[:2])
        lo, hi = spec["per_direction"]
        for d in directions.values():
            nodes = {n: hs for n, hs in start_nodes(d, houses[d.house]).items() if n not in used.get(d.id, set())}
            order = list(nodes)
            k = min(int(rng.integers(lo, hi + 1)), len(order))
            for i in sorted(rng.permutation(len(order))[:k]):
                pairs.append((d.id, _pose(rng, order[i], nodes[order[i]])))
    else:  # sampled: the count spread evenly over the directions, the remainder to random ones
        count = int(spec["count"])
        ids = list(directions)
        if not ids:
            raise SplitDataError(f"split {name!r} has no directions")
        share = [count // len(ids)] * len(ids)
        for i in rng.permutation(len(ids))[: count % len(ids)]:
            share[i] += 1
        for d_id, n_eps in zip(ids, share):
            d = directions[d_id]
            nodes = start_nodes(d, houses[d.house])
            order = list(nodes)
            if not order:
                raise SplitDataError(f"split {name!r}: direction {d_id!r} has no usable start node")
            # Distinct nodes while they last, then repeats.
            picks = [int(i) for i in rng.permutation(len(order))]
            while len(picks) < n_eps:
                picks.extend(int(i) for i in rng.permutation(len(order)))
            pairs.extend((d_id, _pose(rng, order[i], nodes[order[i]])) for i in picks[:n_eps])
    for d_id, _ in pairs:
        if not start_nodes(directions[d_id], houses[directions[d_id].house]):
            raise SplitDataError(f"split {name!r}: direction {d_id!r} has no usable start node")
    if mode != "starts":
        # Interleave directions and houses so that rounds mix companions; train order stays grouped.
        pairs = [pairs[i] for i in rng.permutation(len(pairs))]
    return tuple(Episode(i, directions[d_id].house, d_id, pose) for i, (d_id, pose) in enumerate(pairs))


# ------------------------------------------------------------------------------------------ loading
@cache
def load_split(name: str) -> Split:
    """The registered split ``name`` (cached: loading twice returns the same object)."""
    row = split_row(name)
    shipped = _load_generated_file(name)
    if shipped is not None:
        return shipped
    return _build_registered(name, row)


def resolve_split(split: Any) -> Any:
    """A :class:`envs.tasks.episodes.Split` from a split object or a split name."""
    if isinstance(split, str):
        return load_split(split)
    if not hasattr(split, "episodes") or not hasattr(split, "houses"):
        raise TypeError(f"split must be a split name or a Split, got {type(split).__name__} {split!r}")
    return split


def split_digest(split: Split) -> str:
    """sha256 (hex) of everything that defines a split's episodes: houses, directions, episodes, limits."""
    body = {
        "houses": {name: split.houses[name].to_dict() for name in sorted(split.houses)},
        "directions": [direction_to_dict(split.directions[k]) for k in sorted(split.directions)],
        "episodes": [[e.index, e.house, e.direction, list(e.start)] for e in split.episodes],
        "step_limit": split.step_limit,
        "robots": split.robots,
    }
    return hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def _check_expected(split: Split, row: Mapping[str, Any]) -> Split:
    """The row's stated counts (``expect``: houses, directions, episodes) and digest must match what was built."""
    got = {"houses": len(split.houses), "directions": len(split.directions), "episodes": len(split.episodes)}
    expect = dict(row.get("expect", {}))
    digest = expect.pop("digest", None)
    if digest is not None and split_digest(split)[: len(digest)] != digest:
        raise SplitDataError(f"split {split.name!r}: its data changed (digest {split_digest(split)[:16]}, the table "
                             f"states {digest}); a published split must not change: add a new version instead")
    for key, value in expect.items():
        if key not in got:
            raise SplitDataError(f"split {split.name!r}: expect.{key} is not one of {sorted(got)}")
        if got[key] != value:
            raise SplitDataError(f"split {split.name!r}: the table states {value} {key}, the split has {got[key]}")
    return split


def _build_registered(name: str, row: Mapping[str, Any], fresh: bool = False) -> Split:
    all_houses = _houses_of_row(row, fresh)
    directions = _directions_of(name, fresh)
    episodes = _episodes_of(name, row, all_houses, directions)
    played = {e.direction for e in episodes}  # a direction no episode plays is not part of the split
    directions = {k: d for k, d in directions.items() if k in played}
    used = {d.house for d in directions.values()}
    houses = {h: house for h, house in all_houses.items() if h in used}
    meta = {"role": row["role"], "base": row.get("base"), "family": row.get("family", ""),
            "episodes_spec": row["episodes"]}
    return _check_expected(Split(name=name, houses=MappingProxyType(houses), directions=MappingProxyType(directions),
                                 episodes=episodes, step_limit=int(row["step_limit"]), robots=int(row["robots"]),
                                 seed=int(row["seed"]), description=row.get("description", ""),
                                 metadata=MappingProxyType(meta)), row)


def describe_split(name_or_split: str | Split) -> dict[str, Any]:
    """A summary of a split: houses, directions, episodes, steps per direction, vocabulary, limits."""
    split = load_split(name_or_split) if isinstance(name_or_split, str) else name_or_split
    from envs.language import load_vocabulary, tokenize

    tokens = {t for d in split.directions.values() for t in tokenize(d.text)}
    vocab = load_vocabulary()
    steps = Counter(len(d.steps) for d in split.directions.values())
    return {
        "name": split.name,
        "description": split.description,
        "role": split.metadata.get("role", ""),
        "houses": len(split.houses),
        "house_names": sorted(split.houses),
        "directions": len(split.directions),
        "episodes": len(split.episodes),
        "steps_per_direction": {int(k): int(v) for k, v in sorted(steps.items())},
        "vocabulary_size": len(tokens),
        "vocabulary_file_size": len(vocab),
        "unknown_words": sorted(t for t in tokens if t not in vocab),
        "step_limit": split.step_limit,
        "robots": split.robots,
        "rounds": len(split.rounds()),
        "seed": split.seed,
    }


# ------------------------------------------------------------------------- shipped generated data
def _split_to_dict(split: Split) -> dict[str, Any]:
    return {
        "schema_version": TABLE_SCHEMA,
        "name": split.name,
        "houses": [split.houses[h].to_dict() for h in split.houses],
        "directions": [direction_to_dict(d) for d in split.directions.values()],
        "episodes": [[e.house, e.direction, list(e.start)] for e in split.episodes],
    }


def direction_to_dict(direction: Direction) -> dict[str, Any]:
    """A plain JSON form of a direction (regions as sorted node lists)."""
    return {
        "id": direction.id, "house": direction.house, "writer": direction.writer,
        "steps": [{"text": s.text, "region": [list(n) for n in sorted(s.region)]} for s in direction.steps],
        "start_region": [list(p) for p in direction.start_region],
    }


def direction_from_dict(data: Mapping[str, Any]) -> Direction:
    return Direction(
        id=data["id"], house=data["house"], writer=data.get("writer", ""),
        steps=tuple(Step(s["text"], frozenset((int(n[0]), int(n[1])) for n in s["region"])) for s in data["steps"]),
        start_region=tuple((int(p[0]), int(p[1]), int(p[2])) for p in data["start_region"]),
    )


def generated_file(name: str) -> Path:
    return generated_dir() / f"{name}.json.gz"


def _load_generated_file(name: str) -> Split | None:
    path = generated_file(name)
    if not path.exists():
        return None
    row = split_row(name)
    data = json.loads(gzip.decompress(path.read_bytes()))
    houses = {h["name"]: House.from_dict(h, source=f"{path.name}:{h['name']}") for h in data["houses"]}
    directions = {d["id"]: direction_from_dict(d) for d in data["directions"]}
    episodes = tuple(Episode(i, h, d, (int(p[0]), int(p[1]), int(p[2])))
                     for i, (h, d, p) in enumerate(data["episodes"]))
    meta = {"role": row["role"], "base": row.get("base"), "family": row.get("family", ""),
            "episodes_spec": row["episodes"], "shipped_file": path.name}
    return _check_expected(Split(name=name, houses=MappingProxyType(houses), directions=MappingProxyType(directions),
                 episodes=episodes, step_limit=int(row["step_limit"]), robots=int(row["robots"]),
                 seed=int(row["seed"]), description=row.get("description", ""),
                 metadata=MappingProxyType(meta)), row)


def regenerate(name: str) -> bytes:
    """The compressed JSON of a split built from its row (ignoring any shipped file)."""
    split = _build_registered(name, split_row(name), fresh=True)
    text = json.dumps(_split_to_dict(split), separators=(",", ":"), sort_keys=False)
    return gzip.compress(text.encode(), compresslevel=9, mtime=0)


# --------------------------------------------------------------------------------- user splits
def build_split(name: str, houses: Sequence[House | str | Path], directions: str | Path | Sequence[Direction],
                episodes: int | None = None, seed: int = 0, step_limit: int | None = None, robots: int = 1,
                check_vocabulary: bool = True, vocabulary: Any = None, description: str = "") -> Split:
    """A split over your own houses and directions (as SUMO-RL users bring their own networks).

    ``houses``: House objects or house JSON files. ``directions``: a direction file (the format of
    :mod:`envs.language.direction_files`) or Direction objects. ``episodes``: how many, spread evenly over the
    directions (default 5 per direction). ``step_limit`` defaults to ``max(50, 3 x`` the oracle's
    longest episode``)``. Everything is checked and a bad entry is refused with a
    :class:`SplitDataError` naming it: a direction in an unknown house, a waypoint or start node that
    is outside the house or not walkable, a goal the oracle cannot reach from a start pose, a word
    outside the vocabulary (the shipped one, or ``vocabulary``; unless ``check_vocabulary=False``), a
    direction longer than the encoder's limit. Entries of a file marked ``"split_role": "discarded"``
    are skipped.
    """
    from envs.language import MAX_TOKENS, load_vocabulary, tokenize
    from envs.world.paths import value_table

    def count(key: str, value: Any, lo: int, hi: int, optional: bool = False) -> None:
        if optional and value is None:
            return
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or not lo <= value <= hi:
            raise SplitDataError(f"build_split {name!r}: {key} must be an integer in [{lo}, {hi:,}], got {value!r}")

    count("episodes", episodes, 1, MAX_EPISODES, optional=True)  # checked before anything is loaded or drawn
    count("robots", robots, 1, MAX_ROBOTS)
    count("step_limit", step_limit, 1, MAX_STEP_LIMIT, optional=True)
    count("seed", seed, 0, 2**63 - 1)
    house_map: dict[str, House] = {}
    for item in houses:
        house = item if isinstance(item, House) else load_house(Path(item))
        if house.name in house_map:
            raise SplitDataError(f"build_split {name!r}: two houses are named {house.name!r}")
        house_map[house.name] = house
    if isinstance(directions, (str, Path)):
        from envs.language import direction_files

        try:
            records = direction_files.load_direction_records(Path(directions), houses=house_map)
        except direction_files.DirectionFormatError as error:
            raise SplitDataError(f"build_split {name!r}: {error}") from None
        # Entries a file keeps only for the record (split_role "discarded") are not played.
        directions = [d for d, meta in records if meta.get("split_role") != "discarded"]
    direction_map: dict[str, Direction] = {}
    vocab = (vocabulary or load_vocabulary()) if check_vocabulary else None
    for d in directions:
        where = f"build_split {name!r}: direction {d.id!r}"
        if d.id in direction_map:
            raise SplitDataError(f"{where}: the id appears twice")
        if d.house not in house_map:
            raise SplitDataError(f"{where}: unknown house {d.house!r} (houses: {', '.join(house_map)})")
        house = house_map[d.house]
        for i, step in enumerate(d.steps):
            bad = sorted(n for n in step.region if not (house.in_bounds(n) and house.walkable[n]))
            if bad:
                raise SplitDataError(f"{where}: step {i} ({step.text!r}) waypoint nodes {bad[:5]} are outside "
                                     f"house {d.house!r} or not walkable")
        bad_starts = sorted(p for p in d.start_region if not (house.in_bounds(p[:2]) and house.walkable[p[:2]]))
        if bad_starts:
            raise SplitDataError(f"{where}: start poses {bad_starts[:5]} are outside house {d.house!r} or not walkable")
        nodes = start_nodes(d, house)
        if not nodes:
            raise SplitDataError(f"{where}: no start node outside its first waypoint region")
        n_tokens = len(tokenize(d.text))
        if n_tokens > MAX_TOKENS:
            raise SplitDataError(f"{where}: {n_tokens} tokens, more than MAX_TOKENS={MAX_TOKENS}")
        if vocab is not None:
            unknown = vocab.unknown_tokens(d.text)
            if unknown:
                raise SplitDataError(f"{where}: words outside the vocabulary: {sorted(set(unknown))}")
        table = value_table(house, d.waypoints)
        for node, heads in nodes.items():
            for h in heads:
                if table.distance((*node, h)) < 0:
                    raise SplitDataError(f"{where}: its waypoints cannot be reached in order from start pose {(*node, h)}"
                                         f" (first unreachable step: {_first_unreachable(house, d, (*node, h))})")
        direction_map[d.id] = d
    if not direction_map:
        raise SplitDataError(f"build_split {name!r}: no directions")
    count = 5 * len(direction_map) if episodes is None else int(episodes)
    row = {"name": name, "seed": int(seed), "episodes": {"mode": "sampled", "count": count}}
    used_houses = {h: house_map[h] for h in house_map if any(d.house == h for d in direction_map.values())}
    eps = _episodes_of(name, row, used_houses, direction_map)
    if step_limit is None:
        longest = max(value_table(used_houses[e.house], direction_map[e.direction].waypoints).distance(e.start)
                      for e in eps)
        step_limit = max(50, 3 * longest)
    return Split(name=name, houses=MappingProxyType(used_houses), directions=MappingProxyType(direction_map),
                 episodes=eps, step_limit=int(step_limit), robots=int(robots), seed=int(seed),
                 description=description, metadata=MappingProxyType({"role": "user"}))


#: Separator of a prefix direction's id: ``<direction id>:<number of steps>``.
PREFIX_SEPARATOR = ":"


def with_prefixes(split: Split) -> Split:
    """``split`` with, besides each of its multi-step directions, that direction's proper prefixes
    (its first ``k`` steps, ``k < n``) as directions of their own, played from the same starts: a
    training-time augmentation, not part of the paper's protocol.

    The prefix of ``d`` with ``k`` steps has id ``f"{d.id}:{k}"``, the text of those steps, their
    waypoints (the last one is its goal, paid +1) and ``d``'s start region. Each episode of the
    split becomes ``2 m`` episodes from its start and in its house, where ``m`` is the least common
    multiple of ``n - 1`` over the split's multi-step directions: ``m`` copies of itself, then
    ``m / (n - 1)`` of each of its ``n - 1`` prefixes (a one-step direction: ``2 m`` copies of
    itself). Drawn uniformly, as the batched env draws training episodes within a house, every
    episode of the split keeps its share, and half of it goes to its prefixes. Episodes are
    renumbered in order; the result is a pure function of ``split``.
    """
    lengths = {len(d.steps) - 1 for d in split.directions.values() if len(d.steps) > 1}
    m = math.lcm(*lengths) if lengths else 1
    directions: dict[str, Direction] = dict(split.directions)
    episodes: list[Episode] = []

    def add(direction_id: str, source: Episode, copies: int) -> None:
        for _ in range(copies):
            episodes.append(Episode(len(episodes), source.house, direction_id, source.start))

    for episode in split.episodes:
        direction = split.direction_of(episode)
        n = len(direction.steps)
        if n == 1:
            add(direction.id, episode, 2 * m)
            continue
        add(direction.id, episode, m)
        for k in range(1, n):
            key = f"{direction.id}{PREFIX_SEPARATOR}{k}"
            prefix = Direction(key, direction.house, direction.steps[:k], direction.start_region, direction.writer)
            if directions.setdefault(key, prefix) != prefix:
                raise SplitDataError(f"split {split.name!r}: direction id {key!r} exists and is not the first {k} "
                                     f"steps of {direction.id!r} (same house and start region)")
            add(key, episode, m // (n - 1))
    return replace(split, name=f"{split.name}+prefixes", directions=MappingProxyType(directions),
                   episodes=tuple(episodes),
                   description=f"{split.description} With every direction's proper prefixes (envs.tasks.splits.with_prefixes).")


def with_generated(split: Split, per_house: int, seed: int = 0, steps: tuple[int, int] = (1, 3),
                   starts: tuple[int, int] = (3, 5), max_route: int | None = None) -> Split:
    """``split`` with ``per_house`` more directions in each house it plays, from the grounded generator
    (:mod:`envs.language.grounded`, every phrase true of its route), for training only: an augmentation
    that the paper names as future work ("a much larger dataset"), not its protocol.

    Generated directions have ``steps`` steps (1 to 3 by default, whatever the split's own), only
    words of the shipped vocabulary (which the networks embed), and neither the words nor the route
    (house and waypoints) of any direction of a registered evaluation split, nor the words of any
    registered split (so no evaluation task is trained on, even paraphrased); ids are
    ``"gen/<house>/<nnn>"``. Each is played from ``starts`` start poses drawn from its start region
    as training starts are, keeping only starts whose shortest route (the oracle's, in actions, from
    the pose) is at most ``max_route`` when given. Within each house, the split's episodes and the
    generated ones are repeated so that each side holds about half of the uniform draw (the smaller
    side ``round(larger / smaller)`` times). Houses without episodes of the split get none. The
    result depends on the arguments, the generator, the shipped vocabulary and the registered splits;
    ``split_digest`` of it says which set a run was trained on.
    """
    from envs.language import load_vocabulary, tokenize
    from envs.world.paths import value_table

    if per_house < 1:
        raise ValueError(f"per_house must be >= 1, got {per_house}")
    vocabulary = load_vocabulary()
    registered = [load_split(name) for name in list_splits()]
    taken_words = {tuple(tokenize(d.text)) for other in (*registered, split) for d in other.directions.values()}
    taken_routes = {(d.house, d.waypoints) for other in registered if other.metadata.get("role") == "eval"
                    for d in other.directions.values()}
    directions: dict[str, Direction] = dict(split.directions)
    own: dict[str, list[Episode]] = {}
    for episode in split.episodes:
        own.setdefault(episode.house, []).append(episode)
    generated: dict[str, list[tuple[str, Pose]]] = {}
    played = sorted(own)
    children = np.random.SeedSequence([int(seed), 2_000_003]).spawn(len(played))
    for house_name, child in zip(played, children):
        house = split.houses[house_name]
        rng = np.random.default_rng(child)
        pairs = generated.setdefault(house_name, [])
        kept = drawn = 0
        for _round in range(20):
            for direction in _generate(house, rng, per_house - kept, steps, {}):
                drawn += 1
                words = tuple(tokenize(direction.text))
                if words in taken_words or (house_name, direction.waypoints) in taken_routes:
                    continue
                if vocabulary.unknown_tokens(direction.text) or not (nodes := start_nodes(direction, house)):
                    continue
                poses = train_starts(rng, nodes, starts[0], starts[1], 0.0)
                if max_route is not None:
                    table = value_table(house, direction.waypoints)
                    poses = [p for p in poses if 0 <= table.distance(p) <= max_route]
                if not poses:
                    continue
                taken_words.add(words)
                key = f"gen/{house_name}/{kept:03d}"
                directions[key] = replace(direction, id=key, house=house_name)
                pairs.extend((key, pose) for pose in poses)
                kept += 1
            if kept == per_house:
                break
        if kept < per_house:
            raise SplitDataError(f"with_generated: house {house_name!r} gave only {kept} of {per_house} directions from "
                                 f"{drawn} drawn (each needs words of the shipped vocabulary, a text and route no "
                                 f"registered split has, and a start within max_route={max_route})")
    pairs_out: list[tuple[str, str, Pose]] = []
    for house_name in played:
        mine, theirs = own[house_name], generated[house_name]
        if len(mine) >= len(theirs):
            repeat_mine, repeat_theirs = 1, max(1, round(len(mine) / len(theirs)))
        else:
            repeat_mine, repeat_theirs = max(1, round(len(theirs) / len(mine))), 1
        for e in mine:
            pairs_out += [(house_name, e.direction, e.start)] * repeat_mine
        for key, pose in theirs:
            pairs_out += [(house_name, key, pose)] * repeat_theirs
    episodes = [Episode(i, house, key, pose) for i, (house, key, pose) in enumerate(pairs_out)]
    return replace(split, name=f"{split.name}+generated{per_house}", directions=MappingProxyType(directions),
                   episodes=tuple(episodes),
                   description=f"{split.description} With {per_house} generated directions per house "
                               "(envs.tasks.splits.with_generated).")


def _first_unreachable(house: House, d: Direction, pose: Pose) -> str:
    from envs.world.paths import value_table

    for i in range(1, len(d.steps) + 1):
        if value_table(house, d.waypoints[:i]).distance(pose) < 0:
            return f"{i - 1} ({d.steps[i - 1].text!r})"
    return "?"


# --------------------------------------------------------------------------------- maintenance
def generated_splits() -> list[str]:
    """Registered splits whose directions come from the generator (shipped as files when built)."""
    return [n for n in list_splits() if split_row(n)["directions"].get("source") == "generated"]


def stale_generated_files() -> list[str]:
    """Shipped generated files that differ from a fresh build (the generator or the table changed)."""
    return [n for n in generated_splits()
            if generated_file(n).exists() and generated_file(n).read_bytes() != regenerate(n)]


def oracle_report(name: str) -> dict[str, Any]:
    """Oracle shortest lengths over a split's episodes (alone in the house) and the load time."""
    import time

    from envs.world.paths import route_lengths

    start = time.perf_counter()
    split = load_split(name)
    loaded = time.perf_counter() - start
    lengths = route_lengths(split)
    return {"name": name, "load_seconds": loaded, "episodes": len(lengths), "longest": max(lengths),
            "mean": float(np.mean(lengths)), "infeasible": sum(1 for x in lengths if x < 0),
            "step_limit": split.step_limit, "suggested_step_limit": max(50, 3 * max(lengths))}


# ------------------------------------------------------------------------------------ houses by name
def generated_houses() -> dict[str, str]:
    """Names of the generated houses the splits play (``gen-train-house0``, ...), each with the first
    split of the table that holds it (its frozen copy ships inside that split's file)."""
    found: dict[str, str] = {}
    for split in _generating_splits():
        for name in load_split(split).houses:
            found.setdefault(name, split)
    return found


def _generating_splits() -> Iterator[str]:
    """The splits, in table order, whose houses are generated for them."""
    for split in list_splits():
        row = split_row(split)
        # a row taking another split's directions plays that split's houses, found under its own name
        if "generate" in row["houses"] and row["directions"].get("source") != "split":
            yield split


def _find_generated_house(name: str) -> House | None:
    for split in _generating_splits():  # the first split that holds it, loading no more splits than needed
        house = load_split(split).houses.get(name)
        if house is not None:
            return house
    return None


add_house_source(HouseSource("generated, as the splits name them", _find_generated_house, generated_houses))
