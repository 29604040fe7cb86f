"""``python -m benchmark reference``: per-seed checkpoints are found, scored and logged under their seed."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from agents.base import REFERENCE_AGENTS
from agents.follownet import FollowNet, checkpoint_file, save_checkpoint, shipped_checkpoint
from benchmark.records import read_records
from benchmark.experiments import load_experiments
from benchmark.reference import reference_checkpoints, run_reference

EXPERIMENTS = load_experiments()
FAMILIES = EXPERIMENTS.families
CHECKPOINT = EXPERIMENTS.checkpoint_pattern()
from envs.world.catalog import NUM_CLASSES
from envs.language import load_vocabulary


def test_per_seed_checkpoints_are_scored_under_their_seed(tmp_path):
    vocabulary = list(load_vocabulary().tokens)
    torch.manual_seed(0)
    for name, attention in (("follownet-paper-s3.pt", True), ("no-attention-paper-s1.pt", False), ("other.pt", True)):
        save_checkpoint(tmp_path / "ck" / name, FollowNet(len(vocabulary), NUM_CLASSES, attention=attention), vocabulary)
    found = reference_checkpoints(tmp_path / "ck")
    assert [(agent, seed) for agent, seed, _ in found] == [("follownet", 3), ("no-attention", 1)]

    rows = list(run_reference(tmp_path / "results", splits=["paper-table1-v0"], directory=tmp_path / "ck"))
    assert [(agent, seed, split) for agent, seed, split, _, _ in rows] == [
        ("follownet", 3, "paper-table1-v0"), ("no-attention", 1, "paper-table1-v0")]
    records = read_records(tmp_path / "results/logs/follownet/paper-table1-v0/s3/episodes.jsonl.gz")
    assert len(records) == 30 and {r["seed"] for r in records} == {3} and {r["agent"] for r in records} == {"follownet"}


def test_checkpoint_file_names_parse_back_for_every_agent_family_and_seed():
    for agent in REFERENCE_AGENTS:
        for family in FAMILIES:  # the imitation family too: <agent>-il-s<seed>.pt
            for seed in (0, 12):
                match = CHECKPOINT.match(checkpoint_file(agent, family, seed))
                assert match and (match["agent"], match["family"], int(match["seed"])) == (agent, family, seed)
        assert CHECKPOINT.match(shipped_checkpoint(agent))["family"] == "paper"


def test_gen_family_checkpoints_get_their_own_leaderboard_name(tmp_path):
    vocabulary = list(load_vocabulary().tokens)
    torch.manual_seed(0)
    for name in ("follownet-paper-s0.pt", "follownet-gen-s0.pt", "follownet-paper-200k-s0.pt", "follownet-gen-150k-s0.pt"):
        save_checkpoint(tmp_path / "ck" / name, FollowNet(len(vocabulary), NUM_CLASSES, attention=True), vocabulary)
    assert [p.name for _, _, p in reference_checkpoints(tmp_path / "ck", family="gen")] == ["follownet-gen-s0.pt"]
    assert [p.name for _, _, p in reference_checkpoints(tmp_path / "ck", family="gen-150k")] == [
        "follownet-gen-150k-s0.pt"]
    assert [p.name for _, _, p in reference_checkpoints(tmp_path / "ck")] == ["follownet-paper-s0.pt"]
    assert [p.name for _, _, p in reference_checkpoints(tmp_path / "ck", family="paper-200k")] == [
        "follownet-paper-200k-s0.pt"]
    list(run_reference(tmp_path / "results", splits=["paper-table1-v0"], family="paper", directory=tmp_path / "ck"))
    rows = list(run_reference(tmp_path / "results", splits=["paper-table1-v0"], family="gen", directory=tmp_path / "ck"))
    assert [(agent, seed) for agent, seed, _, _, _ in rows] == [("follownet-gen", 0)]
    rows = list(run_reference(tmp_path / "results", splits=["paper-table1-v0"], family="paper-200k",
                              directory=tmp_path / "ck"))
    assert [(agent, seed) for agent, seed, _, _, _ in rows] == [("follownet-200k", 0)]
    rows = list(run_reference(tmp_path / "results", splits=["paper-table1-v0"], family="gen-150k",
                              directory=tmp_path / "ck", epsilon=0.0))
    assert [(agent, seed) for agent, seed, _, _, _ in rows] == [("follownet-gen-150k-greedy", 0)]
    gen = read_records(tmp_path / "results/logs/follownet-gen/paper-table1-v0/s0/episodes.jsonl.gz")
    paper = read_records(tmp_path / "results/logs/follownet/paper-table1-v0/s0/episodes.jsonl.gz")
    assert {r["agent"] for r in gen} == {"follownet-gen"} and {r["agent"] for r in paper} == {"follownet"}


def test_agent_and_seed_filters_pick_checkpoints_and_name_a_miss(tmp_path):
    vocabulary = list(load_vocabulary().tokens)
    torch.manual_seed(0)
    for name in ("follownet-paper-s0.pt", "follownet-paper-s1.pt", "no-attention-paper-s1.pt"):
        save_checkpoint(tmp_path / "ck" / name, FollowNet(len(vocabulary), NUM_CLASSES, attention=True), vocabulary)
    rows = run_reference(tmp_path / "results", splits=["paper-table1-v0"], directory=tmp_path / "ck",
                         agents=["follownet"], seeds=[1])
    assert [(agent, seed) for agent, seed, _, _, _ in rows] == [("follownet", 1)]
    assert not (tmp_path / "results/logs/follownet/paper-table1-v0/s0").exists()
    greedy = list(run_reference(tmp_path / "results", splits=["paper-table1-v0"], directory=tmp_path / "ck",
                                agents=["follownet"], seeds=[1], epsilon=0.0))
    assert [(agent, seed) for agent, seed, _, _, _ in greedy] == [("follownet-greedy", 1)]
    records = read_records(tmp_path / "results/logs/follownet-greedy/paper-table1-v0/s1/episodes.jsonl.gz")
    assert {r["agent"] for r in records} == {"follownet-greedy"}
    with pytest.raises(ValueError, match="epsilon must be"):
        run_reference(tmp_path / "results", directory=tmp_path / "ck", epsilon=0.1)  # on the call: nothing played
    with pytest.raises(FileNotFoundError, match="seeds \\[7\\]"):
        run_reference(tmp_path / "results", directory=tmp_path / "ck", seeds=[7])


def test_shipped_checkpoints_were_trained_with_the_documented_recipe():
    """Each shipped checkpoint's training options are the trainer's defaults (the README's one
    command), but for what its family changes; every one ran its whole budget, and the registered
    agents are seed 0 of the full-budget ones."""
    import dataclasses

    from agents.follownet import load_checkpoint
    from agents.registry import load_agent
    from agents.train import EXECUTION_ARGS, Args

    recipes = {"paper": {}, "paper-200k": {"total_steps": 200_000, "exploration_fraction": 0.2},
               "gen": {"split": "gen-train-v0"},
               "gen-150k": {"split": "gen-train-v0", "total_steps": 150_000, "exploration_fraction": 0.2}}
    assert set(recipes) | {n for n, f in FAMILIES.items() if f.imitation} == set(FAMILIES)
    for family, changes in recipes.items():
        found = reference_checkpoints(family=family)
        assert {agent for agent, _, _ in found} == {"follownet", "no-attention"}, family
        for agent, seed, path in found:
            _, data = load_checkpoint(path)
            meta = data["metadata"]
            expected = dataclasses.asdict(Args(agent=agent, seed=seed, **changes))
            options = [name for name in expected if name not in EXECUTION_ARGS]
            defaults = {f.name: f.default for f in dataclasses.fields(Args)}  # options newer than the run
            assert {k: meta["args"].get(k, defaults[k]) for k in options} == {k: expected[k] for k in options}, path.name
            assert meta["env_steps"] >= expected["total_steps"], path.name
    for agent in ("follownet", "no-attention"):
        shipped = load_agent(agent)
        assert shipped.metadata["env_steps"] >= 2_500_000 and shipped.metadata["seed"] == 0


def test_shipped_imitation_checkpoints_were_trained_with_the_imitation_recipe():
    """The il family: ``python -m agents.imitate --agent <agent>-il --seed <s>`` with its defaults, whole budget;
    the registered follownet-il / no-attention-il are seed 0."""
    import dataclasses

    from agents.imitate import FIXED, Args
    from agents.imitation import load_il_checkpoint
    from agents.registry import load_agent

    found = reference_checkpoints(family="il")
    assert {agent for agent, _, _ in found} == {"follownet", "no-attention"}
    for agent, seed, path in found:
        meta = load_il_checkpoint(path)[1]["metadata"]
        expected = dataclasses.asdict(Args(agent=f"{agent}-il", seed=seed))
        defaults = {f.name: f.default for f in dataclasses.fields(Args)}  # options newer than the run
        assert {k: meta["args"].get(k, defaults[k]) for k in FIXED} == {k: expected[k] for k in FIXED}, path.name
        assert meta["frames"] >= expected["frames"] and meta["trainer"] == "agents.imitate", path.name
    for agent in ("follownet-il", "no-attention-il"):
        shipped = load_agent(agent)
        assert shipped.metadata["seed"] == 0 and shipped.name == agent and shipped.deadlock_rule
        assert not load_agent(f"{agent}-norule").deadlock_rule


def test_command_line_names_a_missing_checkpoint_without_a_traceback(capsys, tmp_path):
    from benchmark.reference import main

    out = ["--results", str(tmp_path)]  # nothing is written, and never into the repo's results/
    assert main(["--family", "gen-150k", "--seeds", "99", "--splits", "paper-table1-v0", *out]) == 1
    assert "error: no per-seed reference checkpoints (<agent>-gen-150k-s<seed>.pt)" in capsys.readouterr().err
    assert main(["--splits", "no-such-split", *out]) == 1
    assert "unknown split 'no-such-split'" in capsys.readouterr().err


def test_imitation_family_checkpoints_are_scored_greedily_with_and_without_the_rule(tmp_path):
    from agents.imitation import ILConfig, RecurrentFollowNet, save_il_checkpoint

    vocabulary = list(load_vocabulary().tokens)
    torch.manual_seed(0)
    model = RecurrentFollowNet(ILConfig(vocab_size=len(vocabulary), num_classes=NUM_CLASSES))
    save_il_checkpoint(tmp_path / "ck" / "follownet-il-s2.pt", model, vocabulary)
    assert [(a, s) for a, s, _ in reference_checkpoints(tmp_path / "ck", family="il")] == [("follownet", 2)]
    rows = list(run_reference(tmp_path / "results", splits=["paper-table1-v0"], family="il", directory=tmp_path / "ck"))
    assert [(agent, seed) for agent, seed, _, _, _ in rows] == [("follownet-il", 2)]
    rows = list(run_reference(tmp_path / "results", splits=["paper-table1-v0"], family="il", directory=tmp_path / "ck",
                              deadlock_rule=False))
    assert [(agent, seed) for agent, seed, _, _, _ in rows] == [("follownet-il-norule", 2)]
    records = read_records(tmp_path / "results/logs/follownet-il-norule/paper-table1-v0/s2/episodes.jsonl.gz")
    assert len(records) == 30 and {r["agent"] for r in records} == {"follownet-il-norule"}
    with pytest.raises(ValueError, match="acts greedily: epsilon does not apply"):
        run_reference(tmp_path / "results", family="il", directory=tmp_path / "ck", epsilon=0.0)
    with pytest.raises(ValueError, match="imitation family only"):
        run_reference(tmp_path / "results", family="paper", deadlock_rule=False)


def test_the_experiments_file_defines_the_families_and_the_leaderboard_order(tmp_path):
    from benchmark.experiments import ExperimentsError

    assert list(FAMILIES) == ["il", "paper", "paper-200k", "gen", "gen-150k"]
    assert EXPERIMENTS.agent_order[:6] == ("oracle", "random", "forward", "turn-at-wall", "follownet-il", "no-attention-il")
    assert EXPERIMENTS.family_of("no-attention-gen-150k-greedy").name == "gen-150k"
    assert EXPERIMENTS.family_of("follownet-il-greedy") is None  # an imitation family has no -greedy rows
    assert EXPERIMENTS.trained_on("follownet-il-norule") == "paper-train-v0+gen-train-v0"
    # a new experiment is an entry of the file: its checkpoints, rows and order follow
    import json

    data = json.loads((Path("results") / "experiments.json").read_text())
    data["families"]["gen-big"] = {"suffix": "-gen-big", "trained_on": ["gen-train-v0"], "log_tag": "-big", "policy": "dqn"}
    (tmp_path / "experiments.json").write_text(json.dumps(data))
    mine = load_experiments(tmp_path / "experiments.json")
    assert mine.agent_order[-2:] == ("follownet-gen-big-greedy", "no-attention-gen-big-greedy")
    assert mine.checkpoint_pattern().match("no-attention-gen-big-s4.pt")["family"] == "gen-big"
    assert mine.log_tags() == ("-150k", "-200k", "-big")
    for broken, message in [({"policy": "ppo"}, "policy must be one of"), ({"suffix": ""}, "name the same rows"),
                            ({"trained_on": []}, "trained_on must be a non-empty list"), ({"colour": 1}, "unknown field")]:
        data["families"]["gen-big"] = {"suffix": "-gen-big", "trained_on": ["gen-train-v0"], "log_tag": "", "policy": "dqn",
                                       **broken}
        (tmp_path / "experiments.json").write_text(json.dumps(data))
        with pytest.raises(ExperimentsError, match="family 'gen-big'" if "rows" not in message else message):
            load_experiments(tmp_path / "experiments.json")
    with pytest.raises(ExperimentsError, match="no such file"):
        load_experiments(tmp_path / "missing.json")
