"""Head RGB-D camera (D455 intrinsics, depth in millimetres, OpenCV pose) and odometry."""

from __future__ import annotations

import math
import os

os.environ.setdefault("MUJOCO_GL", "egl")  # must precede the first import of mujoco

import cv2
import mujoco
import numpy as np
import pytest
from mujoco.rendering.classic import gl_context

from fleet.locomotion import BaseState
from fleet.sensors import (
    CameraConfig,
    RgbdCamera,
    d455_intrinsics,
    encode_depth_png,
    odometry,
    vertical_fov_deg,
)
from fleet.world import build_world
from shared.codec import decode, encode
from shared.facility import parse_facility
from shared.g1 import G1_DEFAULT_JOINT_POS, G1_STANDING_HEIGHT
from shared.messages import Odometry, RgbdFrame
from tests.fleet.rooms import WALLED_ROOM

ROOM = WALLED_ROOM + """\
checkpoints:
  - {id: cp, position: [5, 3]}
docks:
  - {id: d1, position: [2, 3]}
"""
EAST_WALL_FACE = 10 - 0.1
W, H = 160, 120

# MuJoCo fixes its GL backend when first imported; if an earlier test module imported it with
# MUJOCO_GL unset (GLFW, which needs a display), offscreen rendering cannot work here.
NO_OFFSCREEN_GL = gl_context._MUJOCO_GL not in ("egl", "osmesa") and not os.environ.get("DISPLAY")


@pytest.fixture(scope="module")
def scene():
    if NO_OFFSCREEN_GL:
        pytest.skip("mujoco was imported before MUJOCO_GL=egl was set; run with MUJOCO_GL=egl "
                    "(tests/conftest.py should set it)")
    """A robot standing 3 m from the east wall, facing it; the camera, and one frame."""
    world = build_world(parse_facility(ROOM), ["g1_0"])
    data = mujoco.MjData(world.model)
    robot = world.index.robots[0]
    base = (EAST_WALL_FACE - 3.0, 3.0, G1_STANDING_HEIGHT, 1.0, 0.0, 0.0, 0.0)  # facing +x
    data.qpos[robot.free_qpos: robot.free_qpos + 7] = base
    data.qpos[robot.joint_qpos] = G1_DEFAULT_JOINT_POS
    mujoco.mj_kinematics(world.model, data)
    camera = RgbdCamera(world.model, world.index.robots, CameraConfig(width=W, height=H))
    frame = camera.capture(data, robot, stamp=1.25)
    yield world, data, camera, frame
    camera.close()


def test_intrinsics_scale_the_d455_fov_with_square_pixels() -> None:
    # 4:3 is narrower than the D455's 87 x 58 deg: the vertical FOV is kept.
    k = d455_intrinsics(160, 120)
    assert k.fy == pytest.approx(60 / math.tan(math.radians(29)))
    assert k.fx == k.fy and (k.cx, k.cy) == (80, 60)
    assert vertical_fov_deg(k) == pytest.approx(58)
    assert math.degrees(2 * math.atan(80 / k.fx)) < 87
    # 16:9 is wider: the horizontal FOV is kept.
    k = d455_intrinsics(1280, 720)
    assert k.fx == pytest.approx(640 / math.tan(math.radians(43.5)))
    assert k.fx == k.fy and (k.cx, k.cy) == (640, 360)
    assert vertical_fov_deg(k) < 58
    # Scaling the resolution scales the focal length.
    assert d455_intrinsics(320, 240).fx == pytest.approx(2 * d455_intrinsics(160, 120).fx)


def test_camera_fovy_matches_the_intrinsics(scene) -> None:
    world, _, camera, frame = scene
    assert world.model.cam_fovy[world.index.robots[0].camera_id] == pytest.approx(58)
    assert frame.intrinsics == camera.intrinsics


def test_depth_png_is_millimetres_with_zero_beyond_range() -> None:
    depth = np.array([[0.5, 1.2345, 5.999], [6.5, np.inf, 0.0]], dtype=np.float32)
    png = encode_depth_png(depth, max_range=6.0)
    mm = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)
    assert mm.dtype == np.uint16
    assert mm.tolist() == [[500, 1234, 5999], [0, 0, 0]]


def test_depth_of_a_wall_at_known_distance(scene) -> None:
    _, _, _, frame = scene
    k = frame.intrinsics
    depth = cv2.imdecode(np.frombuffer(frame.depth_png, np.uint8), cv2.IMREAD_UNCHANGED) / 1000.0
    assert depth.shape == (H, W)
    pos = np.array(frame.camera_position)
    rot = np.array(frame.camera_rotation).reshape(3, 3)
    checked = 0
    for v in (10, 30, 50, 70):
        for u in (10, 40, 80, 120, 150):
            # Pixel (u, v) covers [u, u+1) x [v, v+1); its ray goes through its centre.
            ray = rot @ np.array([(u + 0.5 - k.cx) / k.fx, (v + 0.5 - k.cy) / k.fy, 1.0])
            t = (EAST_WALL_FACE - pos[0]) / ray[0]  # along the ray, z_cam = t
            hit = pos + t * ray
            if 0.05 < hit[2] < 2.45:  # the wall, not the floor in front of it
                assert depth[v, u] == pytest.approx(t, rel=0.03), (u, v)
                checked += 1
    assert checked >= 10


def test_rgb_is_a_lit_image(scene) -> None:
    _, _, _, frame = scene
    rgb = cv2.imdecode(np.frombuffer(frame.rgb_jpeg, np.uint8), cv2.IMREAD_COLOR)
    assert rgb.shape == (H, W, 3)
    assert rgb.mean() > 40 and rgb.std() > 5


def test_camera_pose_is_opencv_convention(scene) -> None:
    world, data, _, frame = scene
    rot = np.array(frame.camera_rotation).reshape(3, 3)
    np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-9)
    assert np.linalg.det(rot) == pytest.approx(1.0)
    # The robot faces +x; the head camera looks ahead and 15 degrees down, x to the right (-y).
    tilt = math.radians(15)
    np.testing.assert_allclose(rot[:, 2], [math.cos(tilt), 0, -math.sin(tilt)], atol=1e-6)
    np.testing.assert_allclose(rot[:, 0], [0, -1, 0], atol=1e-6)
    assert rot[2, 1] < 0  # image y (down) points down in the world
    np.testing.assert_allclose(frame.camera_position, data.cam_xpos[world.index.robots[0].camera_id])
    assert 1.0 < frame.camera_position[2] < 1.5


def test_frame_and_odometry_cross_the_wire_intact(scene) -> None:
    _, _, _, frame = scene
    assert decode(encode(frame), RgbdFrame) == frame
    assert frame.robot_id == "g1_0" and frame.stamp == 1.25
    odom = odometry("g1_0", 2.0, BaseState(x=1, y=2, yaw=0.5, z=0.78, vx=0.4, vy=-0.1, wz=0.2))
    assert decode(encode(odom), Odometry) == odom
    assert (odom.pose.x, odom.pose.y, odom.pose.yaw, odom.twist.vx, odom.twist.vy, odom.twist.wz, odom.z) == \
        (1, 2, 0.5, 0.4, -0.1, 0.2, 0.78)
