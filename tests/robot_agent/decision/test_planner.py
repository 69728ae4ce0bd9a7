"""The planner's three protocols end to end on the fake plant, and their branches: hazmat,
electrical fires, suppression offline, a valve that does not respond, blocked paths, budgets."""

from __future__ import annotations

import math
import random
from dataclasses import replace
from pathlib import Path

import pytest

from robot_agent.decision.context import Identity, Incident
from robot_agent.decision.orchestra import default_orchestra
from robot_agent.decision.react import Budget, Response
from robot_agent.decision.reasoners import make_reasoner
from robot_agent.decision.reasoners.base import Call, Step
from shared.facility import Facility, load_facility, parse_facility, resolve_facility_path
from tests.robot_agent.decision.fakes import (
    FakePlant, actions, fire_scene, first, intruder_scene, pipe_scene, run_response, tools,
)

PLANNER = make_reasoner("planner")


@pytest.fixture(scope="module")
def facility() -> Facility:
    return load_facility("default")


def test_a_production_fire_is_isolated_prepared_retreated_from_suppressed_and_watched_out(facility) -> None:
    plant, inc = fire_scene(facility, (13.0, 10.2), "production_floor", "circuit_cnc_a", (16.0, 10.5, math.pi))
    r = run_response(plant, inc, PLANNER, 600)
    assert r.outcome == "resolved" and plant.fire.out
    assert tools(r)[:5] == ["perception_fire_smoke", "perception_depth_localize", "knowledge_facility_map",
                            "reasoning_spill_hazard", "reasoning_fire_severity"]
    isolate = first(r, "actuation_power_isolation", circuit_id="circuit_cnc_a")
    prepare = first(r, "actuation_fire_suppression", action="status")
    discharge = first(r, "actuation_fire_suppression", action="discharge")
    assert first(r, "actuation_alert", to="control_center") < isolate < prepare < discharge
    assert first(r, "actuation_alert", to="emergency_services") < discharge
    assert outside_at_discharge(plant, facility, "production_floor"), "discharged with the robot in the zone"
    assert plant.notified("operators") and r.steps[-1].done and "out" in r.steps[-1].thought
    assert all(s.reasoner == "planner" for s in r.steps)


def test_a_fire_in_chemical_storage_runs_the_hazmat_protocol(facility) -> None:
    plant, inc = fire_scene(facility, (50.0, 31.5), "chemical_storage", None, (47.0, 32.0, 0.0))
    r = run_response(plant, inc, PLANNER, 600)
    calls = [s for s in r.steps if s.tool.startswith("actuation_")]
    assert calls[0].tool == "actuation_alert" and calls[0].arguments["to"] == "emergency_services"
    assert "HAZMAT" in calls[0].arguments["text"]
    assert actions(plant) == [("suppress", "foam_chemical")]
    suppress = next(q for q in plant.requests if q[1] == "suppress")
    assert math.dist(suppress[4], (50.0, 31.5)) >= 9.5 and outside_at_discharge(plant, facility, "chemical_storage")
    assert r.outcome == "resolved" and plant.fire.out


def test_a_fire_at_electrical_equipment_isolates_power_before_anything_else(facility) -> None:
    plant, inc = fire_scene(facility, (57.9, 4.0), "electrical_room", "circuit_utilities", (52.5, 4.0, 0.0))
    r = run_response(plant, inc, PLANNER, 600)
    calls = [s for s in r.steps if s.tool.startswith("actuation_")]
    assert (calls[0].tool, calls[0].arguments["circuit_id"]) == ("actuation_power_isolation", "circuit_utilities")
    assert "electrical" in calls[0].thought
    assert actions(plant)[0] == ("isolate_power", "circuit_utilities")
    assert ("suppress", "co2_electrical") in actions(plant) and outside_at_discharge(plant, facility, "electrical_room")
    assert r.outcome == "resolved"


