"""The evaluator: records, determinism, bad agents (one-line errors), resume, the oracle's score."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from benchmark.evaluate import AgentError, evaluate
from envs.tasks.episodes import fixed_rounds
from benchmark.records import FIELDS, read_records
from helpers import fixture_split, per_split

ev = sys.modules["benchmark.evaluate"]  # the module (the name benchmark.evaluate is the function)

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

FLAKY = textwrap.dedent(
    """
    import os
    import signal

    class Flaky:
        '''Forward, except that with FLAKY=<mode> it misbehaves at its 3rd step of the 5th episode it is
        given (episode 4: the evaluator starts a round's episodes in order).'''
        name = "flaky"

        def __init__(self):
            self.mode = os.environ.get("FLAKY", "")
            self.episode, self.count, self.started = {}, {}, 0

        def reset(self, infos):
            for rid, info in infos.items():
                self.episode[rid], self.count[rid] = self.started, 0
                self.started += 1
                if self.mode == "reset" and self.episode[rid] == 4:
                    raise KeyError("no plan for this episode")

        def act(self, observations):
            out = {rid: 1 for rid in observations}
            for rid in observations:
                self.count[rid] += 1
                if self.episode[rid] == 4 and self.count[rid] == 3:
                    if self.mode == "action":
                        out[rid] = 3
                    elif self.mode == "float":
                        out[rid] = 1.0
                    elif self.mode == "missing":
                        del out[rid]
                    elif self.mode == "unknown":
                        out["h9/robot_9"] = 1
                    elif self.mode == "crash":
                        raise RuntimeError("the flaky agent fell over\\nsecond line")
                    elif self.mode == "hang":
                        import time
                        while True:
                            time.sleep(0.05)
                    elif self.mode == "exit":
                        raise SystemExit(3)
                    elif self.mode == "interrupt":  # a Ctrl-C: SIGINT to the whole process group
                        import time
                        os.killpg(os.getpgrp(), signal.SIGINT)
                        time.sleep(30)
            return out
    """
)

# Runs the CLI in a fresh interpreter on the fixture split (no shipped data needed).
DRIVER = textwrap.dedent(
    """
    import signal
    import sys
    # Ctrl-C raises KeyboardInterrupt, as under a terminal, even when the tests run as a background job
    # (whose shell starts them with SIGINT ignored, which Python then keeps)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    sys.path.insert(0, {tests!r})
    from helpers import fixture_split
    import benchmark.evaluate  # noqa: F401  (puts the module in sys.modules)
    ev = sys.modules["benchmark.evaluate"]  # the name benchmark.evaluate is the function
    ev._load_split = lambda name: fixture_split()
    sys.exit(ev.main(sys.argv[1:]))
    """
)


def flaky_line(text):
    """The line number in flaky.py of the line holding ``text``."""
    return next(i for i, line in enumerate(FLAKY.splitlines(), start=1) if text in line)


@pytest.fixture
def flaky(tmp_path):
    path = tmp_path / "flaky.py"
    path.write_text(FLAKY)
    return f"{path}:Flaky"


def run_cli(tmp_path, *args, env_extra=None):
    driver = tmp_path / "driver.py"
    driver.write_text(DRIVER.format(tests=str(HERE)))
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg", **(env_extra or {}))
    # A session of its own: the process group that a Ctrl-C reaches is the CLI and its agent's process.
    return subprocess.run([sys.executable, str(driver), "--split", "fixture-v0", "--no-progress", *args],
                          capture_output=True, text=True, cwd=ROOT, env=env, timeout=120, start_new_session=True)


def test_records_and_summary(tmp_path):
    report = evaluate("forward", fixture_split(), out=tmp_path, progress=False)
    records = read_records(tmp_path / "episodes.jsonl")
    assert [r["episode"] for r in records] == [0, 1, 2, 3, 4, 5]
    assert all(set(FIELDS) <= set(r) and r["agent"] == "forward" and r["split"] == "fixture-v0" for r in records)
    first = records[0]
    assert first["start"] == [1, 0, 1] and first["waypoints"] == 3 and first["path"][0] == [1, 0, 1]
    assert first["reference"][0] == [1, 0] and first["reference"][-1][1] == 5
    assert first["text"] == "walk to the door. go into the hall. stop at the end."
    # The forward robot of episode 0 walks east along row 1 to the end of the hall: full success.
    assert first["outcome"] == "full" and first["steps"] == 5 == first["shortest"]
    summary = json.loads((tmp_path / "summary.json").read_text())
    for key in ("full_success", "partial_success", "no_success", "spl", "ndtw", "sdtw", "episodes", "intervals"):
        assert key in summary
    assert summary["episodes"] == 6 and summary == report.summary
    assert summary["full_success"] == sum(r["outcome"] == "full" for r in records) / 6


def test_oracle_is_perfect_on_the_fixture(tmp_path):
    report = evaluate("oracle", fixture_split(), out=tmp_path, progress=False)
    assert report.summary["full_success"] == 1.0


def test_example_agent_from_the_readme_contract(tmp_path):
    report = evaluate(f"{HERE / 'example_agent.py'}:ExampleAgent", fixture_split(), out=tmp_path, progress=False)
    assert report.agent == "example" and report.summary["episodes"] == 6
    assert {r["agent"] for r in report.records} == {"example"}


def test_byte_identical_and_independent_of_batching(tmp_path):
    runs = []
    for i, houses in enumerate((None, None, 1)):
        out = tmp_path / str(i)
        evaluate("random", fixture_split(), seed=3, out=out, houses=houses, progress=False)
        runs.append(((out / "episodes.jsonl").read_bytes(), (out / "summary.json").read_bytes()))
    assert runs[0] == runs[1] == runs[2]
    other = tmp_path / "seed4"
    evaluate("random", fixture_split(), seed=4, out=other, progress=False)
    assert (other / "episodes.jsonl").read_bytes() != runs[0][0]


def test_episodes_prefix(tmp_path):
    report = evaluate("forward", fixture_split(), episodes=4, out=tmp_path, progress=False)
    assert [r["episode"] for r in report.records] == [0, 1, 2, 3]
    full = evaluate("forward", fixture_split(), out=tmp_path / "all", progress=False)
    # Each episode is played in its round of the whole split, so its record is the same either way.
    assert report.records == full.records[:4]


@pytest.mark.parametrize(
    "mode, expect",
    [
        ("action", ["returned an action outside {0, 1, 2}, 3", "'h0/robot_0'", "episode 4"]),
        ("float", ["returned a non-integer, 1.0 (float)", "'h0/robot_0'", "episode 4"]),
        ("missing", ["returned no action for robot 'h0/robot_0' in episode 4"]),
        ("unknown", ["unknown robot 'h9/robot_9'", "returned action 1"]),
        ("crash", ["raised RuntimeError in act() at ", "flaky.py:{act} in act while acting for 1 robot "
                   "(first: robot 'h0/robot_0' in episode 4): the flaky agent fell over second line"]),
        ("reset", ["raised KeyError in reset() at ", "flaky.py:{reset} in reset while starting 1 episode "
                   "(first: robot 'h0/robot_0' in episode 4): 'no plan for this episode'"]),
    ],
)
@pytest.mark.parametrize("isolation", ["auto", "in-process"])  # a file agent: its own process, or this one
def test_bad_agents_give_one_line_and_keep_finished(tmp_path, flaky, mode, expect, isolation):
    out = tmp_path / "run"
    proc = run_cli(tmp_path, "--agent", flaky, "--robots", "1", "--houses", "1", "--out", str(out),
                   "--isolation", isolation, env_extra={"FLAKY": mode})
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    for fragment in expect:
        fragment = fragment.replace("{act}", str(flaky_line("raise RuntimeError")))
        assert fragment.replace("{reset}", str(flaky_line("raise KeyError"))) in lines[0]
    assert [r["episode"] for r in read_records(out / "episodes.jsonl")] == [0, 1, 2, 3]
    assert not (out / "summary.json").exists()


@pytest.mark.parametrize("robots", [1, 3])
def test_resume_equals_uninterrupted(tmp_path, flaky, robots):
    cut, whole = tmp_path / "cut", tmp_path / "whole"
    args = ("--agent", flaky, "--robots", str(robots), "--houses", "1")
    assert run_cli(tmp_path, *args, "--out", str(cut), env_extra={"FLAKY": "crash"}).returncode == 2
    kept = [r["episode"] for r in read_records(cut / "episodes.jsonl")]
    assert 4 not in kept and len(kept) >= 3
    resumed = run_cli(tmp_path, *args, "--out", str(cut), "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert "full success" in resumed.stdout
    assert run_cli(tmp_path, *args, "--out", str(whole)).returncode == 0
    for name in ("episodes.jsonl", "summary.json"):
        assert (cut / name).read_bytes() == (whole / name).read_bytes()


def test_resume_refuses_another_agents_log(tmp_path):
    evaluate("forward", fixture_split(), out=tmp_path, progress=False)
    with pytest.raises(ValueError, match="the record's agent is 'forward', this run's is 'random'"):
        evaluate("random", fixture_split(), out=tmp_path, resume=True, progress=False)


def test_bad_agent_in_process_raises_agent_error(tmp_path, flaky, monkeypatch):
    monkeypatch.setenv("FLAKY", "action")
    with pytest.raises(AgentError, match="episode 4"):
        evaluate(flaky, fixture_split(), robots=1, houses=1, out=tmp_path, progress=False)


def test_unknown_split_and_agent_on_the_cli(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "benchmark.evaluate", "--agent", "nope", "--split", "fixture-v0",
                           "--out", str(tmp_path)], capture_output=True, text=True, cwd=ROOT, timeout=60,
                          env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert proc.returncode == 2 and "unknown agent 'nope'" in proc.stderr and "Traceback" not in proc.stderr


def test_replay_gif_of_a_record(tmp_path):
    from PIL import Image

    from benchmark.replay import find_record, replay

    split = fixture_split()
    evaluate("oracle", split, out=tmp_path, progress=False)
    record = find_record(tmp_path, 0)
    gif = replay(record, tmp_path / "r.gif", house=split.houses["fixture-house"],
                 regions=[sorted(r) for r in split.directions["d0"].waypoints])
    with Image.open(gif) as image:
        assert image.n_frames == record["steps"] + 1


PAPER_SPLITS = ("paper-novel-v0", "paper-table1-v0", "paper-newstart-v0", "paper-train-v0")


@pytest.mark.parametrize("name", per_split(PAPER_SPLITS))
def test_oracle_full_success_on_paper_splits(tmp_path, name):
    report = evaluate("oracle", name, out=tmp_path, progress=False)
    assert report.summary["episodes"] > 0
    assert report.summary["full_success"] == 1.0, [r["episode"] for r in report.records if r["outcome"] != "full"]


def _split_names() -> list[str]:
    from envs.tasks.splits import list_splits

    return list_splits()


@pytest.mark.slow
@pytest.mark.parametrize("name", per_split([n for n in _split_names() if n not in PAPER_SPLITS]))
def test_oracle_full_success_on_every_other_split(tmp_path, name):
    report = evaluate("oracle", name, out=tmp_path, progress=False)
    assert report.summary["episodes"] == len(report.records) > 0
    assert report.summary["full_success"] == 1.0, [r["episode"] for r in report.records if r["outcome"] != "full"][:10]


def test_package_level_evaluate_is_callable(tmp_path):
    import benchmark
    import benchmark.evaluate  # binds the package attribute to the (callable) module

    report = benchmark.evaluate("forward", fixture_split(), out=tmp_path, episodes=2, progress=False)
    assert isinstance(report, benchmark.Report) and report.summary["episodes"] == 2


def test_agent_exceptions_keep_their_traceback(tmp_path, flaky, monkeypatch):
    monkeypatch.setenv("FLAKY", "crash")
    with pytest.raises(AgentError) as caught:
        evaluate(flaky, fixture_split(), robots=3, houses=1, out=tmp_path, progress=False, isolation="in-process")
    # Three robots share the house: the message names how many were acted for and which came first,
    # not one robot as if it were at fault.
    assert "while acting for 3 robots (first: robot 'h0/robot_0' in episode 3)" in str(caught.value)
    cause = caught.value.__cause__
    assert isinstance(cause, RuntimeError) and str(cause).startswith("the flaky agent fell over")
    frames = __import__("traceback").extract_tb(cause.__traceback__)
    assert (Path(frames[-1].filename).name, frames[-1].lineno, frames[-1].name) == (
        "flaky.py", flaky_line("raise RuntimeError"), "act")


def test_resume_with_fewer_episodes_keeps_every_record(tmp_path):
    evaluate("forward", fixture_split(), out=tmp_path, progress=False)
    log = tmp_path / "episodes.jsonl"
    whole = log.read_bytes()
    report = evaluate("forward", fixture_split(), out=tmp_path, resume=True, episodes=2, progress=False)
    assert log.read_bytes() == whole  # nothing already computed is lost
    assert [r["episode"] for r in report.records] == [0, 1]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["episodes"] == 2 and summary["episodes_requested"] == 2 and summary == report.summary
    # and resuming the whole split again plays nothing and gives the uninterrupted run's files
    again = evaluate("forward", fixture_split(), out=tmp_path, resume=True, progress=False)
    assert log.read_bytes() == whole and again.summary["episodes"] == 6


def test_an_out_with_finished_episodes_needs_resume_or_overwrite(tmp_path):
    evaluate("forward", fixture_split(), out=tmp_path, progress=False)
    log = tmp_path / "episodes.jsonl"
    before = log.read_bytes()
    with pytest.raises(FileExistsError, match=r"holds 6 finished episodes .*: pass --resume .* or --overwrite"):
        evaluate("random", fixture_split(), out=tmp_path, progress=False)
    assert log.read_bytes() == before
    with pytest.raises(ValueError, match="resume and overwrite exclude each other"):
        evaluate("random", fixture_split(), out=tmp_path, resume=True, overwrite=True, progress=False)
    report = evaluate("random", fixture_split(), out=tmp_path, overwrite=True, progress=False)
    assert {r["agent"] for r in read_records(log)} == {"random"} and report.summary["episodes"] == 6
    # on the command line: one line naming the flags, then --overwrite replaces the log
    refused = run_cli(tmp_path, "--agent", "forward", "--out", str(tmp_path))
    assert refused.returncode == 2 and "Traceback" not in refused.stderr, refused.stderr
    assert "holds 6 finished episodes" in refused.stderr and "--overwrite" in refused.stderr
    assert {r["agent"] for r in read_records(log)} == {"random"}
    replaced = run_cli(tmp_path, "--agent", "forward", "--out", str(tmp_path), "--overwrite")
    assert replaced.returncode == 0, replaced.stderr
    assert log.read_bytes() == before


def test_robots_are_recorded_only_when_not_the_splits_and_a_resume_must_match(tmp_path):
    default = evaluate("forward", fixture_split(), out=tmp_path / "three", progress=False)
    assert all("robots" not in r for r in default.records)  # the split's default: as before
    one = evaluate("forward", fixture_split(), robots=1, out=tmp_path / "one", progress=False)
    assert [r["robots"] for r in read_records(tmp_path / "one" / "episodes.jsonl")] == [1] * 6
    assert one.summary["robots"] == 1
    log = tmp_path / "one" / "episodes.jsonl"
    with pytest.raises(ValueError, match=f"{log}:1: cannot resume: the record's robots is 1, this run's is 3"):
        evaluate("forward", fixture_split(), out=tmp_path / "one", resume=True, progress=False)
    with pytest.raises(ValueError, match=f"{tmp_path / 'three' / 'episodes.jsonl'}:1: cannot resume: the record's "
                                         "robots is 3, this run's is 2"):
        evaluate("forward", fixture_split(), robots=2, out=tmp_path / "three", resume=True, progress=False)


def test_privileged_agents_are_marked_in_records_and_summary(tmp_path):
    from benchmark.records import RecordError, validate_record

    oracle = evaluate("oracle", fixture_split(), out=tmp_path / "oracle", progress=False)
    assert [r["privileged"] for r in read_records(tmp_path / "oracle" / "episodes.jsonl")] == [True] * 6
    assert oracle.summary["privileged"] is True
    forward = evaluate("forward", fixture_split(), out=tmp_path / "forward", progress=False)
    assert all("privileged" not in r for r in forward.records) and forward.summary["privileged"] is False
    with pytest.raises(RecordError, match="field 'privileged' should be true"):
        validate_record(dict(forward.records[0], privileged=False))
    with pytest.raises(RecordError, match="field 'robots' should be a positive integer"):
        validate_record(dict(forward.records[0], robots=0))


def test_bad_seed_is_named_and_internal_errors_keep_their_traceback(tmp_path, monkeypatch):
    from benchmark.evaluate import EvaluateArgumentError

    with pytest.raises(EvaluateArgumentError, match=r"seed \(--seed\) must be a non-negative integer.*got -1"):
        evaluate("forward", fixture_split(), seed=-1, out=tmp_path, progress=False)
    proc = run_cli(tmp_path, "--agent", "forward", "--seed", "-1", "--out", str(tmp_path / "cli"))
    assert proc.returncode == 2 and proc.stderr.startswith("error: seed (--seed) must be a non-negative"), proc.stderr
    assert not (tmp_path / "cli").exists()
    # A ValueError from inside the evaluator is a bug, not a bad argument: main() lets it through.
    import benchmark.evaluate  # noqa: F401  (puts the module in sys.modules)

    ev = sys.modules["benchmark.evaluate"]
    monkeypatch.setattr(ev, "_load_split", lambda name: fixture_split())

    def broken(*args, **kwargs):
        raise ValueError("an internal bug")

    monkeypatch.setattr(ev, "_record", broken)
    with pytest.raises(ValueError, match="an internal bug"):
        ev.main(["--agent", "forward", "--split", "fixture-v0", "--out", str(tmp_path / "bug"), "--no-progress"])


def test_more_episodes_than_the_split_holds_is_an_error(tmp_path):
    from benchmark.evaluate import EvaluateArgumentError

    with pytest.raises(EvaluateArgumentError, match=r"episodes \(--episodes\) is 7, but split fixture-v0 has 6 episodes"):
        evaluate("forward", fixture_split(), episodes=7, out=tmp_path / "api", progress=False)
    proc = run_cli(tmp_path, "--agent", "forward", "--episodes", "100000", "--out", str(tmp_path / "cli"))
    assert proc.returncode == 2 and proc.stdout == "", proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in proc.stderr
    assert "--episodes" in lines[0] and "100000" in lines[0] and "fixture-v0 has 6 episodes" in lines[0]
    assert not (tmp_path / "api").exists() and not (tmp_path / "cli").exists()  # nothing written
    assert evaluate("forward", fixture_split(), episodes=6, out=tmp_path / "all", progress=False).summary["episodes"] == 6


def test_the_progress_bar_counts_full_successes_over_the_finished_episodes(tmp_path, capsys):
    report = evaluate("oracle", fixture_split(), out=tmp_path, progress=True)
    assert report.summary["full_success"] == 1.0
    err = capsys.readouterr().err
    assert "full 6/6 finished" in err and "full=" not in err, err


class _InfoRecorder:
    """Forward always; keeps every reset info it was given."""

    name = "info-recorder"

    def __init__(self):
        self.infos = []

    def reset(self, infos):
        self.infos.extend(infos.values())

    def act(self, observations):
        return {robot_id: 1 for robot_id in observations}


@pytest.mark.parametrize("language", ["given", "swap"])
def test_reset_infos_give_the_words_and_an_opaque_seed_only(tmp_path, language):
    from agents.base import episode_seed

    split = fixture_split()
    agent = _InfoRecorder()
    evaluate(agent, split, seed=5, out=tmp_path, progress=False, language=language)
    # Contract 2: nothing names the split, the house, the episode or (under a control, where the
    # text shown is another direction's) the direction it is scored on.
    assert all(set(info) == {"direction", "seed"} for info in agent.infos), agent.infos
    assert sorted(info["seed"] for info in agent.infos) == sorted(episode_seed(5, e.index) for e in split.episodes)
    assert len({info["seed"] for info in agent.infos}) == len(split.episodes)
    one_house = _InfoRecorder()
    evaluate(one_house, split, seed=5, houses=1, out=tmp_path / "one", progress=False, language=language)
    assert sorted(i["seed"] for i in one_house.infos) == sorted(i["seed"] for i in agent.infos)


def _records_by_episode(path):
    return {r["episode"]: r for r in read_records(path)}


def test_episodes_that_straddle_a_round_play_it_whole_so_resumes_give_fresh_runs(tmp_path):
    # Rounds of the fixture split: (0, 1, 2) and (3, 4, 5). Turn-at-wall's record of episode 3
    # differs when it plays alone, so a run of the first 4 must play 3 beside 4 and 5 (its round
    # of the whole split) and record only 0-3.
    split, done = fixture_split(), tmp_path / "done"
    whole = evaluate("turn-at-wall", split, out=done, progress=False)
    fresh = evaluate("turn-at-wall", split, episodes=4, out=tmp_path / "fresh", progress=False)
    assert [r["episode"] for r in read_records(tmp_path / "fresh" / "episodes.jsonl")] == [0, 1, 2, 3]
    assert fresh.records == whole.records[:4]  # episode 3 as in the whole split's run
    alone = evaluate("turn-at-wall", fixed_rounds(split, [split.rounds()[0], split.episodes[3:4]]),
                     out=tmp_path / "alone", progress=False)
    assert alone.records[3] != whole.records[3]  # companions matter: a round cut short would be wrong
    # a finished log resumed with 4: nothing played, nothing lost, the fresh run's summary
    log_bytes = (done / "episodes.jsonl").read_bytes()
    resumed = evaluate("turn-at-wall", split, episodes=4, out=done, resume=True, progress=False)
    assert (done / "episodes.jsonl").read_bytes() == log_bytes
    assert resumed.summary == fresh.summary and resumed.records == fresh.records
    # and the 4-episode log resumed with the whole split gives the whole run's files, byte for byte
    evaluate("turn-at-wall", split, out=tmp_path / "fresh", resume=True, progress=False)
    evaluate("turn-at-wall", split, out=done, overwrite=True, progress=False)
    for name in ("episodes.jsonl", "summary.json"):
        assert (tmp_path / "fresh" / name).read_bytes() == (done / name).read_bytes()


def test_an_interrupted_prefix_run_resumes_to_the_fresh_run(tmp_path):
    split, cut, fresh = fixture_split(), tmp_path / "cut", tmp_path / "fresh"
    evaluate("turn-at-wall", split, episodes=4, out=fresh, progress=False)
    evaluate("turn-at-wall", split, episodes=4, out=cut, progress=False)
    log = cut / "episodes.jsonl"  # as if stopped before episode 3 finished
    log.write_text("".join(line for line in log.read_text().splitlines(keepends=True) if '"episode":3,' not in line))
    (cut / "summary.json").unlink()
    evaluate("turn-at-wall", split, episodes=4, out=cut, resume=True, progress=False)
    for name in ("episodes.jsonl", "summary.json"):
        assert (cut / name).read_bytes() == (fresh / name).read_bytes()


@pytest.mark.parametrize("mode, code, line", [
    ("hang", 2, "error: agent 'flaky' did not return from act() within 1 s (--step-timeout) while acting for 1 robot "
                "(first: robot 'h0/robot_0' in episode 4) [4 finished episodes kept in"),
    ("exit", 2, "error: agent 'flaky' called sys.exit(3) in act() at "),
    ("interrupt", 130, "interrupted: 4 finished episodes kept in "),
])
@pytest.mark.parametrize("isolation", ["auto", "in-process"])
def test_a_hung_exiting_or_interrupted_agent_stops_the_run_in_one_line_keeping_finished_episodes(
        tmp_path, flaky, mode, code, line, isolation):
    out = tmp_path / "run"
    proc = run_cli(tmp_path, "--agent", flaky, "--robots", "1", "--houses", "1", "--out", str(out),
                   "--step-timeout", "1", "--isolation", isolation, env_extra={"FLAKY": mode})
    assert proc.returncode == code, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert proc.stderr.startswith(line), proc.stderr
    assert [r["episode"] for r in read_records(out / "episodes.jsonl")] == [0, 1, 2, 3]
    assert not (out / "summary.json").exists()
    resumed = run_cli(tmp_path, "--agent", flaky, "--robots", "1", "--houses", "1", "--out", str(out), "--resume",
                      "--isolation", isolation)
    assert resumed.returncode == 0, resumed.stderr
    assert len(read_records(out / "episodes.jsonl")) == len(fixture_split().episodes)


def test_a_bad_step_timeout_or_house_count_is_refused(tmp_path):
    for bad in (-1, "soon", True):
        with pytest.raises(ev.EvaluateArgumentError, match="step_timeout"):
            ev.evaluate("forward", fixture_split(), out=tmp_path / "x", progress=False, step_timeout=bad)
    for bad in (0, -2, 1.5):
        with pytest.raises(ev.EvaluateArgumentError, match=r"houses \(--houses\) must be an integer >= 1"):
            ev.evaluate("forward", fixture_split(), out=tmp_path / "x", progress=False, houses=bad)


def test_two_runs_cannot_write_one_out_at_once(tmp_path):
    out = tmp_path / "run"
    with ev._locked(out):
        with pytest.raises(ev.RunInUseError, match=f"{out} is in use by pid {os.getpid()}"):
            ev.evaluate("forward", fixture_split(), out=out, progress=False)
        proc = run_cli(tmp_path, "--agent", "forward", "--out", str(out))
        assert proc.returncode == 2 and proc.stderr.startswith(f"error: {out} is in use by pid {os.getpid()}")
        assert not (out / "episodes.jsonl").exists()
    ev.evaluate("forward", fixture_split(), out=out, progress=False)  # free again
    assert len(read_records(out / "episodes.jsonl")) == len(fixture_split().episodes)


def test_an_out_that_cannot_be_written_is_an_error_before_anything_is_played(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    proc = run_cli(tmp_path, "--agent", "forward", "--out", str(blocker / "run"))
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert proc.stderr.startswith("error: ") and str(blocker) in proc.stderr and "Traceback" not in proc.stderr


def test_a_privileged_agent_gets_its_own_copy_of_the_house(tmp_path):
    from agents.oracle import OracleAgent

    split = fixture_split()
    house = split.houses["fixture-house"]
    walls = house.blocked.copy()

    class Vandal(OracleAgent):
        def reset(self, infos):
            for info in infos.values():
                info["house_map"].blocked[...] = True  # walls everywhere, in its own copy
            super().reset(infos)

    with pytest.raises(AgentError, match="raised Unreachable in act"):  # it plans on the map it walled up
        ev.evaluate(Vandal(), split, out=tmp_path / "a", progress=False)
    assert (house.blocked == walls).all()
    clean = ev.evaluate(OracleAgent(), split, out=tmp_path / "b", progress=False)
    assert clean.summary["full_success"] == 1.0


def test_records_carry_the_agent_files_fingerprint_and_a_resume_of_changed_code_is_refused(tmp_path, flaky):
    from agents.registry import agent_fingerprint

    out = tmp_path / "run"
    first = run_cli(tmp_path, "--agent", flaky, "--out", str(out), "--episodes", "3")
    assert first.returncode == 0, first.stderr
    mark = agent_fingerprint(flaky)
    assert mark.startswith("sha256:") and len(mark) == len("sha256:") + 16
    assert {r["fingerprint"] for r in read_records(out / "episodes.jsonl")} == {mark}
    assert json.loads((out / "summary.json").read_text())["fingerprint"] == mark
    path = Path(flaky.rpartition(":")[0])
    path.write_text(path.read_text() + "\n# changed\n")  # same agent name, other code
    assert agent_fingerprint(flaky) != mark
    resumed = run_cli(tmp_path, "--agent", flaky, "--out", str(out), "--resume")
    assert resumed.returncode == 2 and f"cannot resume: the record's fingerprint is '{mark}'" in resumed.stderr
    assert run_cli(tmp_path, "--agent", flaky, "--out", str(out), "--overwrite").returncode == 0
    # a registered agent is named by the package's version: its records have no fingerprint
    assert agent_fingerprint("forward") is None and agent_fingerprint("benchmark.testing:check_agent").startswith("sha256:")
    ev.evaluate("forward", fixture_split(), out=tmp_path / "fwd", progress=False)
    assert all("fingerprint" not in r for r in read_records(tmp_path / "fwd" / "episodes.jsonl"))
