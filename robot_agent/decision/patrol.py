"""The patrol behaviour: walk the assigned checkpoints in a loop and report each one (L4).

At a checkpoint the robot also looks at the valves near it, one heading at a time (`looks`):
a stuck valve is where a pipe overheats, and facing it the same way every round keeps the
thermal camera's view, and so its stored baseline, the same from round to round.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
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
    valve_view_m: float = 12.0
    """Valves this near a checkpoint, in its zone (walls stand between zones), are looked at from it."""
    same_look_deg: float = 30.0
    """Valves within this of a heading already looked along are seen in that look."""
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

    def looks(self, checkpoint: Checkpoint, heading: float) -> list[tuple[float, float]]:
        """Points to face at a checkpoint, one per distinct heading to the valves of its zone
        within `valve_view_m`, the smallest turn from `heading` (rad) first; [] without any."""
        x, y = checkpoint.position
        zone = self.facility.zone_at(x, y)
        valves = sorted((v.position for p in self.facility.pipes for v in p.valves
                         if math.dist(v.position, (x, y)) <= self.valve_view_m and self.facility.zone_at(*v.position) == zone),
                        key=lambda v: math.dist(v, (x, y)))
        out: list[tuple[float, float]] = []
        for v in valves:
            if all(_turn(_bearing((x, y), v), _bearing((x, y), w)) > math.radians(self.same_look_deg) for w in out):
                out.append(v)
        return sorted(out, key=lambda v: _turn(heading, _bearing((x, y), v)))


def _bearing(a: Sequence[float], b: Sequence[float]) -> float:
    return math.atan2(b[1] - a[1], b[0] - a[0])


def _turn(a: float, b: float) -> float:
    """The smallest rotation between two headings, radians."""
    return abs((b - a + math.pi) % (2 * math.pi) - math.pi)
