"""The ground-truth event log: real hazards in a real world, stepped as fleet.sim steps them."""

from __future__ import annotations

import io
import json
import math
import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

from fleet.hazards.manager import Hazards
from fleet.hazards.people import PersonSpec
from fleet.scenarios import (
    FireEvent,
    PersonEvent,
    Scenario,
    ValveFaultEvent,
    intruder_appearance,
)
from fleet.truth import (
    TRUTH_SCHEMA,
    WARNING_RISE_C,
    TruthError,
    TruthLog,
    parse_truth,
    read_truth,
)
from fleet.world import build_world
from shared.facility import parse_facility
from tests.fleet.rooms import WALLED_ROOM

PLANT = WALLED_ROOM + """
zones:
  - {id: floor, kind: production, polygon: [[0, 0], [7, 0], [7, 6], [0, 6]]}
  - {id: cage, kind: electrical, polygon: [[7, 0], [10, 0], [10, 6], [7, 6]],
     access: {roles: [electrician], hours: [0, 24]}}
equipment:
  - {id: cabinet, kind: switchgear, center: [3, 1], size: [0.8, 0.8, 1.2], zone: floor, circuit: c1, nominal_temp: 35}
pipes:
  - id: oil
    medium: thermal_oil
    points: [[1, 5.5], [6, 5.5]]
    height: 3.0
    diameter: 0.2
    nominal_temp: 65
    valves:
      - {id: v1, position: [3, 5.5], setpoint: 0.65}
checkpoints:
  - {id: cp, position: [5, 3]}
docks:
  - {id: d1, position: [1, 3]}
suppression:
  - {id: sprinklers, zone: floor, agent: sprinkler}
circuits:
  - {id: c1, equipment: [cabinet]}
"""
DT = 0.05
FIRE_AT, INCIPIENT_S = 2.0, 5.0
VALVE_AT, RISE_TAU_S = 1.0, 60.0
INTRUDER_AT = 1.0
SUPPRESS_AT, RESET_AT, END = 12.0, 40.0, 150.0


def _run(robot_in_zone: bool) -> list[dict]:
    """Step a scripted fire, stuck valve and intruder; suppress and reset at fixed times."""
    facility = parse_facility(PLANT, "truth_room.yaml")
    world = build_world(facility, ["g1_0"])
    data = mujoco.MjData(world.model)
    intruder = PersonSpec("intruder_0", "unknown", None, intruder_appearance(np.random.default_rng(0)),
                          authorized=False)
    scenario = Scenario("mixed", 0, fires=(FireEvent(FIRE_AT, "fire_0", "cabinet", incipient_s=INCIPIENT_S),),
                        valve_faults=(ValveFaultEvent(VALVE_AT, "v1"),),
                        people=(PersonEvent(INTRUDER_AT, intruder, ((5.0, 3.0), (8.5, 3.0)), leave_at=60.0),))
    hazards = Hazards(world, scenario)
    out = io.StringIO()
    out.close = lambda: None  # keep the text readable after TruthLog.close
    log = TruthLog(out, facility, "mixed", 0, ["g1_0"], {"valves_unresponsive": {"v9"}, "suppression_offline": ()})
    robot = (5.0, 3.0) if robot_in_zone else (8.0, 3.0)
    for tick in range(round(END / DT) + 1):
        t = tick * DT
        hazards.update(data, t)
        if math.isclose(t, SUPPRESS_AT):
            assert hazards.suppress("floor") == ["fire_0"]
        if math.isclose(t, RESET_AT):
            assert hazards.reset_valve("v1")
        log.observe(t, hazards, {"g1_0": robot})
    log.close(END)
    return [json.loads(line) for line in out.getvalue().splitlines()]


@pytest.fixture(scope="module")
def lines() -> list[dict]:
    return _run(robot_in_zone=True)


def _first(lines: list[dict], event: str, **match: object) -> dict:
    return next(x for x in lines if x["event"] == event and all(x.get(k) == v for k, v in match.items()))


def test_header_first_end_last_and_times_ascend(lines: list[dict]) -> None:
    assert lines[0] == {"t": 0.0, "event": "run", "schema": TRUTH_SCHEMA, "facility": "room",
                        "scenario": "mixed", "seed": 0, "robots": ["g1_0"],
                        "actuator_faults": {"suppression_offline": [], "valves_unresponsive": ["v9"]}}
    assert lines[-1] == {"t": END, "event": "end"}
    times = [x["t"] for x in lines]
    assert times == sorted(times)


def test_fire_is_logged_from_ignition_to_out_with_the_robot_in_the_discharge_zone(lines: list[dict]) -> None:
    inj = _first(lines, "injected", id="fire_0")
    assert inj["t"] == FIRE_AT and inj["hazard"] == "fire" and inj["zone"] == "floor"
    assert inj["equipment"] == "cabinet" and inj["circuit"] == "c1" and inj["position"] == [3.0, 1.0]
    stages = [x["stage"] for x in lines if x["event"] == "fire_stage"]
    assert stages[:2] == [1, 2] and stages[-1] == 4  # incipient, growth, ..., decay after suppression
    # Flames show when the incipient phase ends: that is when a camera could see the fire.
    assert _first(lines, "detectable", id="fire_0")["t"] == pytest.approx(FIRE_AT + INCIPIENT_S)
    sup = _first(lines, "suppressed", id="fire_0")
    assert sup["t"] == SUPPRESS_AT and sup["zone"] == "floor" and sup["robots_in_zone"] == ["g1_0"]
    out = _first(lines, "fire_out", id="fire_0")
    assert SUPPRESS_AT < out["t"] < SUPPRESS_AT + 60  # tau 8 s from under 100 kW
    assert not any(x["event"] == "isolated" for x in lines)


