"""Fixtures for control-center tests: a real control-center process and real zenoh sessions."""

from __future__ import annotations

import http.server
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator

import pytest
import zenoh

from shared.keys import Keys
from shared.messages import GoalTask, PatrolTask, Pose2D, RobotPath, RobotState, Twist2D
from shared.transport import DropCounter, TransportConfig, open_session, put, typed_handler
from tests.support import procs


@pytest.fixture
def free_port() -> Callable[[], int]:
    """Returns a function giving a TCP port nobody listens on right now."""
    return procs.free_port


class CenterProcess:
    """`python -m control_center ...` as a child process, its output collected line by line."""

    def __init__(self, args: list[str]) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "control_center", *args], cwd=procs.REPO,
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
        self.lines: list[str] = []
        self._new: queue.Queue[str] = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line)
            self._new.put(line)

    def wait_for_line(self, needle: str, timeout: float = 30.0) -> str:
        """Block until a line containing `needle` is printed; fail with the output if not."""
        deadline = time.monotonic() + timeout
        for line in self.lines:
            if needle in line:
                return line
        while time.monotonic() < deadline:
            try:
                line = self._new.get(timeout=0.2)
            except queue.Empty:
                if self.proc.poll() is not None:
                    break
                continue
            if needle in line:
                return line
        pytest.fail(f"control center never printed {needle!r}; output:\n{''.join(self.lines)}")

    def stop(self) -> int:
        """SIGTERM, then wait; returns the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        return self.proc.returncode


@pytest.fixture
def start_center() -> Iterator[Callable[..., CenterProcess]]:
    """Start control-center processes; each is stopped at teardown."""
    started: list[CenterProcess] = []

    def start(*args: str) -> CenterProcess:
        center = CenterProcess(list(args))
        started.append(center)
        center.wait_for_line("control center ready")
        return center

    yield start
    for center in started:
        center.stop()


@pytest.fixture
def connect() -> Iterator[Callable[[int], zenoh.Session]]:
    """Open peer sessions to a local endpoint; closed at teardown."""
    sessions: list[zenoh.Session] = []

    def open_to(port: int) -> zenoh.Session:
        session = open_session(TransportConfig(mode="peer", connect=(f"tcp/127.0.0.1:{port}",)))
        sessions.append(session)
        return session

    yield open_to
    for s in sessions:
        s.close()


def _wait_until(predicate: Callable[[], bool], timeout: float = 15.0, what: str = "condition") -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.05)
    pytest.fail(f"timed out waiting for {what}")


@pytest.fixture
def wait_until() -> Callable[..., None]:
    """Returns `wait_until(predicate, timeout=15, what=...)`: poll until true or fail."""
    return _wait_until


class TestRobot:
    """A stand-in robot agent on a real session: liveliness token, RobotState and RobotPath, task echo.

    It reports the task id of the latest PatrolTask or GoalTask it received, as a robot agent
    does, so the control center sees its assignment acknowledged. Holding a goal it reports
    mode "dispatched" and stands on the goal (it walks there in no time); a PatrolTask
    releases it (docs/PROTOCOL.md, *Goals*).
    """

    __test__ = False  # not a test class, despite the name

    def __init__(self, session: zenoh.Session, keys: Keys, robot_id: str, xy: tuple[float, float],
                 mode: str = "patrol", yaw: float = 0.0,
                 path: tuple[tuple[float, float], ...] = ()) -> None:
        self.session, self.keys, self.robot_id, self.xy, self.mode = session, keys, robot_id, xy, mode
        self.yaw, self.path = yaw, list(path)
        self.battery = 0.87
        """The state of charge it reports; a test sets it."""
        self.tasks: list[PatrolTask] = []
        self.goals: list[GoalTask] = []
        self.holding: GoalTask | None = None
        self._drops = DropCounter()
        self._subs = [
            session.declare_subscriber(keys.task(robot_id), typed_handler(PatrolTask, self._on_task, self._drops)),
            session.declare_subscriber(keys.goal(robot_id), typed_handler(GoalTask, self._on_goal, self._drops)),
        ]
        self._token: zenoh.LivelinessToken | None = session.liveliness().declare_token(keys.alive(robot_id))

    def _on_task(self, _key: str, task: PatrolTask) -> None:
        self.tasks.append(task)
        self.holding = None

    def _on_goal(self, _key: str, goal: GoalTask) -> None:
        self.goals.append(goal)
        self.holding = goal
        self.xy = goal.goal

    @property
    def task(self) -> PatrolTask | None:
        """The latest task received."""
        return self.tasks[-1] if self.tasks else None

    def publish_state(self, stamp: float) -> None:
        """Publish one RobotState at fleet time `stamp`."""
        task, goal = self.task, self.holding
        put(self.session, self.keys.state(self.robot_id), RobotState(
            robot_id=self.robot_id, stamp=stamp, pose=Pose2D(x=self.xy[0], y=self.xy[1], yaw=self.yaw),
            twist=Twist2D(), mode="dispatched" if goal else self.mode,
            task_id=goal.task_id if goal else task.task_id if task else "",
            goal_checkpoint=task.checkpoints[0] if task and task.checkpoints and not goal else "",
            battery=self.battery))
        put(self.session, self.keys.path(self.robot_id), RobotPath(robot_id=self.robot_id, stamp=stamp,
                                                                   points=self.path))

    def leave(self) -> None:
        """Undeclare the liveliness token, as a robot agent that exits does."""
        if self._token is not None:
            self._token.undeclare()
            self._token = None


@pytest.fixture
def make_robot(connect: Callable[[int], zenoh.Session]) -> Iterator[Callable[..., TestRobot]]:
    """Returns `make_robot(session, keys, robot_id, xy, **options)`; tokens go at teardown.

    It depends on `connect` so that its teardown runs while the sessions are still open.
    """
    robots: list[TestRobot] = []

    def make(session: zenoh.Session, keys: Keys, robot_id: str, xy: tuple[float, float],
             **kwargs: object) -> TestRobot:
        robots.append(TestRobot(session, keys, robot_id, xy, **kwargs))
        return robots[-1]

    yield make
    for r in robots:
        r.leave()


@pytest.fixture
def publish_states(make_robot: Callable[..., TestRobot]) -> Iterator[Callable[[list[TestRobot]], None]]:
    """Returns `publish_states(robots)`: a thread publishes each listed robot's state at 10 Hz
    (wall-clock stamps) until teardown; the list may change meanwhile."""
    stop = threading.Event()
    threads: list[threading.Thread] = []

    def start(robots: list[TestRobot]) -> None:
        def run() -> None:
            while not stop.is_set():
                for r in list(robots):
                    r.publish_state(time.time())
                stop.wait(0.1)

        threads.append(threading.Thread(target=run, daemon=True))
        threads[-1].start()

    yield start
    stop.set()
    for t in threads:
        t.join()


class WebhookReceiver(http.server.BaseHTTPRequestHandler):
    """A real local HTTP endpoint: each POST's (headers, body) goes to `received`."""

    received: queue.Queue[tuple[dict[str, str], bytes]]
    fail_first: threading.Event

    def do_POST(self) -> None:  # noqa: N802 - http.server's name
        body = self.rfile.read(int(self.headers["Content-Length"]))
        if self.fail_first.is_set():  # the first attempt fails: the sender must retry
            self.fail_first.clear()
            self.send_response(503)
            self.end_headers()
            return
        self.received.put(({k.lower(): v for k, v in self.headers.items()}, body))
        self.send_response(204)
        self.end_headers()

    def log_message(self, *_args: object) -> None:
        pass


@pytest.fixture
def webhook_receiver() -> Iterator[tuple[str, type[WebhookReceiver]]]:
    """A webhook receiver on 127.0.0.1: (its URL, its handler class holding `received` and
    `fail_first`)."""
    handler = type("Receiver", (WebhookReceiver,), {"received": queue.Queue(), "fail_first": threading.Event()})
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.server_address[1]}/hooks/safeguard", handler
    server.shutdown()
    server.server_close()

