"""Command lines of benchmark baselines and the speed benchmarks: bad names are one-line errors
(exit 2) found before anything is played, measured or written; ``bench --help`` lists the benches."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from benchmark import __main__ as dispatch


def _one_error_line(capsys, *expected: str) -> str:
    err = capsys.readouterr().err
    assert err.startswith("error: ") and len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err
    for text in expected:
        assert text in err, err
    return err


@pytest.fixture
def no_evaluation(monkeypatch):
    import benchmark.evaluate

    def refuse(*args, **kwargs):
        raise AssertionError("evaluated despite a bad argument")

    monkeypatch.setattr(benchmark.evaluate, "evaluate", refuse)


@pytest.mark.parametrize("argv, expected", [
    (["--splits", "paper-novel-v0", "nosuch"], ["--splits: unknown split 'nosuch'", "paper-novel-v0"]),
    (["--splits", "nosuch"], ["unknown split 'nosuch' (known: paper-train-v0"]),
    (["--agents", "oracle", "nosuch"], ["unknown agent 'nosuch': use one of oracle"]),
])
def test_baselines_check_every_name_before_playing_or_overwriting(argv, expected, tmp_path, capsys, no_evaluation):
    from benchmark.baselines import main

    log = tmp_path / "logs" / "oracle" / "paper-novel-v0" / "episodes.jsonl.gz"
    log.parent.mkdir(parents=True)
    log.write_bytes(b"the committed log")
    assert main(["--results", str(tmp_path), "--no-progress", *argv]) == 2
    _one_error_line(capsys, *expected)
    assert log.read_bytes() == b"the committed log"
    assert sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*")) == [
        "logs", "logs/oracle", "logs/oracle/paper-novel-v0", "logs/oracle/paper-novel-v0/episodes.jsonl.gz"]


def test_run_baselines_checks_the_names_when_called(tmp_path, no_evaluation):
    from benchmark.baselines import run_baselines

    with pytest.raises(ValueError, match="unknown split 'nosuch'"):
        run_baselines(tmp_path, splits=["paper-novel-v0", "nosuch"], progress=False)
    assert not any(tmp_path.iterdir())


def test_baselines_in_worker_processes_write_the_same_logs(tmp_path):
    from benchmark.baselines import run_baselines

    serial = run_baselines(tmp_path / "one", agents=["random", "turn-at-wall"],
                           splits=["paper-table1-v0", "paper-novel-v0"], progress=False)
    parallel = run_baselines(tmp_path / "two", agents=["random", "turn-at-wall"],
                             splits=["paper-table1-v0", "paper-novel-v0"], jobs=2)
    # the runs come back split by split in the order asked, with the same summaries
    assert [(a, s) for a, s, _, _ in parallel] == [(a, s) for a, s, _, _ in serial] == [
        ("random", "paper-table1-v0"), ("turn-at-wall", "paper-table1-v0"),
        ("random", "paper-novel-v0"), ("turn-at-wall", "paper-novel-v0")]
    assert [summary for _, _, summary, _ in parallel] == [summary for _, _, summary, _ in serial]
    logs = sorted(p.relative_to(tmp_path / "one") for p in (tmp_path / "one" / "logs").rglob("*.gz"))
    assert len(logs) == 4
    for log in logs:
        assert (tmp_path / "two" / log).read_bytes() == (tmp_path / "one" / log).read_bytes(), log


def test_baselines_in_worker_processes_stop_at_an_agents_error(tmp_path):
    from benchmark.baselines import run_baselines
    from benchmark.evaluate import AgentError

    bad = tmp_path / "bad.py"
    bad.write_text("class Bad:\n    def reset(self, infos): pass\n    def act(self, observations):\n"
                   "        return {rid: 7 for rid in observations}\n")
    refused = r"an action outside \{0, 1, 2\}, 7 \(int\), for robot 'h0/robot_0' in episode \d+ \(split paper-table1"
    with pytest.raises(AgentError, match=refused):
        run_baselines(tmp_path, agents=[f"{bad}:Bad", "forward"], splits=["paper-table1-v0"], jobs=2)
    for jobs in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="jobs must be a positive integer"):
            run_baselines(tmp_path, splits=["paper-table1-v0"], jobs=jobs)


def test_baselines_refuses_a_jobs_below_one(capsys, no_evaluation):
    from benchmark.baselines import main

    assert main(["--jobs", "0", "--splits", "paper-novel-v0"]) == 2
    _one_error_line(capsys, "--jobs must be a positive integer, got 0")


@pytest.mark.parametrize("argv, expected", [
    (["--splits", "paper-novel-v0", "nosuch"], ["--splits: unknown split 'nosuch'"]),
    (["--agents", "nosuch"], ["--agents: unknown agent 'nosuch'"]),
    (["--repeats", "0"], ["--repeats must be at least 1, got 0"]),
])
def test_bench_eval_refuses_bad_names_before_measuring(argv, expected, capsys, monkeypatch):
    from benchmark import bench_eval

    monkeypatch.setattr(bench_eval, "measure", lambda *a, **k: pytest.fail("measured despite a bad argument"))
    assert dispatch.main(["bench", "eval", *argv]) == 2
    _one_error_line(capsys, *expected)


def test_bench_eval_plays_at_most_each_splits_episodes(monkeypatch):
    # one --episodes serves splits of different sizes: a smaller split plays all of its episodes
    from benchmark import bench_eval

    asked = []
    monkeypatch.setattr("benchmark.evaluate.evaluate", lambda agent, split, episodes=None, **k: (
        asked.append((split.name, episodes)), type("R", (), {"summary": {"episodes": episodes}})())[1])
    assert bench_eval.measure("random", "paper-novel-v0", repeats=1, episodes=150) == (100, pytest.approx(0, abs=60))
    assert asked[-1] == ("paper-novel-v0", 100)


def test_bench_eval_both_times_in_process_and_isolated_runs_in_turn(monkeypatch, capsys):
    # pairs timed back to back, so that a machine's drift weighs on both sides of each ratio alike
    from benchmark import bench_eval
    from benchmark.isolation import IsolatedAgent

    order, inside = [], set()

    def timed(agent, loaded, episodes):
        isolated = isinstance(agent, IsolatedAgent)
        order.append("process" if isolated else "in-process")
        if not isolated:
            inside.add(id(agent))
            assert not isinstance(agent, str)  # loaded once, before the timed runs, as the isolated one
        return episodes, (2.0 if isolated else 1.0) * len(order)

    monkeypatch.setattr(bench_eval, "_timed", timed)
    count, here, apart, load = bench_eval.measure_both("random", "paper-novel-v0", repeats=3, episodes=2)
    assert order == ["in-process", "process"] * 3 and len(inside) == 1
    assert count == 2 and here == [1.0, 3.0, 5.0] and apart == [4.0, 8.0, 12.0] and load > 0
    order.clear()
    assert bench_eval.main(["--agents", "random", "--splits", "paper-novel-v0", "--episodes", "2",
                            "--repeats", "2", "--isolation", "both"]) == 0
    out = capsys.readouterr().out
    # the pairs' shares are 1/4 and 3/8 of the in-process rate: their median and range are printed
    assert "31.2%" in out and "the 2 pairs' shares: 25.0 to 37.5%" in out, out


def test_bench_eval_plays_a_file_agent_in_process_as_its_in_process_side(monkeypatch):
    # the in-process figure is the agent in this process, not in a child of evaluate's own
    from benchmark import bench_eval
    from benchmark.isolation import IsolatedAgent

    class Refused(IsolatedAgent):
        def __init__(self, *args, **kwargs):
            pytest.fail("the in-process side played in a child process")

    monkeypatch.setattr("benchmark.evaluate.IsolatedAgent", Refused)
    here = Path(__file__).parent
    n, seconds = bench_eval.measure(f"{here / 'example_agent.py'}:ExampleAgent", "paper-novel-v0", repeats=1, episodes=2)
    assert n == 2 and seconds > 0


@pytest.mark.parametrize("argv, expected", [
    (["--houses", "nosuch"], ["--houses: unknown house 'nosuch'", "paper-house1", "paper-house2"]),
    (["--houses", "paper-house1", "no/such/house.json"], ["no/such/house.json", "shipped houses: paper-house1"]),
    (["--hfov", "200"], ["--hfov must be between 0 and 180"]),
])
def test_bench_world_refuses_an_unknown_house(argv, expected, capsys, monkeypatch):
    from benchmark import bench_world

    monkeypatch.setattr(bench_world, "build_view_table", lambda *a, **k: pytest.fail("measured despite a bad house"))
    assert dispatch.main(["bench", "world", *argv]) == 2
    _one_error_line(capsys, *expected)
    assert capsys.readouterr().out == ""


def test_bench_world_help_has_the_whole_first_paragraph(capsys):
    with pytest.raises(SystemExit) as exited:
        dispatch.main(["bench", "world", "--help"])
    assert exited.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert ("Speed of the world: raycaster rays per second, per-house view-cache build time and memory, and robot "
            "compositing pairs per second.") in text


@pytest.fixture
def without_minigrid(monkeypatch):
    find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "minigrid" else find_spec(name, *a))


def test_bench_env_without_minigrid_says_how_to_install_it(capsys, without_minigrid, monkeypatch):
    from benchmark import bench_env

    monkeypatch.setattr(bench_env, "batched_rate", lambda *a, **k: pytest.fail("measured without the reference"))
    assert dispatch.main(["bench", "env"]) == 2
    _one_error_line(capsys, "needs MiniGrid", "pip install -c constraints.txt '.[dev]'", "--no-reference")
    assert (Path(__file__).resolve().parents[1] / "constraints.txt").is_file()  # the file the advice names


def test_bench_env_no_reference_measures_without_ratios(capsys, without_minigrid, monkeypatch):
    from benchmark import bench_env

    monkeypatch.setattr(bench_env, "babyai_rate", lambda *a, **k: pytest.fail("measured BabyAI"))
    monkeypatch.setattr(bench_env, "batched_rate", lambda *a, **k: 1000.0)
    monkeypatch.setattr(bench_env, "batched_runner", lambda *a, **k: lambda: 10)
    monkeypatch.setattr(bench_env, "gather_runner", lambda *a, **k: lambda: 20)
    monkeypatch.setattr(bench_env, "parallel_rate", lambda *a, **k: 10.0)
    assert dispatch.main(["bench", "env", "--no-reference", "--split", "paper-novel-v0", "--repeats", "1"]) == 0
    out = capsys.readouterr().out
    assert "BabyAI reference not measured (--no-reference)" in out and "x BabyAI" not in out
    assert "batched 64 x 4" in out and "1,000" in out
    assert "batched 1024 x 4 kernel (auto): compiled" in out and "batched 1024 x 4 (kernel=vector)" in out


def test_against_ceiling_gives_each_run_its_share_of_the_ceiling_timed_before_it(monkeypatch):
    from benchmark import bench_env

    now = [0.0]
    monkeypatch.setattr(bench_env.time, "perf_counter", lambda: now[0])
    speeds = iter([100, 200, 100, 50])  # the ceiling's rate in each of four turns: the machine drifts

    def work(steps: int, seconds: float | None = None):
        def run() -> int:
            now[0] += steps / next(speeds) if seconds is None else seconds
            return steps
        return run

    ceiling, timed = bench_env.against_ceiling({"a": work(10, 0.2), "b": work(30, 0.2)}, work(100), repeats=2)
    assert ceiling == pytest.approx(100)  # median of 100, 200, 100, 50
    # a: 50 steps/s against 100 and 100; b: 150 against 200 and 50
    assert timed["a"] == pytest.approx((50, 0.5, 0.5, 0.5))
    assert timed["b"] == pytest.approx((150, (0.75 + 3.0) / 2, 0.75, 3.0))


def test_bench_env_refuses_an_unknown_split(capsys, monkeypatch):
    from benchmark import bench_env

    monkeypatch.setattr(bench_env, "babyai_rate", lambda *a, **k: pytest.fail("measured despite a bad split"))
    assert dispatch.main(["bench", "env", "--split", "nosuch"]) == 2
    _one_error_line(capsys, "--split: unknown split 'nosuch'")


def test_bench_help_lists_the_benches(capsys):
    assert dispatch.main(["bench", "--help"]) == 0
    out = capsys.readouterr().out
    assert "usage: python -m benchmark bench {world|env|eval|train|imitate}" in out
    for name in dispatch.BENCHES:
        assert f"  {name} " in out
    assert dispatch.main(["bench"]) == 2  # no bench named: the same help, as an error
    assert "world" in capsys.readouterr().err
    assert dispatch.main(["bench", "nosuch"]) == 2
    assert "unknown bench 'nosuch'; choose from world, env, eval, train" in capsys.readouterr().err


def _progress_of(module, monkeypatch):
    """Run ``module``'s main with its player replaced by one that notes the ``progress`` it was given."""
    import benchmark.evaluate as ev
    from benchmark import baselines, reference
    from benchmark import controls_cli as controls

    seen = []
    if module == "evaluate":
        def player(*args, progress, **kwargs):
            seen.append(progress)
            raise ev.EvaluateArgumentError("stop here")  # main prints one line and returns 2
        monkeypatch.setattr(ev, "evaluate", player)
        return seen, ev.main, ["--agent", "random", "--split", "paper-novel-v0"]
    if module == "baselines":
        monkeypatch.setattr(baselines, "_play",
                            lambda results, agents, splits, seed, progress, jobs, ray: seen.append(progress) or [])
        return seen, baselines.main, ["--agents", "random", "--splits", "paper-novel-v0"]
    if module == "reference":
        monkeypatch.setattr(reference, "run_reference", lambda *args, **kwargs: seen.append(args[3]) or [])
        return seen, reference.main, []
    monkeypatch.setattr(controls, "run_controls", lambda *args, **kwargs: seen.append(args[6]) or [])
    return seen, controls.main, []


