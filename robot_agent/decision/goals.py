"""The control center's goal for this robot: walk to a point and hold there (L4).

A `GoalTask` (a perimeter guard point, a backup post at an incident, a dock) takes the robot out
of its patrol until the control center releases it with a `PatrolTask`, or until the goal's
`until` passes. `HeldGoal` keeps the rules of docs/PROTOCOL.md ("Goals") and says what the legs
should do; the agent decides when it drives (after the robot's own hazard response, before the
patrol).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from robot_agent.action.legs import Intent
from shared.messages import GoalTask

PUSHED_OFF_M = 1.0
"""A robot holding a goal walks back to it once it is this far off (pushed, or it slid)."""


@dataclass
class HeldGoal:
    """The GoalTask this robot holds, if any, and the legs' intent for it.

    Attributes:
        robot_id: this robot; goals for others are ignored.
        task: the goal held, None while patrolling.
    """

    robot_id: str
    task: GoalTask | None = None
    _intent: Intent | None = None

    def offer(self, goal: GoalTask, now: float) -> bool:
        """Take a goal the control center sent; False if it is ignored (another robot's, the
        one already held, or one whose `until` has passed: a late re-send)."""
        if goal.robot_id != self.robot_id or (self.task is not None and goal.task_id == self.task.task_id):
            return False
        if 0.0 < goal.until <= now:
            return False
        self.task, self._intent = goal, None
        return True

    def release(self) -> None:
        """A PatrolTask came: the goal is over."""
        self.task, self._intent = None, None

    def expire(self, now: float) -> bool:
        """Drop a goal whose `until` has come; True if one was dropped."""
        if self.task is not None and 0.0 < self.task.until <= now:
            self.release()
            return True
        return False

    def intent(self, xy: tuple[float, float]) -> Intent | None:
        """What the legs should do for the goal from where the robot stands; None without one."""
        if self.task is None:
            return None
        goal = self.task.goal
        if self._intent is None or (self._intent.walked and math.dist(xy, goal) > PUSHED_OFF_M):
            self._intent = Intent(goal=goal, face=self.task.face)
        return self._intent
