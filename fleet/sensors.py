"""Robot sensors: the head RGB-D camera (a RealSense D455 stand-in) and odometry.

One `mujoco.Renderer` serves every robot, switching camera per frame. Colour goes out as JPEG,
depth as a 16-bit PNG in millimetres, both aligned and sharing the same pinhole intrinsics.

Intrinsics. The D455's depth field of view is 87 deg x 58 deg (H x V), an aspect of
tan(43.5 deg) / tan(29 deg) = 1.71. MuJoCo renders square pixels (fx == fy), so an image of
another aspect cannot keep both angles; like the sensor itself in its cropped modes, we keep
whichever angle the image would otherwise exceed: f = max(W/2/tan(43.5 deg), H/2/tan(29 deg)).
Narrower images (4:3, e.g. 160x120) keep the 58 deg vertical FOV (and see 73 deg across);
wider ones keep the 87 deg horizontal FOV.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; must precede importing mujoco

import cv2
import mujoco
import numpy as np
import numpy.typing as npt

from fleet.hazards.render import SMOKE_GROUP
from fleet.locomotion import BaseState
from fleet.world import RobotIndex
from shared.messages import CameraIntrinsics, Odometry, Pose2D, RgbdFrame, Twist2D

D455_HFOV_DEG = 87.0
D455_VFOV_DEG = 58.0
D455_MAX_RANGE = 6.0
"""Metres; the D455's rated depth range, beyond which we report no return."""

_MJ_TO_CV = np.diag([1.0, -1.0, -1.0])
"""MuJoCo cameras look along -z with y up; OpenCV's look along +z with y down."""


@dataclass(frozen=True)
class CameraConfig:
    """Settings of the head RGB-D camera."""

    width: int = 160
    """Image width, pixels."""
    height: int = 120
    """Image height, pixels."""
    jpeg_quality: int = 80
    """cv2 JPEG quality, 1..100."""
    max_range: float = D455_MAX_RANGE
    """Metres; depth beyond it reads 0 (no return)."""

    def __post_init__(self) -> None:
        if not (1 <= self.width <= 4096 and 1 <= self.height <= 4096):
            raise ValueError(f"camera size {self.width}x{self.height} outside 1..4096")
        if not 1 <= self.jpeg_quality <= 100:
            raise ValueError(f"jpeg_quality {self.jpeg_quality} outside 1..100")
        if not 0 < self.max_range <= 65.535:
            raise ValueError(f"max_range {self.max_range} m must be in (0, 65.535] (16-bit mm)")


def d455_intrinsics(width: int, height: int) -> CameraIntrinsics:
    """Square-pixel pinhole intrinsics of a D455-like depth camera at this resolution.

    f = max(W/2/tan(87 deg/2), H/2/tan(58 deg/2)); the principal point is the image centre.
    """
    f = max(width / 2 / math.tan(math.radians(D455_HFOV_DEG / 2)),
            height / 2 / math.tan(math.radians(D455_VFOV_DEG / 2)))
    return CameraIntrinsics(width=width, height=height, fx=f, fy=f, cx=width / 2, cy=height / 2)


def vertical_fov_deg(intrinsics: CameraIntrinsics) -> float:
    """The vertical field of view, degrees (MuJoCo's camera `fovy`)."""
    return math.degrees(2 * math.atan(intrinsics.height / 2 / intrinsics.fy))


def encode_rgb_jpeg(rgb: npt.NDArray[np.uint8], quality: int) -> bytes:
    """JPEG bytes of an (H, W, 3) RGB image."""
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR),
                           [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    return buf.tobytes()


def encode_depth_png(depth: npt.NDArray[np.floating], max_range: float) -> bytes:
    """16-bit PNG bytes of an (H, W) depth image in metres: millimetres, 0 beyond `max_range`."""
    mm = np.rint(depth * 1000.0)
    mm[(depth > max_range) | ~np.isfinite(depth) | (depth <= 0)] = 0
    ok, buf = cv2.imencode(".png", mm.astype(np.uint16))
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()


def camera_pose_cv(data: mujoco.MjData, camera_id: int) -> tuple[
        tuple[float, float, float], npt.NDArray[np.float64]]:
    """A camera's position and OpenCV-convention rotation (camera to facility frame).

    Needs `mj_camlight` (or `mj_forward`) to have run on `data`.
    """
    pos = data.cam_xpos[camera_id]
    rot = data.cam_xmat[camera_id].reshape(3, 3) @ _MJ_TO_CV
    return (float(pos[0]), float(pos[1]), float(pos[2])), rot


class RgbdCamera:
    """Renders every robot's head camera with one offscreen renderer.

    Construction sets the head cameras' `fovy` in the model to match `intrinsics` and grows
    the offscreen framebuffer if the image needs it.
    """

    def __init__(self, model: mujoco.MjModel, robots: tuple[RobotIndex, ...],
                 config: CameraConfig | None = None) -> None:
        self.config = config or CameraConfig()
        self.intrinsics = d455_intrinsics(self.config.width, self.config.height)
        self._model = model
        for r in robots:
            model.cam_fovy[r.camera_id] = vertical_fov_deg(self.intrinsics)
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.config.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.config.height)
        self._renderer = mujoco.Renderer(model, self.config.height, self.config.width)
        self._option = mujoco.MjvOption()

    def render(self, data: mujoco.MjData, camera_id: int, smoke: bool = True) -> tuple[
            npt.NDArray[np.uint8], npt.NDArray[np.float32]]:
        """Colour (H, W, 3) uint8 and depth (H, W) float32 metres along the optical axis.

        Needs current kinematics in `data` (mj_kinematics); runs mj_camlight itself. `smoke`
        False leaves the smoke puffs out (labelling: which pixels smoke visibly changes).
        """
        mujoco.mj_camlight(self._model, data)
        r = self._renderer
        self._option.geomgroup[SMOKE_GROUP] = 1 if smoke else 0
        r.update_scene(data, camera=camera_id, scene_option=self._option)
        rgb = r.render()
        r.enable_depth_rendering()
        try:
            depth = r.render()
        finally:
            r.disable_depth_rendering()
        return rgb, depth

    def capture(self, data: mujoco.MjData, robot: RobotIndex, stamp: float) -> RgbdFrame:
        """Render, encode and wrap one robot's head-camera frame."""
        rgb, depth = self.render(data, robot.camera_id)
        pos, rot = camera_pose_cv(data, robot.camera_id)
        return RgbdFrame(
            robot_id=robot.robot_id,
            stamp=stamp,
            intrinsics=self.intrinsics,
            camera_position=pos,
            camera_rotation=tuple(float(v) for v in rot.ravel()),
            rgb_jpeg=encode_rgb_jpeg(rgb, self.config.jpeg_quality),
            depth_png=encode_depth_png(depth, self.config.max_range),
        )

    def close(self) -> None:
        """Free the renderer's GL context."""
        self._renderer.close()


def odometry(robot_id: str, stamp: float, state: BaseState) -> Odometry:
    """The Odometry message of a base state (ground truth; no noise model yet)."""
    return Odometry(
        robot_id=robot_id,
        stamp=stamp,
        pose=Pose2D(x=state.x, y=state.y, yaw=state.yaw),
        twist=Twist2D(vx=state.vx, vy=state.vy, wz=state.wz),
        z=state.z,
    )
