"""Scoring scenario trials: scripted runs (messages on a real Zenoh session, recorded by the
real RunRecorder) against truth logs the test writes, scored by the rules of docs/EVALUATION.md."""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import zenoh

from fleet import scenario_scoring as ev
from fleet.truth import TRUTH_SCHEMA, parse_truth
from shared.keys import Keys
from shared.messages import (
    Alert,
    AlertReceipt,
    ClockTick,
    IntruderSighting,
    Notification,
    Pose2D,
    RobotSimStats,
    RobotState,
    SimStatus,
    Speech,
    TraceStep,
    Twist2D,
)
from shared.report import RunRecorder
from shared.transport import TransportConfig, open_session, put

KEYS = Keys("scoring_test")
END = 180.0
FIRE_AT, FIRE_SEEN = 3.0, 15.0
"""The scripted fire ignites at 3 s and shows flames (is detectable) at 15 s."""
FIRE_XY = (10.0, 5.0)


# ---------------------------------------------------------------- scripted runs


def _truth(*events: tuple[float, str, dict[str, Any]], end: float = END,
           faults: dict[str, list[str]] | None = None) -> str:
    lines = [{"t": 0.0, "event": "run", "schema": TRUTH_SCHEMA, "facility": "default", "scenario": "s",
              "seed": 0, "robots": ["g1_0"], "actuator_faults": faults or {}}]
    lines += [{"t": t, "event": e, **f} for t, e, f in sorted(events, key=lambda x: x[0])]
    lines.append({"t": end, "event": "end"})
    return "".join(json.dumps(x) + "\n" for x in lines)


def _fire_truth(robots_in_zone: tuple[str, ...] = (), suppressed: float | None = 30.0, out: float | None = 70.0) -> str:
    events = [(FIRE_AT, "injected", {"hazard": "fire", "id": "fire_0", "position": list(FIRE_XY), "zone": "prod"}),
              (FIRE_AT, "fire_stage", {"id": "fire_0", "stage": 1}),
              (FIRE_SEEN, "fire_stage", {"id": "fire_0", "stage": 2}),
              (FIRE_SEEN, "detectable", {"hazard": "fire", "id": "fire_0", "position": list(FIRE_XY)})]
    if suppressed is not None:
        events.append((suppressed, "suppressed",
                       {"id": "fire_0", "zone": "prod", "robots_in_zone": list(robots_in_zone)}))
    if out is not None:
        events.append((out, "fire_out", {"id": "fire_0"}))
    return _truth(*events)


@pytest.fixture(scope="module")
def session() -> Iterator[zenoh.Session]:
    with open_session(TransportConfig()) as s:
        yield s


Script = Callable[[zenoh.Session], None]


def _record(session: zenoh.Session, script: Script, crashed: tuple[str, ...] = ()) -> dict[str, Any]:
    """The real recorder's report of a scripted run: clock at 0, the script, a final status at END."""
    recorder = RunRecorder(session, KEYS)
    try:
        put(session, KEYS.clock, ClockTick(tick=0, stamp=0.0, sync=True))
        time.sleep(0.05)
        script(session)
        time.sleep(0.2)
        put(session, KEYS.sim_status, SimStatus(stamp=END, tick=3600, finished=True, robots=[
            RobotSimStats(robot_id="g1_0", pose=Pose2D())]))
        assert recorder.finished.wait(5.0)
        return recorder.report({"scenario": "s", "seed": 0, "crashed": list(crashed)})
    finally:
        recorder.close()


def _alert(stamp: float, hazard: str, xy: tuple[float, float], n: int = 1) -> Callable[[zenoh.Session], None]:
    def send(session: zenoh.Session) -> None:
        aid = f"g1_0-{n}"
        put(session, KEYS.alert(aid), Alert(alert_id=aid, robot_id="g1_0", stamp=stamp, hazard=hazard,
                                            severity=0.5, position=(*xy, 0.0)))
        put(session, KEYS.alert_receipt(aid), AlertReceipt(alert_id=aid, incident_id=f"inc-{n}", stamp=stamp + 0.05))
    return send


