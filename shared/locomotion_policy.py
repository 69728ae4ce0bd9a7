"""The locomotion policy contract: observation and action layout, PD gains, rates, gait clock.

The trainer (fleet/legged) and the agent's runtime (robot_agent/action/policy_runtime.py) both
build observations and PD targets with the functions here, so they cannot drift apart. The
exported policy file format (`.npz` of MLP weights) is defined here too, with a numpy forward
pass, so that running a policy needs nothing but numpy.

Layout (our own design, not Unitree's): 12 actions, the leg joints in `G1_LEG_JOINT_NAMES` order;
the 59-D observation is `OBS_TERMS` concatenated in order, each multiplied by its scale:

    command (3) | base_ang_vel (3) | projected_gravity (3) | leg_joint_pos - default (12) |
    leg_joint_vel (12) | last_action (12) | prev_action (12) | gait_clock sin, cos (2)

Arms and waist hold `G1_DEFAULT_JOINT_POS` with their PD gains. PD law, at physics rate:
    tau = KP * (q_target - q) - KD * qdot,   q_target = q_default + ACTION_SCALE * action (legs).
Every function takes batched arrays (leading dimensions broadcast) or single vectors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shared.g1 import (
    G1_DEFAULT_JOINT_POS,
    G1_JOINT_NAMES,
    G1_JOINT_RANGES,
    G1_LEG_JOINT_NAMES,
    G1_NUM_JOINTS,
)

LAYOUT_VERSION: int = 1
"""Bumped whenever anything below changes meaning; exported policies carry it."""

PHYSICS_DT: float = 0.005
"""s, 200 Hz physics (PD applied every physics step)."""
DECIMATION: int = 4
"""Physics steps per policy step."""
CONTROL_DT: float = PHYSICS_DT * DECIMATION
"""s, 50 Hz policy."""

ACTION_JOINT_NAMES: tuple[str, ...] = G1_LEG_JOINT_NAMES
NUM_ACTIONS: int = len(ACTION_JOINT_NAMES)
ACTION_JOINT_INDICES: tuple[int, ...] = tuple(G1_JOINT_NAMES.index(n) for n in ACTION_JOINT_NAMES)
"""Indices of the acting joints in the 29-joint wire order."""
ACTION_SCALE: float = 0.25
"""rad per unit action."""
ACTION_CLIP: float = 10.0
"""Actions are clipped to +-ACTION_CLIP before scaling."""

_GAINS: dict[str, tuple[float, float]] = {
    # Legs: the G1's deployment gains (Unitree g1.yaml), a physical fact of its drives.
    "hip_pitch": (100.0, 2.0), "hip_roll": (100.0, 2.0), "hip_yaw": (100.0, 2.0),
    "knee": (150.0, 4.0), "ankle_pitch": (40.0, 2.0), "ankle_roll": (40.0, 2.0),
    # Held joints: stiff waist, soft arms.
    "waist": (200.0, 5.0), "shoulder": (40.0, 1.0), "elbow": (40.0, 1.0),
    "wrist_roll": (20.0, 1.0), "wrist_pitch": (20.0, 1.0), "wrist_yaw": (20.0, 1.0),
}  # fmt: skip


def _gain(name: str) -> tuple[float, float]:
    for key, value in _GAINS.items():
        if key in name:
            return value
    raise KeyError(name)


KP: tuple[float, ...] = tuple(_gain(n)[0] for n in G1_JOINT_NAMES)
"""N m / rad, 29 joints in wire order."""
KD: tuple[float, ...] = tuple(_gain(n)[1] for n in G1_JOINT_NAMES)
"""N m s / rad, 29 joints in wire order."""

GAIT_PERIOD: float = 0.8
"""s, one stride of the gait clock."""
GAIT_OFFSETS: tuple[float, float] = (0.0, 0.5)
"""Phase offsets of the left and right leg (alternating gait)."""
STANCE_FRACTION: float = 0.55
"""A leg is in stance while its phase is below this."""
SWING_HEIGHT: float = 0.08
"""m, peak sole height in swing."""


@dataclass(frozen=True)
class ObsTerm:
    """One slice of the observation vector."""

    name: str
    size: int
    scale: tuple[float, ...]
    """Per-element multiplier (length `size`)."""


OBS_TERMS: tuple[ObsTerm, ...] = (
    ObsTerm("command", 3, (1.0, 2.0, 1.0)),  # vx (m/s), vy (m/s), wz (rad/s)
    ObsTerm("base_ang_vel", 3, (0.25,) * 3),  # rad/s, body frame (IMU gyro)
    ObsTerm("projected_gravity", 3, (1.0,) * 3),  # unit gravity in the body frame
    ObsTerm("leg_joint_pos", NUM_ACTIONS, (1.0,) * NUM_ACTIONS),  # rad, minus default
    ObsTerm("leg_joint_vel", NUM_ACTIONS, (0.05,) * NUM_ACTIONS),  # rad/s
    ObsTerm("last_action", NUM_ACTIONS, (1.0,) * NUM_ACTIONS),  # a_{t-1}
    ObsTerm("prev_action", NUM_ACTIONS, (1.0,) * NUM_ACTIONS),  # a_{t-2}
    ObsTerm("gait_clock", 2, (1.0, 1.0)),  # sin, cos of 2 pi phase (left leg)
)
OBS_DIM: int = sum(t.size for t in OBS_TERMS)
OBS_CLIP: float = 100.0

_DEFAULT = np.asarray(G1_DEFAULT_JOINT_POS, dtype=np.float64)
_LEG = np.asarray(ACTION_JOINT_INDICES)
_LOW = np.asarray([r[0] for r in G1_JOINT_RANGES])
_HIGH = np.asarray([r[1] for r in G1_JOINT_RANGES])
_SCALE = np.concatenate([np.asarray(t.scale, dtype=np.float64) for t in OBS_TERMS])


def obs_slices() -> dict[str, slice]:
    """Name -> slice of the observation vector."""
    out, start = {}, 0
    for term in OBS_TERMS:
        out[term.name] = slice(start, start + term.size)
        start += term.size
    return out


def gait_phase(t: np.ndarray | float) -> np.ndarray:
    """Phase in [0, 1) of the left leg's clock at time t (s) since the episode start."""
    return np.mod(np.asarray(t, dtype=np.float64) / GAIT_PERIOD, 1.0)


