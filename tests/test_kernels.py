"""The engine's three kernels (``envs.faces.engine``: vectorised, scalar, and the compiled one of
``envs.faces.compiled``) agree bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from envs.faces.engine import SCALAR_MAX, Engine
from envs.language import Vocabulary
from envs.world.catalog import ROBOT

from helpers import fixture_split



def _state(e: Engine) -> dict[str, np.ndarray]:
    return {name: getattr(e, name).copy() for name in
            ("active", "pose", "steps", "bumps", "ret", "terminated", "truncated", "reached", "path",
             "next_waypoint", "_occ")}


@pytest.mark.parametrize("slots, robots", [(1, 1), (1, 4), (3, 4), (2, 6)])
def test_the_scalar_and_vectorised_kernels_agree_bit_for_bit(slots, robots):
    """The same actions give the same states, rewards, flags and views under both kernels, crowded
    (4 or 6 robots in the 17-node fixture house: swaps, chains, contested nodes, finished robots)."""
    split = fixture_split(step_limit=9)
    vocab = Vocabulary.from_corpus(d.text for d in split.directions.values())
    engines = [Engine.from_split(split, slots, robots, vocabulary=vocab, kernel=k) for k in ("vector", "scalar", "compiled")]
    rng = np.random.default_rng(slots * 10 + robots)
    free = [tuple(int(x) for x in n) for n in np.argwhere(engines[0].houses[0].walkable)]
    directions = len(engines[0].directions)
    crowded = bumps = paid = 0
    for t in range(600):
        idle = np.nonzero(~engines[0].active)[0]
        if idle.size and t % 3 == 0:  # restart idle robots on free nodes
            held = {tuple(int(x) for x in engines[0].pose[b, :2]) + (b // robots,) for b in np.nonzero(engines[0].active)[0]}
            starts, robots_now = [], []
            for b in idle:
                options = [n for n in free if n + (b // robots,) not in held]
                node = options[int(rng.integers(len(options)))]
                held.add(node + (b // robots,))
                starts.append((*node, int(rng.integers(4))))
                robots_now.append(b)
            d = rng.integers(directions, size=len(robots_now))
            for e in engines:
                e.start(np.asarray(robots_now), d, np.asarray(starts), np.arange(len(robots_now)))
        actions = rng.choice(3, size=slots * robots, p=[0.2, 0.6, 0.2])
        before = engines[0].bumps.copy()
        out = [e.step(actions) for e in engines]
        paid += int((out[0][0] > 0).sum())
        bumps += int((engines[0].bumps > before).sum())
        states = [_state(e) for e in engines]
        for other in (1, 2):
            for a, b in zip(out[0], out[other]):
                assert a.dtype == b.dtype and np.array_equal(a, b), t
            for name in states[0]:
                assert np.array_equal(states[0][name], states[other][name]), (t, name)
        for include_inactive in (False, True):
            views = [e.observe(include_inactive=include_inactive) for e in engines]
            for other in (1, 2):
                for key in views[0]:
                    assert views[0][key].dtype == views[other][key].dtype, (t, key)
                    assert np.array_equal(views[0][key], views[other][key]), (t, key, engines[other].kernel)
        crowded += int((views[0]["semantic"] == ROBOT).any())
    if robots > 1:
        assert crowded > 100  # robots were in view often
    assert bumps > 50 and paid > 10  # moves were refused, waypoints reached


def test_the_kernels_agree_across_houses_subsets_and_switches():
    """paper-train-v0's two houses (different widths) changing per slot, observations of random
    subsets (repeats included) into given buffers, the engine's kernel switched at random mid-run, a
    short-sighted wide camera (robots at the sprites' reach), and a direction whose waypoint regions
    overlap (several count in one step)."""
    from envs.faces.engine import KERNELS
    from envs.language.directions import Direction, Step
    from envs.tasks.splits import load_split
    from envs.world.render import Camera

    split = load_split("paper-train-v0")
    houses = list(split.houses.values())
    assert len({h.grid_shape[1] for h in houses}) > 1
    free = {h.name: [tuple(int(x) for x in n) for n in np.argwhere(h.walkable)] for h in houses}
    directions = []
    for h in houses:
        a, b, c = free[h.name][:3]
        directions.append(Direction(f"{h.name}/overlap", h.name, (Step("go.", frozenset({a, b})), Step("on.", frozenset({b})),
                                    Step("stop.", frozenset({b, c}))), start_region=((*a, 0),)))
        directions.append(Direction(f"{h.name}/far", h.name, (Step("go.", frozenset({free[h.name][-1]})),),
                                    start_region=((*a, 0),)))
    engines = [Engine(houses, directions, slots=3, robots=3, step_limit=25, encode=lambda d: np.arange(64) % 7,
                      camera=Camera(max_depth=3.0, hfov=170.0), kernel=k) for k in ("vector", "scalar", "compiled")]
    rng = np.random.default_rng(7)
    B, n = engines[0].num_robots, engines[0].robots
    multi = drawn = 0
    for t in range(500):
        for k in range(engines[0].slots):
            robots = np.arange(k * n, (k + 1) * n)
            if engines[0].slot_idle(k):
                house = int(rng.integers(len(houses)))
                nodes = rng.choice(len(free[houses[house].name]), size=n, replace=False)
                starts = np.asarray([(*free[houses[house].name][i], int(rng.integers(4))) for i in nodes])
                dirs = np.asarray([2 * house + int(rng.integers(2)) for _ in range(n)])
                for e in engines:
                    e.set_house(k, house)
                    e.start(robots, dirs, starts, robots)
        engines[1].kernel = str(rng.choice(KERNELS))
        actions = rng.choice(3, size=B, p=[0.2, 0.6, 0.2])
        before = engines[0].next_waypoint.copy()
        out = [e.step(actions) for e in engines]
        multi += int((engines[0].next_waypoint - before >= 2).any())
        for e, result in zip(engines[1:], out[1:]):
            for a, b in zip(out[0], result):
                assert a.dtype == b.dtype and np.array_equal(a, b), t
            for name, value in _state(engines[0]).items():
                assert np.array_equal(value, getattr(e, name)), (t, name)
        subset = rng.integers(B, size=int(rng.integers(1, 2 * SCALAR_MAX)))
        include = bool(rng.integers(2))
        buffers = [{"semantic": np.full((subset.size, e.height, e.width), 99, np.uint8),
                    "depth": np.full((subset.size, e.height, e.width), -1, np.float32),
                    "instruction": np.full((subset.size, e.max_tokens), -1, np.int64)} for e in engines]
        views = [e.observe(subset, include_inactive=include, out=buf) for e, buf in zip(engines, buffers)]
        for key in views[0]:
            for i in range(len(engines)):
                assert views[i][key] is buffers[i][key]
                assert np.array_equal(views[0][key], views[i][key]), (t, key, engines[i].kernel)
        drawn += int((views[0]["semantic"] == ROBOT).any())
    assert multi > 0 and drawn > 20


def test_the_compiled_drawing_is_built_here():
    """CI has a C compiler: the compiled kernel must build (without it the tests above that ask for
    kernel="compiled" fail with the reason; this one says what is missing)."""
    import subprocess
    import sys

    code = "from envs.faces import compiled; assert compiled.library() is not None, compiled.unavailable_reason()"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr[-500:]


def test_without_a_compiler_auto_draws_with_numpy_and_compiled_is_refused_with_the_reason(tmp_path):
    import subprocess
    import sys

    code = """
import numpy as np, pytest
from envs.faces import compiled
from envs.faces.engine import Engine
from helpers import fixture_split
from envs.language import Vocabulary
split = fixture_split(step_limit=9)
vocab = Vocabulary.from_corpus(d.text for d in split.directions.values())
e = Engine.from_split(split, 4, 4, vocabulary=vocab)
assert e.kernel == "auto" and not e._compiled_draw and not e._compiled_step
e.observe()
with pytest.raises(ValueError, match="compiled kernel is unavailable .*failed"):
    e.kernel = "compiled"
print(compiled.unavailable_reason())
"""
    env = {**__import__("os").environ, "CC": "false", "FOLLOWNET_KERNEL_DIR": str(tmp_path)}
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                            cwd=str(__import__("pathlib").Path(__file__).parent))
    assert result.returncode == 0, result.stderr[-800:]
    assert "false" in result.stdout and "failed" in result.stdout
    assert not list(tmp_path.glob("*.so"))  # nothing half-built is left


def test_every_kernel_reads_negative_robot_indices_as_numpy_does_and_refuses_out_of_range_ones():
    split = fixture_split(step_limit=9)
    vocab = Vocabulary.from_corpus(d.text for d in split.directions.values())
    engines = [Engine.from_split(split, 3, 4, vocabulary=vocab, kernel=k) for k in ("vector", "scalar", "compiled")]
    for e in engines:
        e.start(np.arange(12), np.zeros(12, dtype=np.int64), np.asarray([(r, c, 0) for r, c in
                np.argwhere(e.houses[0].walkable)[:4]] * 3), np.arange(12))
    wanted = np.asarray([-1, -12, 3, 11, 0, 5, 6, 7, 8, 2])
    reference = engines[0].observe(np.where(wanted < 0, wanted + 12, wanted))
    for e in engines:
        views = e.observe(wanted)
        for key in views:
            assert np.array_equal(views[key], reference[key]), (e.kernel, key)
        for bad in ([12, 0, 1, 2, 3, 4, 5, 6, 7], [-13] * 9):
            with pytest.raises(IndexError, match="out of bounds"):
                e.observe(np.asarray(bad))


def test_a_cached_library_that_will_not_load_is_built_again(tmp_path):
    import subprocess
    import sys

    code = """
from envs.faces import compiled
path = compiled.library_path()
path.parent.mkdir(parents=True, exist_ok=True)
path.write_bytes(b"not a shared library")
assert compiled.library() is not None, compiled.unavailable_reason()
print(path.stat().st_size)
"""
    env = {**__import__("os").environ, "FOLLOWNET_KERNEL_DIR": str(tmp_path)}
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert result.returncode == 0, result.stderr[-800:]
    assert int(result.stdout) > 1000  # the damaged file was replaced by a real build


def test_a_copied_or_unpickled_engine_steps_on_its_own_arrays():
    """The compiled kernel caches the arrays' addresses; a copy must not write into its original."""
    import copy
    import pickle

    split = fixture_split(step_limit=9)
    vocab = Vocabulary.from_corpus(d.text for d in split.directions.values())
    original = Engine.from_split(split, 3, 4, vocabulary=vocab, kernel="compiled")
    starts = np.asarray([(r, c, 0) for r, c in np.argwhere(original.houses[0].walkable)[:4]] * 3)
    original.start(np.arange(12), np.zeros(12, dtype=np.int64), starts, np.arange(12))
    original.step(np.ones(12, dtype=np.int64))  # the addresses are cached now
    twins = [copy.deepcopy(original), pickle.loads(pickle.dumps(original))]
    before = _state(original)
    rng = np.random.default_rng(3)
    for _ in range(6):
        actions = rng.integers(0, 3, size=12)
        results = [twin.step(actions) for twin in twins]
        views = [twin.observe() for twin in twins]
        for key in views[0]:
            assert np.array_equal(views[0][key], views[1][key])
        for a, b in zip(*results):
            assert np.array_equal(a, b)
    after = _state(original)
    for name in before:
        assert np.array_equal(before[name], after[name]), name  # the original was not touched
    assert not np.array_equal(_state(twins[0])["steps"], before["steps"])


@pytest.mark.parametrize("slots, robots", [(4, 3), (12, 1)])
def test_the_compiled_kernel_agrees_without_sprites_and_with_one_robot_a_house(slots, robots):
    split = fixture_split(step_limit=9)
    vocab = Vocabulary.from_corpus(d.text for d in split.directions.values())
    engines = [Engine.from_split(split, slots, robots, vocabulary=vocab, kernel=k, sprites=None if robots > 1 else "default")
               for k in ("vector", "compiled")]
    free = [tuple(int(x) for x in n) for n in np.argwhere(engines[0].houses[0].walkable)]
    rng = np.random.default_rng(robots)
    B = slots * robots
    for t in range(200):
        idle = np.nonzero(~engines[0].active)[0]
        if idle.size:
            held = {tuple(int(x) for x in engines[0].pose[b, :2]) + (b // robots,) for b in np.nonzero(engines[0].active)[0]}
            starts = []
            for b in idle:
                node = next(n for n in free[int(rng.integers(len(free))):] + free if n + (b // robots,) not in held)
                held.add(node + (b // robots,))
                starts.append((*node, int(rng.integers(4))))
            starts = np.asarray(starts)
            d = rng.integers(len(engines[0].directions), size=idle.size)
            for e in engines:
                e.start(idle, d, starts, idle)
        actions = rng.integers(0, 3, size=B)
        out = [e.step(actions) for e in engines]
        for a, b in zip(*out):
            assert np.array_equal(a, b), t
        views = [e.observe(include_inactive=bool(t % 2)) for e in engines]
        for key in views[0]:
            assert np.array_equal(views[0][key], views[1][key]), (t, key)
    assert engines[1]._compiled_step and engines[1]._compiled_draw


def _compiled_engine(robots: int = 4, slots: int = 3) -> Engine:
    split = fixture_split(step_limit=9)
    vocab = Vocabulary.from_corpus(d.text for d in split.directions.values())
    e = Engine.from_split(split, slots, robots, vocabulary=vocab, kernel="compiled")
    B = slots * robots
    # along the top row, the first half facing the others (east), the rest facing them (west)
    starts = np.asarray([(r, c, 1 if i < robots // 2 else 3)
                         for i, (r, c) in enumerate(np.argwhere(e.houses[0].walkable)[:robots])] * slots)
    e.start(np.arange(B), np.zeros(B, dtype=np.int64), starts, np.arange(B))
    return e


def test_what_the_compiled_kernel_cannot_be_handed_is_refused_before_it_runs():
    e = _compiled_engine()
    B, H, W, L = e.num_robots, e.height, e.width, e.max_tokens
    fresh = _compiled_engine()
    fresh.stop(np.arange(B))
    with pytest.raises(ValueError, match="robot slots must be in 0..11"):
        fresh.start(np.asarray([-1]), np.asarray([0]), np.asarray([[1, 0, 0]]))
    with pytest.raises(ValueError, match="directions must be in 0.."):
        fresh.start(np.asarray([0]), np.asarray([-3]), np.asarray([[1, 0, 0]]))
    with pytest.raises(ValueError, match="robot slots must be in 0..11"):
        fresh.stop(np.asarray([12]))
    with pytest.raises(ValueError, match=r"one per robot, shape \(12,\)"):
        e.step(np.ones(3, dtype=np.int64))
    with pytest.raises(ValueError, match=r"one per robot"):
        e.step(np.int64(1))
    good = {"semantic": np.zeros((B, H, W), np.uint8), "depth": np.zeros((B, H, W), np.float32),
            "instruction": np.zeros((B, L), np.int64)}
    e.observe(out=good)
    for key, bad in (("semantic", np.zeros((B, 1, 1), np.uint8)), ("depth", np.zeros((B, H * W), np.float32))):
        with pytest.raises(ValueError):  # numpy's own error for a buffer of the wrong shape
            e.observe(out={**good, key: bad})
    frozen = {key: value.copy() for key, value in good.items()}
    frozen["depth"].flags.writeable = False
    with pytest.raises(ValueError, match="read-only"):
        e.observe(out=frozen)
    e.step_limit = e.path.shape[1]  # past the path table it was built with
    with pytest.raises(ValueError, match="past its path table"):
        e.step(np.ones(B, dtype=np.int64))


def test_an_engine_whose_sprites_change_draws_with_the_new_ones():
    e = _compiled_engine()
    drawn = e.observe()
    assert (drawn["semantic"] == ROBOT).any()
    e.sprites = None
    assert not (e.observe()["semantic"] == ROBOT).any()


def test_an_engine_unpickled_where_the_kernel_is_not_built_steps_with_numpy(tmp_path):
    import pickle
    import subprocess
    import sys

    e = _compiled_engine()
    e.step(np.ones(e.num_robots, dtype=np.int64))
    (tmp_path / "engine.pkl").write_bytes(pickle.dumps(e))
    reference = pickle.loads(pickle.dumps(e))
    actions = np.random.default_rng(0).integers(0, 3, size=(20, e.num_robots))
    expected = [reference.step(a)[0].tolist() for a in actions]
    code = f"""
import pickle, numpy as np, sys
engine = pickle.loads(open({str(tmp_path / 'engine.pkl')!r}, 'rb').read())
actions = np.random.default_rng(0).integers(0, 3, size=(20, engine.num_robots))
print([engine.step(a)[0].tolist() for a in actions]); engine.observe()
"""
    env = {**__import__("os").environ, "FOLLOWNET_COMPILED": "0"}
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert result.returncode == 0, result.stderr[-800:]
    assert result.stdout.strip() == str(expected)
