"""End to end: the control center as a real process, driven over a real zenoh session.

Two stand-in robots announce themselves (liveliness token + RobotState); the control center
must split every checkpoint between them exactly once, and hand everything to the survivor
when one robot's token goes. Once on the wall clock, once under --sync with the test acting
as the simulator's tick barrier.
"""

from __future__ import annotations

import threading
import time
from collections import Counter

import pytest

from shared.clock import TickBarrier
from shared.facility import load_facility
from shared.keys import CONTROL_CENTER, Keys
from shared.messages import ClockTick
from shared.transport import put

pytestmark = pytest.mark.slow

CHECKPOINTS = sorted(c.id for c in load_facility("default").checkpoints)
WEST, EAST = (3.0, 3.0), (52.0, 19.0)


def _split_covers_all(*robots) -> bool:
    tasks = [r.task for r in robots]
    if any(t is None for t in tasks) or len({t.stamp for t in tasks}) != 1:
        return False  # not yet one plan for exactly these robots
    counts = Counter(cp for t in tasks for cp in t.checkpoints)
    return sorted(counts) == CHECKPOINTS and set(counts.values()) == {1}


def _solo_covers_all(robot, after: float) -> bool:
    t = robot.task
    return t is not None and t.stamp > after and sorted(t.checkpoints) == CHECKPOINTS


def test_realtime_split_and_handover(start_center, connect, make_robot, free_port, wait_until):
    port = free_port()
    center = start_center("--headless", "--mode", "peer", "--listen", f"tcp/127.0.0.1:{port}")
    session, keys = connect(port), Keys()
    west, east = make_robot(session, keys, "g1_0", WEST), make_robot(session, keys, "g1_1", EAST)
    stop = threading.Event()
    robots = [west, east]

    def publish() -> None:
        while not stop.is_set():
            for r in list(robots):
                r.publish_state(time.time())
            stop.wait(0.1)

    publisher = threading.Thread(target=publish, daemon=True)
    publisher.start()
    try:
        wait_until(lambda: _split_covers_all(west, east), what="a two-robot split of all checkpoints")
        both = west.task.stamp
        # Each gets a non-empty share, and the west robot's loop starts in the west.
        assert west.task.checkpoints and east.task.checkpoints
        start = load_facility("default").checkpoint(west.task.checkpoints[0]).position
        assert start[0] < 30

        robots.remove(east)
        east.leave()
        wait_until(lambda: _solo_covers_all(west, both), what="the survivor taking every checkpoint")
        assert all(t.robot_id == "g1_0" for t in west.tasks)
    finally:
        stop.set()
        publisher.join()
    assert center.stop() == 0


def test_sync_ticks_split_and_handover(start_center, connect, make_robot, free_port, wait_until):
    port = free_port()
    center = start_center("--headless", "--sync", "--seed", "3", "--mode", "peer",
                          "--listen", f"tcp/127.0.0.1:{port}")
    session, keys = connect(port), Keys()
    barrier = TickBarrier(session, keys)  # the simulator's side of sync mode
    assert barrier.wait_participants(1, timeout=15)
    assert barrier.participants == {CONTROL_CENTER}
    west, east = make_robot(session, keys, "g1_0", WEST), make_robot(session, keys, "g1_1", EAST)
    robots = [west, east]
    tick = 0

    def run_ticks(until, limit: int = 300) -> bool:
        # The simulator's side: everyone's data for tick n, then tick n, then wait for TickDone n.
        nonlocal tick
        for _ in range(limit):
            stamp = 10.0 + 0.1 * tick
            for r in robots:
                r.publish_state(stamp)
            put(session, keys.clock, ClockTick(tick=tick, stamp=stamp, sync=True))
            assert barrier.wait_done(tick, timeout=10) == set(), f"control center missed tick {tick}"
            tick += 1
            if until():
                return True
        return False

    assert run_ticks(lambda: _split_covers_all(west, east)), "no two-robot split"
    both = west.task.stamp
    assert west.task.task_id != east.task.task_id
    robots.remove(east)
    east.leave()
    assert run_ticks(lambda: _solo_covers_all(west, both)), "survivor never got every checkpoint"
    # Under sync, task stamps are simulation times of the ticks that issued them.
    assert west.task.stamp > both >= 10.0
    barrier.close()
    assert center.stop() == 0