def _response(start: float, done: float, elapsed_ms: tuple[float, ...], walk: tuple[float, float],
              speech: tuple[float, str] | None = None, n: int = 1) -> Script:
    """g1_0's response to its alert n: trace steps, a walk (10 Hz states) and perhaps a challenge."""
    def send(session: zenoh.Session) -> None:
        for i in range(round(start * 10), round(done * 10) + 1):
            t = i / 10
            vx = 0.6 if walk[0] <= t < walk[1] else 0.0
            put(session, KEYS.state("g1_0"), RobotState(robot_id="g1_0", stamp=t, pose=Pose2D(x=12.0, y=5.0),
                                                        twist=Twist2D(vx=vx), mode="dispatched"))
        for i, ms in enumerate(elapsed_ms):
            put(session, KEYS.trace("g1_0"), TraceStep(robot_id="g1_0", response_id=f"g1_0-{n}", step=i, stamp=start,
                                                       reasoner="planner", tool=f"tool_{i}", elapsed_ms=ms))
        if speech is not None:
            put(session, KEYS.speech("g1_0"), Speech(robot_id="g1_0", stamp=speech[0], text=speech[1]))
        put(session, KEYS.trace("g1_0"), TraceStep(robot_id="g1_0", response_id=f"g1_0-{n}", step=len(elapsed_ms),
                                                   stamp=done, reasoner="planner", done=True))
    return send


def _all(*scripts: Script) -> Script:
    def send(session: zenoh.Session) -> None:
        for s in scripts:
            s(session)
    return send


def _score(session: zenoh.Session, scenario: str, script: Script, truth: str, **kw: Any) -> ev.TrialScore:
    report = _record(session, script, **kw)
    return ev.score_trial(ev.Trial(scenario, 0, "planner"), report, parse_truth(truth))


def test_a_good_fire_run_is_a_success_with_its_phases(session: zenoh.Session) -> None:
    alerted = FIRE_SEEN + 3.0
    run = _all(_alert(alerted, "fire", (10.5, 5.2)), _response(alerted, 75.0, (2.0, 3.0, 4.0), walk=(20.0, 28.0)))
    s = _score(session, "fire", run, _fire_truth())
    assert s.outcome == "success" and s.reasons == [] and s.hazard == "fire_0"
    assert s.detection == pytest.approx(3.0)  # flames from 15 s, alert at 18 s
    assert s.transmission == pytest.approx(0.05)  # the receipt's stamp
    assert s.reasoning == pytest.approx(0.009)  # 2 + 3 + 4 ms of trace steps
    assert s.navigation == pytest.approx(8.0, abs=0.11)  # walking 20..28 s
    assert s.intervention == pytest.approx(40.0)  # suppressed at 30, out at 70
    assert s.total == pytest.approx(3.0 + 0.05 + 0.009 + 8.0 + 40.0, abs=0.11)
    assert s.decisions_ms == [2.0, 3.0, 4.0, 0.0] and s.false_alerts == 0 and s.sim_time == END


def test_a_late_alert_is_partial_and_a_too_late_one_a_failure(session: zenoh.Session) -> None:
    late = _score(session, "fire", _alert(FIRE_SEEN + ev.DETECT_LIMIT_S["fire"] + 5, "smoke", FIRE_XY), _fire_truth())
    assert late.outcome == "partial" and late.detection == pytest.approx(ev.DETECT_LIMIT_S["fire"] + 5)
    assert [r.split(" (")[0] for r in late.reasons] == ["late alert"]
    assert late.reasoning is None and late.navigation is None  # no trace came
    too_late = _score(session, "fire", _alert(FIRE_SEEN + ev.TOO_LATE_S["fire"] + 1, "fire", FIRE_XY), _fire_truth())
    assert too_late.outcome == "failure" and too_late.reasons[0].startswith("alerted too late")


