"""What the fleet's most frequent messages cost on the wire: the regression test for their size.

A RobotState goes out 10 times a second per robot. When it carried the planned path (up to
512 points) and 32 visits it weighed up to 12 KB, went through zenoh's shared memory (over
3 KiB) and took 0.5 ms to decode; 20 agents each decoded every robot's.
"""

from __future__ import annotations

from shared.codec import encode
from shared.messages import (
    MAX_PATH_POINTS,
    MAX_RECENT_VISITS,
    CheckpointVisit,
    Pose2D,
    RobotPath,
    RobotPose,
    RobotState,
    Twist2D,
)

LONG_ID = "r" * 48
"""The longest id the wire allows."""
SHM_THRESHOLD = 3072
"""Bytes above which zenoh (with shared memory on) would hand a payload over through it."""


def _largest_state() -> RobotState:
    visits = [CheckpointVisit(robot_id=LONG_ID, checkpoint_id="c" * 48, stamp=1.7e9 + k)
              for k in range(MAX_RECENT_VISITS)]
    return RobotState(robot_id=LONG_ID, stamp=1.7e9, pose=Pose2D(x=-123.456, y=987.654, yaw=-3.14159),
                      twist=Twist2D(vx=-0.123, vy=0.456, wz=-1.234), mode="dispatched", task_id="t" * 64,
                      goal_checkpoint="g" * 64, visited=visits, battery=0.123)


def test_the_largest_robot_state_stays_small() -> None:
    size = len(encode(_largest_state()))
    assert size < 2048 < SHM_THRESHOLD, size


def test_a_typical_robot_state_is_a_few_hundred_bytes() -> None:
    visits = [CheckpointVisit(robot_id="g1_12", checkpoint_id="cp_prod_se", stamp=1.7e9 + k)
              for k in range(MAX_RECENT_VISITS)]
    state = RobotState(robot_id="g1_12", stamp=1.7e9, pose=Pose2D(x=12.3, y=4.5, yaw=0.7), twist=Twist2D(vx=0.8),
                       mode="patrol", task_id="patrol-0003-1-g1_12", goal_checkpoint="cp_prod_se",
                       visited=visits, battery=0.9)
    assert len(encode(state)) < 800


def test_a_pose_for_the_other_robots_is_under_a_hundred_bytes() -> None:
    pose = RobotPose(robot_id="g1_12", stamp=1.7e9, pose=Pose2D(x=-123.456, y=987.654, yaw=-3.14159))
    assert len(encode(pose)) < 100


def test_robot_state_has_no_path_and_a_path_has_its_own_message() -> None:
    assert "path" not in RobotState.__dataclass_fields__
    full = RobotPath(robot_id="g1_0", stamp=1.0, points=[(float(i), 0.5) for i in range(MAX_PATH_POINTS)])
    assert len(encode(full)) < 12_000  # what a state carried ten times a second; now sent when the path changes
