"""An agent written only from the README's agent contract (no imports from this project).

It walks forward and turns right when the depth straight ahead is short.
"""

from __future__ import annotations


class ExampleAgent:
    name = "example"

    def reset(self, infos):
        # infos: {robot_id: {"direction": text, "seed": opaque per-episode int}}
        self.directions = getattr(self, "directions", {})
        for robot_id, info in infos.items():
            self.directions[robot_id] = info["direction"]

    def act(self, observations):
        actions = {}
        for robot_id, obs in observations.items():
            depth = obs["depth"]
            h, w = depth.shape
            ahead = depth[:, w // 2 - 2 : w // 2 + 2].min()
            actions[robot_id] = 2 if ahead < 0.9 else 1
        return actions


def make_agent():
    """A factory, for the ``file.py:factory`` form of the spec."""
    return ExampleAgent()
