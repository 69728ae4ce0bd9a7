"""The robot's reports: a state per state tick, a pose per fifth, a path's corners when they change."""

from __future__ import annotations

import queue
import time
from collections import Counter

import numpy as np
import pytest

from robot_agent.state_publisher import (
    PATH_EVERY,
    PATH_REFRESH,
    POSE_EVERY,
    StatePublisher,
    path_corners,
)
from shared.codec import decode
from shared.keys import Keys
from shared.messages import Pose2D, RobotPath, RobotState, Twist2D
from shared.transport import TransportConfig, open_session
from tests.support.procs import endpoint, free_port

KEYS = Keys()


def test_a_grid_path_keeps_its_corners() -> None:
    east = [(round(0.1 * i, 1), 0.0) for i in range(51)]               # 5 m east, one point per cell
    north = [(5.0, round(0.1 * i, 1)) for i in range(1, 31)]             # then 3 m north
    assert path_corners(np.array(east + north)) == [(0.0, 0.0), (5.0, 0.0), (5.0, 3.0)]


def test_a_stair_stepped_diagonal_is_one_segment_and_a_real_detour_is_kept() -> None:
    # An 8-connected grid's staircase strays 0.07 m from its diagonal: within one cell.
    stairs = [(0.1 * ((i + 1) // 2), 0.1 * (i // 2)) for i in range(41)]
    assert path_corners(np.array(stairs)) == [(0.0, 0.0), (2.0, 2.0)]
    # A bump of 0.3 m around an obstacle is a corner.
    bump = [(0.0, 0.0), (1.0, 0.0), (1.5, 0.3), (2.0, 0.0), (3.0, 0.0)]
    assert path_corners(np.array(bump)) == [(0.0, 0.0), (1.0, 0.0), (1.5, 0.3), (2.0, 0.0), (3.0, 0.0)]


def test_a_path_that_doubles_back_keeps_its_far_end() -> None:
    # Distance to the segment, not to its line: the far end lies on the line through the ends.
    there_and_back = [(0.0, 0.0), (2.0, 0.0), (1.0, 0.0)]
    assert path_corners(np.array(there_and_back)) == there_and_back


def test_no_path_one_point_and_too_many_corners() -> None:
    assert path_corners(np.zeros((0, 2))) == []
    assert path_corners(np.array([(1.234, 5.678)])) == [(1.23, 5.68)]
    zigzag = np.array([(0.5 * i, float(i % 2)) for i in range(100)])   # every point a corner
    thinned = path_corners(zigzag, limit=10)
    assert len(thinned) == 10 and thinned[0] == (0.0, 0.0) and thinned[-1] == (49.5, 1.0)


@pytest.fixture
def sessions():
    port = free_port()
    with open_session(TransportConfig(listen=(endpoint(port),))) as robot, \
            open_session(TransportConfig(connect=(endpoint(port),))) as listener:
        yield robot, listener


def _state(tick: int) -> RobotState:
    return RobotState(robot_id="g1_0", stamp=tick * 0.05, pose=Pose2D(x=tick * 0.01), twist=Twist2D())


def _publish(sessions, ticks: int, path) -> Counter[str]:
    """Run a StatePublisher (20 Hz ticks, 10 Hz states) for `ticks` and count what arrived, by type."""
    robot, listener = sessions
    got: queue.Queue[object] = queue.Queue()
    subs = [listener.declare_subscriber(key, lambda s: got.put(decode(s.payload.to_bytes())))
            for key in (KEYS.state("*"), KEYS.pose("*"), KEYS.path("*"))]
    publisher = StatePublisher(robot, KEYS, "g1_0", ticks_per_state=2)
    assert publisher.wait_listeners(30.0)
    time.sleep(0.2)  # the pose and path subscriptions reach the robot's session too
    asked: list[int] = []
    for tick in range(ticks):
        publisher.publish(tick, lambda t=tick: _state(t), lambda t=tick: (asked.append(t), path(t))[1])
    expected = ticks // 2
    received = Counter()
    deadline = time.monotonic() + 30.0
    while received["RobotState"] < expected and time.monotonic() < deadline:
        try:
            received[type(got.get(timeout=1.0)).__name__] += 1
        except queue.Empty:
            pass
    time.sleep(0.2)  # poses and paths sent before the last state are in by now (one session, in order)
    while not got.empty():
        received[type(got.get()).__name__] += 1
    publisher.close()
    for sub in subs:
        sub.undeclare()
    assert all(t % 2 == 0 for t in asked)  # the path is read on state ticks only
    return received


def test_an_unchanged_path_goes_out_once_then_every_refresh(sessions) -> None:
    states = 2 * PATH_REFRESH + 1
    got = _publish(sessions, 2 * states, lambda _t: np.array([(0.0, 0.0), (3.0, 4.0)]))
    assert got == Counter(RobotState=states, RobotPose=len(range(0, states, POSE_EVERY)), RobotPath=3)


def test_a_changing_path_goes_out_at_most_every_path_every_states(sessions) -> None:
    states = 40
    got = _publish(sessions, 2 * states, lambda t: np.array([(0.0, 0.0), (float(t), 1.0)]))  # a new goal each tick
    assert got["RobotState"] == states and got["RobotPath"] == states // PATH_EVERY


def test_a_path_message_carries_the_corners(sessions) -> None:
    robot, listener = sessions
    got: queue.Queue[RobotPath] = queue.Queue()
    sub = listener.declare_subscriber(KEYS.path("g1_0"), lambda s: got.put(decode(s.payload.to_bytes(), RobotPath)))
    publisher = StatePublisher(robot, KEYS, "g1_0", ticks_per_state=1)
    time.sleep(0.3)
    grid = np.array([(round(0.1 * i, 1), 2.0) for i in range(101)])
    publisher.publish(0, lambda: _state(0), lambda: grid)
    msg = got.get(timeout=30.0)
    assert (msg.robot_id, msg.points) == ("g1_0", [(0.0, 2.0), (10.0, 2.0)])
    publisher.close()
    sub.undeclare()