def test_suppression_offline_isolates_the_circuit_and_calls_emergency_services(facility) -> None:
    plant, inc = fire_scene(facility, (13.0, 10.2), "production_floor", "circuit_cnc_a", (18.5, 10.5, math.pi),
                            s=0.08)
    plant.systems["sprinklers_production"] = replace(plant.systems["sprinklers_production"], online=False)
    r = run_response(plant, inc, PLANNER, 600)
    assert ("suppress", "sprinklers_production") not in actions(plant)
    isolate = r.steps[first(r, "actuation_power_isolation", circuit_id="circuit_cnc_a")]
    assert "No usable suppression" in isolate.thought
    calls = [s.arguments["text"] for s in r.steps if s.tool == "actuation_alert" and s.arguments["to"] == "emergency_services"]
    assert calls and "no suppression system" in calls[0]
    assert r.outcome == "resolved" and plant.fire.out  # the cut circuit starved it


def test_suppression_offline_uses_another_system_covering_the_zone(tmp_path: Path) -> None:
    text = resolve_facility_path("default").read_text(encoding="utf-8").replace(
        "  - {id: sprinklers_rack,", "  - {id: foam_production, zone: production_floor, agent: foam}\n"
                                     "  - {id: sprinklers_rack,")
    facility = parse_facility(text)
    plant, inc = fire_scene(facility, (13.0, 10.2), "production_floor", "circuit_cnc_a", (18.5, 10.5, math.pi),
                            s=0.08)
    plant.systems["sprinklers_production"] = replace(plant.systems["sprinklers_production"], online=False)
    r = run_response(plant, inc, PLANNER, 600)
    assert ("suppress", "foam_production") in actions(plant)
    assert [s.arguments["system_id"] for s in r.steps if s.tool == "actuation_fire_suppression"][:2] == \
        ["sprinklers_production", "foam_production"]
    # Foam on a fully developed fire goes first; the power is cut after it.
    assert actions(plant).index(("suppress", "foam_production")) < actions(plant).index(("isolate_power",
                                                                                          "circuit_cnc_a"))
    assert r.outcome == "resolved"


def test_a_fully_developed_fire_under_sprinklers_has_its_power_cut_before_the_water(facility) -> None:
    plant, inc = fire_scene(facility, (13.0, 10.2), "production_floor", "circuit_cnc_a", (18.5, 10.5, math.pi),
                            s=0.08)
    r = run_response(plant, inc, PLANNER, 600)
    cut = r.steps[first(r, "actuation_power_isolation", circuit_id="circuit_cnc_a")]
    assert "before water meets live equipment" in cut.thought
    assert actions(plant).index(("isolate_power", "circuit_cnc_a")) < actions(plant).index(
        ("suppress", "sprinklers_production"))
    assert r.outcome == "resolved"


def test_a_blocked_way_out_of_the_discharge_zone_is_replaced_by_another(facility) -> None:
    plant, inc = fire_scene(facility, (13.0, 10.2), "production_floor", "circuit_cnc_a", (18.5, 10.5, math.pi),
                            s=0.08)
    ring = default_orchestra().call("knowledge_facility_map", {"x": 13.0, "y": 10.2, "radius_m": 1.0, "standoff_m": 5.0,
                                                               "outside_zone": "production_floor"}, plant.context())
    exits = [tuple(p["xy"]) for p in ring.data["standoff_points"] if p["route_m"] is not None]
    plant.blocked_goals = {exits[0]}      # no route at all
    plant.blocked_midway = {exits[1]}     # blocked once under way
    r = run_response(plant, inc, PLANNER, 600)
    walks = plant.logged("go_to")
    assert [a["goal"] for a in walks[:3]] == exits[:3]
    assert [a["route"] is None for a in walks[:3]] == [True, False, False]
    go = [s for s in r.steps if s.tool == "actuation_locomotion" and s.arguments.get("action") == "go_to"]
    assert not go[0].ok and "trying another" in go[1].thought and "trying another" in go[2].thought
    suppress = next(q for q in plant.requests if q[1] == "suppress")
    assert math.dist(suppress[4], exits[2]) < 0.1
    assert r.outcome == "resolved"


def outside_at_discharge(plant, facility, zone: str) -> bool:
    where = next(q[4] for q in plant.requests if q[1] == "suppress")
    here = facility.zone_at(*where)
    return here is None or here.id != zone


