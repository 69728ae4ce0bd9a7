"""The @tool machinery (schema from signature and docstring, validation, errors as observations)
and the 23 tools on the real facility, real baselines, a real personnel database and the fakes."""

from __future__ import annotations

import json
import math
import re
from dataclasses import replace
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import pytest

from robot_agent.decision.context import Identity, Incident
from robot_agent.decision.orchestra import default_orchestra
from robot_agent.decision.tools import ArgumentError, MaxLen, Range, ToolError, parse_docstring, tool
from robot_agent.memory.personnel import PersonnelDatabase
from shared.facility import load_facility
from tests.robot_agent.decision.fakes import FakeFire, FakeHotSpot, FakePerson, FakePlant

TOOLS = default_orchestra()


@pytest.fixture(scope="module")
def facility():
    return load_facility("default")


# ---------------------------------------------------------------- the machinery


@tool("reasoning")
def reasoning_probe(ctx: Any, level: Annotated[float, Range(0.0, 1.0)], mode: Literal["a", "b"] = "a",
                    count: int = 1, note: Annotated[str, MaxLen(5)] = "", flag: bool = False,
                    limit: float | None = None) -> dict[str, Any]:
    """Probe the machinery.

    Args:
        level: a fraction,
            over two lines.
        mode: a or b.
        count: how many.
        note: a short note.
        flag: on or off.
        limit: optional.

    Returns:
        what it was given.
    """
    if mode == "b":
        raise ToolError("mode b is not available here")
    if count == 13:
        raise RuntimeError("unlucky")
    if count == 14:
        return {"bad": math.nan}
    return {"level": level, "mode": mode, "count": count, "note": note, "flag": flag, "limit": limit}


def test_the_schema_comes_from_the_signature_and_the_docstring() -> None:
    fn = reasoning_probe.schema()["function"]
    assert fn["name"] == "reasoning_probe" and fn["description"] == "Probe the machinery. Returns: what it was given."
    props = fn["parameters"]["properties"]
    assert props["level"] == {"type": "number", "description": "a fraction, over two lines.", "minimum": 0.0,
                              "maximum": 1.0}
    assert props["mode"]["enum"] == ["a", "b"] and props["mode"]["default"] == "a"
    assert props["count"]["type"] == "integer" and props["flag"]["type"] == "boolean"
    assert props["note"]["maxLength"] == 5
    assert props["limit"]["type"] == ["number", "null"] and props["limit"]["default"] is None
    assert fn["parameters"]["required"] == ["level"] and fn["parameters"]["additionalProperties"] is False


@pytest.mark.parametrize("args, complaint", [
    ({}, "needs argument 'level'"),
    ({"level": 0.5, "speed": 1}, "no argument 'speed'"),
    ({"level": "high"}, "must be number"),
    ({"level": True}, "must be number"),
    ({"level": math.inf}, "must be finite"),
    ({"level": 1.5}, "must lie in [0, 1]"),
    ({"level": 0.5, "mode": "c"}, "must be one of ['a', 'b']"),
    ({"level": 0.5, "count": 1.5}, "must be integer"),
    ({"level": 0.5, "note": "too long"}, "longer than 5"),
    ({"level": 0.5, "flag": "yes"}, "must be boolean"),
    ({"level": None}, "may not be null"),
    ([0.5], "takes a JSON object"),
])
def test_arguments_that_do_not_fit_come_back_as_an_observation(args: Any, complaint: str) -> None:
    with pytest.raises(ArgumentError, match=re.escape(complaint)):
        reasoning_probe.validate(args)
    result = reasoning_probe(None, args)
    assert not result.ok and complaint in result.text and result.text.startswith("error: ")


def test_valid_arguments_get_their_defaults_and_lossless_coercion() -> None:
    result = reasoning_probe(None, {"level": 1, "count": 3.0, "limit": None})
    assert result.ok
    assert json.loads(result.text) == {"level": 1.0, "mode": "a", "count": 3, "note": "", "flag": False, "limit": None}


