"""The web map's render thread on a real viser server: a held robot's goal marker comes and goes
with its goal, and the alert view is pulled from its source when told it changed."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import pytest

from control_center.alerts import AlertsView, AlertView
from control_center.snapshot import FleetSnapshot, IntruderView, RobotView
from control_center.store import IncidentRow
from control_center.webmap import WebMap, goal_text
from shared.facility import load_facility
from shared.messages import GoalTask, Pose2D, RobotState, Twist2D


@pytest.fixture
def webmap(free_port):
    wm = WebMap(load_facility("default"), port=free_port())
    yield wm
    wm.close()


def _view(goal: GoalTask | None, stamp: float) -> FleetSnapshot:
    state = RobotState(robot_id="g1_1", stamp=stamp, pose=Pose2D(x=40.0, y=5.0), twist=Twist2D(),
                       mode="dispatched" if goal else "patrol", task_id=goal.task_id if goal else "patrol-1")
    return FleetSnapshot(stamp, True, (RobotView(state, state.task_id, stamp, goal),))


def test_a_goal_marker_follows_the_goal(webmap, wait_until):
    goal = GoalTask(robot_id="g1_1", task_id="dispatch-0000-1-g1_1", stamp=1.0, kind="dispatch", goal=(44.7, 6.7),
                    face=(46.0, 10.0), incident_id="inc-00001", until=301.0)
    assert goal_text("g1_1", goal) == "g1_1 · dispatch goal"
    webmap.show(_view(goal, 1.0))
    nodes = lambda: webmap._state.robots.get("g1_1")  # noqa: E731
    table = lambda: webmap._state.status.content  # noqa: E731 - written after the scene nodes
    wait_until(lambda: nodes() is not None and nodes().goal is not None and "dispatch at (44.7, 6.7)" in table(),
               what="the goal marker and the table's goal")
    marker, label = nodes().goal
    assert tuple(marker.position[:2]) == pytest.approx((44.7, 6.7)) and label.text == "g1_1 · dispatch goal"
    webmap.show(_view(None, 2.0))
    wait_until(lambda: nodes().goal is None and "dispatch at" not in table(), what="the marker gone with the goal")


def test_the_alert_view_is_pulled_when_it_changed(webmap, wait_until):
    fire = IncidentRow(incident_id="inc-00001", hazard="fire", status="open", position=(20.0, 10.0, 0.5),
                       severity=0.8, priority=3, opened=1.0, last_alert=1.0, updated=1.0, acknowledged_by="",
                       escalated_at=None)
    alert = AlertView(alert_id="g1_2-1", robot_id="g1_2", stamp=1.0, hazard="fire", severity=0.8, stage=2,
                      summary="flames", rgb_jpeg=b"", thermal_jpeg=b"", incident_id="inc-00001", status="open")
    views = [AlertsView()]
    webmap.watch_alerts(lambda: views[-1])
    wait_until(lambda: webmap._state.shown_alerts is views[0], what="the empty view")
    views.append(AlertsView((alert,), (fire,)))
    webmap.alerts_changed()
    wait_until(lambda: "g1_2-1" in webmap._state.alert_rows and "inc-00001" in webmap._state.hazards,
               what="the alert row and its hazard marker")
    row = webmap._state.alert_rows["g1_2-1"]
    assert "flames" in row.content and not row.button.disabled and not row.resolve.disabled
    views.append(AlertsView((replace(alert, status="resolved", resolved_by="Grace"),), ()))
    webmap.alerts_changed()
    wait_until(lambda: row.resolve.disabled and not webmap._state.hazards, what="resolved: buttons off, marker gone")
    assert row.button.disabled and "resolved by Grace" in row.content


def test_a_new_snapshot_waits_for_its_slot_not_a_whole_period(webmap):
    """Sleeping a full period past a snapshot that came just before its slot halved the map's
    rate (5.7 instead of 10 updates a second with 20 robots)."""
    st = webmap._state
    st.stop.set()
    st.wake.set()
    st.thread.join(timeout=2.0)  # drive the loop's timing by hand
    now = time.monotonic()
    assert webmap._until_due(now + 1.0, now + 1.0) == pytest.approx(0.1)  # nothing waits: a period
    webmap.show(_view(None, 1.0))
    assert 0.9 < webmap._until_due(now + 1.0, now + 5.0) <= 1.0
    assert webmap._until_due(now - 1.0, now + 5.0) == 0.0


def test_an_intruder_is_drawn_with_its_trail_and_predicted_path_and_goes_with_it(webmap, wait_until):
    intruder = IntruderView("chemical_storage", trail=((48.0, 32.0), (49.0, 32.0), (50.0, 32.0)),
                            predicted=((51.0, 32.0), (52.0, 32.0)))
    webmap.show(replace(_view(None, 1.0), intruders=(intruder,)))
    nodes = lambda: webmap._state.intruders.get("chemical_storage")  # noqa: E731
    wait_until(lambda: nodes() is not None and nodes().key != (), what="the intruder's nodes")
    n = nodes()
    assert n.trail.visible and n.trail.points.shape == (2, 2, 3) and tuple(n.trail.points[-1, 1, :2]) == (50.0, 32.0)
    assert n.predicted.visible and tuple(n.predicted.points[0, 0, :2]) == (50.0, 32.0)
    assert tuple(n.predicted.points[-1, 1, :2]) == (52.0, 32.0)
    assert tuple(n.marker.position[:2]) == (50.0, 32.0) and "chemical_storage" in n.label.text
    webmap.show(_view(None, 2.0))
    wait_until(lambda: nodes() is None, what="the intruder gone from the map")


def test_a_hot_spot_lights_up_its_stretch_of_pipe(webmap, wait_until):
    from control_center.floorplan import hot_stretch

    facility = load_facility("default")
    assert hot_stretch(facility, (-40.0, -40.0)) is None  # no pipe within reach
    hot = IncidentRow(incident_id="inc-00002", hazard="thermal", status="open", position=(10.0, 27.9, 3.4),
                      severity=0.6, priority=2, opened=1.0, last_alert=1.0, updated=1.0, acknowledged_by="",
                      escalated_at=None)
    fire = replace(hot, incident_id="inc-00003", hazard="fire", position=(20.0, 10.0, 0.5))
    webmap.watch_alerts(lambda: AlertsView((), (hot, fire)))
    wait_until(lambda: {"inc-00002", "inc-00003"} <= set(webmap._state.hazards), what="both hazard markers")
    pipe = webmap._state.hazards["inc-00002"].pipe
    assert pipe is not None and webmap._state.hazards["inc-00003"].pipe is None
    pts = pipe.points.reshape(-1, 3)
    # On pipe_thermal_oil (y = 28, 3.4 m up), 1.5 m either side of the hot spot.
    assert np.allclose(pts[:, 1:], (28.0, 3.4)) and pts[:, 0].min() == pytest.approx(8.5)
    assert pts[:, 0].max() == pytest.approx(11.5)
