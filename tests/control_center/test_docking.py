"""Docking: low robots to the nearest free dock on foot, never two on one dock, release charged.

CHEM stands in the chemical storage, just north of its south wall: dock_3 is the nearest as
the crow flies (6.6 m), but on foot, round through the south door, dock_6 is (11.8 m against
13.0 m). NEAR_CHEM, a metre away, has the same order (11.0 m, 12.3 m).
"""

from __future__ import annotations

import math

import pytest

from control_center.docking import DockingService, check_thresholds
from control_center.goals import GoalBook, GoalRequest
from control_center.store import AlertStore
from shared.facility import load_facility
from shared.keys import Keys
from shared.messages import Pose2D, RobotState, Twist2D
from tests.support.patrol import split_covers_all

FACILITY = load_facility("default")
DOCKS = {d.id: d.position for d in FACILITY.docks}
CHEM, NEAR_CHEM, FLOOR = (45.0, 27.5), (46.0, 28.0), (17.0, 4.5)
CHECKPOINTS = sorted(c.id for c in FACILITY.checkpoints)


def _low(robot_id: str, xy: tuple[float, float], battery: float, mode: str = "patrol") -> RobotState:
    return RobotState(robot_id=robot_id, stamp=1.0, pose=Pose2D(x=xy[0], y=xy[1]), twist=Twist2D(), mode=mode,
                      battery=battery)


@pytest.fixture
def book(tmp_path):
    with AlertStore(tmp_path / "dock.db") as store:
        yield GoalBook(store, "0000")


def test_the_premise_straight_and_walking_nearest_differ(book):
    service = DockingService(FACILITY)
    assert min(DOCKS, key=lambda d: math.dist(CHEM, DOCKS[d])) == "dock_3"
    dock, walk = service.nearest_free(CHEM, book)
    assert dock == "dock_6" and walk == pytest.approx(11.79, abs=0.05)


def test_a_low_robot_docks_at_the_nearest_free_dock_and_is_released_charged(book):
    service = DockingService(FACILITY)
    robots = {"g1_0": _low("g1_0", CHEM, 0.30), "g1_1": _low("g1_1", FLOOR, 0.87)}
    service.step(10.0, robots, book)
    assert book.held == {}  # 0.30 is not below 0.25
    robots["g1_0"] = _low("g1_0", CHEM, 0.24)
    service.step(11.0, robots, book)
    task = book.task("g1_0")
    assert list(book.held) == ["g1_0"] and book.held["g1_0"].owner == "dock/dock_6"
    assert task.kind == "dock" and task.goal == DOCKS["dock_6"] and task.until == 0.0
    assert task.face == (30.0, 20.0)  # the plant's middle
    service.step(12.0, robots, book)
    assert book.task("g1_0") == task  # held, not re-issued
    robots["g1_0"] = _low("g1_0", DOCKS["dock_6"], 0.949, mode="dispatched")
    service.step(500.0, robots, book)
    assert book.task("g1_0") == task
    robots["g1_0"] = _low("g1_0", DOCKS["dock_6"], 0.95, mode="dispatched")
    service.step(501.0, robots, book)
    assert book.held == {}
    actions = [(a.robot_id, a.action, a.detail.get("reason")) for a in book.store.actions("")]
    assert actions == [("g1_0", "dock", None), ("g1_0", "release", "charged to 95%")]


def test_two_low_robots_get_two_docks_the_emptiest_chooses_first(book):
    service = DockingService(FACILITY)
    robots = {"g1_0": _low("g1_0", CHEM, 0.20), "g1_1": _low("g1_1", NEAR_CHEM, 0.15)}
    service.step(1.0, robots, book)
    assert {r: h.owner for r, h in book.held.items()} == {"g1_1": "dock/dock_6", "g1_0": "dock/dock_3"}
    assert service.free_docks(book) == ["dock_1", "dock_2", "dock_4", "dock_5"]


