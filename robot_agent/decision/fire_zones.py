"""Which zones are closed to this robot because another robot's fire response may discharge there.

A suppression system floods its whole zone, and a robot inside it at discharge is in harm's
way, however well the responding robot itself keeps clear. So the fleet keeps one rule, read
from messages every robot hears anyway:

- a fire or smoke `Alert` in a zone that has a suppression system *claims* the zone for the
  robot that raised it; the zone's *owner* is the robot of its earliest live claim (ties: the
  lower robot id), and only the owner responds to fires there;
- the zone is *closed* to every other robot: it walks out, routes around it and skips its
  checkpoints;
- a claim ends when its robot's response ends (its done `TraceStep`, which also ends the
  robot's other claims in that zone made before it) or `keep_out_s` after its alert (a robot
  that went silent); then the zone reopens, or passes to the next claim.

Claims and ends are taken in only once stamped before the tick being handled (`take_in`), so
under --sync the rule sees the same messages whatever the scheduling; two robots alerting in
the same tick are ordered by their ids one tick later.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

from shared.facility import Facility, Zone
from shared.messages import Alert, TraceStep

FIRE_HAZARDS = ("fire", "smoke")
KEEP_OUT_S = 900.0
"""A claim not ended by its response lapses this long after its alert (the ReAct budget's duration)."""


@dataclass(frozen=True)
class Claim:
    """A fire or smoke alert's hold on its zone."""

    alert_id: str
    robot_id: str
    zone: str
    stamp: float


@dataclass(frozen=True)
class Ended:
    """A robot's fire response that ended: its claims in the zone made up to then end too."""

    robot_id: str
    zone: str
    stamp: float
    outcome: str


class FireZones:
    """The fleet's fire claims on zones, as this robot has heard them.

    Args:
        facility: the plant (zones and their suppression systems).
        robot_id: this robot.
        lockstep: --sync: messages stamped at the tick being handled or later wait for the next.
        keep_out_s: see KEEP_OUT_S.
    """

    def __init__(self, facility: Facility, robot_id: str, lockstep: bool, keep_out_s: float = KEEP_OUT_S) -> None:
        self.facility, self.robot_id, self.lockstep, self.keep_out_s = facility, robot_id, lockstep, keep_out_s
        self._suppressed = {s.zone for s in facility.suppression}
        self._lock = threading.Lock()
        self._heard: list[Alert | TraceStep] = []
        self._claims: dict[str, Claim] = {}
        self._responses: dict[str, str] = {}
        """Alert id -> the zone of the claim it made (to place a response's end)."""
        self._over: set[str] = set()
        self.ended: list[Ended] = []

    def zone_of(self, xy: tuple[float, float]) -> Zone | None:
        """The zone at a point if a suppression system covers it (a discharge can flood it), else None."""
        zone = self.facility.zone_at(*xy)
        return zone if zone is not None and zone.id in self._suppressed else None

    def hear(self, msg: Alert | TraceStep) -> None:
        """A fire alert or a response's final trace step from the wire (any thread)."""
        if isinstance(msg, Alert) and msg.hazard not in FIRE_HAZARDS:
            return
        if isinstance(msg, TraceStep) and not msg.done:
            return
        with self._lock:
            self._heard.append(msg)

    def take_in(self, now: float) -> None:
        """Fold in what was heard, stamped before `now` under lockstep (all of it otherwise)."""
        with self._lock:
            due = [m for m in self._heard if not (self.lockstep and m.stamp >= now)]
            self._heard = [m for m in self._heard if self.lockstep and m.stamp >= now]
        for msg in sorted(due, key=lambda m: (m.stamp, m.robot_id, isinstance(m, TraceStep))):
            if isinstance(msg, Alert):
                self._claim(msg)
            else:
                self._end(msg)
        self._claims = {k: c for k, c in self._claims.items() if now - c.stamp <= self.keep_out_s}

    def _claim(self, alert: Alert) -> None:
        zone = self.zone_of((alert.position[0], alert.position[1]))
        if zone is None or alert.alert_id in self._responses:
            return
        self._responses[alert.alert_id] = zone.id
        if not any(e.robot_id == alert.robot_id and e.zone == zone.id and e.stamp >= alert.stamp for e in self.ended):
            self._claims[alert.alert_id] = Claim(alert.alert_id, alert.robot_id, zone.id, alert.stamp)

    def _end(self, step: TraceStep) -> None:
        zone = self._responses.get(step.response_id)
        if zone is None or step.response_id in self._over:
            return
        self._over.add(step.response_id)
        self.ended.append(Ended(step.robot_id, zone, step.stamp, step.observation))
        self._claims = {k: c for k, c in self._claims.items()
                        if not (c.robot_id == step.robot_id and c.zone == zone and c.stamp <= step.stamp)}

    def owner(self, zone_id: str) -> Claim | None:
        """The zone's earliest live claim (ties: the lower robot id), None if unclaimed."""
        claims = [c for c in self._claims.values() if c.zone == zone_id]
        return min(claims, key=lambda c: (c.stamp, c.robot_id, c.alert_id), default=None)

    def closed(self) -> list[Zone]:
        """The zones another robot owns: this robot keeps out of them."""
        owners = {c.zone for c in self._claims.values()}
        return [z for z in self.facility.zones
                if z.id in owners and (claim := self.owner(z.id)) is not None and claim.robot_id != self.robot_id]

    def resolved_since(self, zone_id: str, stamp: float) -> bool:
        """Another robot's fire response in the zone ended 'resolved' at or after `stamp`."""
        return any(e.zone == zone_id and e.robot_id != self.robot_id and e.outcome == "resolved" and e.stamp >= stamp
                   for e in self.ended)
