"""Directions as data: the steps of a direction, each with its text and its region.

A direction step knows two things, how to say itself (``text``) and where it is complete
(``region``), so the words a robot reads and the waypoints it is paid for can never drift apart.
"""

from __future__ import annotations

from dataclasses import dataclass

Node = tuple[int, int]
Pose = tuple[int, int, int]


@dataclass(frozen=True)
class Step:
    """One step of a direction: its text fragment and the nodes where it is complete."""

    text: str
    region: frozenset[Node]

    def __post_init__(self) -> None:
        if not self.region:
            raise ValueError(f"step {self.text!r} has an empty waypoint region")


@dataclass(frozen=True)
class Direction:
    """An ordered list of steps in one house, valid from any pose of ``start_region``."""

    id: str
    house: str
    steps: tuple[Step, ...]
    start_region: tuple[Pose, ...]
    writer: str = ""

    def __post_init__(self) -> None:
        if not self.steps:
            raise ValueError(f"direction {self.id!r} has no steps")
        if not self.start_region:
            raise ValueError(f"direction {self.id!r} has an empty start region")

    @property
    def text(self) -> str:
        return " ".join(step.text for step in self.steps)

    @property
    def waypoints(self) -> tuple[frozenset[Node], ...]:
        return tuple(step.region for step in self.steps)

    @property
    def goal(self) -> frozenset[Node]:
        return self.steps[-1].region
