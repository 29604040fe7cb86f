"""benchmark.grid: the evaluation grids in order, in local processes or as Ray tasks, with the same logs."""

from __future__ import annotations

import builtins
import sys

import pytest

from benchmark.grid import RayUnavailableError, run_grid


def square(x: int) -> int:
    return x * x


def fail_on(x: int, bad: int) -> int:
    if x == bad:
        raise ValueError(f"task {x} failed")
    return x


def _logs(root):
    return {p.relative_to(root): p.read_bytes() for p in sorted((root / "logs").rglob("*.gz"))}


def test_local_grids_keep_the_tasks_order_and_raise_the_first_failure():
    tasks = [(square, (i,)) for i in range(5)]
    assert run_grid(tasks) == run_grid(tasks, jobs=2) == [0, 1, 4, 9, 16]
    with pytest.raises(ValueError, match="task 2 failed"):
        run_grid([(fail_on, (i, 2)) for i in range(4)], jobs=2)


def test_a_reference_grid_writes_the_logs_one_by_one_writes(tmp_path):
    from benchmark.reference import run_reference

    splits = ["paper-table1-v0", "gen-steps1-v0"]
    one = list(run_reference(tmp_path / "one", splits, family="il", seeds=[0], agents=["follownet"]))
    two = list(run_reference(tmp_path / "two", splits, family="il", seeds=[0], agents=["follownet"], jobs=2))
    assert [row[:3] for row in one] == [row[:3] for row in two]
    assert _logs(tmp_path / "one") == _logs(tmp_path / "two") and len(_logs(tmp_path / "one")) == 2


def test_without_ray_the_grid_says_how_to_install_it(monkeypatch):
    real_import = builtins.__import__

    def no_ray(name, *args, **kwargs):
        if name == "ray":
            raise ImportError("No module named 'ray'")
        return real_import(name, *args, **kwargs)

    monkeypatch.delitem(sys.modules, "ray", raising=False)
    monkeypatch.setattr(builtins, "__import__", no_ray)
    with pytest.raises(RayUnavailableError, match=r"--ray needs Ray: pip install -c constraints.txt 'follownet-bench\[ray\]'"):
        run_grid([(square, (1,))], ray="local")


@pytest.fixture(scope="module")
def local_ray():
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def test_baselines_as_ray_tasks_write_the_logs_jobs_1_writes(tmp_path, local_ray):
    from benchmark.baselines import run_baselines

    splits = ["paper-table1-v0", "gen-steps1-v0"]
    serial = run_baselines(tmp_path / "one", agents=["random", "turn-at-wall"], splits=splits, progress=False)
    remote = run_baselines(tmp_path / "two", agents=["random", "turn-at-wall"], splits=splits, ray="auto")
    assert [row[:3] for row in remote] == [row[:3] for row in serial]
    assert _logs(tmp_path / "one") == _logs(tmp_path / "two") and len(_logs(tmp_path / "two")) == 4


def test_the_first_failing_ray_task_stops_the_grid_with_its_own_error(tmp_path, local_ray):
    from benchmark.baselines import run_baselines
    from benchmark.evaluate import AgentError

    # A task's function must be importable where it runs: builtins here (the tests are no package)
    assert run_grid([(pow, (i, 2)) for i in range(4)], ray="auto") == [0, 1, 4, 9]
    with pytest.raises(ValueError, match="invalid literal for int"):
        run_grid([(int, ("1",)), (int, ("one",)), (int, ("3",))], ray="auto")
    bad = tmp_path / "bad.py"
    bad.write_text("class Bad:\n    def reset(self, infos): pass\n    def act(self, observations):\n"
                   "        return {rid: 7 for rid in observations}\n")
    with pytest.raises(AgentError, match=r"an action outside \{0, 1, 2\}, 7 \(int\)"):
        run_baselines(tmp_path, agents=[f"{bad}:Bad", "forward"], splits=["paper-table1-v0"], ray="auto")


def test_the_trainers_collection_as_ray_tasks_equals_local_processes(local_ray):
    from agents.imitation_data import collect_sharded
    from helpers import fixture_split

    split = fixture_split(step_limit=30)
    local, remote = collect_sharded(split, 2, seed=4), collect_sharded(split, 2, seed=4, ray="auto")
    for key in ("semantic", "depth", "label", "prev", "bump", "start", "length", "episode_id"):
        assert (getattr(local, key) == getattr(remote, key)).all(), key


def die(x: int) -> int:
    """A task whose process dies under it (as if killed) when x == 2."""
    import os
    import time

    if x == 2:
        os._exit(3)
    time.sleep(0.2)
    return x


def test_a_worker_that_dies_stops_a_local_grid_with_one_line():
    from benchmark.grid import GridWorkerDied

    with pytest.raises(GridWorkerDied, match=r"a worker process died \(killed or out of memory\?\) with tasks "
                                             r"[1-4, ]+ of 4 unfinished, the first die\([0-3]\); the grid stopped") as info:
        run_grid([(die, (i,)) for i in range(4)], jobs=2)
    assert "\n" not in str(info.value)


def test_a_ray_worker_that_dies_stops_the_grid_with_one_line(local_ray):
    import os

    from benchmark.grid import GridWorkerDied

    with pytest.raises(GridWorkerDied, match=r"the Ray worker running task 2 of 3, _exit\(3\), died \(WorkerCrashedError\); the grid stopped") as info:
        run_grid([(pow, (2, 2)), (os._exit, (3,)), (pow, (3, 2))], ray="auto")
    assert "\n" not in str(info.value)


def test_the_cli_prints_one_line_when_a_grid_worker_dies(monkeypatch, capsys):
    import benchmark.baselines as baselines
    from benchmark.grid import GridWorkerDied

    def dead(*args, **kwargs):
        raise GridWorkerDied("a worker process died while running task 1 of 2, _play_one(...)")

    monkeypatch.setattr(baselines, "_play", dead)
    assert baselines.main(["--agents", "random", "--splits", "gen-steps1-v0", "--jobs", "2"]) == 1
    assert capsys.readouterr().err == "error: a worker process died while running task 1 of 2, _play_one(...)\n"


def test_runs_of_several_seeds_as_ray_tasks_are_what_each_makes_alone(tmp_path, local_ray):
    import torch

    from agents.imitate import Args, train, train_runs
    from agents.imitation import load_il_checkpoint
    from helpers import fixture_split

    splits = [fixture_split(step_limit=30)]

    def args(name: str, seed: int) -> Args:
        return Args(seed=seed, frames=300, batch_episodes=3, checkpoint_every=400, log_every=300, eval_every=0,
                    noise=0.3, progress=False, tensorboard=False, out=str(tmp_path / f"{name}-{seed}"))

    alone = [train(args("alone", seed), splits=splits) for seed in (1, 2)]
    remote = train_runs([args("ray", seed) for seed in (1, 2)], ray="auto", splits=splits)
    assert [r["frames"] for r in remote] == [a["frames"] for a in alone]
    for seed in (1, 2):
        a, b = (load_il_checkpoint(tmp_path / f"{kind}-{seed}" / "model.pt")[0].state_dict() for kind in ("alone", "ray"))
        assert all(torch.equal(a[k], b[k]) for k in a)
