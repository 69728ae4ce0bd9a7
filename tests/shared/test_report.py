"""The run report's incident records, from a scripted incident put on a real Zenoh session."""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

import pytest
import zenoh

from shared.codec import encode
from shared.keys import Keys
from shared.messages import (
    Alert,
    AlertAck,
    AlertReceipt,
    BmsState,
    CircuitState,
    ClockTick,
    GoalTask,
    IncidentUpdate,
    IntruderSighting,
    Notification,
    Pose2D,
    RobotSimStats,
    RobotState,
    SimStatus,
    Speech,
    SuppressionState,
    TraceStep,
    Twist2D,
    ValveState,
)
from shared.report import REPORT_SCHEMA, RunRecorder, message_kind
from shared.transport import TransportConfig, open_session, put

T0 = 10.0
"""The first ClockTick's stamp: report times count from it."""
KEYS = Keys("report_test")


def _state(stamp: float, x: float, vx: float) -> RobotState:
    return RobotState(robot_id="g1_0", stamp=stamp, pose=Pose2D(x=x, y=2.0), twist=Twist2D(vx=vx), mode="patrol")


def _bms(stamp: float, *, opening: float = 0.15, discharged: bool = False, energized: bool = True) -> BmsState:
    return BmsState(stamp=stamp, valves=[ValveState(valve_id="v1", setpoint=0.65, opening=opening)],
                    suppression=[SuppressionState(system_id="sup_a", zone="floor", discharged=discharged)],
                    circuits=[CircuitState(circuit_id="c1", energized=energized)])


def _step(step: int, stamp: float, tool: str, elapsed: float, done: bool = False, robot: str = "g1_0") -> TraceStep:
    return TraceStep(robot_id=robot, response_id="g1_0-1", step=step, stamp=stamp, reasoner="planner",
                     thought="why", tool=tool, arguments="{}", observation="ok", elapsed_ms=elapsed, done=done)


