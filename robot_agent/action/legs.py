"""The robot's legs shared by whoever drives them: the patrol, a response, the keep-out rule (L6).

`Legs.drive(owner, intent, pose, velocity)` turns one owner's intent into this tick's velocity
command: walk to a goal (the Navigator's D* Lite route and MPPI steps, re-planned when the goal
or the owner changes) and then face a point, turn on the spot, or stand still. Exactly one
owner drives per tick (the agent decides who); the others keep their intents and resume them
when their turn comes.

`route_lengths` answers every candidate goal with one Dijkstra search from the robot
(`RouteField`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from robot_agent.planning.navigator import Navigator
from robot_agent.planning.route_field import RouteField

XY = tuple[float, float]
Pose = tuple[float, float, float]
Twist = tuple[float, float, float]

ARRIVE_M = 0.5
"""A walk has arrived within this of its goal."""
FACE_TOLERANCE = math.radians(6.0)
TURN_GAIN = 2.0
"""Yaw rate per radian of heading error while turning on the spot (1/s)."""
TURN_RATE = 1.0
"""Fastest turn on the spot, rad/s."""
STILL: Twist = (0.0, 0.0, 0.0)


@dataclass
class Intent:
    """What an owner wants of the legs, and how far it got.

    Attributes:
        goal: walk there first; None to stay where the robot is.
        face: then turn to look at this point; None to keep the heading.
        walked: the walk reached its goal (true without one).
        arrived: walked, and the turn is done.
        blocked: no route to the goal exists now.
        remaining_m: walking distance left to the goal when last driven, metres.
    """

    goal: XY | None = None
    face: XY | None = None
    walked: bool = False
    arrived: bool = False
    blocked: bool = False
    remaining_m: float = 0.0

    def __post_init__(self) -> None:
        self.walked = self.walked or self.goal is None

    @classmethod
    def hold(cls) -> Intent:
        return cls(arrived=True)


def _yaw_error(pose: Pose, point: XY) -> float:
    bearing = math.atan2(point[1] - pose[1], point[0] - pose[0]) - pose[2]
    return (bearing + math.pi) % (2 * math.pi) - math.pi


class Legs:
    """Drives the Navigator for one owner at a time; the patrol is an owner like any other."""

    def __init__(self, navigator: Navigator) -> None:
        self.navigator = navigator
        static = navigator.layer.static
        self.routes = RouteField(static.resolution, static.origin)
        self._owner: object = None
        self._goal: XY | None = None

    def route_lengths(self, start: XY, goals: Sequence[XY]) -> list[float | None]:
        """Walking distance from `start` to each goal over the planners' map; None where no route."""
        self.routes.update(self.navigator.layer.inflated, start)
        return self.routes.distances(list(goals))

    def release(self) -> None:
        """Drop the current walk: the next owner plans afresh."""
        self._owner, self._goal = None, None
        self.navigator.clear_goal()

    def drive(self, owner: object, intent: Intent, pose: Pose, velocity: Twist) -> Twist:
        """This tick's velocity command for `owner`'s intent (and its progress, in `intent`)."""
        if intent.goal is not None and not intent.walked:
            if owner is not self._owner or intent.goal != self._goal or self.navigator.goal is None:
                self.navigator.set_goal(intent.goal, pose[:2])
                self._owner, self._goal = owner, intent.goal
            intent.remaining_m = math.dist(pose[:2], intent.goal)
            if intent.remaining_m > ARRIVE_M:
                command = self.navigator.step(pose, velocity)
                intent.blocked = command is None
                path = self.navigator.path_xy
                if command is not None and len(path) > 1:
                    intent.remaining_m = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
                return command or STILL
            intent.remaining_m, intent.blocked, intent.walked = 0.0, False, True
            if owner is self._owner:
                self.release()  # the walk is over: stand, then turn
        if intent.face is not None:
            error = _yaw_error(pose, intent.face)
            if abs(error) > FACE_TOLERANCE:
                intent.arrived = False
                return 0.0, 0.0, max(-TURN_RATE, min(TURN_RATE, TURN_GAIN * error))
        intent.arrived = True
        return STILL
