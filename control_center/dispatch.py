"""Dispatch: an incident that calls for backup gets the robots with the shortest walk to it.

`backups_needed` is the rule (docs/PROTOCOL.md, *Goals*): a fire at stage 3-4 wants two
robots, a fire at stage 2 (or unstaged with severity >= 0.5) or a thermal hot spot with
severity >= 0.7 one. Each filed alert may raise its incident's need, never lower it. Backups
are chosen by walking distance to the hazard on the geodesic grid, not straight distance:
one Dijkstra from the hazard gives every robot's path length, and its predecessors lead each
chosen robot's own path to a standoff point short of the hazard. A backup is released when
its hold time ends, the incident is resolved, or a robot that alerted the incident reports
its response done (a `TraceStep` with `done`).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping

import numpy as np
import zenoh

from control_center.geodesic import GeodesicMap, geodesic_map
from control_center.goals import AVAILABLE_MODES, GoalBook, GoalRequest
from control_center.inbox import Inbox
from control_center.store import AlertStore
from shared.codec import WireError
from shared.facility import Facility
from shared.keys import Keys
from shared.messages import Alert, RobotState, TraceStep
from shared.transport import DropCounter, typed_handler

log = logging.getLogger(__name__)

DISPATCH_HOLD = 300.0
"""Fleet seconds a backup holds its post before it resumes patrol (the GoalTask's `until`)."""
STANDOFF = 4.0
"""Metres of walking short of the hazard where a backup stops."""
MAX_FIELDS = 8
"""Dijkstra fields kept for incidents still waiting for a robot (0.7 MiB each on the default
plant; a storm of fires opened one per incident); past it the oldest goes, computed again
if needed."""


def backups_needed(hazard: str, stage: int, severity: float) -> int:
    """How many backup robots an alert of this hazard, stage and severity calls for."""
    if hazard == "fire":
        if stage >= 3:
            return 2
        return int(stage == 2 or (stage == 0 and severity >= 0.5))
    return int(hazard == "thermal" and severity >= 0.7)


class Dispatcher:
    """Sends and releases backup robots.

    Args:
        facility: the plant, for walking distances.
        keys: the site's keys.
        store: the incidents and their alerts.
        hold: see DISPATCH_HOLD.
        standoff: see STANDOFF.
        lockstep: sync mode (see `control_center.inbox`).
    """

    def __init__(self, facility: Facility, keys: Keys, store: AlertStore, *, hold: float = DISPATCH_HOLD,
                 standoff: float = STANDOFF, lockstep: bool = False) -> None:
        self.keys, self.store, self.hold, self.standoff = keys, store, hold, standoff
        self.geodesic: GeodesicMap = geodesic_map(facility)
        self.drops = DropCounter()
        self._needs: dict[str, int] = {}
        """incident id -> backups it calls for, while its call stands."""
        self._fields: dict[str, tuple[tuple[float, float], np.ndarray, np.ndarray]] = {}
        """incident id -> (hazard position, its Dijkstra field): kept while no robot is free."""
        self._done: Inbox[TraceStep] = Inbox(lockstep=lockstep)
        self._subscriber: zenoh.Subscriber | None = None

    def attach(self, session: zenoh.Session) -> None:
        """Subscribe to `robot/*/trace` for responses that end (undeclared by `close`)."""
        self._subscriber = session.declare_subscriber(
            self.keys.trace("*"), typed_handler(TraceStep, self.on_trace, self.drops))

    def on_trace(self, key: str, step: TraceStep) -> None:
        """Enqueue a robot's final trace step (thread-safe); other steps are not needed here."""
        if self.keys.robot_of(key) != step.robot_id:
            self.drops.drop(key, WireError(f"robot_id {step.robot_id!r} does not match the key"))
        elif step.done:
            self._done.put(step)

    def step(self, now: float, filed: list[tuple[Alert, str]], robots: Mapping[str, RobotState],
             book: GoalBook) -> None:
        """Raise needs from the alerts filed this tick, release what ended, dispatch what is missing."""
        done = {s.response_id for s in self._done.drain(now)}
        for alert, incident_id in filed:
            need = backups_needed(alert.hazard, alert.stage, alert.severity)
            if need > self._needs.get(incident_id, 0):
                self._needs[incident_id] = need
        for incident_id in sorted(self._needs):
            owner = f"dispatch/{incident_id}"
            reason = self._ended(incident_id, done, book.owned_by(owner), book, now)
            if reason:
                for r in book.owned_by(owner):
                    book.release(r, now, reason)
                del self._needs[incident_id]
                self._fields.pop(incident_id, None)
                continue
            missing = self._needs[incident_id] - len(book.owned_by(owner))
            if missing > 0:
                self._dispatch(incident_id, owner, missing, now, robots, book)

    def _ended(self, incident_id: str, done: set[str], held: list[str], book: GoalBook, now: float) -> str:
        """Why an incident's call is over, "" while it stands."""
        inc = self.store.incident(incident_id)
        if inc is None or inc.status == "resolved":
            return "incident resolved"
        if done & set(self.store.alert_ids(incident_id)):
            return "response done"
        if any(now >= book.task(r).until for r in held):  # type: ignore[union-attr]
            return "hold time over"
        if not held and now - inc.last_alert >= self.hold:  # nobody was free for it, and no news since
            return "call expired"
        return ""

    def _dispatch(self, incident_id: str, owner: str, missing: int, now: float,
                  robots: Mapping[str, RobotState], book: GoalBook) -> None:
        inc = self.store.incident(incident_id)
        assert inc is not None  # _ended checked it
        hazard = (float(inc.position[0]), float(inc.position[1]))
        cached = self._fields.get(incident_id)
        if cached is None or cached[0] != hazard:
            self._fields.pop(incident_id, None)
            cached = self._fields[incident_id] = (hazard, *self.geodesic.field(hazard))
            while len(self._fields) > MAX_FIELDS:
                del self._fields[next(iter(self._fields))]
        _, dist, pred = cached
        alerters, costs = set(self.store.robots(incident_id)), []
        for r, s in sorted(robots.items()):
            if r in alerters or not book.available(r, owner) or r in book.owned_by(owner):
                continue
            if s.mode not in AVAILABLE_MODES:
                continue
            cell = self.geodesic.cell_of((s.pose.x, s.pose.y))
            if math.isfinite(dist[cell]):
                costs.append((float(dist[cell]), r, cell))
        for cost, r, cell in sorted(costs)[:missing]:
            goal = self.geodesic.centre_of(self._standoff_cell(cell, dist, pred))
            log.info("incident %s: %s dispatched, %.1f m to walk", incident_id, r, cost)
            book.hold(r, owner, GoalRequest("dispatch", goal, hazard, incident_id, now + self.hold), now)

    def _standoff_cell(self, cell: int, dist: np.ndarray, pred: np.ndarray) -> int:
        # Predecessors from the hazard's Dijkstra lead back towards the hazard: follow them
        # until the rest of the walk is no longer than the standoff.
        while dist[cell] > self.standoff and pred[cell] >= 0:
            cell = int(pred[cell])
        return cell

    def close(self) -> None:
        """Undeclare the subscriber."""
        if self._subscriber is not None:
            self._subscriber.undeclare()
            self._subscriber = None