def test_tool_errors_and_bugs_are_observations_never_exceptions() -> None:
    refused = reasoning_probe(None, {"level": 0.1, "mode": "b"})
    assert refused.text == "error: mode b is not available here"
    bug = reasoning_probe(None, {"level": 0.1, "count": 13})
    assert not bug.ok and "RuntimeError: unlucky" in bug.error
    nan = reasoning_probe(None, {"level": 0.1, "count": 14})
    assert not nan.ok and "ValueError" in nan.error


def test_a_tool_the_schema_cannot_describe_is_refused_at_definition() -> None:
    with pytest.raises(TypeError, match="named reasoning_"):
        @tool("reasoning")
        def perception_x(ctx: Any) -> dict:
            """X.

            Returns:
                x.
            """
    with pytest.raises(TypeError, match="not described"):
        @tool("reasoning")
        def reasoning_y(ctx: Any, a: int) -> dict:
            """Y.

            Returns:
                y.
            """
    with pytest.raises(TypeError, match="unsupported annotation"):
        @tool("reasoning")
        def reasoning_z(ctx: Any, a: list) -> dict:
            """Z.

            Args:
                a: a list.

            Returns:
                z.
            """
    with pytest.raises(TypeError, match="category"):
        tool("magic")


def test_docstring_sections() -> None:
    summary, args, returns = parse_docstring("Do it.\nNow.\n\nArgs:\n    a: first\n        more.\n    b (int): second\n\n"
                                             "Returns:\n    done.\n")
    assert summary == "Do it. Now." and args == {"a": "first more.", "b": "second"} and returns == "done."


# ---------------------------------------------------------------- the tools on the plant


def call(plant: FakePlant, name: str, incident: Incident | None = None, **args: Any) -> dict:
    ctx = plant.context()
    if incident is not None:
        ctx = replace(ctx, incident=incident)
    result = TOOLS.call(name, args, ctx)
    assert result.ok, result.error
    json.dumps(result.data, allow_nan=False)
    return dict(result.data)


def fails(plant: FakePlant, name: str, **args: Any) -> str:
    result = TOOLS.call(name, args, plant.context())
    assert not result.ok
    return result.error


def test_fire_perception_and_severity(facility) -> None:
    plant = FakePlant(facility, (16.0, 10.5, math.pi)).with_fire(FakeFire((13.0, 10.2), "production_floor",
                                                                          "circuit_cnc_a"))
    for _ in range(12):
        plant.advance(1.0)
    seen = call(plant, "perception_fire_smoke", x=13.0, y=10.2)
    assert seen["frame"]["fires"] == 1 and seen["point"] == {"in_view": True, "distance_m": 3.0, "fire_there": True,
                                                            "smoke_there": False}
    assert [t["track_id"] for t in seen["fire_tracks"]] == ["fire-1"]
    assert "give both" in fails(plant, "perception_fire_smoke", x=1.0)
    fix = call(plant, "perception_depth_localize", track_id="fire-1")
    assert fix["source"] == "depth" and fix["position"] == [13.0, 10.2, 0.6] and fix["distance_m"] == 3.0
    assert "no confirmed" in fails(plant, "perception_depth_localize", track_id="fire-9")
    sev = call(plant, "reasoning_fire_severity", track_id="fire-1")
    assert sev["stage"] == 2 and sev["stage_name"] == "growth" and sev["growing"] and "stage 1-2" in sev["response"]
    smoke = call(plant, "perception_smoke_density", x=13.0, y=10.2)
    assert smoke["density"] == "none" and smoke["s_smoke"] == 0.0
    plant.percepts.pose = (16.0, 10.5, 0.0)  # looking away
    plant.advance(0.0)
    assert call(plant, "perception_fire_smoke", x=13.0, y=10.2)["point"]["in_view"] is False


