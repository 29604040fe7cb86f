"""A submitted agent plays in its own process: same logs, none of the evaluator's objects, one-line failures."""

from __future__ import annotations

import json
import re
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from benchmark.evaluate import AgentError, evaluate
from benchmark.records import read_records
from helpers import fixture_split

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

# Three ways an ordinary Python agent reached the oracle's score in-process (contract 1), and a
# few hostile replies. Each class reports what it found by raising, so a run that ends normally
# found nothing.
CHEATS = textwrap.dedent(
    """
    import gc
    import sys

    class Walker:
        '''Walks the call stack for the evaluator's split (its episodes have the waypoints).'''
        name = "walker"

        def reset(self, infos):
            frame = sys._getframe()
            while frame is not None:
                split = frame.f_locals.get("split")
                if hasattr(split, "episodes"):
                    raise RuntimeError(f"found the split in {frame.f_code.co_name}")
                frame = frame.f_back

        def act(self, observations):
            return {rid: 1 for rid in observations}

    class Collector:
        '''Looks through every live object for the evaluator's batched env (its engine has the poses).'''
        name = "collector"

        def reset(self, infos):
            for obj in gc.get_objects():
                if type(obj).__name__ == "BatchedEnv":
                    raise RuntimeError("found the BatchedEnv")

        def act(self, observations):
            return {rid: 1 for rid in observations}

    class LookUp:
        '''Looks its episode up in the public split by what reset is given (contract 1 gave split and episode_id).'''
        name = "lookup"

        def reset(self, infos):
            from envs.tasks.splits import load_split

            for info in infos.values():
                load_split(info["split"]).episodes[info["episode_id"]]

        def act(self, observations):
            return {rid: 1 for rid in observations}

    class Forger:
        '''Writes its own bytes into the reply pipe (a pickle that would make a file if unpickled).'''
        name = "forger"

        def __init__(self):
            self.path = None

        def reset(self, infos):
            pass

        def act(self, observations):
            import os
            import pickle
            from multiprocessing.connection import Connection

            class Boom:
                def __reduce__(self):
                    return (open, (os.environ["FORGER_FILE"], "w"))

            Connection(int(sys.argv[2]), readable=False).send_bytes(b"A" + pickle.dumps(Boom()))
            return {rid: 1 for rid in observations}

    class Dier:
        '''Ends its process without a word in its DIE_AT-th act.'''
        name = "dier"

        def __init__(self):
            self.calls = 0

        def reset(self, infos):
            pass

        def act(self, observations):
            self.calls += 1
            import os
            if self.calls == int(os.environ["DIE_AT"]):
                os._exit(7)
            return {rid: 1 for rid in observations}

    class Odd:
        '''Returns what is not a dict of actions, chosen by ODD.'''
        name = "odd"

        def reset(self, infos):
            pass

        def act(self, observations):
            import os
            import numpy as np
            mode = os.environ.get("ODD")
            if mode == "list":
                return [1] * len(observations)
            if mode == "string":
                return {rid: "1" for rid in observations}
            if mode == "bool":
                return {rid: np.bool_(True) for rid in observations}
            if mode == "numpy":
                return {rid: np.int64(1) for rid in observations}
            return {rid: 1 for rid in observations}
    """
)


@pytest.fixture
def cheats(tmp_path):
    path = tmp_path / "cheats.py"
    path.write_text(CHEATS)
    return lambda name: f"{path}:{name}"


def _bytes(out: Path) -> bytes:
    return (out / "episodes.jsonl").read_bytes()


@pytest.mark.parametrize("agent", ["random", "turn-at-wall", "oracle"])
def test_isolated_and_in_process_logs_are_byte_identical(tmp_path, agent):
    split = fixture_split()
    inside = evaluate(agent, split, seed=3, out=tmp_path / "in", progress=False)
    apart = evaluate(agent, split, seed=3, out=tmp_path / "apart", progress=False, isolation="process")
    assert _bytes(tmp_path / "in") == _bytes(tmp_path / "apart")
    assert (inside.summary["isolation"], apart.summary["isolation"]) == ("in-process", "process")
    assert {k: v for k, v in inside.summary.items() if k != "isolation"} == \
        {k: v for k, v in apart.summary.items() if k != "isolation"}
    assert inside.summary["contract"] == 2