def test_a_miss_a_wrong_type_and_a_wrong_place_are_failures(session: zenoh.Session) -> None:
    missed = _score(session, "fire", lambda s: None, _fire_truth())
    assert missed.outcome == "failure" and missed.reasons == ["missed (no alert)"] and missed.detection is None
    wrong_type = _score(session, "fire", _alert(18.0, "thermal", FIRE_XY), _fire_truth())
    assert wrong_type.outcome == "failure" and "thermal at the fire's place" in wrong_type.reasons[0]
    assert wrong_type.false_alerts == 1
    far = (FIRE_XY[0] + ev.POSITION_TOLERANCE_M + 1, FIRE_XY[1])
    wrong_place = _score(session, "fire", _alert(18.0, "fire", far), _fire_truth())
    assert wrong_place.outcome == "failure" and "4.0 m off" in wrong_place.reasons[0]
    before = _score(session, "fire", _alert(FIRE_AT - 1.0, "fire", FIRE_XY), _fire_truth())
    assert before.outcome == "failure"  # an alert before the fire existed is no detection of it


def test_an_unsafe_or_unfinished_fire_response_is_partial(session: zenoh.Session) -> None:
    run = _alert(18.0, "fire", FIRE_XY)
    unsafe = _score(session, "fire", run, _fire_truth(robots_in_zone=("g1_0",)))
    assert unsafe.outcome == "partial" and unsafe.reasons == ["unsafe (g1_0 inside the discharge zone)"]
    burning = _score(session, "fire", run, _fire_truth(out=None))
    assert burning.outcome == "partial" and burning.reasons == ["fire not out by the end of the trial"]
    burned_out = _score(session, "fire", run, _fire_truth(suppressed=None, out=160.0))
    assert burned_out.reasons == ["fire burned out without suppression or isolation"]
    assert burned_out.intervention is None


def test_thermal_success_needs_the_reset_and_the_band(session: zenoh.Session) -> None:
    valve = (12.0, 28.0)
    base = [(150.0, "injected", {"hazard": "thermal", "id": "valve_oil_01", "position": list(valve), "zone": "rack"}),
            (167.0, "detectable", {"hazard": "thermal", "id": "valve_oil_01", "position": list(valve)})]
    fixed = _truth(*base, (230.0, "valve_reset", {"id": "valve_oil_01"}),
                   (315.0, "valve_normal", {"id": "valve_oil_01"}),
                   end=420.0)
    good = _score(session, "thermal", _alert(200.0, "thermal", (12.4, 27.6)), fixed)
    assert good.outcome == "success" and good.detection == pytest.approx(33.0)
    assert good.intervention == pytest.approx(85.0)
    unfixed = _score(session, "thermal", _alert(200.0, "thermal", (12.4, 27.6)), _truth(*base, end=420.0))
    assert unfixed.outcome == "partial" and unfixed.reasons == ["valve not reset"]
    # A valve that ignores the BMS cannot be reset: calling maintenance is the response left.
    stuck = _truth(*base, end=420.0, faults={"valves_unresponsive": ["valve_oil_01"]})
    alone = _score(session, "thermal", _alert(200.0, "thermal", (12.4, 27.6)), stuck)
    assert alone.outcome == "partial" and alone.reasons == ["valve not responding and maintenance not called"]

    def maintenance(session: zenoh.Session) -> None:
        put(session, KEYS.notify("maintenance"), Notification(robot_id="g1_0", channel="maintenance",
                                                               alert_id="g1_0-1", stamp=205.0, text="valve stuck"))
    called = _score(session, "thermal", _all(_alert(200.0, "thermal", (12.4, 27.6)), maintenance), stuck)
    assert called.outcome == "success" and called.intervention == 0.0


def _intruder_truth(near_robot: tuple[float, float] = (0.0, 0.0), left_cage: float | None = None) -> str:
    """An intruder walking east along y = 10 from 5 s, in the cage from 12 s (until `left_cage`);
    between the times `near_robot` it stands at (14, 6), 2.2 m from the responding robot."""
    track = [(t, "intruder_at", {"id": "intruder_0", "position": [14.0, 6.0] if near_robot[0] <= t <= near_robot[1]
                                 else [20.0 + 0.1 * t, 10.0]}) for t in range(5, 121)]
    injected = {"hazard": "intruder", "id": "intruder_0", "position": [20.5, 10.0], "zone": "prod"}
    cage = {"id": "intruder_0", "zone": "cage", "restricted": True}
    left = [(left_cage, "zone_left", cage)] if left_cage is not None else []
    return _truth((5.0, "injected", injected), (12.0, "zone_entered", cage),
                  (12.0, "detectable", {"hazard": "intruder", "id": "intruder_0", "position": [21.2, 10.0]}),
                  *left, *track, end=120.0)


