"""Reward terms: small pure functions of batched arrays, each returning shape (num_envs,).

The env computes `reward = sum(scale[name] * term(...)) * CONTROL_DT` and logs every term on
its own (`reward/{name}`). Tracking and style terms follow the paper's Locomotion Policy
Training section; the rest are the usual legged-gym regularizers.
"""

from __future__ import annotations

import numpy as np


def track_lin_vel_xy(lin_vel_b: np.ndarray, command: np.ndarray, sigma: float = 0.25) -> np.ndarray:
    """exp(-|v_xy - v_cmd,xy|^2 / sigma); 1 at zero error. lin_vel_b (N, 3) m/s body frame."""
    return np.exp(-np.sum((lin_vel_b[:, :2] - command[:, :2]) ** 2, axis=1) / sigma)


def track_ang_vel_z(ang_vel_b: np.ndarray, command: np.ndarray, sigma: float = 0.25) -> np.ndarray:
    """exp(-(w_z - w_cmd)^2 / sigma); 1 at zero error."""
    return np.exp(-((ang_vel_b[:, 2] - command[:, 2]) ** 2) / sigma)


def upright(gravity_b: np.ndarray) -> np.ndarray:
    """(1 - g_z) / 2 of the unit gravity in the body frame: 1 upright, 0.5 lying, 0 upside down.

    (The paper's w (g_z + 1) with g the body's up axis; our g points down, hence the sign.)"""
    return 0.5 * (1.0 - gravity_b[:, 2])


def flat_orientation(gravity_b: np.ndarray) -> np.ndarray:
    """|g_xy|^2: 0 upright."""
    return np.sum(gravity_b[:, :2] ** 2, axis=1)


def lin_vel_z(lin_vel_b: np.ndarray) -> np.ndarray:
    return lin_vel_b[:, 2] ** 2


def ang_vel_xy(ang_vel_b: np.ndarray) -> np.ndarray:
    return np.sum(ang_vel_b[:, :2] ** 2, axis=1)


def torques(tau: np.ndarray) -> np.ndarray:
    """|tau|^2 (N m)^2 over the acting joints."""
    return np.sum(tau**2, axis=1)


def dof_acc(qdd: np.ndarray) -> np.ndarray:
    """|qdd|^2 (rad/s^2)^2 over the acting joints."""
    return np.sum(qdd**2, axis=1)


def action_rate(action: np.ndarray, last_action: np.ndarray) -> np.ndarray:
    return np.sum((action - last_action) ** 2, axis=1)


def feet_slip(foot_vel_xy: np.ndarray, contact: np.ndarray) -> np.ndarray:
    """sum over feet of |v_foot,xy|^2 while in contact. foot_vel_xy (N, 2, 2), contact (N, 2)."""
    return np.sum(np.sum(foot_vel_xy**2, axis=2) * contact, axis=1)


def feet_height(foot_z: np.ndarray, target_z: np.ndarray, sigma: float = 0.0025) -> np.ndarray:
    """exp(-|h_feet - h_target|^2 / sigma): 1 when both soles are at the gait clock's height."""
    return np.exp(-np.sum((foot_z - target_z) ** 2, axis=1) / sigma)


def gait_contact(contact: np.ndarray, stance: np.ndarray) -> np.ndarray:
    """Fraction of feet whose contact matches the gait clock's stance (0, 0.5 or 1)."""
    return np.mean(contact == stance, axis=1)


def base_height(z: np.ndarray, target: float = 0.78) -> np.ndarray:
    return (z - target) ** 2


def hip_pos(leg_q_offset: np.ndarray) -> np.ndarray:
    """Squared hip roll and yaw offsets from the default (keeps the legs under the body)."""
    return np.sum(leg_q_offset[:, [1, 2, 7, 8]] ** 2, axis=1)


def alive(n: int) -> np.ndarray:
    return np.ones(n)


def termination(fallen: np.ndarray) -> np.ndarray:
    return fallen.astype(np.float64)


DEFAULT_SCALES: dict[str, float] = {
    "track_lin_vel_xy": 1.5,
    "track_ang_vel_z": 0.5,
    "upright": 1.0,
    "flat_orientation": -1.0,
    "lin_vel_z": -2.0,
    "ang_vel_xy": -0.05,
    "torques": -1e-5,
    "dof_acc": -2.5e-7,
    "action_rate": -0.01,
    "feet_slip": -0.2,
    "feet_height": 0.5,
    "gait_contact": 0.5,
    "base_height": -10.0,
    "hip_pos": -1.0,
    "alive": 0.15,
    "termination": -100.0,
}
"""Scale per term; the env multiplies the weighted sum by the control dt."""
