"""benchmark.testing.check_agent: an agent that keeps the contract and is deterministic passes; one that
breaks either is refused with one line saying how."""

from __future__ import annotations

import random

import numpy as np
import pytest

from benchmark.testing import AgentCheckError, check_agent
from helpers import fixture_split

SPLIT = fixture_split()


class Seeded:
    """Random actions drawn from a generator seeded per episode: deterministic."""

    def reset(self, infos):
        self.rngs = getattr(self, "rngs", {})
        self.rngs.update({robot: np.random.default_rng(info["seed"]) for robot, info in infos.items()})

    def act(self, observations):
        return {robot: int(self.rngs[robot].integers(3)) for robot in observations}


class Unseeded(Seeded):
    def act(self, observations):
        return {robot: random.randrange(3) for robot in observations}


def test_a_deterministic_agent_passes_and_gets_its_summary():
    summary = check_agent(Seeded, SPLIT, episodes=6)
    assert summary["episodes"] == 6 and 0.0 <= summary["full_success"] <= 1.0
    assert check_agent("turn-at-wall", SPLIT, episodes=6) == check_agent("turn-at-wall", SPLIT, episodes=6)


def test_an_agent_drawing_from_an_unseeded_generator_is_refused():
    random.seed(0)
    with pytest.raises(AgentCheckError, match=r"not deterministic: episode \d+ differs between two runs with seed 0"):
        check_agent(Unseeded, SPLIT, episodes=6)


@pytest.mark.parametrize("agent, message", [
    (type("NoAct", (), {"reset": lambda self, infos: None}), "agent NoAct has no act method"),
    (type("Seven", (Seeded,), {"act": lambda self, obs: {r: 7 for r in obs}}), "returned an action outside {0, 1, 2}"),
    (type("Quiet", (Seeded,), {"act": lambda self, obs: {}}), "run 1 of 2: agent"),
])
def test_an_agent_that_breaks_the_contract_is_refused_in_one_line(agent, message):
    with pytest.raises(AgentCheckError, match=message) as error:
        check_agent(agent, SPLIT, episodes=6)
    assert "\n" not in str(error.value)