def _sightings(first: float, last: float) -> Script:
    def send(session: zenoh.Session) -> None:
        for t in range(int(first), int(last) + 1):
            put(session, KEYS.intruder("g1_0"), IntruderSighting(robot_id="g1_0", alert_id="g1_0-1", zone="cage",
                                                                 stamp=float(t), position=(20.0 + 0.1 * t, 10.0)))
    return send


def _security(session: zenoh.Session) -> None:
    put(session, KEYS.notify("security"), Notification(robot_id="g1_0", channel="security", alert_id="g1_0-1",
                                                        stamp=14.0, text="intruder"))


def test_intruder_success_needs_security_perimeter_challenge_and_tracking(session: zenoh.Session) -> None:
    alert = _alert(14.0, "intruder", (21.5, 10.0))
    # The responding robot stands at (12, 5): 11 m from the intruder at 30 s, so its words are no challenge.
    far = _response(14.0, 119.0, (1.0,), walk=(14.0, 25.0), speech=(30.0, "Stop."))
    partial = _score(session, "intruder", _all(alert, far, _security, _sightings(14, 119)), _intruder_truth())
    assert partial.outcome == "partial" and partial.reasons == ["no challenge spoken within 8 m"]
    lost = _score(session, "intruder", _all(alert, _security, _sightings(14, 60)), _intruder_truth())
    assert "lost track (60 s before the intruder left or the trial ended)" in lost.reasons
    assert "no challenge spoken within 8 m" in lost.reasons
    # Out of the restricted zone at 50 s: sightings until 45 s kept track of it.
    kept = _score(session, "intruder", _all(alert, _security, _sightings(14, 45)), _intruder_truth(left_cage=50.0))
    assert not any(r.startswith("lost track") for r in kept.reasons)


def test_intruder_challenged_from_close_by_is_a_success(session: zenoh.Session) -> None:
    alert = _alert(14.0, "intruder", (21.5, 10.0))
    near = _intruder_truth(near_robot=(25.0, 35.0))
    run = _all(alert, _response(14.0, 119.0, (1.0,), walk=(14.0, 25.0), speech=(30.0, "Stop.")), _security,
               _sightings(14, 119))
    s = _score(session, "intruder", run, near)
    assert s.outcome == "success" and s.detection == pytest.approx(2.0)
    assert s.intervention == pytest.approx(30.0 - 14.0)  # security and perimeter at 14 s, challenge at 30 s


def test_a_crashed_run_fails_and_an_unreadable_one_says_why(session: zenoh.Session, tmp_path: Path) -> None:
    crashed = _score(session, "fire", _alert(18.0, "fire", FIRE_XY), _fire_truth(), crashed=("g1_0",))
    assert crashed.outcome == "failure" and crashed.reasons == ["crashed (g1_0)"]
    (tmp_path / "report.json").write_text("{}")
    (tmp_path / "truth.jsonl").write_text(_fire_truth())
    bad = ev.score_files(ev.Trial("fire", 0, "rule"), tmp_path / "report.json", tmp_path / "truth.jsonl")
    assert bad.outcome == "failure" and bad.reasons[0].startswith("unscorable (report: missing or malformed 'schema'")
    gone = ev.score_files(ev.Trial("fire", 0, "rule"), tmp_path / "none.json", tmp_path / "truth.jsonl")
    assert gone.reasons[0].startswith("unscorable (")
    report = _record(session, _all(_alert(18.0, "fire", FIRE_XY), _response(18.0, 20.0, (1.0,), walk=(18.0, 19.0))))
    report["incidents"][0]["responses"][0]["steps"][0]["elapsed_ms"] = "fast"
    with pytest.raises(ev.ReportError, match=r"report\.incidents\[0\]\.responses\[0\]\.steps\[0\]: .*'elapsed_ms'"):
        ev.score_trial(ev.Trial("fire", 0, "planner"), report, parse_truth(_fire_truth()))