def _script(session: zenoh.Session) -> None:
    """An intruder incident: alert, receipt, response with a walk and a challenge, notifications,
    sightings, acknowledgement, BMS changes, a perimeter guard's goal (re-sent) and a backup's;
    plus an alert nobody filed and some bad messages."""
    put(session, KEYS.clock, ClockTick(tick=0, stamp=T0, sync=True))
    time.sleep(0.1)
    put(session, KEYS.bms_state, _bms(T0))
    # g1_0 stands until 12, walks 12..20 (a stop at 15..16), stands after.
    for i in range(0, 121):
        t = T0 + i * 0.1
        walking = 2.0 <= i * 0.1 < 10.0 and not 5.0 <= i * 0.1 < 6.0
        put(session, KEYS.state("g1_0"), _state(t, 0.1 * i, 0.5 if walking else 0.0))
    alert = Alert(alert_id="g1_0-1", robot_id="g1_0", stamp=T0 + 2.0, hazard="intruder", severity=0.8,
                  position=(8.0, 2.0, 0.0), summary="unknown person in the cage")
    put(session, KEYS.alert("g1_0-1"), alert)
    put(session, KEYS.alert("g1_0-1"), alert)  # re-sent until receipted: kept once
    put(session, KEYS.alert_receipt("g1_0-1"), AlertReceipt(alert_id="g1_0-1", incident_id="inc-00001",
                                                            stamp=T0 + 2.4))
    put(session, KEYS.incident("inc-00001"), IncidentUpdate(
        incident_id="inc-00001", hazard="intruder", status="open", position=(8.0, 2.0, 0.0), severity=0.8,
        alert_ids=["g1_0-1"], robots=["g1_0"], stamp=T0 + 2.4))
    for i, (t, tool, ms) in enumerate([(2.0, "perception_person_reid", 3.0), (2.0, "actuation_locomotion", 4.5),
                                       (8.0, "actuation_speaker", 1.25)]):
        put(session, KEYS.trace("g1_0"), _step(i, T0 + t, tool, ms))
    put(session, KEYS.trace("g1_0"), _step(0, T0 + 2.0, "perception_person_reid", 99.0))  # a repeat: ignored
    put(session, KEYS.speech("g1_0"), Speech(robot_id="g1_0", stamp=T0 + 8.0, text="Stop. Identify yourself."))
    put(session, KEYS.speech("g1_0"), Speech(robot_id="g1_0", stamp=T0 + 30.0, text="after the response"))
    put(session, KEYS.notify("security"), Notification(robot_id="g1_0", channel="security", alert_id="g1_0-1",
                                                        stamp=T0 + 2.0, text="intruder in the cage"))
    for t in (3.0, 4.0, 11.0):
        put(session, KEYS.intruder("g1_0"), IntruderSighting(robot_id="g1_0", alert_id="g1_0-1", zone="cage",
                                                             stamp=T0 + t, position=(8.0 + t / 10, 2.0)))
    guard = GoalTask(robot_id="g1_1", task_id="perimeter-0001-1-g1_1", stamp=T0 + 3.5, kind="perimeter",
                     goal=(7.123, 4.0), face=(8.0, 3.0), incident_id="inc-00001")
    for _ in range(2):  # re-sent until the robot reports it: kept once
        put(session, KEYS.goal("g1_1"), guard)
    put(session, KEYS.goal("g1_2"), GoalTask(robot_id="g1_2", task_id="dispatch-0001-2-g1_2", stamp=T0 + 3.0,
                                             kind="dispatch", goal=(5.0, 1.0), face=(8.0, 2.0), until=T0 + 303.0))
    put(session, KEYS.goal("g1_1"), GoalTask(robot_id="g1_2", task_id="x-1", stamp=T0 + 4.0, kind="dock",
                                             goal=(0.0, 0.0), face=(1.0, 0.0)))  # another robot's key: bad
    put(session, KEYS.bms_state, _bms(T0 + 5.0, discharged=True, energized=False))
    put(session, KEYS.bms_state, _bms(T0 + 6.0, opening=0.65, discharged=True, energized=False))
    put(session, KEYS.trace("g1_0"), _step(3, T0 + 20.0, "", 0.5, done=True))
    put(session, KEYS.alert_ack("g1_0-1"), AlertAck(alert_id="g1_0-1", incident_id="inc-00001", operator="ana",
                                                    note="security on the way", stamp=T0 + 9.0))
    # An alert the control center never filed, and a notification for it.
    put(session, KEYS.alert("g1_1-1"), Alert(alert_id="g1_1-1", robot_id="g1_1", stamp=T0 + 4.0, hazard="fire",
                                             severity=0.3, stage=2, position=(1.0, 1.0, 0.0)))
    put(session, KEYS.notify("operators"), Notification(robot_id="g1_1", channel="operators",
                                                         alert_id="g1_1-1", stamp=T0 + 4.5))
    # Bad: garbage, a trace step of g1_1 on g1_0's key, an alert on a trace key.
    session.put(KEYS.alert("g1_9-1"), b"\x00not msgpack")
    put(session, KEYS.trace("g1_0"), _step(9, T0 + 3.0, "x", 1.0, robot="g1_1"))
    session.put(KEYS.trace("g1_0"), encode(alert))
    time.sleep(0.3)
    put(session, KEYS.sim_status, SimStatus(
        stamp=T0 + 40.0, tick=800, finished=True,
        robots=[RobotSimStats(robot_id="g1_0", collisions=0, falls=2, resets=1, distance=4.0,
                              pose=Pose2D(x=12.0, y=2.0))]))


@pytest.fixture(scope="module")
def report() -> Iterator[dict[str, Any]]:
    with open_session(TransportConfig()) as session:
        recorder = RunRecorder(session, KEYS)
        try:
            _script(session)
            assert recorder.finished.wait(5.0)
            yield recorder.report({"seed": 3})
        finally:
            recorder.close()


def test_alerts_carry_their_receipt(report: dict[str, Any]) -> None:
    assert report["schema"] == REPORT_SCHEMA and report["seed"] == 3 and report["sim_time"] == 40.0
    first, second = report["alerts"]
    assert first["id"] == "g1_0-1" and first["time"] == 2.0
    assert first["received"] == 2.4 and first["incident"] == "inc-00001"
    assert second["id"] == "g1_1-1" and second["received"] is None and second["incident"] is None