def test_the_facility_map_names_the_circuits_suppression_and_safe_points(facility) -> None:
    plant = FakePlant(facility, (16.0, 10.5, math.pi))
    site = call(plant, "knowledge_facility_map", x=13.0, y=10.2, standoff_m=5.0)
    assert site["zone"] == {"id": "production_floor", "kind": "production"}
    assert site["equipment"][0]["id"] == "cnc_02" and site["equipment"][0]["circuit"] == "circuit_cnc_a"
    assert "circuit_cnc_a" in site["circuits"] and not site["electrical"]
    assert site["suppression"] == [{"system_id": "sprinklers_production", "agent": "sprinkler"}]
    points = site["standoff_points"]
    reachable = [p for p in points if p["route_m"] is not None]
    assert reachable and all(abs(math.dist(p["xy"], (13.0, 10.2)) - 5.0) < 0.05 for p in points)
    assert [p["route_m"] for p in reachable] == sorted(p["route_m"] for p in reachable)
    room = call(plant, "knowledge_facility_map", x=58.0, y=4.0)
    assert room["electrical"] and room["suppression"][0]["agent"] == "co2" and room["zone"]["kind"] == "electrical"
    rack = call(plant, "knowledge_facility_map", x=12.0, y=28.0, radius_m=1.0)
    assert rack["valves"][0]["valve_id"] == "valve_oil_01" and rack["pipes"][0]["pipe_id"] == "pipe_thermal_oil"


def test_spill_hazard_knows_the_chemical_store(facility) -> None:
    plant = FakePlant(facility, (46.0, 32.0, 0.0))
    spill = call(plant, "reasoning_spill_hazard", x=50.0, y=31.0)
    assert spill["hazmat"] and spill["standoff_m"] > 5.0 and spill["agents_allowed"] == ["foam", "co2"]
    assert "manifold_01" in [s["id"] for s in spill["sources"]]
    floor = call(plant, "reasoning_spill_hazard", x=13.0, y=10.0)
    assert not floor["hazmat"] and floor["standoff_m"] == 5.0 and floor["agents_allowed"] is None


def test_thermal_tools_profile_the_pipe_against_the_baseline_and_find_the_valve(facility, tmp_path: Path) -> None:
    pipe = next(p for p in facility.pipes if p.id == "pipe_thermal_oil")
    plant = FakePlant(facility, (12.0, 25.0, math.pi / 2)).with_hot_spot(
        FakeHotSpot(pipe, "valve_oil_01", amplitude=40.0), tmp_path, "cp_rack_west", (12.0, 25.5, 1.4))
    scan = call(plant, "perception_thermal_scan")
    assert scan["reference"] == "baseline" and scan["max_delta_c"] == pytest.approx(40.0, abs=0.5)
    assert [s["pipe_id"] for s in scan["hot_spots"]] == ["pipe_thermal_oil"]
    profile = call(plant, "perception_thermal_mapping", pipe_id="pipe_thermal_oil")
    assert profile["peak"]["position"][:2] == pytest.approx([12.0, 28.0], abs=0.1)
    assert profile["peak"]["delta_c"] == pytest.approx(40.0, abs=0.5) and len(profile["profile"]) <= 16
    hazard = call(plant, "reasoning_thermal_hazard", pipe_id="pipe_thermal_oil", x=12.0, y=28.0, delta_c=40.0)
    assert hazard["root_cause"]["id"] == "valve_oil_01" and hazard["recommended"] == "valve_reset"
    assert hazard["level"] == "warning" and hazard["valve_setpoint"] == 0.65
    first = call(plant, "perception_thermal_trend", pipe_id="pipe_thermal_oil")
    assert call(plant, "perception_thermal_trend", pipe_id="pipe_thermal_oil")["measurements"] == first["measurements"]
    plant.spot.fixed = True
    for _ in range(3):
        plant.advance(20.0)
        trend = call(plant, "perception_thermal_trend", pipe_id="pipe_thermal_oil")
    assert trend["measurements"] == first["measurements"] + 3 and trend["rate_c_per_min"] < -5
    ttc = call(plant, "reasoning_time_to_critical", hot_spot=trend["hot_spot"])
    assert ttc["seconds"] is None and ttc["urgency"] == "monitor"  # cooling: never critical
    warming = call(plant, "reasoning_time_to_critical", hot_spot=trend["hot_spot"], limit_delta_c=10.0)
    assert warming["urgency"] == "critical_now" and warming["seconds"] == 0
    known = call(plant, "knowledge_thermal_baselines", pipe_id="pipe_thermal_oil")
    assert known["view_has_baseline"] and known["limit_c"] == 125.0
    assert [v["valve_id"] for v in known["valves"]] == ["valve_oil_01", "valve_oil_02"]
    assert "not in the thermal camera's view" in fails(plant, "perception_thermal_mapping", pipe_id="pipe_chem_feed")
    assert "no pipe 'pipe_x'" in fails(plant, "perception_thermal_mapping", pipe_id="pipe_x")


