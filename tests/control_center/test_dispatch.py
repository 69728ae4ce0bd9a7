"""Dispatch by walking distance: the rule, the choice with a wall between, release and re-split.

The fire is in the electrical room. g1_0 stands just north of the room's north wall (4 m as
the crow flies, 15.5 m on foot round to the door); g1_1 stands on the production floor by
the door (7.8 m straight, 9.2 m on foot). The robot that saw the fire is never its backup.
"""

from __future__ import annotations

import math
import time

import pytest

from control_center.alerts import AlertService
from control_center.dispatch import Dispatcher, backups_needed
from control_center.geodesic import geodesic_map
from control_center.goals import GoalBook
from control_center.store import AlertStore
from shared.facility import load_facility
from shared.keys import Keys
from shared.messages import Alert, IncidentUpdate, Pose2D, RobotState, TraceStep, Twist2D
from shared.transport import DropCounter, put, typed_handler
from tests.support.patrol import split_covers_all

FACILITY = load_facility("default")
FIRE = (46.0, 10.0)
BEHIND_WALL, BY_DOOR, FINDER = (47.0, 14.0), (40.0, 5.0), (45.0, 8.0)
CHECKPOINTS = sorted(c.id for c in FACILITY.checkpoints)


def _fire(alert_id: str, stage: int, stamp: float) -> Alert:
    return Alert(alert_id=alert_id, robot_id="g1_9", stamp=stamp, hazard="fire", severity=0.3 + 0.2 * stage,
                 stage=stage, position=(*FIRE, 0.5), summary=f"stage {stage} fire at the transformer")


def dispatch_a_backup(session, keys: Keys, make_robot, publish_states, wait_until):
    """Two stand-in robots patrolling with a running control center; g1_9 alerts a stage-2 fire and
    g1_1 is dispatched as its backup. Returns the IncidentUpdates seen (and their subscriber),
    the backup and the finder."""
    updates: list[IncidentUpdate] = []
    sub = session.declare_subscriber(keys.incident("*"), typed_handler(
        IncidentUpdate, lambda _k, m: updates.append(m), DropCounter()))
    backup, finder = make_robot(session, keys, "g1_1", BY_DOOR), make_robot(session, keys, "g1_9", FINDER)
    publish_states([backup, finder])
    wait_until(lambda: backup.task is not None and finder.task is not None, what="the patrol")
    put(session, keys.alert("g1_9-1"), _fire("g1_9-1", 2, time.time()))
    wait_until(lambda: backup.holding is not None, what="a backup dispatched")
    return updates, sub, backup, finder


def test_the_rule():
    assert [backups_needed("fire", s, 0.9) for s in (1, 2, 3, 4)] == [0, 1, 2, 2]
    assert backups_needed("fire", 0, 0.5) == 1 and backups_needed("fire", 0, 0.49) == 0
    assert backups_needed("thermal", 0, 0.7) == 1 and backups_needed("thermal", 0, 0.6) == 0
    assert backups_needed("intruder", 0, 1.0) == backups_needed("smoke", 2, 1.0) == 0


def test_the_premise_a_wall_between():
    gm = geodesic_map(FACILITY)
    dist, _ = gm.field(FIRE)
    walk = {p: dist[gm.cell_of(p)] for p in (BEHIND_WALL, BY_DOOR)}
    assert math.dist(BEHIND_WALL, FIRE) < math.dist(BY_DOOR, FIRE)
    assert walk[BY_DOOR] < walk[BEHIND_WALL] - 5


def _state(robot_id: str, xy: tuple[float, float], mode: str = "patrol") -> RobotState:
    return RobotState(robot_id=robot_id, stamp=1.0, pose=Pose2D(x=xy[0], y=xy[1]), twist=Twist2D(), mode=mode)