def test_a_budget_cuts_the_response_off_cleanly(facility) -> None:
    plant, inc = fire_scene(facility, (13.0, 10.2), "production_floor", "circuit_cnc_a", (16.0, 10.5, math.pi))
    r = run_response(plant, inc, PLANNER, 600, budget=Budget(max_steps=7))
    assert r.outcome == "budget_exhausted" and len(r.steps) == 7
    assert r.steps[-1].done and r.steps[-1].tool == "" and "budget exhausted" in r.steps[-1].thought
    plant, inc = fire_scene(facility, (13.0, 10.2), "production_floor", "circuit_cnc_a", (16.0, 10.5, math.pi))
    timed = run_response(plant, inc, PLANNER, 600, budget=Budget(max_duration_s=30))
    assert timed.outcome == "budget_exhausted" and "since detection" in timed.steps[-1].thought


def test_a_stuck_valve_is_diagnosed_reset_and_watched_until_normal(facility, tmp_path: Path) -> None:
    plant, inc = pipe_scene(facility, tmp_path, "valve_oil_01")
    r = run_response(plant, inc, PLANNER, 900)
    assert r.outcome == "resolved" and r.steps[-1].stamp - inc.opened_at < 360
    names = tools(r)
    for tool in ("perception_thermal_scan", "perception_thermal_mapping", "perception_thermal_trend",
                 "reasoning_time_to_critical", "reasoning_thermal_hazard", "knowledge_thermal_baselines"):
        assert tool in names
    hazard = r.steps[first(r, "reasoning_thermal_hazard")]
    assert hazard.data["root_cause"]["id"] == "valve_oil_01" and "stuck" in hazard.data["condition"]
    assert first(r, "reasoning_thermal_hazard") < first(r, "actuation_remote_valve", action="reset")
    assert actions(plant) == [("valve_reset", "valve_oil_01")]
    assert plant.spot.amplitude < 15


def test_a_valve_that_does_not_respond_gets_alternatives_and_maintenance(facility, tmp_path: Path) -> None:
    plant, inc = pipe_scene(facility, tmp_path, "valve_oil_02")
    plant.unresponsive.add("valve_oil_02")
    r = run_response(plant, inc, PLANNER, 900)
    assert actions(plant) == [("valve_reset", "valve_oil_02"), ("valve_setpoint", "valve_oil_02"),
                              ("valve_setpoint", "valve_oil_01")]
    closed = next(q for q in plant.requests if q[2] == "valve_oil_01")
    assert closed[3] == 0.0
    assert plant.notified("maintenance") and "does not respond" in plant.logged("notify")[0]["text"]
    assert r.outcome == "resolved"


def test_an_intruder_is_identified_approached_challenged_fenced_in_and_handed_to_security(facility) -> None:
    plant, inc = intruder_scene(facility, 23.0, Identity(None, None, False, 4, 0.3))
    r = run_response(plant, inc, PLANNER, 400)
    order = [first(r, "perception_person_detect"), first(r, "perception_person_reid"),
             first(r, "knowledge_access_rules"), first(r, "reasoning_intruder_threat"),
             first(r, "actuation_locomotion", action="go_to"), first(r, "actuation_speaker"),
             first(r, "actuation_alert", to="perimeter"), first(r, "actuation_alert", to="security")]
    assert order == sorted(order)
    assert r.outcome == "handed_over"
    speech = plant.logged("speak")
    assert len(speech) == 1 and "restricted area" in speech[0]["text"]
    said_at = next(t for t, kind, _ in plant.log if kind == "speak")
    assert len(plant.logged("intruder")) > 10 and all(a["zone"] == "quality_lab" for a in plant.logged("intruder"))
    assert plant.notified("security")[0] >= said_at
    threat = r.steps[first(r, "reasoning_intruder_threat")]
    assert threat.data["threat"] == "high"


def test_an_allowed_worker_is_a_false_alarm(facility) -> None:
    plant, inc = intruder_scene(facility, 10.0, Identity("emp_007", "quality_engineer", True, 5, 0.9))
    plant.percepts.pose = (31.0, 35.0, 0.0)
    plant.advance(1.0)
    r = run_response(plant, inc, PLANNER, 120)
    assert r.outcome == "false_alarm" and not plant.logged("speak") and not plant.notified("security")
    assert plant.notified("operators")


