"""The decision layer's Protocols (robot_agent.decision.context) over the agent's own parts.

- `LegsMobility`: one response's view of the shared legs (`Mobility`). Its calls set the
  response's intent; nothing moves until the agent lets that response drive. Route lengths
  come from one Dijkstra search from the robot for every candidate goal.
- `ZenohComms`: alerts through the `AlertSender` (re-sent until receipted), `Notification` on
  `notify/{channel}`, `Speech` on `robot/{id}/speech`, `IntruderSighting` on
  `robot/{id}/intruder` (`Comms`).
- `NoBms`: the plant's BMS for a robot started without `--bms-keys`: every request is refused
  with the reason, which the reasoner reads like any refusal and works around.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence

import zenoh

from robot_agent.action.alerts import AlertSender
from robot_agent.action.legs import Intent, Legs
from robot_agent.decision.context import MobilityStatus
from shared.keys import Keys
from shared.messages import MAX_TEXT, BmsReply, BmsState, IntruderSighting, Notification, Speech
from shared.transport import put

log = logging.getLogger(__name__)

XY = tuple[float, float]
Pose = tuple[float, float, float]
MAX_SPEECH = 512
"""Speech.text's limit."""


def clip(text: str, limit: int = MAX_TEXT) -> str:
    return text if len(text) <= limit else text[:limit - 3] + "..."


class LegsMobility:
    """One response's `Mobility`: what it wants of the legs, and how its own walk goes.

    Args:
        legs: the robot's legs.
        pose: the robot's pose now.
    """

    def __init__(self, legs: Legs, pose: Callable[[], Pose]) -> None:
        self.legs = legs
        self._pose = pose
        self.intent = Intent.hold()
        """A new response holds the robot where it stands until it says otherwise."""

    def route_lengths(self, goals: Sequence[XY]) -> list[float | None]:
        return self.legs.route_lengths(self._pose()[:2], goals)

    def go_to(self, goal: XY, face: XY | None = None) -> float | None:
        route = self.route_lengths([goal])[0]
        if route is None:
            return None
        self.intent = Intent(goal=(float(goal[0]), float(goal[1])), face=face, remaining_m=route)
        return route

    def face(self, point: XY) -> None:
        self.intent = Intent(face=(float(point[0]), float(point[1])))

    def hold(self) -> None:
        self.intent = Intent.hold()

    def status(self) -> MobilityStatus:
        i = self.intent
        return MobilityStatus(goal=i.goal, remaining_m=i.remaining_m, arrived=i.arrived, blocked=i.blocked)


class ZenohComms:
    """One response's radio and loudspeaker (`Comms`).

    Args:
        session: the agent's zenoh session.
        keys: the site's keys.
        robot_id: this robot.
        alerts: the robot's alert sender.
        clock: fleet time now (the tick's stamp).
        trace: the response's trace so far, one line per step (an updated alert carries it).
    """

    def __init__(self, session: zenoh.Session, keys: Keys, robot_id: str, alerts: AlertSender,
                 clock: Callable[[], float], trace: Callable[[], list[str]]) -> None:
        self.session, self.keys, self.robot_id, self.alerts = session, keys, robot_id, alerts
        self._clock, self._trace = clock, trace

    def alert(self, hazard: str, position: tuple[float, float, float], severity: float, stage: int,
              summary: str) -> str:
        return self.alerts.raise_alert(hazard, position, stamp=self._clock(), severity=severity, stage=stage,
                                       summary=clip(summary, 512), trace=self._trace())

    def notify(self, channel: str, alert_id: str, text: str) -> None:
        log.info("notifying %s about %s: %s", channel, alert_id, text)
        put(self.session, self.keys.notify(channel), Notification(
            robot_id=self.robot_id, channel=channel, alert_id=alert_id, stamp=self._clock(), text=clip(text)))

    def speak(self, text: str) -> None:
        log.info("says: %s", text)
        put(self.session, self.keys.speech(self.robot_id),
            Speech(robot_id=self.robot_id, stamp=self._clock(), text=clip(text, MAX_SPEECH)))

    def report_intruder(self, alert_id: str, zone: str, position: XY, velocity: XY) -> None:
        put(self.session, self.keys.intruder(self.robot_id), IntruderSighting(
            robot_id=self.robot_id, alert_id=alert_id, zone=zone, stamp=self._clock(),
            position=(float(position[0]), float(position[1])), velocity=(float(velocity[0]), float(velocity[1]))))


class NoBms:
    """The BMS of a robot without a BMS key: it refuses every request, saying why."""

    def __init__(self, clock: Callable[[], float]) -> None:
        self._clock = clock

    def request(self, action: str, target: str = "", value: float = 0.0) -> BmsReply:
        return BmsReply(request_id="none", ok=False, stamp=max(self._clock(), 0.0),
                        error="this robot has no BMS key (--bms-keys): it cannot act on the plant")

    def state(self) -> BmsState | None:
        return None
