"""Intruder perimeter end to end: the control center process, stand-in robots on real zenoh.

A robot tracking an intruder in the chemical store publishes IntruderSightings. The control
center must send the free robots GoalTasks onto the guard points that cut the store's exits
(the door the intruder heads for first while only one robot is free), move them as the
intruder turns, never take the tracking robot, keep the others patrolling every checkpoint,
and release everyone to patrol once sightings stop.
"""

from __future__ import annotations

import math
import threading
import time

import pytest

from control_center.perimeter import PerimeterPlanner
from shared.clock import TickBarrier
from shared.facility import load_facility
from shared.keys import Keys
from shared.messages import Alert, ClockTick, IntruderSighting
from shared.transport import put
from tests.support.patrol import split_covers_all

pytestmark = pytest.mark.slow

FACILITY = load_facility("default")
ZONE = next(z for z in FACILITY.zones if z.id == "chemical_storage")
PLANNER = PerimeterPlanner(ZONE, FACILITY)
SOUTH, WEST = (PLANNER.points[i] for i in sorted(range(2), key=lambda k: PLANNER.openings[k].centre[1]))
CHECKPOINTS = sorted(c.id for c in FACILITY.checkpoints)


class Intruder:
    """Publishes what a tracking robot sees: sightings at 5 Hz along a straight walk."""

    def __init__(self, session, keys: Keys, robot_id: str, alert_id: str) -> None:
        self.session, self.keys, self.robot_id, self.alert_id = session, keys, robot_id, alert_id
        self.walk((58.0, 38.0), (0.0, 0.0))
        self.stop = threading.Event()
        self.sent = 0
        self._thread = threading.Thread(target=self._run, daemon=True)

    def walk(self, start: tuple[float, float], velocity: tuple[float, float]) -> None:
        self.start, self.velocity, self.t0 = start, velocity, time.time()

    def _run(self) -> None:
        while not self.stop.is_set():
            t = time.time()
            x = min(max(self.start[0] + self.velocity[0] * (t - self.t0), 44.5), 59.5)
            y = min(max(self.start[1] + self.velocity[1] * (t - self.t0), 26.5), 39.5)
            put(self.session, self.keys.intruder(self.robot_id), IntruderSighting(
                robot_id=self.robot_id, alert_id=self.alert_id, zone=ZONE.id, stamp=t, position=(x, y),
                velocity=self.velocity))
            self.sent += 1
            self.stop.wait(0.2)

    def __enter__(self) -> Intruder:
        self._thread.start()
        return self

    def __exit__(self, *_exc: object) -> None:
        self.stop.set()
        self._thread.join()


def _on(robot, point, tol: float = 0.3) -> bool:
    g = robot.holding
    return g is not None and g.kind == "perimeter" and math.dist(g.goal, point) <= tol


def _covers_all(*robots) -> bool:
    return split_covers_all(robots, CHECKPOINTS)


def test_perimeter_cuts_the_exits_follows_the_intruder_and_releases(
        start_center, connect, make_robot, publish_states, free_port, wait_until, tmp_path):
    port = free_port()
    center = start_center("--headless", "--mode", "peer", "--listen", f"tcp/127.0.0.1:{port}",
                          "--db", str(tmp_path / "p.db"), "--intruder-lost-after", "2")
    session, keys = connect(port), Keys()
    tracker = make_robot(session, keys, "g1_0", (47.0, 30.0))
    guard = make_robot(session, keys, "g1_1", (30.0, 20.0))
    robots = [tracker, guard]
    publish_states(robots)
    wait_until(lambda: _covers_all(tracker, guard), what="the first patrol split")
    put(session, keys.alert("g1_0-1"), Alert(alert_id="g1_0-1", robot_id="g1_0", stamp=time.time(),
                                             hazard="intruder", severity=0.6, position=(58.0, 38.0, 0.0)))
    with Intruder(session, keys, "g1_0", "g1_0-1") as intruder:
        # Heading for the south door: the one free robot blocks it.
        intruder.walk((58.0, 38.0), (-0.6, -0.6))
        wait_until(lambda: _on(guard, SOUTH), what="the guard on the south door")
        goal = guard.holding
        assert goal.face == pytest.approx(PLANNER.openings[PLANNER.points.index(SOUTH)].centre)
        assert goal.until == 0.0 and goal.incident_id.startswith("inc-")
        # The tracker keeps tracking and now patrols alone... every checkpoint.
        wait_until(lambda: tracker.task is not None and sorted(tracker.task.checkpoints) == CHECKPOINTS,
                   what="the tracker's patrol covering everything")
        # The intruder turns for the west door: the guard follows.
        intruder.walk((56.0, 30.0), (-1.2, 0.2))
        wait_until(lambda: _on(guard, WEST), what="the guard moved to the west door")
        # A second free robot joins: both exits are cut.
        second = make_robot(session, keys, "g1_2", (35.0, 24.0))
        robots.append(second)
        wait_until(lambda: _on(guard, WEST) and _on(second, SOUTH), what="both doors guarded")
        assert not tracker.goals, "the tracking robot was taken off the intruder"
        assert intruder.sent > 10
    # Sightings stop: after --intruder-lost-after everyone patrols again, all checkpoints covered.
    wait_until(lambda: guard.holding is None and second.holding is None and _covers_all(tracker, guard, second),
               timeout=20, what="the guards released to a three-robot patrol")
    assert center.stop() == 0


def _sync_run(start_center, connect, make_robot, free_port, tmp_path, run: int) -> list[tuple]:
    """One --sync run with the test as the simulator: the guard's goals as (task id, goal, stamp)."""
    port = free_port()
    center = start_center("--headless", "--sync", "--seed", "7", "--mode", "peer", "--listen",
                          f"tcp/127.0.0.1:{port}", "--db", str(tmp_path / f"sync{run}.db"))
    session, keys = connect(port), Keys()
    barrier = TickBarrier(session, keys)
    assert barrier.wait_participants(1, timeout=15)
    tracker, guard = make_robot(session, keys, "g1_0", (47.0, 30.0)), make_robot(session, keys, "g1_1", (30.0, 20.0))
    for tick in range(60):
        stamp = 10.0 + 0.2 * tick
        # South-west for 4 s, then west: the one guard must switch doors at the same tick every run.
        x, y = (58.0 - 0.6 * (stamp - 10), 38.0 - 0.6 * (stamp - 10)) if stamp < 14 else (
            55.6 - 1.2 * (stamp - 14), 35.6 + 0.2 * (stamp - 14))
        for r in (tracker, guard):
            r.publish_state(stamp)
        put(session, keys.intruder("g1_0"), IntruderSighting(robot_id="g1_0", alert_id="g1_0-1", zone=ZONE.id,
                                                            stamp=stamp, position=(x, y)))
        put(session, keys.clock, ClockTick(tick=tick, stamp=stamp, sync=True))
        assert barrier.wait_done(tick, timeout=10) == set(), f"control center missed tick {tick}"
    time.sleep(0.3)  # the last goals arrive
    barrier.close()
    assert center.stop() == 0
    assert not tracker.goals
    return list(dict.fromkeys((g.task_id, g.goal, g.stamp) for g in guard.goals))


def test_sync_perimeter_repeats_from_the_seed(start_center, connect, make_robot, free_port, tmp_path):
    runs = [_sync_run(start_center, connect, make_robot, free_port, tmp_path, k) for k in range(2)]
    assert runs[0] == runs[1]
    assert [goal for _, goal, _ in runs[0]] == [SOUTH, WEST]