def test_a_blocked_approach_goes_round_the_other_way(facility) -> None:
    plant, inc = intruder_scene(facility, 23.0, Identity(None, None, False, 4, 0.3))
    plant.person.speed = 0.0
    plant.blocked_area = ((30.6, 35.0), 1.0)   # the direct way in, short of the person
    r = run_response(plant, inc, PLANNER, 200)
    go = plant.logged("go_to")
    assert go[0]["route"] is None and any(a["route"] is not None for a in go[1:])
    assert any(s.tool == "knowledge_facility_map" and s.arguments.get("standoff_m") == 3.0 for s in r.steps)
    assert plant.logged("speak") and r.outcome == "handed_over"


def test_the_planner_repeats_itself(facility) -> None:
    runs = []
    for _ in range(2):
        plant, inc = fire_scene(facility, (13.0, 10.2), "production_floor", "circuit_cnc_a", (16.0, 10.5, math.pi))
        r = run_response(plant, inc, PLANNER, 600)
        runs.append([(s.stamp, s.tool, dict(s.arguments), s.observation, s.thought) for s in r.steps])
    assert runs[0] == runs[1]


class ThenPlanner:
    """A model that calls random tools with random (schema-valid) arguments, then hands over."""

    name = "model"

    def __init__(self, rng: random.Random, calls: int, words: list[str]) -> None:
        self.rng, self.calls, self.words = rng, calls, words
        self.tools = default_orchestra()

    def decide(self, incident, steps, now):
        if len(steps) >= self.calls:
            return PLANNER.decide(incident, steps, now)
        tool = self.tools.get(self.rng.choice(self.tools.names))
        return Call("random", tool.name, {p.name: self._value(p) for p in tool.params
                                          if p.required or self.rng.random() < 0.5})

    def _value(self, p):
        rng = self.rng
        if p.nullable and rng.random() < 0.3:
            return None
        if p.enum:
            return rng.choice(p.enum)
        if p.json_type == "number":
            lo, hi = (p.bounds.lo, p.bounds.hi) if p.bounds else (0.0, 60.0)
            return rng.uniform(lo, hi)
        if p.json_type == "integer":
            return rng.randint(int(p.bounds.lo), int(p.bounds.hi)) if p.bounds else rng.randint(0, 4)
        if p.json_type == "boolean":
            return rng.random() < 0.5
        return rng.choice(self.words)[:p.max_len or 64]


def test_the_planner_takes_over_any_history_a_model_leaves_it(facility, tmp_path: Path) -> None:
    """The llm reasoner's fallback: whatever tools a model called before, the planner goes on."""
    words = ["fire-1", "person-1", "hotspot-0", "pipe_thermal_oil", "valve_oil_01", "circuit_cnc_a",
             "sprinklers_production", "quality_lab", "emp_007", "", "nonsense"]
    rng = random.Random(7)
    for trial in range(24):
        kind = trial % 3
        if kind == 0:
            plant, inc = fire_scene(facility, (13.0, 10.2), "production_floor", "circuit_cnc_a", (16.0, 10.5, math.pi))
        elif kind == 1:
            plant, inc = pipe_scene(facility, tmp_path / str(trial), "valve_oil_01")
        else:
            plant, inc = intruder_scene(facility, 23.0, Identity(None, None, False, 4, 0.3))
        r = run_response(plant, inc, ThenPlanner(rng, rng.randint(1, 12), words), 300)
        assert r.outcome != "error", r.steps[-1].thought


def _look(t: float, fire: bool, smoke: bool) -> Step:
    return Step(0, t, "planner", "look", "perception_fire_smoke", {}, "", data={"point": {
        "in_view": True, "fire_there": fire, "smoke_there": smoke}})


def test_a_fire_that_outlasts_its_power_cut_lingers_and_stays_so() -> None:
    from robot_agent.decision.reasoners.history import History
    from robot_agent.decision.reasoners.planner_fire import LINGER_S, lingering
    cut = Step(0, 100.0, "planner", "cut", "actuation_power_isolation", {"action": "isolate"}, "")
    smoke = Incident("g1_0-1", "smoke", (27.0, 12.5, 1.0), 99.0)
    fire = replace(smoke, hazard="fire")
    assert not lingering(History([cut, _look(100.0 + LINGER_S - 1, False, True)]), smoke)
    assert lingering(History([cut, _look(100.0 + LINGER_S, False, True)]), smoke)
    assert not lingering(History([_look(99.0, False, True), _look(200.0, False, True)]), smoke)  # nothing was cut
    assert not lingering(History([cut, _look(200.0, False, True)]), fire)  # smoke is not flames
    assert lingering(History([_look(99.0, True, False), _look(99.0 + LINGER_S, True, False)]), fire)
    # Seen lingering once, it stays so from out of the camera's range (outside its zone).
    assert lingering(History([cut, _look(140.0, True, False), _look(150.0, False, False)]), fire)


