"""The goals the control center holds robots to: one `GoalTask` per robot at most.

Planners (the perimeter, dispatch) ask the book to `hold` a robot at a point for an owner
("perimeter/{zone}", "dispatch/{incident}") and to `release` it. A robot held by one owner
is not available to another. Each change is recorded with its incident in the store; the
control center sends held robots their `GoalTask` and re-splits the patrol among the rest.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

from control_center.store import ActionRow, AlertStore
from shared.messages import GoalTask, check_id

log = logging.getLogger(__name__)

AVAILABLE_MODES = ("patrol", "idle")
"""Robots in these modes may be taken off patrol; others are busy (responding, charging, fallen)."""
MOVE_TOLERANCE = 0.5
"""Metres a goal must move before the robot is sent a new one."""


@dataclass(frozen=True)
class GoalRequest:
    """Where an owner wants a robot.

    Attributes:
        kind: a `GOAL_KINDS` entry.
        goal: (x, y) to stand at.
        face: (x, y) to face there.
        incident_id: the incident served, "" if not known.
        until: fleet time the robot may resume patrol by itself, 0 for never.
    """

    kind: str
    goal: tuple[float, float]
    face: tuple[float, float]
    incident_id: str = ""
    until: float = 0.0


@dataclass(frozen=True)
class Held:
    """One robot's current goal and who holds it there."""

    owner: str
    task: GoalTask


class GoalBook:
    """Which robot is held where, by whom.

    Args:
        store: where issued and released goals are recorded.
        run_tag: the control center's run tag, part of every task id.
    """

    def __init__(self, store: AlertStore, run_tag: str) -> None:
        self.store, self.run_tag = store, run_tag
        self._held: dict[str, Held] = {}
        self._seq = 0

    @property
    def held(self) -> dict[str, Held]:
        """Robot id -> its goal, for every held robot."""
        return dict(self._held)

    def task(self, robot_id: str) -> GoalTask | None:
        """The GoalTask a robot is held to, None if it is free."""
        held = self._held.get(robot_id)
        return held.task if held else None

    def owned_by(self, owner: str) -> list[str]:
        """The robots `owner` holds, sorted."""
        return sorted(r for r, h in self._held.items() if h.owner == owner)

    def available(self, robot_id: str, owner: str) -> bool:
        """True if the robot is free or already held by `owner`."""
        held = self._held.get(robot_id)
        return held is None or held.owner == owner

    def hold(self, robot_id: str, owner: str, request: GoalRequest, now: float) -> GoalTask | None:
        """Hold a robot for `owner`; the new GoalTask, or None if its current goal already fits."""
        held = self._held.get(robot_id)
        if held is not None and held.owner != owner:
            raise ValueError(f"{robot_id} is held by {held.owner}, not {owner}")
        if held is not None and _fits(held.task, request):
            return None
        self._seq += 1
        task_id = f"{request.kind}-{self.run_tag}-{self._seq}-{robot_id}"[:48]
        check_id(task_id, "task_id")
        task = GoalTask(robot_id=robot_id, task_id=task_id, stamp=now, kind=request.kind, goal=request.goal,
                        face=request.face, incident_id=request.incident_id, until=request.until)
        self._held[robot_id] = Held(owner, task)
        log.info("%s: %s to (%.1f, %.1f) for %s", robot_id, request.kind, *request.goal, owner)
        self.store.add_action(ActionRow(request.incident_id, now, robot_id, request.kind, {
            "task_id": task_id, "owner": owner, "goal": list(request.goal), "face": list(request.face),
            "until": request.until}))
        return task

    def release(self, robot_id: str, now: float, reason: str) -> bool:
        """Free a robot; False if it was not held."""
        held = self._held.pop(robot_id, None)
        if held is None:
            return False
        log.info("%s released from %s (%s)", robot_id, held.owner, reason)
        self.store.add_action(ActionRow(held.task.incident_id, now, robot_id, "release", {
            "task_id": held.task.task_id, "owner": held.owner, "kind": held.task.kind, "reason": reason}))
        return True


def _fits(task: GoalTask, request: GoalRequest) -> bool:
    return (task.kind == request.kind and task.incident_id == request.incident_id and task.until == request.until
            and math.dist(task.goal, request.goal) <= MOVE_TOLERANCE
            and math.dist(task.face, request.face) <= MOVE_TOLERANCE)
