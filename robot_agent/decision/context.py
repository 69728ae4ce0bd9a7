"""What the decision layer's tools may reach: the robot's view of the world and its effectors.

The ReAct loop reaches perception, memory, planning and action only through its tools, and
the tools reach them only through a `ToolContext`: the facility, a `Percepts` snapshot the
agent refreshes every tick, and small Protocols for what lives elsewhere (the legs, the
plant's BMS, the radio and loudspeaker, the personnel database). Tests fill them with
in-memory fakes; `agent.py` with its Navigator, BmsClient and Zenoh publishers.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol

from robot_agent.decision.thermal_watch import ThermalWatch
from robot_agent.memory.personnel import Person
from robot_agent.perception.pipeline import Sighting
from robot_agent.understanding.fire_stage import FireStage
from robot_agent.understanding.tracks import Track
from shared.facility import Facility
from shared.messages import BmsReply, BmsState, ThermalFrame

XY = tuple[float, float]


@dataclass(frozen=True)
class Incident:
    """What a response is about: the alert that opened it.

    Attributes:
        response_id: the alert id that opened the response (TraceStep.response_id).
        hazard: "fire", "smoke", "thermal" or "intruder" (shared.messages.HAZARDS).
        position: facility-frame (x, y, z) of the hazard at detection, metres.
        opened_at: fleet time of detection, seconds.
        severity: 0..1 as alerted.
        stage: fire stage 1..4 as alerted, 0 where it does not apply.
        summary: the alert's one line.
        track_id: the track (or hot spot) that raised it, "" if none.
    """

    response_id: str
    hazard: str
    position: tuple[float, float, float]
    opened_at: float
    severity: float = 0.0
    stage: int = 0
    summary: str = ""
    track_id: str = ""

    @property
    def xy(self) -> XY:
        return self.position[0], self.position[1]


@dataclass(frozen=True)
class Identity:
    """Who a tracked person is, by the vote of the frames that identified them.

    Attributes:
        person_id: the enrolled person, None for someone the database does not know.
        role: their role, None when unknown.
        authorized: the enrolled person's flag.
        votes: frames that voted for this identity.
        similarity: best cosine similarity seen, 0..1.
    """

    person_id: str | None
    role: str | None
    authorized: bool
    votes: int
    similarity: float = 0.0


@dataclass
class Percepts:
    """The robot's latest view of the world; the agent refreshes it before each `Response.step`.

    Attributes:
        now: fleet time, seconds.
        hour: local hour of day 0..24 (zone access hours are local).
        pose: the robot's (x, y, yaw), metres and radians.
        frame_stamp: fleet time of the RGB-D frame `sightings` come from; -inf before any.
        sightings: that frame's detections, measured (perception.pipeline).
        tracks: confirmed facility-frame tracks of fires, smoke and people.
        fire_stages: fire track id -> its four-stage estimate.
        identities: person track id -> who the track's frames voted they are.
        thermal: the latest thermal frame, None before any.
        checkpoint: the patrol checkpoint the robot stands at, None between checkpoints
            (thermal baselines are kept per checkpoint and view).
        camera_hfov: horizontal field of view of the head camera, radians.
        camera_range_m: farthest a fire or person is made out in the image, metres.
        fleet: the other robots' latest positions, robot id -> (x, y) (from their states).
        lidar_people: where the head lidar sees person-sized things now, all round (the glance's
            live tracks, `decision.glance`): it cannot tell who they are, but it sees those beside
            and behind the robot that the camera does not.
    """

    now: float = 0.0
    hour: float = 12.0
    pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    frame_stamp: float = -math.inf
    sightings: Sequence[Sighting] = ()
    tracks: Sequence[Track] = ()
    fire_stages: Mapping[str, FireStage] = field(default_factory=dict)
    identities: Mapping[str, Identity] = field(default_factory=dict)
    thermal: ThermalFrame | None = None
    checkpoint: str | None = None
    camera_hfov: float = math.radians(72.9)
    camera_range_m: float = 12.0
    fleet: Mapping[str, XY] = field(default_factory=dict)
    lidar_people: Sequence[XY] = ()

    @property
    def xy(self) -> XY:
        return self.pose[0], self.pose[1]


@dataclass(frozen=True)
class MobilityStatus:
    """Where the legs stand with the response's goal.

    Attributes:
        goal: the goal walked to, None when holding.
        remaining_m: walking distance left to it, metres (0 without a goal).
        arrived: within the goal's tolerance (or holding).
        blocked: no route to the goal exists now.
    """

    goal: XY | None
    remaining_m: float
    arrived: bool
    blocked: bool


class Mobility(Protocol):
    """The robot's legs as a response drives them; the agent maps this onto its Navigator.

    While a response holds the robot (after the first call here) its patrol waits.
    """

    def route_lengths(self, goals: Sequence[XY]) -> list[float | None]:
        """Walking distance (m) from where the robot stands to each goal; None where no route.

        Called with up to a few hundred goals (standoff candidates): one search from the robot
        (Dijkstra over the inflated grid) should answer them all.
        """
        ...

    def go_to(self, goal: XY, face: XY | None = None) -> float | None:
        """Walk to `goal`, then turn to face `face`; the route length, None (no goal set) if none."""
        ...

    def face(self, point: XY) -> None:
        """Turn on the spot to look at `point`."""
        ...

    def hold(self) -> None:
        """Stand still where the robot is."""
        ...

    def status(self) -> MobilityStatus:
        ...


class Bms(Protocol):
    """The plant's building-management system (robot_agent.action.actuation.BmsClient)."""

    def request(self, action: str, target: str = "", value: float = 0.0) -> BmsReply:
        """One signed BmsRequest (action in shared.messages.BMS_ACTIONS) and its reply."""
        ...

    def state(self) -> BmsState | None:
        """The latest BmsState heard on `bms/state`, None before any."""
        ...