def test_robot_outside_the_zone_is_not_in_it() -> None:
    sup = _first(_run(robot_in_zone=False), "suppressed", id="fire_0")
    assert sup["robots_in_zone"] == []


def test_stuck_valve_detectable_above_the_warning_band_and_normal_after_reset(lines: list[dict]) -> None:
    inj = _first(lines, "injected", id="v1")
    assert inj["hazard"] == "thermal" and inj["t"] == VALVE_AT and inj["position"] == [3.0, 5.5]
    assert inj["pipe"] == "oil" and inj["stuck_at"] == 0.15 and inj["setpoint"] == 0.65
    # The hot spot grows as A (1 - exp(-dt / 60 s)), A = 60.8 K at 15 % against 65 %.
    amp = 60.8
    due = VALVE_AT + RISE_TAU_S * math.log(amp / (amp - WARNING_RISE_C))
    assert _first(lines, "detectable", id="v1")["t"] == pytest.approx(due, abs=DT)
    assert _first(lines, "valve_reset", id="v1")["t"] == RESET_AT
    # After the reset it relaxes as A(t_r) exp(-dt / 60 s) until it is within the band.
    at_reset = amp * (1 - math.exp(-(RESET_AT - VALVE_AT) / RISE_TAU_S))
    normal = _first(lines, "valve_normal", id="v1")
    assert normal["t"] == pytest.approx(RESET_AT + 60.0 * math.log(at_reset / WARNING_RISE_C), abs=DT)
    assert normal["rise_c"] <= WARNING_RISE_C


def test_intruder_zone_crossing_track_and_leaving(lines: list[dict]) -> None:
    assert _first(lines, "injected", id="intruder_0")["zone"] == "floor"
    entered = _first(lines, "zone_entered", id="intruder_0", zone="cage")
    assert entered["restricted"] is True
    detectable = _first(lines, "detectable", id="intruder_0")
    assert detectable["t"] == entered["t"] and detectable["position"][0] >= 7.0
    left = _first(lines, "left", id="intruder_0")
    assert left["t"] == 60.0
    track = [x for x in lines if x["event"] == "intruder_at"]
    gaps = {round(b["t"] - a["t"], 3) for a, b in zip(track, track[1:])}
    assert gaps == {1.0} and track[0]["t"] == INTRUDER_AT and track[-1]["t"] < left["t"]
    # the path loops between the two waypoints: in and out of the cage until the intruder goes
    assert sum(x["event"] == "zone_left" and x["zone"] == "cage" for x in lines) >= 1


def test_parsed_back_into_hazards(lines: list[dict], tmp_path: Path) -> None:
    path = tmp_path / "truth.jsonl"
    path.write_text("".join(json.dumps(x) + "\n" for x in lines))
    truth = read_truth(path)
    assert truth.end == END and truth.header["scenario"] == "mixed"
    assert truth.failed("v9") and not truth.failed("v1")
    by_id = {h.id: h for h in truth.hazards()}
    assert [by_id[k].hazard for k in ("v1", "intruder_0", "fire_0")] == ["thermal", "intruder", "fire"]
    fire = by_id["fire_0"]
    assert fire.detectable == pytest.approx(FIRE_AT + INCIPIENT_S) and fire.time_of("isolated") is None
    intruder = by_id["intruder_0"]
    p = intruder.position_at(INTRUDER_AT + 1.5)
    a, b = intruder.position_at(INTRUDER_AT + 1.0), intruder.position_at(INTRUDER_AT + 2.0)
    assert p == pytest.approx(((a[0] + b[0]) / 2, (a[1] + b[1]) / 2))


def _header(**change: object) -> str:
    return json.dumps({"t": 0, "event": "run", "schema": TRUTH_SCHEMA, "facility": "f", "scenario": "s", "seed": 0,
                       "robots": [], "actuator_faults": {}, **change}) + "\n"


@pytest.mark.parametrize(("text", "error"), [
    ("", "no run header"),
    ('{"t": 0, "event": "end"}\n', "header must come first"),
    (_header() + '{"t": 1, "event": "fire_out"}\n', "lacks 'id'"),
    (_header(schema="other/9"), "schema"),
    (_header() + '{"t": 5, "event": "fire_out", "id": "f"}\n{"t": 4, "event": "fire_out", "id": "f"}\n',
     "not before the previous"),
    (_header() + '{"t": 1, "event": "injected", "hazard": "flood", "id": "x", "position": [0, 0], "zone": null}\n',
     "flood"),
    (_header() + '{"t": 1, "event": "detectable", "hazard": "fire", "id": "x", "position": [0]}\n', "[x, y]"),
    ('{"t": 0, "event": "run"\n', "not JSON"),
    ('{"t": 0, "event": "quake"}\n', "unknown event"),
    (_header(seed=True), "seed"),
    (_header(actuator_faults={"valves_unresponsive": "v1"}), "actuator_faults must map"),
    (_header() + '{"t": 9, "event": "end"}\n{"t": 9, "event": "fire_out", "id": "f"}\n', "after the end line"),
])
def test_malformed_truth_is_refused_with_the_line(text: str, error: str) -> None:
    with pytest.raises(TruthError, match=re.escape(error)):
        parse_truth(text, "t.jsonl")
