"""Runs the exported locomotion policy on the robot: joint states + IMU in, PD targets out.

The observation and the action-to-target map are the shared contract
(`shared.locomotion_policy`), the same functions the trainer uses. The policy file is the
trainer's export: `.npz` weights (numpy only) or TorchScript `.pt` (needs torch). No training
code is imported.

    runtime = PolicyRuntime("policy.npz")
    targets = runtime.step(command=(0.5, 0, 0), joint_pos=q29, joint_vel=qd29,
                           imu_quat_wxyz=quat, imu_gyro=gyro)   # every 20 ms (50 Hz)
    # send targets.q, targets.kp, targets.kd to the motor drivers (PD at physics rate)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shared import locomotion_policy as lp
from shared.g1 import G1_NUM_JOINTS


@dataclass(frozen=True)
class PdTargets:
    """One control step's motor command, 29 joints in wire order."""

    q: np.ndarray
    """rad, position targets (within joint limits)."""
    kp: np.ndarray
    """N m / rad."""
    kd: np.ndarray
    """N m s / rad."""
    action: np.ndarray
    """(12,) the raw policy action (for logs)."""


class _JitPolicy:
    def __init__(self, path: Path) -> None:
        import torch  # only for .pt policies

        self._torch = torch
        self._module = torch.jit.load(str(path), map_location="cpu").eval()

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        with self._torch.inference_mode():
            out = self._module(self._torch.as_tensor(obs, dtype=self._torch.float32)[None])
        return out[0].numpy()


class PolicyRuntime:
    """Stateful 50 Hz wrapper: keeps the last two actions and the gait clock."""

    def __init__(self, path: str | Path) -> None:
        path = Path(path)
        self.policy = _JitPolicy(path) if path.suffix == ".pt" else lp.MlpPolicy.load(path)
        self.kp = np.asarray(lp.KP)
        self.kd = np.asarray(lp.KD)
        self.reset()

    def reset(self) -> None:
        """Restart the gait clock and forget past actions (call when the robot starts standing)."""
        self.time = 0.0
        self.last_action = np.zeros(lp.NUM_ACTIONS)
        self.prev_action = np.zeros(lp.NUM_ACTIONS)

    def observation(self, command: Sequence[float], joint_pos: Sequence[float], joint_vel: Sequence[float],
                    imu_quat_wxyz: Sequence[float], imu_gyro: Sequence[float]) -> np.ndarray:
        q, qd = np.asarray(joint_pos, dtype=np.float64), np.asarray(joint_vel, dtype=np.float64)
        if q.shape != (G1_NUM_JOINTS,) or qd.shape != (G1_NUM_JOINTS,):
            raise ValueError(f"joint_pos and joint_vel must have {G1_NUM_JOINTS} entries in wire order")
        return lp.build_observation(np.asarray(command, dtype=np.float64), np.asarray(imu_gyro, dtype=np.float64),
                                    lp.projected_gravity(np.asarray(imu_quat_wxyz, dtype=np.float64)), q, qd,
                                    self.last_action, self.prev_action, lp.gait_phase(self.time))

    def step(self, command: Sequence[float], joint_pos: Sequence[float], joint_vel: Sequence[float],
             imu_quat_wxyz: Sequence[float], imu_gyro: Sequence[float]) -> PdTargets:
        """One policy step (advance the clock by CONTROL_DT).

        Args:
            command: vx, vy (m/s), wz (rad/s), body frame.
            joint_pos, joint_vel: 29 values each, wire order (rad, rad/s).
            imu_quat_wxyz: pelvis orientation in the world (w, x, y, z).
            imu_gyro: pelvis angular velocity (rad/s), body frame.
        """
        obs = self.observation(command, joint_pos, joint_vel, imu_quat_wxyz, imu_gyro)
        action = np.asarray(self.policy(obs), dtype=np.float64).reshape(lp.NUM_ACTIONS)
        if not np.all(np.isfinite(action)):
            action = np.zeros(lp.NUM_ACTIONS)  # hold the default pose rather than send NaNs
        action = np.clip(action, -lp.ACTION_CLIP, lp.ACTION_CLIP)
        self.prev_action, self.last_action = self.last_action, action
        self.time += lp.CONTROL_DT
        return PdTargets(q=lp.action_to_targets(action), kp=self.kp.copy(), kd=self.kd.copy(), action=action)
