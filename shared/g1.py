"""Unitree G1 facts shared by the simulator and the robot agents (wire contract).

Joint vectors on the wire (commands, joint states) are ordered as
`G1_JOINT_NAMES`, the order of Unitree's 29-DoF G1 description and its motor
indices. Values are plain tuples and floats so this module imports nothing
beyond the standard library.
"""

from __future__ import annotations

G1_JOINT_NAMES: tuple[str, ...] = (
    "left_hip_pitch_joint",
    "left_hip_roll_joint",
    "left_hip_yaw_joint",
    "left_knee_joint",
    "left_ankle_pitch_joint",
    "left_ankle_roll_joint",
    "right_hip_pitch_joint",
    "right_hip_roll_joint",
    "right_hip_yaw_joint",
    "right_knee_joint",
    "right_ankle_pitch_joint",
    "right_ankle_roll_joint",
    "waist_yaw_joint",
    "waist_roll_joint",
    "waist_pitch_joint",
    "left_shoulder_pitch_joint",
    "left_shoulder_roll_joint",
    "left_shoulder_yaw_joint",
    "left_elbow_joint",
    "left_wrist_roll_joint",
    "left_wrist_pitch_joint",
    "left_wrist_yaw_joint",
    "right_shoulder_pitch_joint",
    "right_shoulder_roll_joint",
    "right_shoulder_yaw_joint",
    "right_elbow_joint",
    "right_wrist_roll_joint",
    "right_wrist_pitch_joint",
    "right_wrist_yaw_joint",
)
"""The 29 actuated joints, in wire / actuator order."""

G1_NUM_JOINTS: int = len(G1_JOINT_NAMES)

G1_LEG_JOINT_NAMES: tuple[str, ...] = G1_JOINT_NAMES[:12]
"""The 12 leg joints (left then right), present in every G1 variant."""

G1_FREE_JOINT_NAME: str = "floating_base_joint"
G1_ROOT_BODY_NAME: str = "pelvis"

G1_JOINT_RANGES: tuple[tuple[float, float], ...] = (
    (-2.5307, 2.8798),
    (-0.5236, 2.9671),
    (-2.7576, 2.7576),
    (-0.087267, 2.8798),
    (-0.87267, 0.5236),
    (-0.2618, 0.2618),
    (-2.5307, 2.8798),
    (-2.9671, 0.5236),
    (-2.7576, 2.7576),
    (-0.087267, 2.8798),
    (-0.87267, 0.5236),
    (-0.2618, 0.2618),
    (-2.618, 2.618),
    (-0.52, 0.52),
    (-0.52, 0.52),
    (-3.0892, 2.6704),
    (-1.5882, 2.2515),
    (-2.618, 2.618),
    (-1.0472, 2.0944),
    (-1.97222, 1.97222),
    (-1.61443, 1.61443),
    (-1.61443, 1.61443),
    (-3.0892, 2.6704),
    (-2.2515, 1.5882),
    (-2.618, 2.618),
    (-1.0472, 2.0944),
    (-1.97222, 1.97222),
    (-1.61443, 1.61443),
    (-1.61443, 1.61443),
)
"""Joint position limits (rad), same order as `G1_JOINT_NAMES` (Unitree g1_29dof)."""

G1_JOINT_TORQUE_LIMITS: tuple[float, ...] = (
    88.0, 88.0, 88.0, 139.0, 50.0, 50.0,
    88.0, 88.0, 88.0, 139.0, 50.0, 50.0,
    88.0, 50.0, 50.0,
    25.0, 25.0, 25.0, 25.0, 25.0, 5.0, 5.0,
    25.0, 25.0, 25.0, 25.0, 25.0, 5.0, 5.0,
)  # fmt: skip
"""Symmetric actuator torque limits (N m), same order as `G1_JOINT_NAMES`."""

_DEFAULT_POSE: dict[str, float] = {
    "left_hip_pitch_joint": -0.1,
    "left_knee_joint": 0.3,
    "left_ankle_pitch_joint": -0.2,
    "right_hip_pitch_joint": -0.1,
    "right_knee_joint": 0.3,
    "right_ankle_pitch_joint": -0.2,
}

G1_DEFAULT_JOINT_POS: tuple[float, ...] = tuple(_DEFAULT_POSE.get(n, 0.0) for n in G1_JOINT_NAMES)
"""Default standing pose (rad): knees slightly bent as in Unitree's rl_gym; hip + knee + ankle
pitch sum to zero so the soles stay level."""

G1_STANDING_HEIGHT: float = 0.7842
"""Pelvis height (m) at which the soles rest on z=0 in `G1_DEFAULT_JOINT_POS`, from forward
kinematics of fleet/assets/g1.xml (the straight-legged zero pose needs 0.7919 m)."""

# Base motion limits. The real G1 walks at up to 2 m/s; patrols are capped lower for safety.
G1_MAX_FORWARD_SPEED: float = 2.0
"""m/s, real G1 specification."""
G1_PATROL_SPEED: float = 1.0
"""m/s, cap on forward speed while patrolling."""
G1_MAX_LATERAL_SPEED: float = 0.5
"""m/s."""
G1_MAX_YAW_RATE: float = 1.5
"""rad/s."""
G1_MAX_LINEAR_ACCEL: float = 1.0
"""m/s^2, planar acceleration limit for commanded base velocity."""
G1_MAX_YAW_ACCEL: float = 3.0
"""rad/s^2."""

G1_BODY_RADIUS: float = 0.3
"""m, footprint radius used for navigation and clearance checks."""