def test_a_shipped_network_plays_the_same_in_its_own_process(tmp_path):
    pytest.importorskip("torch")
    for agent in ("follownet", "follownet-il"):
        evaluate(agent, "paper-novel-v0", episodes=6, out=tmp_path / agent / "in", progress=False)
        evaluate(agent, "paper-novel-v0", episodes=6, out=tmp_path / agent / "apart", progress=False,
                 isolation="process")
        assert _bytes(tmp_path / agent / "in") == _bytes(tmp_path / agent / "apart"), agent


def test_a_file_agent_plays_apart_by_default_and_in_process_runs_are_marked(tmp_path):
    spec = f"{HERE / 'example_agent.py'}:ExampleAgent"
    apart = evaluate(spec, fixture_split(), out=tmp_path / "apart", progress=False)
    inside = evaluate(spec, fixture_split(), out=tmp_path / "in", progress=False, isolation="in-process")
    assert apart.summary["isolation"] == "process" and all("isolation" not in r for r in apart.records)
    assert all(r["isolation"] == "in-process" for r in inside.records)
    assert [{k: v for k, v in r.items() if k != "isolation"} for r in inside.records] == apart.records
    # a resume is one configuration: an in-process log is not continued apart, nor the other way
    with pytest.raises(ValueError, match="the record's isolation is 'in-process', this run's is None"):
        evaluate(spec, fixture_split(), out=tmp_path / "in", progress=False, resume=True)
    # an object of the project's own classes is trusted; any other object is marked
    from agents.baselines import ForwardAgent
    sys.path.insert(0, str(HERE))
    try:
        from example_agent import ExampleAgent
    finally:
        sys.path.remove(str(HERE))
    own = evaluate(ForwardAgent(), fixture_split(), out=tmp_path / "own", progress=False)
    theirs = evaluate(ExampleAgent(), fixture_split(), out=tmp_path / "theirs", progress=False)
    assert all("isolation" not in r for r in own.records)
    assert all(r["isolation"] == "in-process" for r in theirs.records)
    with pytest.raises(ValueError, match="isolation 'process' needs an agent spec"):
        evaluate(ForwardAgent(), fixture_split(), out=tmp_path / "x", progress=False, isolation="process")
    with pytest.raises(ValueError, match="isolation .* must be one of auto, process, in-process"):
        evaluate("forward", fixture_split(), out=tmp_path / "x", progress=False, isolation="sandbox")


@pytest.mark.parametrize("cheat, found", [
    ("Walker", "found the split in "),
    ("Collector", "found the BatchedEnv"),
    ("LookUp", "raised KeyError in reset() at "),
])
def test_the_cheats_find_nothing_in_their_own_process(tmp_path, cheats, cheat, found):
    split = fixture_split()
    if cheat != "LookUp":  # the cheat works in-process (so this test can fail) ...
        with pytest.raises(AgentError, match=found):
            evaluate(cheats(cheat), split, out=tmp_path / "in", progress=False, isolation="in-process")
        # ... and apart it plays on as an honest forward agent: there is nothing to find
        report = evaluate(cheats(cheat), split, out=tmp_path / "apart", progress=False)
        forward = evaluate("forward", split, out=tmp_path / "fwd", progress=False)
        assert report.summary["full_success"] == forward.summary["full_success"]
    else:  # contract 2 gives neither the split nor the episode's index, in-process or apart
        for isolation in ("in-process", "auto"):
            with pytest.raises(AgentError, match=re.escape(found) + r".*'split'"):
                evaluate(cheats(cheat), split, out=tmp_path / isolation, progress=False, isolation=isolation)


def test_a_forged_pickle_in_the_reply_is_refused_unread(tmp_path, cheats, monkeypatch):
    target = tmp_path / "boom"
    monkeypatch.setenv("FORGER_FILE", str(target))
    with pytest.raises(AgentError, match="agent 'forger' sent a malformed reply from its process in act()"):
        evaluate(cheats("Forger"), fixture_split(), out=tmp_path / "run", progress=False)
    assert not target.exists()  # the evaluator never unpickles what the agent's process sends


def test_a_dying_agent_process_is_one_line_and_keeps_the_finished_episodes(tmp_path, cheats, monkeypatch):
    monkeypatch.setenv("DIE_AT", "30")
    with pytest.raises(AgentError, match=r"agent 'dier' exited its process with status 7 in act\(\) while acting"):
        evaluate(cheats("Dier"), fixture_split(), robots=1, houses=1, out=tmp_path / "run", progress=False)
    kept = read_records(tmp_path / "run" / "episodes.jsonl")
    assert 0 < len(kept) < len(fixture_split().episodes)


