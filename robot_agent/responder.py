"""The robot's open responses: the decision layer's ReAct loops, run beside the patrol.

Hybrid safety: the agent raises an alert the moment HazardWatch or ThermalWatch confirms a
hazard, and only then hands it here (`open`): the response never delays the alert. Each
response is a `react.Response` over its own `ToolContext`: the shared `Percepts` (refreshed
every tick by `refresh`), its own view of the legs (`LegsMobility`), its own radio
(`ZenohComms`, whose updated alerts carry its trace), the BMS, the thermal watch and the
personnel database. `step` runs every open response each tick and publishes each new step as
a `TraceStep` on `robot/{id}/trace`; a finished response is dropped.

- One response per hazard: an alert of the same kind near an open response's (a fire's stage
  rising, smoke turning to flame), or a fire alert in the zone an open fire response's
  suppression would flood, adds nothing.
- One driver: the legs follow the open response of the highest priority (fire, then intruder
  or smoke with no flame in sight, then pipe; the earliest first: smoke alone does not take the
  robot from an intruder it is already following, as a false plume on a wall did in trials); the
  others go on reasoning and waiting, and their walks start when their turn comes. The patrol
  waits while any response is open.
- One fire responder per zone (`FireZones`): a fire response opens only on the tick after its
  alert, once every alert of the fleet stamped before it is in; if another robot claimed the
  zone first, it waits for that robot's response and is dropped if that one resolves the fire.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import zenoh

from robot_agent.action.alerts import AlertSender
from robot_agent.action.legs import Legs
from robot_agent.adapters import LegsMobility, ZenohComms, clip
from robot_agent.decision.context import Identity, Incident, Percepts, ToolContext
from robot_agent.decision.fire_zones import FIRE_HAZARDS, FireZones
from robot_agent.decision.hazard_watch import HazardAlert, HazardWatch
from robot_agent.decision.orchestra import ToolOrchestra
from robot_agent.decision.react import Budget, Response, trace_step
from robot_agent.decision.reasoners.base import Reasoner
from robot_agent.perception.pipeline import Sighting
from shared.codec import encode
from shared.keys import Keys
from shared.messages import ThermalFrame
from shared.transport import declare_publisher

log = logging.getLogger(__name__)

PRIORITY = {"fire": 0, "intruder": 1, "smoke": 1, "thermal": 2}
"""Which response drives the legs: lower first (hazards without a protocol come last)."""
SAME_HAZARD_M = {"fire": 10.0, "thermal": 3.0, "intruder": 5.0}
"""An alert this near an open response of its kind is the same hazard."""
DEFER_MAX_S = 300.0
"""A fire response waiting for another robot's is given up after this long."""
TRACE_LINE = 160
"""Characters of a step kept in an updated alert's trace."""


def family(hazard: str) -> str:
    """Fire and smoke are one hazard (one protocol); the others are their own."""
    return "fire" if hazard in FIRE_HAZARDS else hazard


@dataclass
class _Open:
    response: Response
    mobility: LegsMobility

    @property
    def rank(self) -> tuple[int, float, str]:
        inc = self.response.incident
        return PRIORITY.get(inc.hazard, len(PRIORITY)), inc.opened_at, inc.response_id


