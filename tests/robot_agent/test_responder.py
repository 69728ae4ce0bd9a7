"""Responder: the agent's open responses on a real Zenoh session, over an in-memory plant.

The plant (tests/robot_agent/decision/fakes.py) plays the hazards, the BMS and the percepts;
the responder's own parts are real: its legs over the navigation stack, its alerts through an
AlertSender, its trace steps, notifications, speech and intruder sightings on the wire.
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import pytest
import zenoh

from robot_agent.action.alerts import AlertSender
from robot_agent.action.legs import Legs
from robot_agent.decision.context import Identity, Incident
from robot_agent.decision.fire_zones import FireZones
from robot_agent.decision.hazard_watch import HazardAlert
from robot_agent.decision.orchestra import default_orchestra
from robot_agent.decision.reasoners.base import Call, Decision, Finish, Step, Wait
from robot_agent.decision.reasoners.planner import PlannerReasoner
from robot_agent.planning.mppi import MPPI, MPPIConfig
from robot_agent.planning.navigator import Navigator
from robot_agent.planning.obstacle_layer import ObstacleLayer
from robot_agent.planning.occupancy import OccupancyGrid
from robot_agent.responder import Responder
from shared.codec import decode
from shared.facility import load_facility
from shared.keys import Keys
from shared.messages import Alert, IntruderSighting, Notification, Speech, TraceStep
from shared.transport import TransportConfig, open_session
from tests.robot_agent.decision.fakes import FakePlant, actions, pipe_scene
from tests.support.procs import endpoint, free_port

FACILITY = load_facility("default")
KEYS = Keys("responder_test")
TIMEOUT = 30.0
"""Generous wall-clock bound on waiting for our own messages to come back; never asserted."""


@pytest.fixture(scope="module")
def session() -> Iterator[zenoh.Session]:
    with open_session(TransportConfig(mode="peer", listen=(endpoint(free_port()),))) as s:
        yield s


class Wire:
    """Everything the site hears, decoded, in arrival order."""

    def __init__(self, session: zenoh.Session) -> None:
        self.heard: list[object] = []
        self._lock = threading.Lock()
        self._sub = session.declare_subscriber(f"{KEYS.prefix}/**", self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        with self._lock:
            self.heard.append(decode(sample.payload.to_bytes()))

    def of(self, kind: type) -> list:
        with self._lock:
            return [m for m in self.heard if isinstance(m, kind)]

    def wait(self, condition: Callable[[], bool]) -> None:
        deadline = time.monotonic() + TIMEOUT
        while not condition():
            assert time.monotonic() < deadline, "the messages never came back"
            time.sleep(0.02)

    def close(self) -> None:
        self._sub.undeclare()


@pytest.fixture()
def wire(session: zenoh.Session) -> Iterator[Wire]:
    w = Wire(session)
    yield w
    w.close()


class Scripted:
    """A fake model playing a fixed list of decisions."""

    name = "scripted"

    def __init__(self, decisions: list[Decision]) -> None:
        self.decisions = list(decisions)

    def decide(self, incident: Incident, steps: Sequence[Step], now: float) -> Decision:
        return self.decisions.pop(0) if self.decisions else Finish("nothing left", "resolved")


def _responder(session: zenoh.Session, plant: FakePlant, tmp_path: Path, reasoner=None,
               zones: FireZones | None = None) -> Responder:
    static = OccupancyGrid.from_polygons(*FACILITY.bounds, FACILITY.obstacle_footprints(), 0.1)
    legs = Legs(Navigator(ObstacleLayer(static, 0.45), MPPI(MPPIConfig(seed=0))))
    alerts = AlertSender(session, KEYS, "g1_0", state_dir=tmp_path / "state")
    return Responder("g1_0", plant.context(), reasoner or PlannerReasoner(), default_orchestra(), legs, session,
                     KEYS, alerts, lambda: plant.percepts.now, zones or FireZones(FACILITY, "g1_0", lockstep=True))


def _hazard(hazard: str, xy: tuple[float, float], track: str = "", z: float = 0.6) -> HazardAlert:
    return HazardAlert(hazard, (*xy, z), 0.5, 2 if hazard == "fire" else 0, f"{hazard} here", track)


def _run(responder: Responder, plant: FakePlant, seconds: float, dt: float = 1.0) -> None:
    end = plant.percepts.now + seconds
    while plant.percepts.now < end and (responder.open or responder.waiting):
        responder.step(plant.percepts.now)
        plant.advance(dt)


def test_a_pipe_response_runs_to_the_end_and_every_step_goes_out_as_a_trace(
        session: zenoh.Session, wire: Wire, tmp_path: Path) -> None:
    plant, inc = pipe_scene(FACILITY, tmp_path, "valve_oil_01")
    responder = _responder(session, plant, tmp_path)
    alert = _hazard("thermal", inc.xy, "hotspot-0", z=inc.position[2])
    responder.open_for(alert, "g1_0-7", plant.percepts.now)
    responder.open_for(_hazard("thermal", (inc.xy[0] + 1.0, inc.xy[1])), "g1_0-8", plant.percepts.now)
    assert len(responder.open) == 1  # the same hot spot alerted again is the same response
    assert responder.busy and responder.driver() is responder.open[0].mobility
    _run(responder, plant, 900)
    assert not responder.open and not responder.busy
    assert actions(plant) == [("valve_reset", "valve_oil_01")]
    wire.wait(lambda: any(s.done for s in wire.of(TraceStep)))
    steps = wire.of(TraceStep)
    assert [s.step for s in steps] == list(range(len(steps)))
    assert {s.response_id for s in steps} == {"g1_0-7"} and {s.robot_id for s in steps} == {"g1_0"}
    assert steps[-1].done and steps[-1].observation == "resolved" and steps[0].tool == "actuation_locomotion"
    assert json.loads(steps[0].arguments) == {"action": "hold"}
    operators = [n for n in wire.of(Notification) if n.channel == "operators"]
    assert operators and operators[0].alert_id == "g1_0-7" and "back to normal" in operators[0].text
    responder.close()


def test_comms_reach_the_wire_and_an_updated_alert_carries_the_trace(
        session: zenoh.Session, wire: Wire, tmp_path: Path) -> None:
    plant = FakePlant(FACILITY, (26.0, 35.0, 0.0), now=300.0)
    responder = _responder(session, plant, tmp_path, Scripted([
        Call("challenge", "actuation_speaker", {"text": "Stay where you are."}),
        Call("call security", "actuation_alert", {"to": "security", "text": "Intruder in the quality lab."}),
        Call("update", "actuation_alert", {"to": "control_center", "text": "Challenged them.", "stage": 0}),
        Finish("done", "handed_over"),
    ]))
    responder.open_for(_hazard("intruder", (33.0, 35.0), "person-1", z=0.9), "g1_0-3", 300.0)
    _run(responder, plant, 10)
    wire.wait(lambda: wire.of(Speech) and wire.of(Notification) and wire.of(Alert))
    (speech,) = wire.of(Speech)
    assert speech.text == "Stay where you are." and speech.robot_id == "g1_0" and speech.stamp == 300.0
    (security,) = wire.of(Notification)
    assert (security.channel, security.alert_id, security.text) == ("security", "g1_0-3", "Intruder in the quality lab.")
    update = wire.of(Alert)[0]
    assert update.hazard == "intruder" and update.summary == "Challenged them."
    assert update.trace[:2] == ["0: challenge -> actuation_speaker", "1: call security -> actuation_alert"]
    responder.close()


def test_an_intruder_sighting_names_the_zone_for_the_perimeter(
        session: zenoh.Session, wire: Wire, tmp_path: Path) -> None:
    from tests.robot_agent.decision.fakes import FakePerson
    plant = FakePlant(FACILITY, (30.0, 35.0, 0.0), now=300.0, hour=23.0).with_person(
        FakePerson([(36.0, 36.0), (37.0, 36.0)], speed=0.2, identity=Identity(None, None, False, 4, 0.3)))
    responder = _responder(session, plant, tmp_path, Scripted([
        Call("perimeter", "actuation_alert", {"to": "perimeter", "track_id": "person-1", "text": "fence them in"}),
    ]))
    responder.open_for(_hazard("intruder", (36.0, 36.0), "person-1", z=0.9), "g1_0-4", 300.0)
    _run(responder, plant, 5)
    wire.wait(lambda: bool(wire.of(IntruderSighting)))
    (sighting,) = wire.of(IntruderSighting)
    assert (sighting.alert_id, sighting.zone) == ("g1_0-4", "quality_lab")
    assert math.dist(sighting.position, (36.0, 36.0)) < 1.0
    responder.close()


def test_the_fire_response_drives_the_legs_before_a_pipe_response(session: zenoh.Session, tmp_path: Path) -> None:
    plant, inc = pipe_scene(FACILITY, tmp_path, "valve_oil_01")
    responder = _responder(session, plant, tmp_path, Scripted([Wait("think", 300.0)] * 3))
    responder.open_for(_hazard("thermal", inc.xy), "g1_0-1", plant.percepts.now)
    pipe = responder.driver()
    responder.open_for(_hazard("fire", (50.0, 20.0)), "g1_0-2", plant.percepts.now)  # the dock bay: no suppression
    assert responder.driver() is pipe and len(responder.waiting) == 1  # a fire opens on the next tick
    plant.advance(0.05)
    responder.step(plant.percepts.now)
    assert len(responder.open) == 2 and responder.driver() is not pipe
    assert responder.driver() is next(o.mobility for o in responder.open if o.response.incident.hazard == "fire")
    responder.close()


def test_smoke_waits_behind_an_intruder_response_and_a_fire_does_not(session: zenoh.Session, tmp_path: Path) -> None:
    plant = FakePlant(FACILITY, (30.0, 35.0, 0.0), now=300.0, hour=23.0)
    responder = _responder(session, plant, tmp_path, Scripted([Wait("think", 300.0)] * 6))
    responder.open_for(_hazard("intruder", (36.0, 36.0), "person-1", z=0.9), "g1_0-1", 300.0)
    intruder = responder.driver()
    responder.open_for(_hazard("smoke", (50.0, 20.0), "smoke-0", z=2.0), "g1_0-2", 300.0)
    plant.advance(0.05)
    responder.step(plant.percepts.now)
    assert len(responder.open) == 2 and responder.driver() is intruder  # the earlier of equal rank leads
    responder.open_for(_hazard("fire", (12.0, 20.0), "fire-0"), "g1_0-3", plant.percepts.now)
    plant.advance(0.05)
    responder.step(plant.percepts.now)
    assert responder.driver() is next(o.mobility for o in responder.open if o.response.incident.hazard == "fire")
    responder.close()


def _claimed_floor(zones: FireZones, outcome: str | None) -> None:
    zones.hear(Alert(alert_id="g1_1-1", robot_id="g1_1", stamp=99.0, hazard="fire", position=(27.0, 12.5, 0.5)))
    if outcome is not None:
        zones.hear(TraceStep(robot_id="g1_1", response_id="g1_1-1", step=5, stamp=100.5, reasoner="planner",
                             observation=outcome, done=True))


@pytest.mark.parametrize("outcome, opened", [("resolved", False), ("false_alarm", True)])
def test_a_fire_in_a_zone_another_robot_claimed_first_waits_for_its_response(
        session: zenoh.Session, tmp_path: Path, outcome: str, opened: bool) -> None:
    plant = FakePlant(FACILITY, (24.0, 14.0, 0.0), now=100.0)
    zones = FireZones(FACILITY, "g1_0", lockstep=True)
    responder = _responder(session, plant, tmp_path, Scripted([Wait("watch", 300.0)]), zones)
    _claimed_floor(zones, None)
    responder.open_for(_hazard("fire", (27.5, 12.0)), "g1_0-5", 100.0)
    for now in (100.05, 100.1, 100.5):
        zones.take_in(now)
        responder.step(now)
    assert responder.waiting and not responder.open  # g1_1 alerted it first: g1_1 responds
    assert [z.id for z in zones.closed()] == ["production_floor"]
    _claimed_floor(zones, outcome)
    zones.take_in(100.6)
    responder.step(100.6)
    assert not responder.waiting and bool(responder.open) is opened  # resolved: nothing left to do
    responder.close()
