"""A real agent with a real simulator: a GoalTask sends it to a point to hold, a PatrolTask releases it.

The test plays the control center over Zenoh: it sends the goal, watches the robot's states
(mode, task id, pose) and releases it with a patrol.
"""

from __future__ import annotations

import math
import threading
import time

import pytest

from shared.codec import decode
from shared.facility import load_facility
from shared.keys import Keys
from shared.messages import GoalTask, PatrolTask, RobotState
from shared.transport import TransportConfig, open_session, put
from tests.support.procs import endpoint, free_port, process, wait_port

pytestmark = pytest.mark.slow
TIMEOUT = 120.0
_POST = load_facility("default").checkpoints[2].position  # a free floor point the patrol below skips
GOAL, FACE = (_POST[0], _POST[1]), (_POST[0], _POST[1] + 3.0)
ROUTE = ["cp_prod_sw", "cp_prod_s"]


def _wait(states: list[RobotState], lock: threading.Lock, ok, what: str) -> RobotState:
    deadline = time.monotonic() + TIMEOUT
    while time.monotonic() < deadline:
        with lock:
            hit = next((s for s in reversed(states) if ok(s)), None)
        if hit is not None:
            return hit
        time.sleep(0.2)
    with lock:
        last = states[-1] if states else None
    raise AssertionError(f"no state {what} within {TIMEOUT} s; last {last}")


def test_a_goal_takes_the_robot_off_patrol_until_a_patrol_task_releases_it(tmp_path) -> None:
    port, keys = free_port(), Keys()
    sim = ("-m", "fleet.sim", "--robots", "1", "--no-cameras", "--mode", "peer", "--listen", endpoint(port))
    agent = ("-m", "robot_agent", "--id", "g1_0", "--no-perception", "--mode", "peer",
             "--connect", endpoint(port), "--state-dir", str(tmp_path / "g1_0"))
    with process(*sim) as sim_proc:
        wait_port(port, timeout=TIMEOUT)
        with process(*agent) as agent_proc, open_session(TransportConfig(mode="peer", connect=(endpoint(port),))) as s:
            states: list[RobotState] = []
            lock = threading.Lock()

            def keep(sample) -> None:
                with lock:
                    states.append(decode(sample.payload.to_bytes(), RobotState))

            sub = s.declare_subscriber(keys.state("g1_0"), keep)
            start = _wait(states, lock, lambda st: True, "at all")
            put(s, keys.task("g1_0"), PatrolTask(robot_id="g1_0", task_id="patrol-1", stamp=start.stamp,
                                                 checkpoints=ROUTE))
            _wait(states, lock, lambda st: st.mode == "patrol" and st.task_id == "patrol-1", "patrolling")
            goal = GoalTask(robot_id="g1_0", task_id="perimeter-1", stamp=start.stamp, kind="perimeter",
                            goal=GOAL, face=FACE)
            put(s, keys.goal("g1_0"), goal)
            put(s, keys.goal("g1_1"), GoalTask(robot_id="g1_1", task_id="perimeter-2", stamp=start.stamp,
                                               kind="perimeter", goal=(0.0, 0.0), face=(1.0, 0.0)))
            held = _wait(states, lock, lambda st: st.mode == "dispatched" and st.task_id == "perimeter-1"
                         and math.dist((st.pose.x, st.pose.y), GOAL) <= 0.6 and abs(st.twist.wz) < 0.05
                         and abs(math.remainder(st.pose.yaw - math.atan2(FACE[1] - st.pose.y, FACE[0] - st.pose.x),
                                                math.tau)) < 0.2, "holding the goal facing its point")
            assert held.goal_checkpoint == ""
            put(s, keys.task("g1_0"), PatrolTask(robot_id="g1_0", task_id="patrol-2", stamp=held.stamp,
                                                 checkpoints=ROUTE))
            _wait(states, lock, lambda st: st.mode == "patrol" and st.task_id == "patrol-2", "released to patrol")
            sub.undeclare()
            assert agent_proc.poll() is None and sim_proc.poll() is None
