"""The control center's memory does not grow with every alert (docs/RELIABILITY.md, guarantee 10).

The growth the 20-agent load found was a backlog: every RobotState waited in the registry's
queue for the loop, and a loop held up by an alert storm fell behind the fleet's states
without bound. In real time the registry now keeps only each robot's newest state. The
first test holds the loop still and counts the bytes the registry keeps (tracemalloc); the
second runs a real control center process under robots' states and a few thousand alerts
and bounds its RSS growth per alert, read from /proc.
"""

from __future__ import annotations

import threading
import time
import tracemalloc

import pytest

from bench.procfs import proc_status
from control_center import memtrace
from control_center.alerts import AlertService
from control_center.dispatch import MAX_FIELDS, Dispatcher
from control_center.goals import GoalBook
from control_center.registry import FleetRegistry
from control_center.store import AlertStore
from shared.facility import load_facility
from shared.keys import Keys
from shared.messages import (
    MAX_PATH_POINTS, MAX_RECENT_VISITS, Alert, AlertReceipt, CheckpointVisit, Pose2D, RobotState, Twist2D,
)
from shared.transport import DropCounter, put, typed_handler

KEYS = Keys()
FACILITY = load_facility("default")
PATH = [(float(i % 50), float(i // 50)) for i in range(MAX_PATH_POINTS)]
"""A full-length planned path: the largest RobotPath a robot sends."""


def _state(robot: str, stamp: float, visits: int = MAX_RECENT_VISITS) -> RobotState:
    visited = [CheckpointVisit(robot_id=robot, checkpoint_id=f"cp{k}", stamp=stamp - k) for k in range(visits)]
    return RobotState(robot_id=robot, stamp=stamp, pose=Pose2D(x=1.0, y=2.0, yaw=0.0), twist=Twist2D(),
                      mode="patrol", visited=visited)


STALLED_STATES = 2000
"""States that arrive while the loop is held up (20 robots at 10 Hz for 10 s)."""
STALLED_BOUND = 1024 * 1024
"""Bytes the registry may keep for them: each robot's newest state; queuing them all kept 12 MiB
(when a state carried its path)."""


def test_a_stalled_loop_keeps_only_each_robots_newest_state() -> None:
    reg = FleetRegistry(KEYS)
    reg.on_token("g1_0", True)
    reg.on_token("g1_1", True)
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        for i in range(STALLED_STATES):
            robot = f"g1_{i % 2}"
            reg.on_state(KEYS.state(robot), _state(robot, 100.0 + i))
        kept = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    assert kept < STALLED_BOUND, f"{kept} bytes kept for {STALLED_STATES} states"
    update = reg.update(200.0)
    assert update.joined == ("g1_0", "g1_1")
    assert reg.record("g1_0").state.stamp == 100.0 + STALLED_STATES - 2  # the newest, not the first
    assert reg.record("g1_1").state.stamp == 100.0 + STALLED_STATES - 1
    assert {v.checkpoint_id for v in update.visits} == {f"cp{k}" for k in range(MAX_RECENT_VISITS)}


ALERTS = 3000
WARM_UP = 1000
"""Alerts before the first RSS reading: SQLite's page cache and the allocator's arenas fill."""
BATCH = 100
"""Alerts put before waiting for their receipts (the storm is as fast as the center takes it)."""
PER_ALERT_BOUND = 3 * 1024
"""Most bytes of RSS per alert after the warm-up. The backlog grew the control center by
about 10 KiB per alert under the 20-agent load; an alert's row lives in SQLite, not in RAM."""


@pytest.mark.slow
def test_rss_growth_per_alert_is_bounded_under_robot_traffic(start_center, connect, make_robot, free_port,
                                                              wait_until, tmp_path) -> None:
    port = free_port()
    center = start_center("--headless", "--mode", "peer", "--listen", f"tcp/127.0.0.1:{port}",
                          "--db", str(tmp_path / "center.db"))
    session = connect(port)
    robots = [make_robot(session, KEYS, f"g1_{k}", (3.0 + 40 * k, 3.0), path=PATH) for k in range(2)]
    receipted: set[str] = set()
    lock = threading.Lock()

    def on_receipt(_key: str, receipt: AlertReceipt) -> None:
        with lock:
            receipted.add(receipt.alert_id)

    sub = session.declare_subscriber(KEYS.alert_receipt("*"), typed_handler(AlertReceipt, on_receipt, DropCounter()))
    stop = threading.Event()

    def publish_states() -> None:
        # Far more states than a robot sends (50 Hz each, full paths): what a busy loop must not queue.
        while not stop.wait(0.02):
            for r in robots:
                r.publish_state(time.time())

    states = threading.Thread(target=publish_states, daemon=True)
    states.start()
    rss: dict[int, int] = {}
    try:
        for first in range(0, ALERTS, BATCH):
            for i in range(first, first + BATCH):
                robot = f"g1_{i % 2}"
                put(session, KEYS.alert(f"{robot}-{i}"), Alert(
                    alert_id=f"{robot}-{i}", robot_id=robot, stamp=time.time(), hazard="smoke", severity=0.3,
                    position=(10.0 + i % 50, 5.0 + i // 50 % 20, 0.0), summary=f"test alert {i}",
                    trace=["smoke seen", "confirmed"]))
            wait_until(lambda n=first + BATCH: len(receipted) >= n, 120.0, f"{first + BATCH} alerts receipted")
            if first + BATCH in (WARM_UP, ALERTS):
                rss[first + BATCH] = proc_status(center.proc.pid)["VmRSS"] * 1024
    finally:
        stop.set()
        states.join()
        sub.undeclare()
    per_alert = (rss[ALERTS] - rss[WARM_UP]) / (ALERTS - WARM_UP)
    print(f"control center RSS {rss[WARM_UP] / 2**20:.1f} MiB after {WARM_UP} alerts, "
          f"{rss[ALERTS] / 2**20:.1f} MiB after {ALERTS}: {per_alert:.0f} B per alert")
    assert per_alert < PER_ALERT_BOUND


def test_memtrace_reports_the_growth_when_asked(monkeypatch, tmp_path, wait_until) -> None:
    report = tmp_path / "memtrace.txt"
    monkeypatch.setenv(memtrace.ENV_FILE, str(report))
    monkeypatch.setenv(memtrace.ENV_EVERY, "0.05")
    stop = threading.Event()
    thread = memtrace.start_from_env(stop)
    try:
        kept = [bytearray(1024) for _ in range(1000)]  # a growth for the report to find
        wait_until(lambda: report.exists() and "KiB in" in report.read_text(), 30.0, "a report")
        assert report.read_text().startswith("traced ")
    finally:
        stop.set()
        assert thread is not None
        thread.join()
        tracemalloc.stop()
    assert len(kept) == 1000


def test_memtrace_is_off_unless_asked_and_checks_its_period(monkeypatch, tmp_path) -> None:
    monkeypatch.delenv(memtrace.ENV_FILE, raising=False)
    assert memtrace.start_from_env(threading.Event()) is None
    monkeypatch.setenv(memtrace.ENV_FILE, str(tmp_path / "memtrace.txt"))
    monkeypatch.setenv(memtrace.ENV_EVERY, "0")
    with pytest.raises(ValueError, match="positive"):
        memtrace.start_from_env(threading.Event())



def test_a_storm_of_fires_nobody_can_answer_keeps_few_dijkstra_fields(tmp_path) -> None:
    # Stage-2 fires far apart: one incident each, each calling for a backup, and no robot free.
    fires = [(float(x), float(y)) for x in range(5, 56, 10) for y in range(5, 36, 8)]
    with AlertStore(tmp_path / "fires.db") as store:
        alerts = AlertService(store, KEYS, realtime=False)
        book, dispatcher = GoalBook(store, "0000"), Dispatcher(FACILITY, KEYS, store)
        tracemalloc.start()
        try:
            before = tracemalloc.get_traced_memory()[0]
            for i, (x, y) in enumerate(fires):
                alerts.on_alert(KEYS.alert(f"g1_9-{i}"), Alert(
                    alert_id=f"g1_9-{i}", robot_id="g1_9", stamp=100.0 + i, hazard="fire", severity=0.7, stage=2,
                    position=(x, y, 0.5)))
                dispatcher.step(101.0 + i, alerts.step(101.0 + i), {}, book)
            kept = tracemalloc.get_traced_memory()[0] - before
        finally:
            tracemalloc.stop()
        assert len(store.incidents()) == len(fires)
    field_bytes = sum(a.nbytes for a in dispatcher.geodesic.field(fires[0]))
    assert len(fires) > 2 * MAX_FIELDS
    assert kept < (MAX_FIELDS + 2) * field_bytes, f"{kept} bytes kept for {len(fires)} fires"


def test_re_sends_waiting_behind_their_first_copy_are_not_queued_again(tmp_path) -> None:
    # Under a storm a robot re-sends what the control center has not receipted yet; each copy
    # queued cost two transactions and crowded out new alerts.
    alert = Alert(alert_id="g1_0-1", robot_id="g1_0", stamp=100.0, hazard="smoke", severity=0.3,
                  position=(10.0, 5.0, 0.0))
    with AlertStore(tmp_path / "copies.db") as store:
        alerts = AlertService(store, KEYS, realtime=True)  # not attached: `step` takes the alerts in
        for _ in range(50):
            alerts.on_alert(KEYS.alert(alert.alert_id), alert)
        assert [a.alert_id for a, _ in alerts.step(101.0)] == ["g1_0-1"]
        assert store.receipts("g1_0-1") == 1
        alerts.on_alert(KEYS.alert(alert.alert_id), alert)  # a re-send after it was taken in: answered
        alerts.step(102.0)
        assert store.receipts("g1_0-1") == 2 and store.alerts()[0].copies == 2
