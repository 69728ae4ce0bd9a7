"""What the control center shows its operators at one moment: the web map's input."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from shared.messages import GoalTask, RobotState


@dataclass(frozen=True)
class RobotView:
    """One live robot as the map shows it.

    Attributes:
        state: its latest RobotState.
        assigned_task: the task id the control center assigned it, "" when none.
        last_seen: fleet time its latest state was taken in.
        goal: the goal the control center holds it to, None while it patrols.
        path: its planned path's corners, (x, y) in metres, from its latest RobotPath.
    """

    state: RobotState
    assigned_task: str = ""
    last_seen: float = 0.0
    goal: GoalTask | None = None
    path: tuple[tuple[float, float], ...] = ()


@dataclass(frozen=True)
class IntruderView:
    """One intruder the control center tracks, as the map shows it.

    Attributes:
        zone: the zone whose perimeter tracks it.
        trail: its fused (Kalman) positions so far, oldest first, (x, y) in metres.
        predicted: where the track puts it 1, 2, ... s after its latest sighting, (x, y).
    """

    zone: str
    trail: tuple[tuple[float, float], ...]
    predicted: tuple[tuple[float, float], ...] = ()


@dataclass(frozen=True)
class FleetSnapshot:
    """What the map shows at one moment.

    Attributes:
        stamp: fleet time.
        sim_time: True when `stamp` is simulation seconds, False when it is Unix time.
        robots: live robots, sorted by id.
        last_visits: checkpoint id -> fleet time of its latest visit.
        intruders: tracked intruders, sorted by zone.
    """

    stamp: float
    sim_time: bool = False
    robots: tuple[RobotView, ...] = ()
    last_visits: Mapping[str, float] = field(default_factory=dict)
    intruders: tuple[IntruderView, ...] = ()