def test_the_discharge_waits_for_other_robots_to_leave_the_zone_but_not_for_ever(facility) -> None:
    from robot_agent.decision.react import Response
    from robot_agent.decision.reasoners.planner_fire import CLEAR_WAIT_S
    for leaves_at in (20.0, None):
        plant, inc = fire_scene(facility, (13.0, 10.2), "production_floor", "circuit_cnc_a", (16.0, 10.5, math.pi))
        plant.fire.s = 0.06  # fully developed: suppress at once
        plant.percepts.fleet = {"g1_1": (30.0, 20.0)}  # on the floor
        response = Response(inc, PLANNER, default_orchestra(), plant.context())
        stood_clear = None
        while not any(q[1] == "suppress" for q in plant.requests) and plant.percepts.now < inc.opened_at + 300:
            response.step(plant.percepts.now)
            plant.advance(1.0)
            here = facility.zone_at(*plant.percepts.pose[:2])
            if stood_clear is None and (here is None or here.id != "production_floor"):
                stood_clear = plant.percepts.now
            if leaves_at is not None and stood_clear is not None and plant.percepts.now >= stood_clear + leaves_at:
                plant.percepts.fleet = {"g1_1": (30.0, 28.0)}  # in the pipe rack aisle
        suppress = next(q[0] for q in plant.requests if q[1] == "suppress")
        waits = [s for s in response.steps if s.tool == "wait" and "g1_1 still inside" in s.thought]
        assert waits, "it never waited for g1_1"
        if leaves_at is not None:
            assert stood_clear + leaves_at <= suppress <= stood_clear + leaves_at + 5.0
        else:
            assert CLEAR_WAIT_S <= suppress - waits[0].stamp <= CLEAR_WAIT_S + 5.0


def test_a_decaying_fire_out_of_sight_from_outside_its_zone_is_still_suppressed(facility) -> None:
    # Stage 4 (decay) calls for suppression; from outside the floor the fire is out of the
    # camera's range and reads stage 0, which must not call the discharge off.
    plant, inc = fire_scene(facility, (27.0, 12.5), "production_floor", "circuit_conveyor", (27.0, 17.5, -math.pi / 2))
    r = run_response(plant, inc, PLANNER, 400)
    assert [a for a, _ in actions(plant)] == ["isolate_power", "suppress"]
    assert outside_at_discharge(plant, facility, "production_floor")
    assert r.outcome == "resolved" and plant.fire.out


def test_a_fire_found_from_across_the_plant_is_closed_in_on_and_watched_out(facility) -> None:
    # The thermal camera places a flame 25 m off, beyond the RGB-D camera's range (12 m): the
    # robot cuts the power, then walks to the standoff ring to see the fire, which outlasts the
    # cut (it decays slowly), and so is suppressed and watched out from there.
    plant, inc = fire_scene(facility, (13.0, 10.2), "production_floor", "circuit_cnc_a", (38.0, 10.5, math.pi))
    assert not plant.percepts.tracks
    r = run_response(plant, inc, PLANNER, 600)
    closer = [s for s in r.steps if s.tool == "actuation_locomotion" and "Close in" in s.thought]
    assert closer and math.dist((closer[0].arguments["x"], closer[0].arguments["y"]), (13.0, 10.2)) <= 5.5
    assert first(r, "actuation_power_isolation", circuit_id="circuit_cnc_a") < closer[0].index
    assert actions(plant)[-1] == ("suppress", "sprinklers_production")
    assert outside_at_discharge(plant, facility, "production_floor")
    assert r.outcome == "resolved" and plant.fire.out