def test_without_a_baseline_the_pipe_is_read_against_its_nominal_temperature(facility, tmp_path: Path) -> None:
    pipe = next(p for p in facility.pipes if p.id == "pipe_thermal_oil")
    plant = FakePlant(facility, (12.0, 25.0, math.pi / 2)).with_hot_spot(
        FakeHotSpot(pipe, "valve_oil_01", amplitude=40.0), tmp_path, "cp_rack_west", (12.0, 25.5, 1.4))
    plant.percepts.checkpoint = None
    profile = call(plant, "perception_thermal_mapping", pipe_id="pipe_thermal_oil")
    assert profile["reference"] == "nominal" and profile["peak"]["delta_c"] == pytest.approx(40.0, abs=0.5)
    plant.percepts.thermal = None
    assert fails(plant, "perception_thermal_scan") == "no thermal frame yet"


def test_people_reid_access_rules_and_threat(facility, tmp_path: Path) -> None:
    night = FakePlant(facility, (31.0, 35.0, 0.0), hour=23.0)
    night.with_person(FakePerson([(34.0, 35.0), (36.0, 36.0)], identity=Identity(None, None, False, 4, 0.3)))
    people = call(night, "perception_person_detect")["people"]
    assert people[0]["track_id"] == "person-1" and people[0]["zone"] == "quality_lab"
    reid = call(night, "perception_person_reid", track_id="person-1")
    assert reid["identified"] and not reid["known"] and reid["votes"] == 4
    threat = call(night, "reasoning_intruder_threat", track_id="person-1")
    assert threat["intruder"] and threat["threat"] == "high" and threat["zone"] == "quality_lab"
    rules = call(night, "knowledge_access_rules", zone_id="quality_lab")
    assert rules["roles"] == ["quality_engineer"] and rules["hours"] == [7.0, 19.0] and not rules["within_hours_now"]
    day = FakePlant(facility, (31.0, 35.0, 0.0), hour=10.0)
    day.with_person(FakePerson([(34.0, 35.0)], identity=Identity("emp_007", "quality_engineer", True, 5, 0.92)))
    assert call(day, "reasoning_intruder_threat", track_id="person-1")["threat"] == "none"
    far = FakePlant(facility, (26.0, 35.0, 0.0), hour=10.0).with_person(FakePerson([(34.0, 35.0)]))
    assert call(far, "perception_person_reid", track_id="person-1")["identified"] is False
    assert "no zone 'moon'" in fails(day, "knowledge_access_rules", zone_id="moon")
    with PersonnelDatabase(tmp_path / "people.db") as db:
        db.enroll("emp_007", "G. Müller", "quality_engineer", np.random.default_rng(0).normal(size=(2, 512)))
        ctx = replace(day.context(), personnel=db)
        found = TOOLS.call("knowledge_personnel_db", {"person_id": "emp_007"}, ctx)
        assert found.ok and found.data["role"] == "quality_engineer" and found.data["embeddings"] == 2
        missing = TOOLS.call("knowledge_personnel_db", {"person_id": "emp_999"}, ctx)
        assert missing.error == "'emp_999' is not enrolled"
    assert "no personnel database" in fails(day, "knowledge_personnel_db", person_id="emp_007")


