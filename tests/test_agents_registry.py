"""load_agent specs, the baselines' determinism and their use of observations only."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from agents.base import Agent
from agents.baselines import ForwardAgent, RandomAgent, TurnAtWallAgent
from agents.registry import REGISTERED, AgentSpecError, load_agent

HERE = Path(__file__).resolve().parent


def obs(depth_value=5.0):
    return {"semantic": np.zeros((32, 32), np.uint8), "depth": np.full((32, 32), depth_value, np.float32),
            "instruction": np.zeros(64, np.int64)}


def test_registered_names():
    assert set(REGISTERED) >= {"oracle", "random", "forward", "turn-at-wall", "follownet", "no-attention"}
    for name in ("random", "forward", "turn-at-wall", "oracle"):
        agent = load_agent(name)
        assert isinstance(agent, Agent) and agent.name == name


def test_file_and_module_specs():
    agent = load_agent(f"{HERE / 'example_agent.py'}:ExampleAgent")
    assert agent.name == "example"
    agent.reset({"h0/robot_0": {"direction": "go", "episode_id": 0}})
    assert agent.act({"h0/robot_0": obs(5.0)}) == {"h0/robot_0": 1}
    assert agent.act({"h0/robot_0": obs(0.5)}) == {"h0/robot_0": 2}
    assert load_agent(f"{HERE / 'example_agent.py'}:make_agent").name == "example"
    assert isinstance(load_agent("agents.baselines:ForwardAgent"), ForwardAgent)
    assert load_agent("agents.baselines:RandomAgent", seed=5).seed == 5


@pytest.mark.parametrize(
    "spec, message",
    [
        ("nope", "unknown agent 'nope': use one of oracle"),
        ("missing_file.py:X", "no such file missing_file.py"),
        ("agents.baselines:Nope", "has no attribute 'Nope'"),
        ("no_such_module_xyz:X", "cannot import module 'no_such_module_xyz'"),
        ("agents.base:ACTIONS", "neither a class, a factory nor an agent"),
        ("agents.base:Observation", "building it failed|no callable"),
    ],
)
def test_bad_specs(spec, message):
    with pytest.raises(AgentSpecError, match=message):
        load_agent(spec)


def test_missing_checkpoint_is_clear(monkeypatch, tmp_path):
    from agents import follownet

    monkeypatch.setattr(follownet, "CHECKPOINT_DIR", tmp_path)
    with pytest.raises(AgentSpecError, match="checkpoint .*no-attention-paper-s0.pt is missing"):
        load_agent("no-attention")


def test_random_is_per_episode_deterministic():
    ids = ["h0/robot_0", "h1/robot_0"]
    a, b = RandomAgent(seed=3), RandomAgent(seed=3)
    a.reset({ids[0]: {"episode_id": 7}, ids[1]: {"episode_id": 8}})
    b.reset({ids[1]: {"episode_id": 7}})  # same episode under another id, alone
    seq_a = [a.act({i: obs() for i in ids})[ids[0]] for _ in range(30)]
    seq_b = [b.act({ids[1]: obs()})[ids[1]] for _ in range(30)]
    assert seq_a == seq_b and set(seq_a) == {0, 1, 2}
    c = RandomAgent(seed=4)
    c.reset({ids[0]: {"episode_id": 7}})
    assert [c.act({ids[0]: obs()})[ids[0]] for _ in range(30)] != seq_a


def test_forward_and_turn_at_wall():
    assert ForwardAgent().act({"x": obs(), "y": obs()}) == {"x": 1, "y": 1}
    agent = TurnAtWallAgent(seed=0)
    agent.reset({"r": {"episode_id": 0}})
    assert agent.act({"r": obs(5.0)}) == {"r": 1}
    # Unchanged view after a forward: a bump, so it turns.
    assert agent.act({"r": obs(5.0)})["r"] in (0, 2)
    near = obs(5.0)
    near["depth"][:, 14:18] = 0.5  # a wall 0.5 m ahead
    assert agent.act({"r": near})["r"] in (0, 2)


def test_a_file_agent_imports_its_sibling_modules_from_any_folder(tmp_path, monkeypatch):
    import sys

    folder = tmp_path / "agent_dir"
    folder.mkdir()
    (folder / "my_sibling_helper_xyz.py").write_text("ACTION = 1\n")
    (folder / "uses_sibling.py").write_text(
        "import my_sibling_helper_xyz\n\n\n"
        "class Sibling:\n"
        "    def reset(self, infos):\n        pass\n\n"
        "    def act(self, obs):\n        return {k: my_sibling_helper_xyz.ACTION for k in obs}\n")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    monkeypatch.delitem(sys.modules, "my_sibling_helper_xyz", raising=False)
    before = list(sys.path)
    try:
        agent = load_agent(f"{folder / 'uses_sibling.py'}:Sibling")
        assert agent.act({"r": obs()}) == {"r": 1}
        assert sys.path == before  # the file's folder was on sys.path only while it ran
    finally:
        sys.modules.pop("my_sibling_helper_xyz", None)


def test_an_error_in_the_agent_file_names_its_line_and_keeps_its_traceback(tmp_path):
    bad = tmp_path / "bad_import.py"
    bad.write_text("X = 1\n\n\ndef helper():\n    return {}['missing']\n\n\nhelper()\n")
    with pytest.raises(AgentSpecError, match=r"importing .*bad_import.py failed \(at \S*bad_import.py:5 in helper\): "
                                              r"KeyError: 'missing'") as caught:
        load_agent(f"{bad}:X")
    assert isinstance(caught.value.__cause__, KeyError)  # raised from the user's error, traceback kept
    assert caught.value.__cause__.__traceback__ is not None

    build = tmp_path / "bad_build.py"
    build.write_text("class Agent:\n    def __init__(self):\n        self.size = 1 / 0\n\n"
                     "    def reset(self, infos):\n        pass\n\n    def act(self, obs):\n        return {}\n")
    with pytest.raises(AgentSpecError, match=r"building it failed \(at \S*bad_build.py:3 in __init__\): "
                                              r"ZeroDivisionError") as caught:
        load_agent(f"{build}:Agent")
    assert isinstance(caught.value.__cause__, ZeroDivisionError)
    with pytest.raises(AgentSpecError, match=r"\(at \S*bad_syntax.py:1\): SyntaxError"):
        (tmp_path / "bad_syntax.py").write_text("def (:\n")
        load_agent(f"{tmp_path / 'bad_syntax.py'}:X")


def test_imitation_agents_are_registered_and_a_checkpoint_path_loads_either_kind(tmp_path, monkeypatch):
    import torch

    from agents import follownet
    from agents.imitation import ILConfig, RecurrentAgent, RecurrentFollowNet, save_il_checkpoint
    from envs.world.catalog import NUM_CLASSES
    from envs.language import load_vocabulary

    assert {"follownet-il", "no-attention-il", "follownet-il-norule", "no-attention-il-norule"} <= set(REGISTERED)
    vocabulary = list(load_vocabulary().tokens)
    torch.manual_seed(0)
    save_il_checkpoint(tmp_path / "mine.pt", RecurrentFollowNet(ILConfig(len(vocabulary), NUM_CLASSES)), vocabulary)
    agent = load_agent(str(tmp_path / "mine.pt"))
    assert isinstance(agent, RecurrentAgent) and agent.name == "mine" and agent.deadlock_rule
    agent.reset({"h0/robot_0": {"direction": "go"}})
    assert agent.act({"h0/robot_0": obs()})["h0/robot_0"] in (0, 1, 2)
    monkeypatch.setattr(follownet, "CHECKPOINT_DIR", tmp_path)
    with pytest.raises(AgentSpecError, match="checkpoint .*follownet-il-s0.pt is missing"):
        load_agent("follownet-il")
    (tmp_path / "follownet-il-s0.pt").write_bytes((tmp_path / "mine.pt").read_bytes())
    assert load_agent("follownet-il").name == "follownet-il"
    assert load_agent("follownet-il-norule").name == "follownet-il-norule"
