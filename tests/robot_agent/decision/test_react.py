"""The ReAct loop: resumable steps, waits, budgets, errors as observations, the trace on the wire."""

from __future__ import annotations

import math
from collections.abc import Sequence

import pytest

from robot_agent.decision.context import Incident
from robot_agent.decision.orchestra import default_orchestra
from robot_agent.decision.react import Budget, Response, trace_step
from robot_agent.decision.reasoners.base import WAIT, Call, Decision, Finish, Step, Wait
from shared.codec import decode, encode
from shared.facility import load_facility
from shared.messages import MAX_TEXT, TraceStep
from tests.robot_agent.decision.fakes import FakeFire, FakePlant

INCIDENT = Incident("g1_0-4", "fire", (13.0, 10.2, 0.6), 100.0, 0.02, 2, "fire at cnc_02", "fire-1")


class Scripted:
    """A fake model: plays a fixed list of decisions, one per call, and records what it saw."""

    name = "scripted"

    def __init__(self, decisions: list[Decision]) -> None:
        self.decisions = list(decisions)
        self.seen: list[tuple[int, float]] = []

    def decide(self, incident: Incident, steps: Sequence[Step], now: float) -> Decision:
        self.seen.append((len(steps), now))
        return self.decisions.pop(0)


@pytest.fixture()
def plant() -> FakePlant:
    return FakePlant(load_facility("default"), (16.0, 10.5, math.pi), now=100.0).with_fire(
        FakeFire((13.0, 10.2), "production_floor", "circuit_cnc_a"))


def response(plant: FakePlant, decisions: list[Decision], budget: Budget | None = None) -> tuple[Response, Scripted]:
    model = Scripted(decisions)
    return Response(INCIDENT, model, default_orchestra(), plant.context(), budget), model


def test_steps_run_until_a_wait_and_resume_when_it_is_over(plant: FakePlant) -> None:
    r, model = response(plant, [
        Call("look", "perception_fire_smoke", {"x": 13.0, "y": 10.2}),
        Call("isolate", "actuation_power_isolation", {"circuit_id": "circuit_cnc_a"}),
        Wait("let it settle", 10.0),
        Call("look again", "perception_fire_smoke", {}),
        Finish("out", "resolved"),
    ])
    first = r.step(100.0)
    assert [s.tool for s in first] == ["perception_fire_smoke", "actuation_power_isolation", WAIT]
    assert first[1].data["energized"] is False and first[2].observation == "waiting until t=110.0 s"
    assert r.step(105.0) == [] and r.step(109.9) == []
    last = r.step(110.0)
    assert [s.tool for s in last] == ["perception_fire_smoke", ""] and last[-1].done
    assert r.done and r.outcome == "resolved" and r.step(200.0) == []
    assert [s.index for s in r.steps] == list(range(5))
    assert model.seen == [(0, 100.0), (1, 100.0), (2, 100.0), (3, 110.0), (4, 110.0)]
    assert all(s.reasoner == "scripted" and s.elapsed_ms >= 0 for s in r.steps)


def test_a_wait_for_arrival_ends_early_when_the_walk_does(plant: FakePlant) -> None:
    r, _ = response(plant, [
        Call("walk", "actuation_locomotion", {"action": "go_to", "x": 19.0, "y": 10.5}),
        Wait("until there", 60.0, until_arrived=True),
        Finish("there", "resolved"),
    ])
    r.step(100.0)
    woke = None
    while woke is None:
        plant.advance(1.0)
        if r.step(plant.percepts.now):
            woke = plant.percepts.now
    assert woke < 110.0 and r.outcome == "resolved"


def test_tool_errors_are_observations_and_the_loop_goes_on(plant: FakePlant) -> None:
    r, _ = response(plant, [
        Call("no such tool", "perception_xray", {}),
        Call("bad arguments", "actuation_power_isolation", {"circuit": "c"}),
        Finish("enough", "unresolved"),
    ])
    steps = r.step(100.0)
    assert [s.ok for s in steps] == [False, False, True]
    assert steps[0].observation.startswith("error: no tool 'perception_xray'")
    assert "has no argument 'circuit'" in steps[1].observation and steps[1].data == {}


def test_one_tick_runs_at_most_calls_per_tick_tool_calls(plant: FakePlant) -> None:
    r, _ = response(plant, [Call(f"look {i}", "perception_fire_smoke", {}) for i in range(5)] + [Finish("ok", "resolved")],
                    Budget(calls_per_tick=2))
    assert [len(r.step(100.0 + t)) for t in range(4)] == [2, 2, 2, 0]
    assert r.outcome == "resolved"


def test_the_step_budget_ends_the_response_with_a_clear_final_step(plant: FakePlant) -> None:
    r, _ = response(plant, [Call("look", "perception_fire_smoke", {})] * 10, Budget(max_steps=4))
    steps = r.step(100.0)
    assert len(steps) == 4 and r.outcome == "budget_exhausted"
    final = steps[-1]
    assert final.done and final.tool == "" and "budget exhausted (3 steps)" in final.thought
    assert "the alert stands" in final.thought


def test_the_time_budget_ends_a_response_even_while_it_waits(plant: FakePlant) -> None:
    r, _ = response(plant, [Wait("long watch", 300.0)], Budget(max_duration_s=120.0))
    r.step(100.0)
    assert r.step(200.0) == []
    final = r.step(221.0)
    assert len(final) == 1 and r.outcome == "budget_exhausted" and "121 s since detection" in final[0].thought


def test_a_reasoner_that_raises_ends_its_response_not_the_robot(plant: FakePlant) -> None:
    class Broken(Scripted):
        def decide(self, incident, steps, now):
            raise KeyError("fire_tracks")
    r = Response(INCIDENT, Broken([]), default_orchestra(), plant.context())
    steps = r.step(100.0)
    assert r.outcome == "error" and steps[0].done and "KeyError" in steps[0].thought


def test_decisions_are_validated() -> None:
    with pytest.raises(ValueError):
        Wait("forever", math.inf)
    with pytest.raises(ValueError):
        Wait("never", 0.0)
    with pytest.raises(ValueError):
        Finish("meh", "whatever")
    with pytest.raises(ValueError):
        Budget(max_steps=1)


def test_every_step_goes_on_the_wire_as_a_trace_step(plant: FakePlant) -> None:
    r, _ = response(plant, [Call("x" * 5000, "perception_fire_smoke", {"x": 13.0, "y": 10.2}),
                            Wait("watch", 10.0), Finish("done", "resolved")])
    r.step(100.0)
    r.step(110.0)
    for s in r.steps:
        wire = trace_step(s, "g1_0", INCIDENT.response_id)
        back = decode(encode(wire), TraceStep)
        assert back == wire and back.step == s.index and back.done == s.done
        assert len(back.thought) <= MAX_TEXT and len(back.observation) <= MAX_TEXT
    first = trace_step(r.steps[0], "g1_0", INCIDENT.response_id)
    assert first.arguments == '{"x":13.0,"y":10.2}' and first.thought.endswith("...")
    assert trace_step(r.steps[-1], "g1_0", "g1_0-4").tool == ""
