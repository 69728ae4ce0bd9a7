"""The rule baseline: thresholds and fixed reactions, no reasoning, no alternatives; the
planner beats it where the primary action is unavailable."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import pytest

from robot_agent.decision.context import Identity
from robot_agent.decision.reasoners import make_reasoner
from shared.facility import Facility, load_facility
from tests.robot_agent.decision.fakes import actions, fire_scene, intruder_scene, pipe_scene, run_response, tools

RULE = make_reasoner("rule")


@pytest.fixture(scope="module")
def facility() -> Facility:
    return load_facility("default")


def test_a_fire_is_suppressed_at_once_without_isolation_retreat_or_watching(facility) -> None:
    plant, inc = fire_scene(facility, (13.0, 10.2), "production_floor", "circuit_cnc_a", (16.0, 10.5, math.pi))
    r = run_response(plant, inc, RULE, 600)
    assert actions(plant) == [("suppress", "sprinklers_production")]
    assert tools(r) == ["perception_fire_smoke", "knowledge_facility_map", "actuation_fire_suppression",
                        "actuation_alert", ""]
    assert r.outcome == "handed_over" and r.steps[-1].stamp == inc.opened_at
    suppress = plant.requests[0]
    assert math.dist(suppress[4], (13.0, 10.2)) < 4.0  # discharged where it stood
    assert all(s.reasoner == "rule" for s in r.steps)


def test_with_suppression_offline_the_rule_has_no_alternative_and_the_planner_does(facility) -> None:
    outcomes = {}
    for name in ("rule", "planner"):
        plant, inc = fire_scene(facility, (13.0, 10.2), "production_floor", "circuit_cnc_a", (18.5, 10.5, math.pi),
                                s=0.08)
        plant.systems["sprinklers_production"] = replace(plant.systems["sprinklers_production"], online=False)
        run_response(plant, inc, make_reasoner(name), 600)
        for _ in range(int(600 - (plant.percepts.now - inc.opened_at))):
            plant.advance(1.0)  # the same 10 minutes for both
        outcomes[name] = (plant.fire.out, [a for a, _ in actions(plant)])
    assert outcomes["rule"] == (False, ["suppress"])  # refused, and nothing else tried
    assert outcomes["planner"][0] and "isolate_power" in outcomes["planner"][1]


def test_a_hot_pipe_gets_a_valve_reset_and_maintenance_and_no_watching(facility, tmp_path: Path) -> None:
    plant, inc = pipe_scene(facility, tmp_path, "valve_oil_01")
    r = run_response(plant, inc, RULE, 900)
    assert actions(plant) == [("valve_reset", "valve_oil_01")] and plant.notified("maintenance")
    assert r.outcome == "handed_over" and "perception_thermal_mapping" not in tools(r)


def test_a_valve_that_does_not_respond_is_left_as_it_is(facility, tmp_path: Path) -> None:
    plant, inc = pipe_scene(facility, tmp_path, "valve_oil_02")
    plant.unresponsive.add("valve_oil_02")
    run_response(plant, inc, RULE, 900)
    assert actions(plant) == [("valve_reset", "valve_oil_02")]


def test_an_intruder_is_challenged_from_afar_and_security_called(facility) -> None:
    plant, inc = intruder_scene(facility, 23.0, Identity(None, None, False, 4, 0.3))
    r = run_response(plant, inc, RULE, 400)
    assert tools(r) == ["actuation_speaker", "actuation_alert", ""]
    assert not plant.logged("go_to") and not plant.logged("intruder") and plant.notified("security")


def test_below_the_threshold_nothing_is_done(facility) -> None:
    plant, inc = fire_scene(facility, (13.0, 10.2), "production_floor", "circuit_cnc_a", (16.0, 10.5, 0.0))
    plant.fire.s = 0.0
    plant.advance(20.0)  # looking away, and the track has gone stale
    r = run_response(plant, inc, RULE, 60)
    assert r.outcome == "false_alarm" and not plant.requests
