"""The fleet's processes in the deploy tests, and what the probe saw them do.

`ProbeLog` reads the JSON lines tests/deploy/probe.py writes (robot states and tasks as the
control center's host sees them). `Processes` keeps the named processes of one test fleet,
each with its log file, so that a test can kill one and start it again. `wait_until` polls a
condition and fails at once if any process the test did not stop itself has died.
"""

from __future__ import annotations

import json
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tests.support.procs import stop


@dataclass
class ProbeLog:
    """What the probe wrote to `path`: robot states and tasks, with monotonic times."""

    path: Path
    _rows: list[dict[str, Any]] = field(default_factory=list)
    _read: int = 0
    """Bytes of the file parsed so far (each call reads only what was appended since)."""

    def rows(self) -> list[dict[str, Any]]:
        if not self.path.exists():
            return []
        with open(self.path, "rb") as f:
            f.seek(self._read)
            new = f.read()
        complete = new[:new.rfind(b"\n") + 1]  # a line being written stays for the next call
        self._read += len(complete)
        self._rows += [json.loads(line) for line in complete.splitlines() if line.endswith(b"}")]
        return list(self._rows)

    def states(self, robot: str, since: float = 0.0) -> list[dict[str, Any]]:
        return [r for r in self.rows() if r["type"] == "RobotState" and r["robot_id"] == robot and r["t"] >= since]

    def tasks(self, robot: str, since: float = 0.0) -> list[dict[str, Any]]:
        return [r for r in self.rows() if r["type"] == "PatrolTask" and r["robot_id"] == robot and r["t"] >= since]

    def on_task(self, robot: str, since: float = 0.0) -> bool:
        """The robot reports a task from the control center and has moved under it since `since`,
        on patrol or dispatched from it (its own response, or keeping an unknown person in sight:
        in real time a worker the camera misnames at the docks can hold it from the first seconds)."""
        states = [s for s in self.states(robot, since) if s["task_id"] and s["mode"] in ("patrol", "dispatched")]
        return len(states) > 1 and abs(states[-1]["x"] - states[0]["x"]) + abs(states[-1]["y"] - states[0]["y"]) > 0.5

    def runs_newest_task(self, robot: str, since: float) -> bool:
        """Since `since`, the robot reports running the newest task the control center sent it.

        That task may predate `since`: a fault shorter than the registry's state timeout
        leaves the robot live and its task unchanged.
        """
        sent = self.tasks(robot)
        return bool(sent) and any(s["task_id"] == sent[-1]["task_id"]
                                  for s in self.states(robot, max(since, sent[-1]["t"])))


@dataclass
class Processes:
    """Named processes of one test fleet; `logs/NAME.log` holds each one's output."""

    logs: Path
    running: dict[str, subprocess.Popen] = field(default_factory=dict)

    def log(self, name: str) -> Path:
        return self.logs / f"{name}.log"

    def add(self, name: str, proc: subprocess.Popen) -> subprocess.Popen:
        self.running[name] = proc
        return proc

    def remove(self, name: str) -> subprocess.Popen:
        """Forget a process the test is about to stop or kill (so that wait_until allows it)."""
        return self.running.pop(name)

    def alive(self) -> dict[str, int | None]:
        return {name: p.poll() for name, p in self.running.items()}

    def close(self) -> None:
        for proc in self.running.values():
            stop(proc)
        self.running.clear()


def wait_until(check: Callable[[], bool], timeout: float, what: str, procs: Processes) -> None:
    """Poll `check` every 0.5 s; fail if it is not true within `timeout` s or a process died."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if check():
            return
        dead = {n: rc for n, rc in procs.alive().items() if rc is not None}
        assert not dead, f"processes died while waiting for {what}: {dead}"
        time.sleep(0.5)
    raise AssertionError(f"{what}: not within {timeout} s")
