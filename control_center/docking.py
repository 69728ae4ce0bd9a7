"""Docking: a robot whose battery runs low is sent to the nearest free dock and released charged.

The rule (docs/PROTOCOL.md, *Goals*): a live robot whose `RobotState.battery` is below
`dock_below` gets a "dock" `GoalTask` to the free dock with the shortest walk from it (one
Dijkstra per dock on the geodesic grid, computed once). While it is held the others patrol
its checkpoints. It is released back into the patrol once its battery is at or above
`undock_above`. A robot held by another owner (a perimeter guard, a dispatched backup) stays
at its post until its battery is below `critical`; then it is taken off the post and docked.
A dock is taken while a robot holds a goal to it: never two robots on one dock. When several
robots need a dock at once, the emptiest chooses first; one that finds no free dock keeps its
work and asks again every tick.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping

import numpy as np
import numpy.typing as npt

from control_center.geodesic import GeodesicMap, geodesic_map
from control_center.goals import GoalBook, GoalRequest
from shared.facility import Facility
from shared.messages import RobotState

log = logging.getLogger(__name__)

DOCK_BELOW = 0.25
"""A patrolling robot below this state of charge is sent to dock."""
UNDOCK_ABOVE = 0.95
"""A docked robot at or above this state of charge goes back to patrol."""
DOCK_CRITICAL = 0.10
"""A robot holding another goal (perimeter, dispatch) is docked only below this."""
UNABLE_MODES = ("fallen", "stopped")
"""Robots in these modes cannot walk to a dock; none is reserved for them."""


def check_thresholds(dock_below: float, undock_above: float, critical: float) -> None:
    """Raise ValueError unless 0 <= critical <= dock_below < undock_above <= 1."""
    if not 0.0 <= critical <= dock_below < undock_above <= 1.0:
        raise ValueError(f"battery thresholds must satisfy 0 <= critical ({critical}) <= dock below "
                         f"({dock_below}) < undock above ({undock_above}) <= 1")


class DockingService:
    """Reserves docks for low robots and releases them when charged.

    Args:
        facility: the plant (its docks, for walking distances).
        dock_below: see DOCK_BELOW.
        undock_above: see UNDOCK_ABOVE.
        critical: see DOCK_CRITICAL.
    """

    def __init__(self, facility: Facility, *, dock_below: float = DOCK_BELOW, undock_above: float = UNDOCK_ABOVE,
                 critical: float = DOCK_CRITICAL) -> None:
        check_thresholds(dock_below, undock_above, critical)
        self.dock_below, self.undock_above, self.critical = dock_below, undock_above, critical
        self.docks = {d.id: d.position for d in facility.docks}
        xmin, ymin, xmax, ymax = facility.bounds
        self.face = ((xmin + xmax) / 2, (ymin + ymax) / 2)
        """Where a docked robot faces: the plant's middle, so its cameras watch the floor."""
        self.geodesic: GeodesicMap = geodesic_map(facility)
        self._fields: dict[str, npt.NDArray[np.float64]] = {
            d: self.geodesic.field(p)[0] for d, p in sorted(self.docks.items())}
        """dock id -> walking distance from that dock to every grid cell, metres."""

    def free_docks(self, book: GoalBook) -> list[str]:
        """Dock ids no robot holds a goal to, sorted."""
        return [d for d in sorted(self.docks) if not book.owned_by(_owner(d))]

    def nearest_free(self, xy: tuple[float, float], book: GoalBook) -> tuple[str, float] | None:
        """(dock id, walking distance) of the free dock nearest to `xy` on foot, None if none
        is free or reachable."""
        cell = self.geodesic.cell_of(xy)
        walks = [(float(self._fields[d][cell]), d) for d in self.free_docks(book)]
        walks = [(w, d) for w, d in walks if math.isfinite(w)]
        if not walks:
            return None
        walk, dock = min(walks)
        return dock, walk

    def step(self, now: float, robots: Mapping[str, RobotState | None], book: GoalBook) -> None:
        """Release the charged, then dock the low, emptiest first."""
        for r in sorted(robots):
            state, dock = robots[r], self._dock_of(r, book)
            if dock and state is not None and state.battery >= self.undock_above:
                book.release(r, now, f"charged to {state.battery:.0%}")
        low = sorted((s.battery, r) for r, s in robots.items()
                     if s is not None and self._needs_dock(r, s, book))
        for battery, r in low:
            state = robots[r]
            assert state is not None
            found = self.nearest_free((state.pose.x, state.pose.y), book)
            if found is None:
                log.warning("%s at %.0f%% battery: no free dock", r, 100 * battery)
                continue
            dock, walk = found
            held = book.held.get(r)
            if held is not None:
                book.release(r, now, f"battery critical ({battery:.0%})")
            log.info("%s at %.0f%% battery: docking at %s, %.1f m to walk", r, 100 * battery, dock, walk)
            book.hold(r, _owner(dock), GoalRequest("dock", self.docks[dock], self.face), now)

    def _needs_dock(self, robot_id: str, state: RobotState, book: GoalBook) -> bool:
        if state.mode in UNABLE_MODES or self._dock_of(robot_id, book):
            return False
        threshold = self.dock_below if robot_id not in book.held else self.critical
        return state.battery < threshold

    def _dock_of(self, robot_id: str, book: GoalBook) -> str:
        """The dock a robot is held to, "" if none."""
        held = book.held.get(robot_id)
        if held is None or not held.owner.startswith(_OWNER_PREFIX):
            return ""
        return held.owner.removeprefix(_OWNER_PREFIX)


_OWNER_PREFIX = "dock/"


def _owner(dock_id: str) -> str:
    return f"{_OWNER_PREFIX}{dock_id}"