@pytest.mark.parametrize("module, default", [("evaluate", True), ("baselines", True), ("reference", False),
                                             ("controls", False)])
def test_every_evaluator_takes_progress_and_no_progress(module, default, monkeypatch, capsys):
    seen, main, argv = _progress_of(module, monkeypatch)
    for flag in ([], ["--progress"], ["--no-progress"]):
        main([*argv, *flag])
    assert seen == [default, True, False]
    with pytest.raises(SystemExit):
        main(["--help"])
    help_text = " ".join(capsys.readouterr().out.split())
    assert "--progress, --no-progress" in help_text
    assert f"(default: {'shown' if default else 'hidden'}" in help_text


@pytest.mark.parametrize("fps", [0, 101])
def test_replay_refuses_an_fps_a_gif_cannot_hold(fps, tmp_path):
    from benchmark.replay import replay

    with pytest.raises(ValueError, match=f"fps must be from 1 to 100 .*got {fps}"):
        replay({"path": [[0, 0, 0]]}, tmp_path / "x.gif", fps=fps)
    assert not (tmp_path / "x.gif").exists()


def test_replay_fps_has_help_with_its_default(capsys):
    from benchmark import replay

    with pytest.raises(SystemExit):
        replay.main(["--help"])
    help_text = " ".join(capsys.readouterr().out.split())
    assert "--fps FPS frames (steps) per second of the GIF (default: 4)" in help_text