def leg_phases(phase: np.ndarray | float) -> np.ndarray:
    """(..., 2) phases of the left and right leg."""
    return np.mod(np.asarray(phase)[..., None] + np.asarray(GAIT_OFFSETS), 1.0)


def stance_mask(phase: np.ndarray | float) -> np.ndarray:
    """(..., 2) True where a leg should be on the ground."""
    return leg_phases(phase) < STANCE_FRACTION


def swing_height_target(phase: np.ndarray | float) -> np.ndarray:
    """(..., 2) desired sole height (m): a half-sine bump over the swing part of each leg's phase."""
    p = leg_phases(phase)
    s = np.clip((p - STANCE_FRACTION) / (1.0 - STANCE_FRACTION), 0.0, 1.0)
    return SWING_HEIGHT * np.sin(math.pi * s)


def projected_gravity(quat_wxyz: np.ndarray) -> np.ndarray:
    """Unit gravity (0, 0, -1) expressed in the body frame of orientation `quat_wxyz` (..., 4)."""
    q = np.asarray(quat_wxyz, dtype=np.float64)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    # R^T @ (0, 0, -1) = -(third row of R)
    return -np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1)


def build_observation(
    command: np.ndarray,
    base_ang_vel: np.ndarray,
    gravity_b: np.ndarray,
    joint_pos: np.ndarray,
    joint_vel: np.ndarray,
    last_action: np.ndarray,
    prev_action: np.ndarray,
    phase: np.ndarray | float,
) -> np.ndarray:
    """The scaled, clipped observation (..., OBS_DIM), float32.

    Args:
        command: (..., 3) vx, vy (m/s), wz (rad/s), body frame.
        base_ang_vel: (..., 3) rad/s, body frame.
        gravity_b: (..., 3) from `projected_gravity`.
        joint_pos, joint_vel: (..., 29) in wire order (rad, rad/s).
        last_action, prev_action: (..., 12) the policy's previous two raw actions.
        phase: (...) gait phase from `gait_phase`.
    """
    q = np.asarray(joint_pos, dtype=np.float64)
    qd = np.asarray(joint_vel, dtype=np.float64)
    ph = 2.0 * math.pi * np.asarray(phase, dtype=np.float64)[..., None]
    parts = [
        np.asarray(command, dtype=np.float64),
        np.asarray(base_ang_vel, dtype=np.float64),
        np.asarray(gravity_b, dtype=np.float64),
        q[..., _LEG] - _DEFAULT[_LEG],
        qd[..., _LEG],
        np.asarray(last_action, dtype=np.float64),
        np.asarray(prev_action, dtype=np.float64),
        np.concatenate([np.sin(ph), np.cos(ph)], axis=-1),
    ]
    lead = np.broadcast_shapes(*(p.shape[:-1] for p in parts))
    obs = np.concatenate([np.broadcast_to(p, lead + p.shape[-1:]) for p in parts], axis=-1) * _SCALE
    return np.clip(obs, -OBS_CLIP, OBS_CLIP).astype(np.float32)