def test_the_incident_record_holds_the_response_and_everything_around_it(report: dict[str, Any]) -> None:
    inc = report["incidents"][0]
    assert inc["id"] == "inc-00001" and inc["hazard"] == "intruder" and inc["status"] == "open"
    assert inc["alerts"] == ["g1_0-1"] and inc["robots"] == ["g1_0"] and inc["position"] == [8.0, 2.0]
    assert inc["opened"] == 2.0 and inc["received"] == 2.4
    assert inc["acknowledged"] == {"time": 9.0, "operator": "ana", "note": "security on the way"}
    (resp,) = inc["responses"]
    assert resp["id"] == "g1_0-1" and resp["robot"] == "g1_0" and resp["reasoners"] == ["planner"]
    assert resp["started"] == 2.0 and resp["ended"] == 20.0
    assert [s["tool"] for s in resp["steps"]] == ["perception_person_reid", "actuation_locomotion",
                                                  "actuation_speaker", ""]
    assert resp["reasoning_ms"] == 3.0 + 4.5 + 1.25 + 0.5  # the repeated step 0 is not counted twice
    # Walking 2..10 s after T0 with a stop from 5 to 6: 7 s (pose samples every 0.1 s).
    assert resp["navigation_s"] == pytest.approx(7.0, abs=0.11)
    assert resp["speech"] == [{"time": 8.0, "text": "Stop. Identify yourself.", "position": [8.0, 2.0]}]
    assert inc["notifications"] == [{"channel": "security", "robot": "g1_0", "alert": "g1_0-1", "time": 2.0,
                                     "text": "intruder in the cage"}]
    assert inc["sightings"] == [{"robot": "g1_0", "alert": "g1_0-1", "zone": "cage", "count": 3, "first": 3.0,
                                 "last": 11.0, "position": [9.1, 2.0]}]


def test_an_unfiled_alert_is_an_incident_of_its_own(report: dict[str, Any]) -> None:
    inc = report["incidents"][1]
    assert inc["id"] is None and inc["alerts"] == ["g1_1-1"] and inc["hazard"] == "fire"
    assert inc["received"] is None and inc["acknowledged"] is None and inc["responses"] == []
    assert [n["channel"] for n in inc["notifications"]] == ["operators"]
    assert len(report["incidents"]) == 2


def test_goals_issued_are_listed_once_each(report: dict[str, Any]) -> None:
    assert report["goals"] == [
        {"robot": "g1_2", "kind": "dispatch", "time": 3.0, "point": [5.0, 1.0], "face": [8.0, 2.0],
         "incident": None, "until": 303.0, "task": "dispatch-0001-2-g1_2"},
        {"robot": "g1_1", "kind": "perimeter", "time": 3.5, "point": [7.12, 4.0], "face": [8.0, 3.0],
         "incident": "inc-00001", "until": None, "task": "perimeter-0001-1-g1_1"},
    ]
    assert report["messages"]["robot.goal"] == 4


def test_each_robot_lists_its_falls_and_resets(report: dict[str, Any]) -> None:
    (robot,) = report["robots"]
    assert (robot["id"], robot["falls"], robot["resets"], robot["distance_m"]) == ("g1_0", 2, 1, 4.0)


def test_bms_changes_are_listed_after_the_first_snapshot(report: dict[str, Any]) -> None:
    assert report["bms"] == [
        {"time": 5.0, "kind": "circuit", "id": "c1", "field": "energized", "value": False},
        {"time": 5.0, "kind": "suppression", "id": "sup_a", "field": "discharged", "value": True},
        {"time": 6.0, "kind": "valve", "id": "v1", "field": "opening", "value": 0.65},
    ]


def test_bad_messages_are_counted_and_dropped(report: dict[str, Any]) -> None:
    assert report["bad_messages"] == 4
    assert all(s["step"] != 9 for i in report["incidents"] for r in i["responses"] for s in r["steps"])
    assert report["messages"]["robot.trace"] == 7 and report["messages"]["notify"] == 2


def test_message_kinds() -> None:
    assert message_kind(KEYS, KEYS.trace("g1_0")) == "robot.trace"
    assert message_kind(KEYS, KEYS.alert_receipt("a-1")) == "alert"
    assert message_kind(KEYS, KEYS.bms_state) == "bms"
    assert message_kind(KEYS, KEYS.notify("security")) == "notify"