def test_a_robot_waits_while_every_dock_is_taken(book):
    service = DockingService(FACILITY)
    for i, d in enumerate(sorted(DOCKS)):
        book.hold(f"g1_{i}", f"dock/{d}", GoalRequest("dock", DOCKS[d], service.face), 0.0)
    late = {"g1_9": _low("g1_9", FLOOR, 0.1)}
    service.step(1.0, late, book)
    assert book.task("g1_9") is None
    book.release("g1_2", 2.0, "test")  # dock_3 frees up
    service.step(3.0, late, book)
    assert book.held["g1_9"].owner == "dock/dock_3"


def test_guards_and_backups_dock_only_when_critical_and_fallen_robots_never(book):
    service = DockingService(FACILITY)
    book.hold("g1_0", "dispatch/inc-1", GoalRequest("dispatch", FLOOR, CHEM, "inc-1", 300.0), 0.0)
    robots = {"g1_0": _low("g1_0", FLOOR, 0.2, mode="dispatched"), "g1_1": _low("g1_1", CHEM, 0.05, mode="fallen")}
    service.step(1.0, robots, book)
    assert book.held["g1_0"].owner == "dispatch/inc-1" and "g1_1" not in book.held
    robots["g1_0"] = _low("g1_0", FLOOR, 0.09, mode="dispatched")
    service.step(2.0, robots, book)
    assert book.held["g1_0"].owner.startswith("dock/") and book.task("g1_0").kind == "dock"
    assert [(a.action, a.detail.get("reason")) for a in book.store.actions("inc-1")] == [
        ("dispatch", None), ("release", "battery critical (9%)")]


@pytest.mark.parametrize("below, above, critical", [(0.25, 0.25, 0.1), (0.25, 0.95, 0.3), (0.25, 1.1, 0.1),
                                                     (float("nan"), 0.95, 0.1), (0.25, 0.95, -0.1)])
def test_bad_thresholds_are_refused(below, above, critical):
    with pytest.raises(ValueError, match="battery thresholds"):
        check_thresholds(below, above, critical)


def test_bad_threshold_flags_stop_the_control_center(capsys):
    from control_center.__main__ import main

    assert main(["--headless", "--dock-below", "0.5", "--undock-above", "0.4"]) == 2
    assert "battery thresholds" in capsys.readouterr().err


def _covers_all(*robots) -> bool:
    return split_covers_all(robots, CHECKPOINTS)


@pytest.mark.slow
def test_the_control_center_docks_low_robots_re_splits_and_releases_them(
        start_center, connect, make_robot, publish_states, free_port, wait_until, tmp_path):
    port = free_port()
    start_center("--headless", "--mode", "peer", "--listen", f"tcp/127.0.0.1:{port}", "--db",
                 str(tmp_path / "dock.db"))
    session, keys = connect(port), Keys()
    first = make_robot(session, keys, "g1_0", CHEM)
    second = make_robot(session, keys, "g1_1", NEAR_CHEM)
    other = make_robot(session, keys, "g1_2", FLOOR)
    publish_states([first, second, other])
    wait_until(lambda: _covers_all(first, second, other), what="the three-robot patrol")

    first.battery = 0.2
    wait_until(lambda: first.holding is not None, what="the low robot sent to dock")
    assert first.holding.kind == "dock" and first.holding.goal == DOCKS["dock_6"]  # nearest on foot
    wait_until(lambda: _covers_all(second, other), what="the others covering its checkpoints")

    second.battery = 0.2  # its nearest dock, dock_6, is taken: the next nearest
    wait_until(lambda: second.holding is not None, what="the second low robot sent to dock")
    assert second.holding.kind == "dock" and second.holding.goal == DOCKS["dock_3"]
    wait_until(lambda: other.task is not None and sorted(other.task.checkpoints) == CHECKPOINTS,
               what="the last robot patrolling everything")

    first.battery = 0.96  # charged on its dock
    wait_until(lambda: first.holding is None and _covers_all(first, other), what="the charged robot released")
    assert second.holding is not None
    second.battery = 0.97
    wait_until(lambda: second.holding is None and _covers_all(first, second, other),
               what="both back in a three-robot patrol")