def action_to_targets(action: np.ndarray) -> np.ndarray:
    """PD position targets (..., 29) in wire order from raw actions (..., 12), within joint limits.

    Non-acting joints hold the default pose."""
    a = np.clip(np.asarray(action, dtype=np.float64), -ACTION_CLIP, ACTION_CLIP)
    targets = np.broadcast_to(_DEFAULT, a.shape[:-1] + (G1_NUM_JOINTS,)).copy()
    targets[..., _LEG] += ACTION_SCALE * a
    return np.clip(targets, _LOW, _HIGH)


# ----------------------------------------------------------------------------------------------
# Exported policy file: an .npz with arrays w0, b0, w1, b1, ... (y = x @ w.T + b, ELU between
# layers, none after the last), obs_mean, obs_std, obs_eps (x_n = (x - mean) / (std + eps)), and
# scalars layout_version, obs_dim, num_actions. `activation` is the string "elu".


@dataclass
class MlpPolicy:
    """A deterministic MLP policy in numpy: obs (..., OBS_DIM) -> action (..., NUM_ACTIONS)."""

    weights: list[np.ndarray]
    biases: list[np.ndarray]
    obs_mean: np.ndarray
    obs_std: np.ndarray
    obs_eps: float = 1e-2

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        x = (np.asarray(obs, dtype=np.float32) - self.obs_mean) / (self.obs_std + self.obs_eps)
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            x = x @ w.T + b
            if i < len(self.weights) - 1:
                x = np.where(x > 0, x, np.expm1(np.minimum(x, 0)))  # ELU
        return x

    def save(self, path: str | Path) -> None:
        arrays = {f"w{i}": w for i, w in enumerate(self.weights)}
        arrays |= {f"b{i}": b for i, b in enumerate(self.biases)}
        np.savez_compressed(
            path, **arrays, obs_mean=self.obs_mean, obs_std=self.obs_std, obs_eps=np.float32(self.obs_eps),
            layout_version=np.int64(LAYOUT_VERSION), obs_dim=np.int64(OBS_DIM),
            num_actions=np.int64(NUM_ACTIONS), activation=np.array("elu"),
        )

    @classmethod
    def load(cls, path: str | Path) -> MlpPolicy:
        """Load an exported policy; ValueError if its layout is not this contract's."""
        with np.load(path, allow_pickle=False) as z:
            if int(z["layout_version"]) != LAYOUT_VERSION or int(z["obs_dim"]) != OBS_DIM \
                    or int(z["num_actions"]) != NUM_ACTIONS or str(z["activation"]) != "elu":
                raise ValueError(f"{path}: policy layout does not match shared.locomotion_policy")
            n = sum(1 for k in z.files if k.startswith("w"))
            policy = cls([z[f"w{i}"].astype(np.float32) for i in range(n)],
                         [z[f"b{i}"].astype(np.float32) for i in range(n)],
                         z["obs_mean"].astype(np.float32), z["obs_std"].astype(np.float32), float(z["obs_eps"]))
        if policy.weights[0].shape[1] != OBS_DIM or policy.weights[-1].shape[0] != NUM_ACTIONS:
            raise ValueError(f"{path}: weight shapes do not match the layout")
        return policy
