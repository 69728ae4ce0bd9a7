"""Intruder perimeters: robots' sightings become guard goals at the zone's exits.

Robots tracking an intruder publish `IntruderSighting`s on `robot/{id}/intruder`. Sightings
of one zone, from any robot, feed one Kalman track (`perimeter.IntruderTrack`). On each tick
with new sightings the zone's `PerimeterPlanner` places guard points outside its doorways,
nearest the predicted intruder first, and assigns the available robots by walking distance;
the book sends each guard a "perimeter" `GoalTask` facing its doorway. Robots that reported
the intruder recently keep tracking it and are never made guards. The perimeter is released
when the zone has had no sighting for `lost_after` seconds or its incident is resolved.
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field

import zenoh

from control_center.goals import AVAILABLE_MODES, GoalBook, GoalRequest
from control_center.inbox import Inbox
from control_center.perimeter import IntruderTrack, PerimeterPlanner
from control_center.snapshot import IntruderView
from control_center.store import AlertStore
from shared.codec import WireError
from shared.facility import Facility
from shared.keys import Keys
from shared.messages import IntruderSighting, RobotState
from shared.transport import DropCounter, typed_handler

log = logging.getLogger(__name__)

LOST_AFTER = 15.0
"""Fleet seconds without a sighting of a zone after which its perimeter is released."""
HORIZON = 5.0
"""Seconds ahead the track is predicted to order the exits (and the map draws its path)."""
TRAIL_POINTS = 120
"""Fused positions the map's trail keeps per intruder (one per tick with a sighting)."""


@dataclass
class _Perimeter:
    planner: PerimeterPlanner
    track: IntruderTrack = field(default_factory=IntruderTrack)
    last_sighting: float = 0.0
    alert_id: str = ""
    reporters: dict[str, float] = field(default_factory=dict)
    """robot id -> stamp of its latest sighting of this zone."""
    trail: deque[tuple[float, float]] = field(default_factory=lambda: deque(maxlen=TRAIL_POINTS))


class PerimeterService:
    """Keeps one perimeter per zone with an intruder in it.

    Args:
        facility: the plant (its zones and walls).
        keys: the site's keys.
        store: where the sightings' alerts and their incidents are.
        lost_after: see LOST_AFTER.
        lockstep: sync mode (see `control_center.inbox`).
    """

    def __init__(self, facility: Facility, keys: Keys, store: AlertStore, *,
                 lost_after: float = LOST_AFTER, lockstep: bool = False) -> None:
        self.facility, self.keys, self.store, self.lost_after = facility, keys, store, lost_after
        self._zones = {z.id: z for z in facility.zones}
        self._planners: dict[str, PerimeterPlanner] = {}
        self._active: dict[str, _Perimeter] = {}
        self.drops = DropCounter()
        self._inbox: Inbox[IntruderSighting] = Inbox(lockstep=lockstep)
        self._subscriber: zenoh.Subscriber | None = None

    def attach(self, session: zenoh.Session) -> None:
        """Subscribe to `robot/*/intruder` (undeclared by `close`)."""
        self._subscriber = session.declare_subscriber(
            self.keys.intruder("*"), typed_handler(IntruderSighting, self.on_sighting, self.drops))

    def on_sighting(self, key: str, s: IntruderSighting) -> None:
        """Enqueue a sighting that arrived on `key` (thread-safe); unknown zones are dropped."""
        if self.keys.robot_of(key) != s.robot_id:
            self.drops.drop(key, WireError(f"robot_id {s.robot_id!r} does not match the key"))
        elif s.zone not in self._zones:
            self.drops.drop(key, WireError(f"no zone {s.zone!r} in facility {self.facility.name}"))
        else:
            self._inbox.put(s)

    @property
    def zones(self) -> list[str]:
        """Zones with an active perimeter, sorted."""
        return sorted(self._active)

    def track(self, zone: str) -> IntruderTrack | None:
        """The fused track of a zone's intruder, None without an active perimeter."""
        p = self._active.get(zone)
        return p.track if p else None

    def views(self) -> tuple[IntruderView, ...]:
        """The tracked intruders for the map: each one's trail and predicted path."""
        ahead = range(1, int(HORIZON) + 1)
        return tuple(IntruderView(zone, tuple(p.trail), tuple(_rounded(p.track.predict(t)) for t in ahead))
                     for zone, p in sorted(self._active.items()) if p.trail)

    def step(self, now: float, robots: Mapping[str, RobotState], book: GoalBook) -> None:
        """Take in sightings, release lost perimeters, re-plan the zones that had news."""
        fresh: set[str] = set()
        for s in self._inbox.drain(now):
            p = self._active.get(s.zone)
            if p is None:
                p = self._active[s.zone] = _Perimeter(self._planner(s.zone))
                p.planner.assignment = {}  # a new intruder: nobody stands anywhere yet
                log.info("intruder in %s (alert %s, robot %s): perimeter", s.zone, s.alert_id, s.robot_id)
            if p.track.stamp is None or s.stamp >= p.track.stamp:
                p.track.update(s.stamp, *s.position)
            p.last_sighting = max(p.last_sighting, s.stamp)
            p.alert_id = s.alert_id
            p.reporters[s.robot_id] = max(p.reporters.get(s.robot_id, 0.0), s.stamp)
            fresh.add(s.zone)
        for zone in fresh:
            track = self._active[zone].track
            self._active[zone].trail.append(_rounded(track.position))
        for zone in sorted(self._active):
            p = self._active[zone]
            incident = self.store.incident_of_alert(p.alert_id)
            incident_id = incident.incident_id if incident else ""
            resolved = incident is not None and incident.status == "resolved"
            if resolved or now - p.last_sighting > self.lost_after:
                reason = "incident resolved" if resolved else f"no sighting for {now - p.last_sighting:.0f} s"
                for r in book.owned_by(_owner(zone)):
                    book.release(r, now, reason)
                del self._active[zone]
                log.info("perimeter of %s released: %s", zone, reason)
            elif zone in fresh:
                self._plan(zone, p, incident_id, now, robots, book)

    def _plan(self, zone: str, p: _Perimeter, incident_id: str, now: float,
              robots: Mapping[str, RobotState], book: GoalBook) -> None:
        owner = _owner(zone)
        mine = set(book.owned_by(owner))
        trackers = {r for r, t in p.reporters.items() if now - t <= self.lost_after}
        candidates = {r: (s.pose.x, s.pose.y) for r, s in sorted(robots.items())
                      if r not in trackers and book.available(r, owner)
                      and (r in mine or s.mode in AVAILABLE_MODES)}
        plan = p.planner.plan(p.track, candidates, HORIZON)
        for r in sorted(mine - set(plan)):
            book.release(r, now, "not needed at the perimeter")
        for r, point in sorted(plan.items()):
            door = p.planner.openings[p.planner.points.index(point)].centre
            book.hold(r, owner, GoalRequest("perimeter", point, door, incident_id), now)

    def _planner(self, zone: str) -> PerimeterPlanner:
        # Built once per zone: its Dijkstra fields from the guard points outlive one intruder.
        if zone not in self._planners:
            self._planners[zone] = PerimeterPlanner(self._zones[zone], self.facility)
        return self._planners[zone]

    def close(self) -> None:
        """Undeclare the subscriber."""
        if self._subscriber is not None:
            self._subscriber.undeclare()
            self._subscriber = None


def _owner(zone: str) -> str:
    return f"perimeter/{zone}"


def _rounded(xy: tuple[float, float]) -> tuple[float, float]:
    return round(xy[0], 2), round(xy[1], 2)
