"""Kinematic walking gait for the G1: joint angles that read as walking.

Used by the "kinematic" locomotion backend, which moves the base itself and
writes these angles into qpos; nothing here is dynamically balanced.

The phase is a number in [0, 1) per stride. The left leg swings (moves forward
with a bent knee) around phase 0, the right leg half a stride later.
"""

from __future__ import annotations

import math

import numpy as np

from shared.g1 import (
    G1_DEFAULT_JOINT_POS,
    G1_JOINT_NAMES,
    G1_JOINT_RANGES,
    G1_MAX_LATERAL_SPEED,
    G1_MAX_YAW_RATE,
    G1_PATROL_SPEED,
)

STEP_FREQ_MIN: float = 1.6
"""Stride frequency (Hz) when just starting to move."""
STEP_FREQ_MAX: float = 2.0
"""Stride frequency (Hz) at patrol speed and above."""

# Amplitudes (rad) at full command intensity.
_HIP_PITCH_AMP = 0.35
_KNEE_LIFT_AMP = 0.6
_HIP_ROLL_AMP = 0.1
_HIP_YAW_AMP = 0.2
_ARM_SWING_AMP = 0.3
_ELBOW_SWING_AMP = 0.15

# Speeds below this count as standing still.
_STANDSTILL = 1e-3

_IDX = {name: i for i, name in enumerate(G1_JOINT_NAMES)}
_DEFAULT = np.asarray(G1_DEFAULT_JOINT_POS, dtype=float)
_LOWER = np.asarray([lo for lo, _ in G1_JOINT_RANGES], dtype=float)
_UPPER = np.asarray([hi for _, hi in G1_JOINT_RANGES], dtype=float)


def gait_speed(vx: float, vy: float, wz: float) -> float:
    """Scalar locomotion speed (m/s) to drive `advance_phase`.

    Turning on the spot still needs steps, so yaw rate counts as the speed of a
    foot at the stance half-width (~0.12 m from the pelvis axis).

    Args:
        vx: Forward velocity command (m/s, body frame).
        vy: Lateral velocity command (m/s, body frame, left positive).
        wz: Yaw rate command (rad/s, counter-clockwise positive).

    Returns:
        A non-negative speed in m/s.
    """
    return math.hypot(vx, vy) + 0.12 * abs(wz)


def advance_phase(phase: float, dt: float, speed: float) -> float:
    """Advance the gait phase by one time step.

    Args:
        phase: Current phase in [0, 1).
        dt: Time step (s).
        speed: Non-negative locomotion speed (m/s), e.g. from `gait_speed`.
            At standstill the phase freezes.

    Returns:
        The new phase in [0, 1).
    """
    if speed < _STANDSTILL:
        return phase % 1.0
    frac = min(speed / G1_PATROL_SPEED, 1.0)
    freq = STEP_FREQ_MIN + (STEP_FREQ_MAX - STEP_FREQ_MIN) * frac
    return (phase + freq * dt) % 1.0


def gait_joint_targets(phase: float, vx: float, vy: float, wz: float) -> np.ndarray:
    """Joint angles for a walking G1 at the given phase and velocity command.

    The default standing pose plus: hip pitch swing scaled by forward speed
    (signed, so walking backwards swings the other way), a knee lift during each
    leg's swing half scaled by overall command intensity, ankle pitch keeping
    the sole level, small hip roll / yaw swings for sidestepping / turning and
    arms swinging opposite to the legs. A zero command gives exactly the default
    pose at any phase.

    Args:
        phase: Gait phase in [0, 1) (see `advance_phase`).
        vx: Forward velocity command (m/s, body frame).
        vy: Lateral velocity command (m/s, body frame, left positive).
        wz: Yaw rate command (rad/s, counter-clockwise positive).

    Returns:
        Array of shape (29,), radians, in `G1_JOINT_NAMES` order, within the
        joint ranges.
    """
    q = _DEFAULT.copy()
    fwd = float(np.clip(vx / G1_PATROL_SPEED, -1.0, 1.0))
    lat = float(np.clip(vy / G1_MAX_LATERAL_SPEED, -1.0, 1.0))
    yaw = float(np.clip(wz / G1_MAX_YAW_RATE, -1.0, 1.0))
    lift = max(abs(fwd), abs(lat), abs(yaw))
    if lift == 0.0:
        return q

    angle = 2.0 * math.pi * phase
    for side, offset in (("left", 0.0), ("right", math.pi)):
        s = math.sin(angle + offset)
        # The leg moves forward (hip pitch decreasing) while cos > 0: that is its swing half.
        swing = max(0.0, math.cos(angle + offset))
        hip = _DEFAULT[_IDX[f"{side}_hip_pitch_joint"]] - _HIP_PITCH_AMP * fwd * s
        knee = _DEFAULT[_IDX[f"{side}_knee_joint"]] + _KNEE_LIFT_AMP * lift * swing
        q[_IDX[f"{side}_hip_pitch_joint"]] = hip
        q[_IDX[f"{side}_knee_joint"]] = knee
        # Pitch axes are parallel at zero roll/yaw, so this keeps the sole parallel to the pelvis.
        q[_IDX[f"{side}_ankle_pitch_joint"]] = -(hip + knee)
        # Sidestep: the swing leg abducts towards the commanded side (positive roll moves both legs left).
        q[_IDX[f"{side}_hip_roll_joint"]] += _HIP_ROLL_AMP * lat * swing
        q[_IDX[f"{side}_hip_yaw_joint"]] += _HIP_YAW_AMP * yaw * s
        # Each arm swings with the opposite leg: back while its own-side leg is forward.
        q[_IDX[f"{side}_shoulder_pitch_joint"]] += _ARM_SWING_AMP * fwd * s
        q[_IDX[f"{side}_elbow_joint"]] += _ELBOW_SWING_AMP * abs(fwd) * (1.0 - s) / 2.0
    return np.clip(q, _LOWER, _UPPER)