class Responder:
    """The set of open responses of one robot, and the percepts they read.

    Args:
        robot_id: this robot.
        context: the shared ToolContext (its mobility and comms are replaced per response).
        reasoner: the reasoner every response uses.
        orchestra: the tools.
        legs: the robot's legs.
        session, keys, alerts: the radio (trace steps, notifications, speech, alerts).
        clock: fleet time now.
        fire_zones: the fleet's fire claims.
        budget: each response's limits.
    """

    def __init__(self, robot_id: str, context: ToolContext, reasoner: Reasoner, orchestra: ToolOrchestra,
                 legs: Legs, session: zenoh.Session, keys: Keys, alerts: AlertSender, clock: Callable[[], float],
                 fire_zones: FireZones, budget: Budget | None = None) -> None:
        self.robot_id, self.context, self.reasoner, self.orchestra = robot_id, context, reasoner, orchestra
        self.legs, self.session, self.keys, self.alerts, self.clock = legs, session, keys, alerts, clock
        self.fire_zones = fire_zones
        self.budget = budget or Budget()
        self.open: list[_Open] = []
        self.waiting: list[Incident] = []
        """Fire incidents waiting for their zone's owner (or for the next tick)."""
        self._trace_pub = declare_publisher(session, keys.trace(robot_id))

    @property
    def percepts(self) -> Percepts:
        return self.context.percepts

    # ------------------------------------------------------------ percepts

    def refresh(self, now: float, hour: float, pose: tuple[float, float, float], checkpoint: str | None,
                thermal: ThermalFrame | None, fleet: dict[str, tuple[float, float]], watch: HazardWatch | None,
                frame: tuple[float, list[Sighting]] | None = None,
                lidar_people: Sequence[tuple[float, float]] = ()) -> None:
        """Bring the percepts up to this tick: pose, time, the thermal frame, the other robots'
        positions, the person-sized things the lidar sees, and when a frame was looked at, its
        sightings with the watch's tracks, fire stages and identities."""
        p = self.percepts
        p.now, p.hour, p.pose, p.checkpoint, p.thermal, p.fleet = now, hour, pose, checkpoint, thermal, fleet
        p.lidar_people = list(lidar_people)
        if frame is not None:
            p.frame_stamp, p.sightings = frame[0], list(frame[1])
        if watch is not None:
            p.tracks = watch.tracker.tracks()
            p.fire_stages = dict(watch.fire_stages)
            p.identities = {tid: Identity(m.person_id, m.role, m.authorized, votes, m.similarity)
                            for tid, (m, votes) in watch.identities().items()}

    # ------------------------------------------------------------ opening

    def open_for(self, alert: HazardAlert, alert_id: str, now: float) -> None:
        """A hazard was just alerted as `alert_id`: respond to it, unless a response to it is open."""
        kind = family(alert.hazard)
        near = SAME_HAZARD_M.get(kind, 0.0)
        flooded = self.fire_zones.zone_of(alert.position[:2]) if kind == "fire" else None
        for inc in [o.response.incident for o in self.open] + self.waiting:
            same_track = bool(alert.track_id) and alert.track_id == inc.track_id
            same_zone = flooded is not None and self.fire_zones.zone_of(inc.xy) == flooded
            if family(inc.hazard) == kind and (same_track or same_zone or math.dist(alert.position[:2], inc.xy) <= near):
                return
        incident = Incident(alert_id, alert.hazard, alert.position, now, alert.severity, alert.stage,
                            alert.summary, alert.track_id)
        if kind == "fire":
            self.waiting.append(incident)  # opened next tick, once the fleet's claims of this tick are in
        else:
            self._start(incident)

    def _start(self, incident: Incident) -> None:
        mobility = LegsMobility(self.legs, lambda: self.percepts.pose)
        holder: list[Response] = []
        comms = ZenohComms(self.session, self.keys, self.robot_id, self.alerts, self.clock,
                           lambda: _trace_lines(holder[0]) if holder else [])
        response = Response(incident, self.reasoner, self.orchestra,
                            replace(self.context, mobility=mobility, comms=comms), self.budget)
        holder.append(response)
        self.open.append(_Open(response, mobility))
        log.info("responding to %s (%s at (%.1f, %.1f)) with the %s reasoner", incident.response_id,
                 incident.hazard, incident.xy[0], incident.xy[1], self.reasoner.name)

    def _admit_waiting(self, now: float) -> None:
        """Open the fire responses whose zone is this robot's (or nobody's); drop those another resolved."""
        still = []
        for inc in self.waiting:
            zone = self.fire_zones.zone_of(inc.xy)
            owner = self.fire_zones.owner(zone.id) if zone is not None else None
            if zone is not None and self.fire_zones.resolved_since(zone.id, inc.opened_at):
                log.info("dropping %s: another robot resolved the fire in %s", inc.response_id, zone.id)
            elif now - inc.opened_at > DEFER_MAX_S:
                log.info("dropping %s: waited %.0f s for %s's response", inc.response_id, DEFER_MAX_S,
                         owner.robot_id if owner else "another robot")
            elif now <= inc.opened_at or (owner is not None and owner.robot_id != self.robot_id):
                still.append(inc)
            else:
                self._start(inc)
        self.waiting = still

    # ------------------------------------------------------------ the loop

    def step(self, now: float) -> None:
        """Run every open response's steps due now and publish them; drop the finished ones."""
        self._admit_waiting(now)
        for o in list(self.open):
            r = o.response
            for s in r.step(now):
                log.info("%s step %d: %s -> %s %s: %s", r.incident.response_id, s.index, s.thought, s.tool or "done",
                         json.dumps(dict(s.arguments), default=repr), clip(s.observation, 200))
                self._trace_pub.put(encode(trace_step(s, self.robot_id, r.incident.response_id)))
            if r.done:
                log.info("response %s over: %s", r.incident.response_id, r.outcome)
                self.open.remove(o)

    def driver(self) -> LegsMobility | None:
        """The legs of the open response that drives them now, None with none open."""
        return min(self.open, key=lambda o: o.rank).mobility if self.open else None

    @property
    def busy(self) -> bool:
        """A response holds the robot: the patrol waits."""
        return bool(self.open)

    def close(self) -> None:
        self._trace_pub.undeclare()


def _trace_lines(response: Response) -> list[str]:
    """The response's steps as an alert's trace lines, the first ones (Alert.trace holds 64)."""
    return [clip(f"{s.index}: {s.thought} -> {s.tool or s.observation}", TRACE_LINE) for s in response.steps[:64]]
