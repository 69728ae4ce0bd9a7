"""A robot that stops (SIGKILL) has its checkpoints re-split within 3 s of its token going.

A real control center process (headless, wall clock), two stand-in robots in their own
processes with their own zenoh sessions (`robot_standin`), and this test's session watching
the PatrolTasks. After both robots hold a share, one robot process is SIGKILLed; the time
from the kill (a conservative start: the token goes away at or after it) to the survivor
receiving a task covering every checkpoint must be under 3 s, the issue's requirement. The
bound is measured on the wall clock; the real figure is printed (typically a few hundred ms:
the closed TCP link drops the token at once, then the next 10 Hz tick re-plans).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections import Counter

import pytest

from shared.facility import load_facility
from shared.keys import Keys
from shared.messages import PatrolTask
from shared.transport import DropCounter, typed_handler
from tests.support import procs

pytestmark = pytest.mark.slow

CHECKPOINTS = sorted(c.id for c in load_facility("default").checkpoints)
RESPLIT_BOUND = 3.0
"""Seconds, the issue's requirement."""


def test_killed_robot_is_resplit_within_3_s(start_center, connect, free_port, wait_until, tmp_path):
    port = free_port()
    center = start_center("--headless", "--mode", "peer", "--listen", f"tcp/127.0.0.1:{port}",
                          "--db", str(tmp_path / "alerts.db"))
    session, keys = connect(port), Keys()
    lock = threading.Lock()
    received: list[tuple[float, PatrolTask]] = []

    def on_task(_key: str, task: PatrolTask) -> None:
        with lock:
            received.append((time.monotonic(), task))

    session.declare_subscriber(keys.task("*"), typed_handler(PatrolTask, on_task, DropCounter()))

    def latest() -> dict[str, PatrolTask]:
        with lock:
            return {t.robot_id: t for _, t in received}

    robots = {}
    try:
        for rid, xy in (("g1_0", (3.0, 3.0)), ("g1_1", (52.0, 19.0))):
            p = subprocess.Popen(
                [sys.executable, "-m", "tests.control_center.robot_standin", "--connect",
                 f"tcp/127.0.0.1:{port}", "--id", rid, "--xy", *map(str, xy)],
                cwd=procs.REPO, stdout=subprocess.PIPE, text=True, start_new_session=True,
                env={**os.environ, "PYTHONUNBUFFERED": "1"})
            robots[rid] = p
            assert p.stdout is not None and p.stdout.readline().strip() == "ready"

        def split() -> bool:
            tasks = latest()
            if set(tasks) != set(robots) or len({t.stamp for t in tasks.values()}) != 1:
                return False
            counts = Counter(cp for t in tasks.values() for cp in t.checkpoints)
            return sorted(counts) == CHECKPOINTS and set(counts.values()) == {1}

        wait_until(split, timeout=20, what="a two-robot split of all checkpoints")
        both = latest()["g1_0"].stamp

        killed_at = time.monotonic()
        os.killpg(robots["g1_1"].pid, signal.SIGKILL)
        robots["g1_1"].wait()

        def survivor_has_all() -> float | None:
            with lock:
                for t_rx, task in received:
                    if (t_rx >= killed_at and task.robot_id == "g1_0" and task.stamp > both
                            and sorted(task.checkpoints) == CHECKPOINTS):
                        return t_rx
            return None

        wait_until(lambda: survivor_has_all() is not None, timeout=10,
                   what="the survivor taking every checkpoint")
        elapsed = survivor_has_all() - killed_at
        print(f"\nre-split after SIGKILL: {elapsed * 1000:.0f} ms (bound {RESPLIT_BOUND:.0f} s)")
        assert elapsed < RESPLIT_BOUND
    finally:
        for p in robots.values():
            procs.stop(p)
    assert center.stop() == 0
