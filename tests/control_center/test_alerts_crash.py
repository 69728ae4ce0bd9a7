"""Alerts survive a control-center crash: SIGKILL it midway through 50 alerts, restart it on the
same database, and every alert is stored exactly once and the robot's outbox drains.

Both sides are real processes on a real zenoh link: `python -m control_center run` and a robot-side
`AlertSender` in its own interpreter.
"""

from __future__ import annotations

import queue
import signal
import subprocess
import textwrap
import threading
import time

import pytest

from control_center.store import AlertStore
from tests.support import procs

pytestmark = pytest.mark.slow

ALERTS = 50

SENDER = textwrap.dedent("""
    import sys, time
    from robot_agent.action.alerts import AlertSender
    from shared.keys import Keys
    from shared.transport import TransportConfig, open_session

    port, state_dir, count = sys.argv[1], sys.argv[2], int(sys.argv[3])
    with open_session(TransportConfig(mode="peer", connect=(f"tcp/127.0.0.1:{port}",))) as session:
        sender = AlertSender(session, Keys(), "g1_0", state_dir=state_dir)
        raised, deadline = 0, time.monotonic() + 90
        while time.monotonic() < deadline:
            now = time.time()
            if raised < count:
                sender.raise_alert("fire", (10.0 + raised % 3, 5.0, 0.5), stamp=now, severity=0.6,
                                   summary=f"fire #{raised}", rgb_jpeg=bytes(range(256)) * 4)
                raised += 1
                print(f"raised {raised}", flush=True)
            sender.pump(now)
            if raised == count and not sender.unreceipted:
                print("DRAINED", flush=True)
                break
            time.sleep(0.03)
        else:
            print(f"STUCK {sender.unreceipted}", flush=True)
        sender.close()
""")


def test_sigkill_midway_loses_nothing(start_center, free_port, tmp_path):
    port, db, state = free_port(), tmp_path / "x.db", tmp_path / "g1_0"
    args = ("--headless", "--mode", "peer", "--listen", f"tcp/127.0.0.1:{port}", "--db", str(db))
    first = start_center(*args)
    with procs.process("-c", SENDER, str(port), str(state), str(ALERTS)) as proc:
        lines = _Lines(proc)
        lines.wait("raised 15")
        first.proc.send_signal(signal.SIGKILL)
        first.proc.wait(10)
        lines.wait(f"raised {ALERTS}")
        assert len(list((state / "outbox").glob("*.msgpack"))) > 0  # waiting for the new center
        start_center(*args)
        lines.wait("DRAINED", timeout=60)
        assert proc.wait(20) == 0
    assert list((state / "outbox").glob("*.msgpack")) == []
    assert (state / "next_seq").read_text().strip() == str(ALERTS + 1)
    with AlertStore(db) as store:
        ids = [a.alert_id for a in store.alerts()]
        assert sorted(ids) == sorted(f"g1_0-{i}" for i in range(1, ALERTS + 1))
        assert len(ids) == len(set(ids)) == ALERTS
        assert all(a.rgb_jpeg == bytes(range(256)) * 4 for a in store.alerts())
        assert store.receipts() >= ALERTS


class _Lines:
    """A child's stdout, line by line."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.seen: list[str] = []
        self._q: queue.Queue[str] = queue.Queue()

        def read() -> None:
            for line in proc.stdout:
                self._q.put(line)
        threading.Thread(target=read, daemon=True).start()

    def wait(self, line_wanted: str, timeout: float = 30.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                line = self._q.get(timeout=0.2)
            except queue.Empty:
                continue
            self.seen.append(line)
            if line.strip() == line_wanted:
                return
        pytest.fail(f"sender never printed {line_wanted!r}; output:\n{''.join(self.seen[-20:])}", pytrace=False)