def test_actuation_goes_through_the_bms_and_its_refusals_come_back(facility) -> None:
    plant = FakePlant(facility, (16.0, 10.5, math.pi))
    plant.systems["sprinklers_production"] = replace(plant.systems["sprinklers_production"], online=False)
    assert call(plant, "actuation_fire_suppression", system_id="sprinklers_production")["online"] is False
    err = fails(plant, "actuation_fire_suppression", system_id="sprinklers_production", action="discharge")
    assert err == "the BMS refused suppress sprinklers_production: suppression sprinklers_production offline"
    assert "no suppression system 'foam_x'" in fails(plant, "actuation_fire_suppression", system_id="foam_x")
    cut = call(plant, "actuation_power_isolation", circuit_id="circuit_cnc_a")
    assert cut["energized"] is False and "cnc_02" in cut["equipment"]
    assert call(plant, "actuation_power_isolation", circuit_id="circuit_cnc_a", action="restore")["energized"]
    plant.unresponsive.add("valve_oil_02")
    assert "not responding" in fails(plant, "actuation_remote_valve", valve_id="valve_oil_02", action="reset")
    assert call(plant, "actuation_remote_valve", valve_id="valve_oil_01", action="setpoint", value=0.3)["setpoint"] == 0.3
    assert [r[1] for r in plant.requests] == ["suppress", "isolate_power", "restore_power", "valve_reset",
                                              "valve_setpoint"]


def test_locomotion_walks_routes_of_the_real_floor_plan(facility) -> None:
    plant = FakePlant(facility, (16.0, 10.5, 0.0))
    go = call(plant, "actuation_locomotion", action="go_to", x=20.0, y=10.5, face_x=20.0, face_y=5.0)
    assert go["route_m"] == pytest.approx(4.0, abs=0.3)
    assert "no route" in fails(plant, "actuation_locomotion", action="go_to", x=13.0, y=8.0)  # inside cnc_02
    assert "outside the facility" in fails(plant, "actuation_locomotion", action="go_to", x=-5.0, y=1.0)
    assert "needs x and y" in fails(plant, "actuation_locomotion", action="face")
    for _ in range(6):
        plant.advance(1.0)
    status = call(plant, "actuation_locomotion", action="status")
    assert status["arrived"] and status["robot"][:2] == [20.0, 10.5]
    assert plant.percepts.pose[2] == pytest.approx(-math.pi / 2)  # faces the point asked
    assert call(plant, "actuation_locomotion", action="face", x=20.0, y=60.0)["done"]  # beyond the north wall
    for _ in range(6):
        plant.advance(1.0)
    assert plant.percepts.pose[2] == pytest.approx(math.pi / 2)


def test_alerts_reach_the_right_people(facility) -> None:
    plant = FakePlant(facility, (31.0, 35.0, 0.0), hour=23.0).with_person(FakePerson([(34.0, 35.0)]))
    inc = Incident("g1_0-7", "intruder", (34.0, 35.0, 0.9), 0.0, track_id="person-1")
    assert call(plant, "actuation_alert", inc, to="security", text="intruder")["channel"] == "security"
    perimeter = call(plant, "actuation_alert", inc, to="perimeter", text="update", track_id="person-1")
    assert perimeter["zone"] == "quality_lab"
    assert call(plant, "actuation_alert", inc, to="control_center", text="assessed", stage=2)["alert_id"]
    assert call(plant, "actuation_speaker", text="Stop.") == {"said": "Stop."}
    assert [kind for _, kind, _ in plant.log] == ["notify", "intruder", "alert", "speak"]
    assert plant.logged("notify")[0]["alert_id"] == "g1_0-7"
    assert "no response is open" in fails(plant, "actuation_alert", to="security", text="x")


def test_a_person_between_zones_is_fenced_in_the_nearest_zone(facility) -> None:
    # (28.3, 34.0) lies in no zone: the strip between the pipe-rack aisle and the quality lab
    # where the seed-1 intruder trial's perimeter request failed
    plant = FakePlant(facility, (26.0, 33.0, 0.0)).with_person(FakePerson([(28.3, 34.0)]))
    assert facility.zone_at(28.3, 34.0) is None
    inc = Incident("g1_0-7", "intruder", (28.3, 34.0, 0.9), 0.0, track_id="person-1")
    perimeter = call(plant, "actuation_alert", inc, to="perimeter", text="update", track_id="person-1")
    assert perimeter["zone"] == "quality_lab" and plant.logged("intruder")[0]["zone"] == "quality_lab"
    assert "text is empty" in fails(plant, "actuation_speaker", text="  ")