def _smoke_scene(facility: Facility, xy: tuple[float, float], zone: str, circuit: str | None,
                 robot: tuple[float, float, float]):
    """A fire the camera sees only as smoke (its flame hidden), which goes on burning after a cut."""
    from tests.robot_agent.decision.fakes import FakeFire, FakePlant
    plant = FakePlant(facility, robot, now=100.0).with_fire(FakeFire(xy, zone, circuit, s=0.02, kind="smoke"))
    plant.advance(1.0)
    return plant, Incident("g1_0-1", "smoke", (*xy, 1.5), plant.percepts.now, 0.02, 0, "smoke", "fire-1")


def test_smoke_alone_is_flooded_only_once_it_outlasts_its_power_cut(facility) -> None:
    from robot_agent.decision.reasoners.planner_fire import LINGER_S
    plant, inc = _smoke_scene(facility, (27.0, 12.5), "production_floor", "circuit_conveyor", (27.0, 17.5, -math.pi / 2))
    r = run_response(plant, inc, PLANNER, 400)
    cut = next(q[0] for q in plant.requests if q[1] == "isolate_power")
    suppress = next(q[0] for q in plant.requests if q[1] == "suppress")
    assert cut == inc.opened_at and suppress - cut >= LINGER_S
    assert outside_at_discharge(plant, facility, "production_floor") and r.outcome == "resolved"


def test_smoke_alerted_off_its_flame_is_alerted_again_as_the_fire_where_it_burns(facility) -> None:
    from tests.robot_agent.decision.fakes import FakeFire, FakePlant
    flame, plume = (13.0, 10.2), (13.0, 14.5)  # the smoke placed 4.3 m off, under the roof
    plant = FakePlant(facility, (17.0, 12.5, math.pi), now=100.0).with_fire(
        FakeFire(flame, "production_floor", "circuit_cnc_a", s=0.02, plume=plume))
    plant.advance(1.0)
    inc = Incident("g1_0-1", "smoke", (*plume, 2.5), plant.percepts.now, 0.02, 0, "smoke", "smoke-1")
    r = run_response(plant, inc, PLANNER, 600)
    update = r.steps[first(r, "actuation_alert", to="control_center")]
    assert update.arguments["hazard"] == "fire" and math.dist((update.arguments["x"], update.arguments["y"]), flame) < 1.0
    alerts = [a for _, kind, a in plant.log if kind == "alert"]
    assert alerts[0]["hazard"] == "fire" and math.dist(alerts[0]["position"][:2], flame) < 1.0
    maps = [s.arguments for s in r.steps if s.tool == "knowledge_facility_map" and s.arguments.get("standoff_m") == 0.0]
    assert math.dist((maps[-1]["x"], maps[-1]["y"]), flame) < 1.0  # the response reads the map at the flame
    assert ("isolate_power", "circuit_cnc_a") in actions(plant)  # the flame's own circuit
    assert r.outcome == "resolved" and plant.fire.out


def test_smoke_placed_on_a_machine_in_front_of_its_fire_is_traced_up_the_plume_to_the_flame(facility) -> None:
    # The seed-2 fire trial: cnc_07 burns at (20, 17); from east of cnc_08 (27, 17), which stands
    # in front of it, depth places its smoke on cnc_08's top, 7 m off, and the flame is out of
    # depth range. The robot walks up the plume and finds it.
    from robot_agent.decision.reasoners.planner_smoke import SEEK_NEAR_M, SEEK_S
    from tests.robot_agent.decision.fakes import FakeFire, FakePlant
    flame, plume = (20.0, 17.0), (26.8, 17.3)
    plant = FakePlant(facility, (31.5, 18.8, math.radians(-162.0)), now=30.0).with_fire(
        FakeFire(flame, "production_floor", "circuit_cnc_b", s=0.02, plume=plume, plume_z=2.2))
    plant.advance(1.0)
    inc = Incident("g1_1-1", "smoke", (*plume, 2.2), plant.percepts.now, 0.02, 0, "smoke", "smoke-1")
    r = run_response(plant, inc, PLANNER, 300)
    walks = [s for s in r.steps if s.tool == "actuation_locomotion" and s.arguments.get("action") == "go_to"]
    assert (walks[0].arguments["face_x"], walks[0].arguments["face_y"]) == flame  # cnc_07, beyond cnc_08, first
    found = r.steps[first(r, "actuation_alert", to="control_center", hazard="fire")]
    assert math.dist((found.arguments["x"], found.arguments["y"]), flame) < 1.0
    assert found.stamp - inc.opened_at < SEEK_S
    fires = [a for a in plant.logged("alert") if a["hazard"] == "fire"]
    assert fires and math.dist(fires[0]["position"][:2], flame) < 1.0
    closest = min(math.dist(q[4], flame) for q in plant.requests)
    assert ("isolate_power", "circuit_cnc_b") in actions(plant) and closest >= SEEK_NEAR_M - 0.6
    assert r.outcome == "resolved" and plant.fire.out