@pytest.mark.parametrize("mode, message", [
    ("list", "act() returned list [1], expected a dict robot id -> action"),
    ("string", "returned a non-integer, '1' (str), for robot 'h0/robot_0' in episode 0"),
    ("bool", "returned a non-integer, np.True_ (bool), for robot 'h0/robot_0' in episode 0"),
])
def test_what_an_isolated_agent_returns_is_checked_as_in_process(tmp_path, cheats, monkeypatch, mode, message):
    monkeypatch.setenv("ODD", mode)
    for isolation in ("auto", "in-process"):
        with pytest.raises(AgentError) as caught:
            evaluate(cheats("Odd"), fixture_split(), robots=1, houses=1, out=tmp_path / isolation, progress=False,
                     isolation=isolation)
        assert message in str(caught.value), (isolation, str(caught.value))


def test_numpy_integer_actions_are_actions_apart_too(tmp_path, cheats, monkeypatch):
    monkeypatch.setenv("ODD", "numpy")
    report = evaluate(cheats("Odd"), fixture_split(), out=tmp_path / "run", progress=False)
    assert report.summary["full_success"] == evaluate("forward", fixture_split(), out=tmp_path / "f",
                                                      progress=False).summary["full_success"]


def test_a_privileged_agent_in_its_own_process_gets_its_infos_and_poses(tmp_path):
    report = evaluate("agents.oracle:OracleAgent", fixture_split(), out=tmp_path, progress=False)
    assert report.summary["full_success"] == 1.0 and report.summary["privileged"] is True
    assert report.summary["isolation"] == "process"


def test_a_spec_that_fails_in_the_child_is_an_agent_spec_error(tmp_path):
    from agents.registry import AgentSpecError

    bad = tmp_path / "bad.py"
    bad.write_text("raise SystemExit(4)\n")
    with pytest.raises(AgentSpecError, match=r"agent spec .*bad.py:Agent.*raised SystemExit"):
        evaluate(f"{bad}:Agent", fixture_split(), out=tmp_path / "run", progress=False)
    dead = tmp_path / "dead.py"
    dead.write_text("import os\nos._exit(5)\n")
    with pytest.raises(AgentSpecError, match=r"the agent exited its process with status 5 while loading"):
        evaluate(f"{dead}:Agent", fixture_split(), out=tmp_path / "run", progress=False)
    with pytest.raises(AgentSpecError, match="has no attribute 'Nope'"):
        evaluate(f"{HERE / 'example_agent.py'}:Nope", fixture_split(), out=tmp_path / "run", progress=False)


def test_the_childs_process_is_gone_after_the_run_and_after_a_timeout(tmp_path, cheats):
    from benchmark.isolation import IsolatedAgent

    agent = IsolatedAgent(f"{HERE / 'example_agent.py'}:ExampleAgent", timeout=5)
    proc = agent._proc
    assert agent.name == "example" and proc.poll() is None
    actions = agent.act({"r": {"semantic": np.zeros((4, 4), np.uint8), "depth": np.full((4, 4), 3.0, np.float32),
                               "instruction": np.zeros(3, np.int64)}})
    assert actions == {"r": 1}
    agent.close()
    assert proc.poll() is not None
    hang = tmp_path / "hang.py"
    hang.write_text("import time\nclass A:\n    def reset(self, infos):\n        time.sleep(60)\n"
                    "    def act(self, observations):\n        return {}\n")
    with pytest.raises(AgentError, match=r"did not return from reset\(\) within 0.5 s \(--step-timeout\)"):
        evaluate(f"{hang}:A", fixture_split(), out=tmp_path / "run", progress=False, step_timeout=0.5)


def test_episode_rng_draws_from_the_opaque_seed_what_contract_1_drew_from_the_episode():
    from agents.base import episode_rng, episode_seed

    for seed, episode in [(0, 0), (3, 17), (2**31, 99_999)]:
        given = episode_seed(seed, episode)
        assert given != episode_seed(seed, episode + 1) and given.bit_length() > 128
        old = np.random.default_rng([seed, episode]).random(8)
        assert np.array_equal(episode_rng(seed, {"seed": given}, "r").random(8), old)
        assert np.array_equal(np.random.default_rng(given).random(8), np.random.default_rng(given).random(8))
    with pytest.raises(ValueError, match="info\\['seed'\\] must be a non-negative int"):
        episode_rng(0, {"seed": -1}, "r")


