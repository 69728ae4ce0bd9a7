"""The patrol behaviour: walk the assigned checkpoints in a loop and report each one (L4)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from shared.facility import Checkpoint, Facility
from shared.messages import PatrolTask


@dataclass
class Patrol:
    """Which checkpoint is next, and when the robot gives up on one it cannot reach.

    Attributes:
        facility: the plant.
        give_up_s: skip a checkpoint not reached within this long (blocked, or unreachable).
    """

    facility: Facility
    give_up_s: float = 90.0
    task_id: str = ""
    route: list[Checkpoint] = field(default_factory=list)
    index: int = 0
    goal_since: float = 0.0

    def assign(self, task: PatrolTask, now: float) -> list[str]:
        """Take a new task; returns the checkpoint ids it names that the facility lacks."""
        known = {c.id: c for c in self.facility.checkpoints}
        unknown = [c for c in task.checkpoints if c not in known]
        self.task_id = task.task_id
        self.route = [known[c] for c in task.checkpoints if c in known]
        self.index = 0
        self.goal_since = now
        return unknown

    @property
    def goal(self) -> Checkpoint | None:
        return self.route[self.index] if self.route else None

    def reached(self, x: float, y: float) -> bool:
        goal = self.goal
        return goal is not None and math.hypot(goal.position[0] - x, goal.position[1] - y) <= goal.radius

    def advance(self, now: float) -> None:
        """Move on to the next checkpoint of the loop."""
        if self.route:
            self.index = (self.index + 1) % len(self.route)
            self.goal_since = now

    def overdue(self, now: float) -> bool:
        return bool(self.route) and now - self.goal_since > self.give_up_s
