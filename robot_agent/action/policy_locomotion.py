"""The `policy` locomotion backend of the agent (L6): the robot walks on its trained policy.

The planner's velocity commands still go out on `cmd/vel` (what the robot means to do), and
are the policy's command input: every `LowState` the body publishes (50 Hz, joint states and
IMU) runs `PolicyRuntime` once, and the PD targets go back at once as the `LowCmd` answering
it (the same stamp). The work happens in the subscriber's callback, as a motor-bus loop
beside the agent's 20 Hz loop: under --sync the simulator exchanges LowState and LowCmd only
after the agent has finished its tick, so the command each step sees is fixed by the seed.

Falls: the IMU tilted past 60 degrees (body-frame gravity z above FALL_GRAVITY_Z) stops the
policy and sends the damping command (no stiffness, the contract's damping), as Unitree's
damping mode does; once the body is upright again (stood up by the simulator or by hand) the
policy restarts from a fresh gait clock. `fallen(pelvis_z)` adds the odometry's pelvis height.
"""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path

import numpy as np
import zenoh

from robot_agent.action.locomotion import VelocityLocomotion
from robot_agent.action.policy_runtime import PolicyRuntime
from shared import locomotion_policy as lp
from shared.codec import encode
from shared.g1 import G1_DEFAULT_JOINT_POS, G1_NUM_JOINTS
from shared.keys import Keys
from shared.messages import LowCmd, LowState, Twist2D
from shared.transport import DropCounter, declare_publisher, typed_handler

log = logging.getLogger(__name__)

FALL_GRAVITY_Z = -0.5
"""Body-frame gravity z above this (a tilt over 60 degrees) is a fall, as in training."""
FALL_HEIGHT = 0.5
"""m, a pelvis below this is a fall, as in training."""

REPO = Path(__file__).resolve().parents[2]
DEFAULT_POLICY = REPO / "fleet" / "legged" / "policies" / "cpu_seed2.npz"
"""The committed policy (a file in the repository; the agent never imports fleet/)."""


def load_policy(path: str | Path) -> PolicyRuntime:
    """The runtime for an exported policy.

    Raises:
        ValueError: the file is missing, unreadable, or not of this layout version.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"policy {path}: no such file")
    try:
        return PolicyRuntime(path)
    except (OSError, KeyError, ValueError, EOFError) as exc:  # np.load's ways to fail
        raise ValueError(f"policy {path}: not a {lp.__name__} layout {lp.LAYOUT_VERSION} export: {exc}") from None


class StepTimer:
    """Wall-clock time of the policy steps, for the log and the benchmarks (never for decisions)."""

    def __init__(self) -> None:
        self.count = 0
        self.total = 0.0
        self.worst = 0.0

    def add(self, seconds: float) -> None:
        self.count += 1
        self.total += seconds
        self.worst = max(self.worst, seconds)

    def summary(self) -> str:
        mean = self.total / self.count * 1e3 if self.count else 0.0
        return f"{self.count} policy steps, mean {mean:.3f} ms, max {self.worst * 1e3:.3f} ms"


class PolicyLocomotion:
    """Velocity commands to the policy, LowState in, LowCmd out.

    Args:
        session: the agent's zenoh session.
        keys: the site's keys.
        robot_id: this robot.
        runtime: the loaded policy (`load_policy`).
    """

    def __init__(self, session: zenoh.Session, keys: Keys, robot_id: str, runtime: PolicyRuntime) -> None:
        self._velocity = VelocityLocomotion(session, keys, robot_id)
        self._runtime = runtime
        self._robot_id = robot_id
        self._keys = keys
        self._lock = threading.Lock()
        self._twist = Twist2D()
        self._tilted = False
        self.falls = 0
        """Falls the IMU saw."""
        self.timer = StepTimer()
        self.drops = DropCounter()
        self._pub = declare_publisher(session, keys.cmd_low(robot_id))
        self._sub = session.declare_subscriber(keys.sensor(robot_id, "lowstate"),
                                               typed_handler(LowState, self._on_state, self.drops))

    @property
    def last(self) -> Twist2D:
        """The last velocity commanded (clamped)."""
        return self._velocity.last

    def command(self, vx: float, vy: float, wz: float, stamp: float) -> None:
        """The policy's command input from now on; it also goes out on cmd/vel."""
        self._velocity.command(vx, vy, wz, stamp)
        with self._lock:
            self._twist = self._velocity.last

    def fallen(self, pelvis_z: float) -> bool:
        """The robot is down: its IMU is tilted past 60 degrees or its pelvis below FALL_HEIGHT."""
        with self._lock:
            return self._tilted or pelvis_z < FALL_HEIGHT

    def _on_state(self, key: str, state: LowState) -> None:
        if state.robot_id != self._robot_id or self._keys.robot_of(key) != state.robot_id:
            log.warning("dropped LowState for %s on %s", state.robot_id, key)
            self.drops.count += 1
            return
        with self._lock:
            twist = self._twist
            tilted = float(lp.projected_gravity(np.asarray(state.imu_quat))[2]) > FALL_GRAVITY_Z
            if tilted and not self._tilted:
                self.falls += 1
                log.warning("fell (IMU tilted) at %.2f: damping mode until upright", state.stamp)
            elif self._tilted and not tilted:
                log.info("upright again at %.2f: the policy restarts", state.stamp)
                self._runtime.reset()
            self._tilted = tilted
            if tilted:
                q, kp, kd = G1_DEFAULT_JOINT_POS, (0.0,) * G1_NUM_JOINTS, lp.KD  # no stiffness: q is moot
            else:
                start = time.perf_counter()
                targets = self._runtime.step((twist.vx, twist.vy, twist.wz), state.q, state.qd,
                                             state.imu_quat, state.imu_gyro)
                self.timer.add(time.perf_counter() - start)
                q, kp, kd = tuple(targets.q.tolist()), tuple(targets.kp.tolist()), tuple(targets.kd.tolist())
        self._pub.put(encode(LowCmd(robot_id=self._robot_id, stamp=state.stamp, q=q, kp=kp, kd=kd)))

    def close(self) -> None:
        log.info("locomotion policy: %s; falls %d", self.timer.summary(), self.falls)
        self._sub.undeclare()
        self._pub.undeclare()
        self._velocity.close()