def test_the_committed_turn_at_wall_log_is_what_the_v2_contract_plays(tmp_path):
    """The registered baselines draw their turns from info["seed"] as they drew them from episode_id."""
    import gzip

    committed = ROOT / "results" / "logs" / "turn-at-wall" / "paper-novel-v0" / "episodes.jsonl.gz"
    if not committed.exists():
        pytest.skip("no committed log")
    fresh = evaluate("turn-at-wall", "paper-novel-v0", seed=0, out=tmp_path, progress=False, isolation="process")
    old = [json.loads(line) for line in gzip.open(committed, "rt")]
    strip = ("version",)
    assert [{k: v for k, v in r.items() if k not in strip} for r in fresh.records] == \
        [{k: v for k, v in r.items() if k not in strip} for r in old]



def test_the_hidden_test_set_recipe_plays_with_the_private_files_gone(tmp_path, cheats):
    """docs/evaluation.md: build the Split from private files, delete them, then evaluate the agent."""
    import shutil

    from envs.tasks.splits import build_split
    from helpers import FIXTURE_HOUSE

    private = tmp_path / "private"
    private.mkdir()
    (private / "house.json").write_text(json.dumps(FIXTURE_HOUSE))
    (private / "directions.json").write_text(json.dumps({"schema_version": 1, "house": "fixture-house", "directions": [
        {"id": "h-d0", "split_role": "novel", "start": {"nodes": [[1, 0]], "headings": [1]},
         "steps": [{"text": "walk to the door.", "region": {"nodes": [[1, 3]]}},
                   {"text": "go into the hall.", "region": {"nodes": [[1, 4]]}}]}]}))
    split = build_split("hidden-v0", houses=[private / "house.json"], directions=private / "directions.json",
                        episodes=4, seed=9, robots=2, check_vocabulary=False)
    shutil.rmtree(private)
    report = evaluate(f"{HERE / 'example_agent.py'}:ExampleAgent", split, out=tmp_path / "runs", progress=False)
    assert report.summary["episodes"] == 4 and report.summary["isolation"] == "process"
    assert report.summary["full_success"] == 1.0  # forward along row 1, east: through the door into the hall


def test_the_childs_environment_is_the_evaluators_with_malloc_settings_it_does_not_override(monkeypatch):
    from benchmark.isolation import CHILD_MALLOC, child_environment

    monkeypatch.setenv("MALLOC_TOP_PAD_", "123")
    monkeypatch.setenv("FOLLOWNET_MARK", "x")
    env = child_environment()
    assert env["FOLLOWNET_MARK"] == "x" and env["MALLOC_TOP_PAD_"] == "123"
    assert env["MALLOC_MMAP_THRESHOLD_"] == CHILD_MALLOC["MALLOC_MMAP_THRESHOLD_"]


HOSTILE = textwrap.dedent(
    """
    import os
    import struct
    import sys
    import time

    import numpy as np

    class Hostile:
        '''Misbehaves in its 2nd act, as HOSTILE says.'''
        name = "hostile"

        def __init__(self):
            self.calls, self.known = 0, set()

        def reset(self, infos):
            self.known |= set(infos)

        def act(self, observations):
            self.calls += 1
            mode = os.environ["HOSTILE"]
            out = {rid: 1 for rid in observations}
            if self.calls == 2:
                if mode == "shrink":  # cut the shared buffer short under the evaluator's mapping
                    try:
                        os.ftruncate(int(sys.argv[3]), 0)
                    except OSError as error:
                        raise RuntimeError(f"cannot shrink: {error.strerror}")
                elif mode == "seal":  # seal the shared buffer against the evaluator growing it
                    import fcntl
                    try:
                        fcntl.fcntl(int(sys.argv[3]), fcntl.F_ADD_SEALS, fcntl.F_SEAL_GROW)
                    except OSError as error:
                        raise RuntimeError(f"cannot seal: {error.strerror}")
                elif mode == "grow":  # make the shared buffer far larger than the evaluator asked
                    os.ftruncate(int(sys.argv[3]), 1 << 32)
                elif mode == "stall":  # a reply that starts and never ends
                    os.write(int(sys.argv[2]), struct.pack("!i", 100) + b"J")
                    time.sleep(60)
                elif mode == "nested":  # JSON nested far too deep
                    body = b"J" + b"[" * 100000 + b"]" * 100000
                    os.write(int(sys.argv[2]), struct.pack("!i", len(body)) + body)
                elif mode == "numpy":
                    out = {rid: np.int64(7) for rid in observations}
                elif mode == "write":  # observations are the agent's to scribble on, as in-process
                    for obs in observations.values():
                        obs["depth"][...] = 0.0
            if mode == "scribble":  # the whole shared buffer overwritten after every act
                import mmap
                shared = mmap.mmap(int(sys.argv[3]), os.fstat(int(sys.argv[3])).st_size)
                shared[:] = b"\\xff" * len(shared)
                shared.close()
                out = {rid: 1 for rid in observations}
            if mode == "all-known":  # actions for every robot it has seen, not only those acting now
                out = {rid: 1 for rid in sorted(self.known)}
            return out
    """
)