def test_smoke_found_right_at_a_searched_machine_is_its_source_though_its_flame_stays_hidden(facility) -> None:
    # The seed-2 fire trial again, as it went: from 5 m the camera saw cnc_07's smoke but not
    # its flame (above the view); the response took cnc_08's place for the fire's, found no
    # smoke there and called the fire out while it burned.
    from tests.robot_agent.decision.fakes import FakeFire, FakePlant
    source, plume = (20.0, 17.0), (26.8, 17.3)
    plant = FakePlant(facility, (31.5, 18.8, math.radians(-162.0)), now=30.0).with_fire(
        FakeFire(source, "production_floor", "circuit_cnc_b", s=0.02, kind="smoke", plume=plume, plume_z=2.2))
    plant.advance(1.0)
    inc = Incident("g1_1-1", "smoke", (*plume, 2.2), plant.percepts.now, 0.02, 0, "smoke", "smoke-1")
    r = run_response(plant, inc, PLANNER, 300)
    placed = [s for s in r.steps if s.tool == "perception_depth_localize" and s.ok]
    assert [s.arguments["track_id"] for s in placed] == ["smoke-1", "fire-1"]  # the plume, then the smoke at cnc_07
    assert plant.fire.suppressed and plant.fire.out and r.outcome == "resolved"
    looks = [s for s in r.steps if s.tool == "perception_fire_smoke" and s.stamp > placed[1].stamp]
    assert all((s.arguments["x"], s.arguments["y"]) == source for s in looks)  # watched where it burns


def test_the_search_for_a_smoke_source_ends_after_its_budget(facility) -> None:
    from robot_agent.decision.reasoners.planner_smoke import SEEK_S
    plant, inc = _smoke_scene(facility, (27.0, 12.5), "production_floor", "circuit_conveyor", (27.0, 17.5, -math.pi / 2))
    r = run_response(plant, inc, PLANNER, 400)
    looks = [s for s in r.steps if s.tool == "perception_fire_smoke" and (s.arguments.get("x"), s.arguments.get("y"))
             != (r.steps[0].arguments["x"], r.steps[0].arguments["y"])]
    assert looks and max(s.stamp for s in looks) - inc.opened_at < SEEK_S  # it looked elsewhere, for a while
    assert any(q[1] == "suppress" for q in plant.requests) and r.outcome == "resolved"


def test_smoke_alone_among_chemicals_calls_the_fire_brigade_and_is_not_flooded(facility) -> None:
    from robot_agent.decision.reasoners.planner_fire import SMOKE_WATCH_S
    plant, inc = _smoke_scene(facility, (50.0, 31.5), "chemical_storage", None, (47.0, 32.0, 0.0))
    r = run_response(plant, inc, PLANNER, 400)
    assert [a for a, _ in actions(plant)] == []  # no foam on smoke alone
    assert plant.notified("emergency_services") and plant.notified("operators")
    assert r.outcome == "handed_over" and r.steps[-1].stamp - inc.opened_at >= SMOKE_WATCH_S