def test_hold_time_ends_a_dispatch_and_busy_robots_are_not_sent(tmp_path):
    with AlertStore(tmp_path / "d.db") as store:
        alerts = AlertService(store, Keys(), realtime=False)
        book, dispatcher = GoalBook(store, "0000"), Dispatcher(FACILITY, Keys(), store, hold=30.0)
        alert = _fire("g1_9-1", 2, 100.0)
        incident = alerts.ingest(alert, 100.0)
        robots = {"g1_0": _state("g1_0", BEHIND_WALL), "g1_1": _state("g1_1", BY_DOOR, mode="charging"),
                  "g1_9": _state("g1_9", FINDER)}
        dispatcher.step(100.0, [(alert, incident)], robots, book)
        assert list(book.held) == ["g1_0"]  # g1_1 is charging, g1_9 found the fire
        task = book.task("g1_0")
        assert task.kind == "dispatch" and task.until == 130.0 and task.incident_id == incident
        dispatcher.step(129.9, [], robots, book)
        assert list(book.held) == ["g1_0"]
        dispatcher.step(130.0, [], robots, book)
        assert book.held == {}
        assert [(a.action, a.detail.get("reason")) for a in store.actions(incident)] == [
            ("dispatch", None), ("release", "hold time over")]
        # A call nobody is free for stands (answered once someone is) and lapses without news.
        later = _fire("g1_9-2", 3, 200.0)
        dispatcher.step(200.0, [(later, alerts.ingest(later, 200.0))], {"g1_9": robots["g1_9"]}, book)
        assert book.held == {} and dispatcher._needs
        dispatcher.step(229.0, [], {"g1_9": robots["g1_9"], "g1_0": robots["g1_0"]}, book)
        assert list(book.held) == ["g1_0"]
        book.release("g1_0", 229.5, "test")
        dispatcher.step(230.0, [], {"g1_9": robots["g1_9"]}, book)
        assert dispatcher._needs == {}


def _covers_all(*robots) -> bool:
    return split_covers_all(robots, CHECKPOINTS)


@pytest.mark.slow
def test_dispatch_picks_the_shorter_walk_then_releases(start_center, connect, make_robot, publish_states,
                                                       free_port, wait_until, tmp_path):
    port, db = free_port(), tmp_path / "dispatch.db"
    center = start_center("--headless", "--mode", "peer", "--listen", f"tcp/127.0.0.1:{port}", "--db", str(db),
                          "--dispatch-hold", "120")
    session, keys = connect(port), Keys()
    behind = make_robot(session, keys, "g1_0", BEHIND_WALL)
    by_door = make_robot(session, keys, "g1_1", BY_DOOR)
    finder = make_robot(session, keys, "g1_9", FINDER)
    publish_states([behind, by_door, finder])
    wait_until(lambda: _covers_all(behind, by_door, finder), what="the three-robot patrol")
    put(session, keys.alert("g1_9-1"), _fire("g1_9-1", 2, time.time()))
    wait_until(lambda: by_door.holding is not None, what="a backup dispatched")
    goal = by_door.holding
    assert goal.kind == "dispatch" and goal.face == pytest.approx(FIRE) and goal.until == pytest.approx(
        goal.stamp + 120)
    dist, _ = geodesic_map(FACILITY).field(FIRE)
    assert 3.0 < dist[geodesic_map(FACILITY).cell_of(goal.goal)] <= 4.0  # 4 m of walking short of it
    assert not behind.goals and not finder.goals
    wait_until(lambda: _covers_all(behind, finder), what="the others re-covering the patrol")

    put(session, keys.alert("g1_9-2"), _fire("g1_9-2", 3, time.time()))  # it grows: a second backup
    wait_until(lambda: behind.holding is not None, what="the second backup")
    assert behind.holding.incident_id == goal.incident_id and by_door.holding == goal
    wait_until(lambda: finder.task is not None and sorted(finder.task.checkpoints) == CHECKPOINTS,
               what="the finder patrolling everything")

    put(session, keys.trace("g1_9"), TraceStep(robot_id="g1_9", response_id="g1_9-1", step=5, stamp=time.time(),
                                               reasoner="planner", thought="fire out", done=True))
    wait_until(lambda: behind.holding is None and by_door.holding is None and _covers_all(behind, by_door, finder),
               what="both released to a three-robot patrol")
    assert center.stop() == 0
    with AlertStore(db) as store:
        actions = [(a.robot_id, a.action, a.detail.get("reason")) for a in store.actions(goal.incident_id)]
    assert actions == [("g1_1", "dispatch", None), ("g1_0", "dispatch", None),
                       ("g1_0", "release", "response done"), ("g1_1", "release", "response done")]