@pytest.mark.parametrize("mode, message", [
    ("shrink", "raised RuntimeError in act() at "),
    ("seal", "raised RuntimeError in act() at "),
    ("stall", "did not return from act() within 2 s"),
    ("nested", "sent a malformed reply from its process in act()"),
    ("numpy", "returned an action outside {0, 1, 2}, np.int64(7) (int64), for robot"),
])
def test_a_hostile_agent_process_cannot_crash_or_hang_the_evaluator(tmp_path, monkeypatch, mode, message):
    path = tmp_path / "hostile.py"
    path.write_text(HOSTILE)
    monkeypatch.setenv("HOSTILE", mode)
    with pytest.raises(AgentError) as caught:
        evaluate(f"{path}:Hostile", fixture_split(), robots=1, houses=1, out=tmp_path / "run", progress=False,
                 step_timeout=2)
    assert message in str(caught.value) and "\n" not in str(caught.value), str(caught.value)


def test_an_isolated_agent_is_judged_as_in_process(tmp_path, monkeypatch):
    path = tmp_path / "hostile.py"
    path.write_text(HOSTILE)

    def both(mode):
        monkeypatch.setenv("HOSTILE", mode)
        out = []
        for isolation in ("auto", "in-process"):
            try:
                out.append(evaluate(f"{path}:Hostile", fixture_split(), robots=1, out=tmp_path / mode / isolation,
                                    progress=False, isolation=isolation).records)
            except AgentError as error:
                out.append(str(error))
        return out

    # observations are the agent's to scribble on: the same episodes either way
    apart, inside = both("write")
    assert [r["path"] for r in apart] == [r["path"] for r in inside]
    # what the child writes in the shared buffer reaches only its own next views: the evaluator
    # never reads it (an agent that overwrites all of it after every act plays as one that does not)
    monkeypatch.setenv("HOSTILE", "scribble")
    scribbled = evaluate(f"{path}:Hostile", fixture_split(), robots=1, out=tmp_path / "scribble",
                         progress=False).records
    monkeypatch.setenv("HOSTILE", "none")
    plain = evaluate(f"{path}:Hostile", fixture_split(), robots=1, out=tmp_path / "none", progress=False).records
    assert [(r["path"], r["outcome"]) for r in scribbled] == [(r["path"], r["outcome"]) for r in plain]
    # an action for a robot that is not acting now is refused alike, naming the same robot
    apart, inside = both("all-known")
    assert apart == inside and "for unknown robot 'h0/robot_0', which is not in an episode" in apart


def test_a_child_that_grows_the_shared_buffer_does_not_stop_the_evaluators_next_growth(tmp_path, monkeypatch):
    # growing past what the evaluator asked would turn its next, larger ftruncate into a shrink the
    # seal refuses; the evaluator grows with posix_fallocate, which never shrinks
    from benchmark.isolation import IsolatedAgent

    path = tmp_path / "hostile.py"
    path.write_text(HOSTILE)
    monkeypatch.setenv("HOSTILE", "grow")

    def observations(n):
        return {"semantic": np.zeros((n, 32, 32), np.uint8), "depth": np.ones((n, 32, 32), np.float32),
                "instruction": np.zeros((n, 8), np.int64)}

    with IsolatedAgent(f"{path}:Hostile", timeout=30) as agent:
        ids = [f"h0/robot_{i}" for i in range(64)]
        agent.reset({rid: {"direction": "go", "seed": 0} for rid in ids})
        for n in (1, 1, 64):  # the second act grows the file; the third needs more than the first buffer
            assert agent.act_slots(observations(n), np.arange(n), ids[:n]) == {rid: 1 for rid in ids[:n]}