def _walked_behind(facility, lidar: bool) -> tuple[Response, FakePlant, int]:
    """An intruder tracked walking north-east is lost from the camera's view; once the robot
    turned to their heading, they stand 2 m behind it. (response, plant, steps before then)"""
    from tests.robot_agent.decision.fakes import FakePerson
    plant, inc = intruder_scene(facility, 23.0, Identity(None, None, False, 4, 0.3))
    plant.lidar = lidar
    person = plant.person
    person.waypoints, person.speed = [person.xy, (41.0, 38.0)], 0.8
    plant.advance(1.0)
    response = Response(inc, PLANNER, default_orchestra(), plant.context())
    response.step(plant.percepts.now)  # the first look sees them
    plant.person = None
    while not response.done and not any(s.thought.startswith("Not in sight: turn") for s in response.steps):
        response.step(plant.percepts.now)
        plant.advance(1.0)
    plant.advance(1.0)  # turned to their heading; they stand 2 m behind the robot
    x, y, yaw = plant.percepts.pose
    plant.person = FakePerson([(x - 2.0 * math.cos(yaw), y - 2.0 * math.sin(yaw))], identity=person.identity)
    lost = len(response.steps)
    for _ in range(30):
        if response.done or any(s.tool == "perception_person_detect" and s.ok and s.data["people"]
                                for s in response.steps[lost:]):
            break
        response.step(plant.percepts.now)
        plant.advance(1.0)
    assert any(s.tool == "perception_person_detect" and s.ok and s.data["people"] for s in response.steps[lost:])
    assert not response.done
    return response, plant, lost


def _turns(response: Response, since: int) -> list:
    return [s for s in response.steps[since:] if s.tool == "actuation_locomotion" and s.arguments["action"] == "face"]


def test_an_intruder_who_walked_behind_the_robot_out_of_the_lidars_view_is_found_by_looking_all_round(
        facility) -> None:
    """Intruder seed 6 (25 Dec): the intruder walked past the tracking robot's shoulder and paced
    behind it, while the robot faced where they had been heading, look after look, for 17 s.
    Here the lidar does not see them either (behind a machine the scan does not reach over)."""
    response, _, lost = _walked_behind(facility, lidar=False)
    turns = _turns(response, lost)
    assert turns and all("all round" in s.thought for s in turns)


def test_an_intruder_behind_the_robot_whom_the_lidar_sees_is_turned_to_at_once(facility) -> None:
    """Intruder seed 1 (25 Dec): the intruder paced 1-3 m from the tracking robot, out of the
    camera's 73 degrees, and the look all round turned the robot away from them; the lidar saw
    them all along."""
    response, plant, lost = _walked_behind(facility, lidar=True)
    turns = _turns(response, lost)
    assert len(turns) == 1 and "the lidar sees someone" in turns[0].thought
    assert math.dist((turns[0].arguments["x"], turns[0].arguments["y"]), plant.person.xy) < 0.1
    look = next(s for s in response.steps[lost:] if s.tool == "perception_person_detect")
    assert look.data["lidar"][0]["distance_m"] == pytest.approx(2.0, abs=0.1)


def test_an_intruder_lost_from_sight_is_fenced_in_at_once_and_searched_for_where_they_went(facility) -> None:
    """Out of sight before the challenge (through a door, behind a machine): the perimeter (where
    they were last seen) and security are asked for at once, and the robot walks on their way."""
    plant, inc = intruder_scene(facility, 23.0, Identity(None, None, False, 4, 0.3))
    person = plant.person
    person.waypoints, person.speed = [person.xy, (41.0, 38.0)], 0.8  # walking on, north-east
    plant.advance(1.0)
    response = Response(inc, PLANNER, default_orchestra(), plant.context())
    response.step(plant.percepts.now)  # the first look sees them
    plant.person, last = None, person.xy
    for _ in range(12):  # 12 s out of sight, walking on
        response.step(plant.percepts.now)
        plant.advance(1.0)
        person.step(1.0)
    assert not plant.logged("speak")
    fenced = response.steps[first(response, "actuation_alert", to="perimeter")]
    assert fenced.ok and fenced.data["zone"] == "quality_lab"
    assert plant.notified("security")
    search = [s.arguments for s in response.steps if s.tool == "actuation_locomotion"
              and s.arguments["action"] == "go_to" and "search" in s.thought]
    aim = (search[-1]["face_x"], search[-1]["face_y"])
    assert math.dist(aim, (41.0, 38.0)) < math.dist(last, (41.0, 38.0)) - 1.0  # on their way, not back
    plant.person = person  # in sight again
    for _ in range(60):
        if response.done or plant.logged("speak"):
            break
        response.step(plant.percepts.now)
        plant.advance(1.0)
    assert plant.logged("speak") and "restricted area" in plant.logged("speak")[0]["text"]