class Comms(Protocol):
    """The robot's radio and loudspeaker."""

    def alert(self, hazard: str, position: tuple[float, float, float], severity: float, stage: int,
              summary: str) -> str:
        """Raise an Alert to the control center (re-sent until receipted); its alert id."""
        ...

    def notify(self, channel: str, alert_id: str, text: str) -> None:
        """Publish a Notification on `notify/{channel}` (shared.messages.NOTIFY_CHANNELS)."""
        ...

    def speak(self, text: str) -> None:
        """Say `text` through the loudspeaker and publish it as Speech."""
        ...

    def report_intruder(self, alert_id: str, zone: str, position: XY, velocity: XY) -> None:
        """Publish an IntruderSighting: the control center sets up the perimeter from it."""
        ...


class Personnel(Protocol):
    """The personnel database (robot_agent.memory.personnel.PersonnelDatabase)."""

    def get(self, person_id: str) -> Person:
        """The enrolled person; KeyError if not enrolled."""
        ...


@dataclass(frozen=True)
class ToolContext:
    """Everything a tool may reach. The agent builds one; each response adds its incident.

    Attributes:
        robot_id: this robot.
        facility: the plant: zones, equipment, pipes, suppression systems, circuits.
        percepts: the latest view of the world (refreshed in place by the agent).
        mobility: the legs.
        bms: the plant's building-management system.
        comms: alerts, notifications, speech, intruder sightings.
        thermal_watch: thermal baselines and hot-spot trends, None without a thermal camera.
        personnel: the personnel database, None when nobody is enrolled.
        incident: the response's incident (set by `Response`), None outside a response.
    """

    robot_id: str
    facility: Facility
    percepts: Percepts
    mobility: Mobility
    bms: Bms
    comms: Comms
    thermal_watch: ThermalWatch | None = None
    personnel: Personnel | None = None
    incident: Incident | None = None
