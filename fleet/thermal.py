"""The head thermal camera (a FLIR Lepton 3.5 stand-in) and segmentation rendering.

A radiometric image is built from the scene's temperatures, not from light: one
segmentation render (`mujoco.Renderer.enable_segmentation_rendering`) from a camera at the
head RGB-D camera's pose tells which geom each pixel sees; each geom's true surface
temperature (`fleet.hazards.manager.Hazards.geom_temperatures`) and emissivity give the
apparent temperature the sensor reports with its scene emissivity set to 1,

    T_app^4 = eps T^4 + (1 - eps) T_refl^4          (kelvin; T_refl = ambient)

Pixels that see nothing (above the walls) read ambient (the ceiling). Smoke is not drawn in
the segmentation image (long-wave infrared sees through it): each smoke puff in view and not
hidden behind a static geom (mj_ray) blends its temperature into a disc with a small
opacity. Gaussian noise (NETD 50 mK) comes from a seeded generator, so sync runs repeat.

Lepton 3.5: 160 x 120, 57 deg horizontal field of view, 8.7 Hz; square pixels, so
f = W / 2 / tan(28.5 deg) and the vertical field of view follows (44.3 deg at 4:3).

The wire format (`shared.messages.ThermalFrame`) is uint16 centikelvin, TLinear high
resolution, which saturates at 655.35 K (382.2 degC): flames read as that ceiling, as a
Lepton in high-gain mode saturates. Non-finite temperatures are refused before encoding.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; must precede importing mujoco

import mujoco
import numpy as np
import numpy.typing as npt

from fleet.sensors import camera_pose_cv
from fleet.world import RobotIndex
from shared.messages import CameraIntrinsics, ThermalFrame

LEPTON_HFOV_DEG = 57.0
CENTIKELVIN_MAX = 65535
ZERO_C_CK = 27315
SMOKE_THERMAL_OPACITY = 0.35
"""Opacity of the densest smoke puff to long-wave infrared (alpha of the puff times this)."""


@dataclass(frozen=True)
class ThermalConfig:
    width: int = 160
    height: int = 120
    hfov_deg: float = LEPTON_HFOV_DEG
    noise_k: float = 0.05
    """Standard deviation of the per-pixel noise, kelvin (the Lepton's NETD)."""

    def __post_init__(self) -> None:
        if not (8 <= self.width <= 640 and 8 <= self.height <= 480):
            raise ValueError(f"thermal size {self.width}x{self.height} outside 8..640 x 8..480")
        if not 10.0 <= self.hfov_deg <= 120.0:
            raise ValueError(f"hfov {self.hfov_deg} deg outside 10..120")
        if not (self.noise_k >= 0 and math.isfinite(self.noise_k)):
            raise ValueError(f"noise {self.noise_k} K must be >= 0")


def lepton_intrinsics(width: int = 160, height: int = 120, hfov_deg: float = LEPTON_HFOV_DEG) -> CameraIntrinsics:
    f = width / 2 / math.tan(math.radians(hfov_deg / 2))
    return CameraIntrinsics(width=width, height=height, fx=f, fy=f, cx=width / 2, cy=height / 2)


def fovy_deg(k: CameraIntrinsics) -> float:
    return math.degrees(2 * math.atan(k.height / 2 / k.fy))


def encode_centikelvin(temp_c: npt.ArrayLike) -> bytes:
    """Little-endian uint16 centikelvin of an (H, W) degC image; saturates at 0 and 65535.

    Raises:
        ValueError: if any temperature is NaN or infinite.
    """
    t = np.asarray(temp_c, dtype=np.float64)
    if not np.all(np.isfinite(t)):
        raise ValueError(f"thermal image holds {int(np.count_nonzero(~np.isfinite(t)))} non-finite temperatures")
    ck = np.clip(np.rint(t * 100.0 + ZERO_C_CK), 0, CENTIKELVIN_MAX).astype("<u2")
    return ck.tobytes()


def decode_centikelvin(frame: ThermalFrame) -> npt.NDArray[np.float32]:
    """The (H, W) degC image of a ThermalFrame."""
    k = frame.intrinsics
    ck = np.frombuffer(frame.centikelvin, dtype="<u2").reshape(k.height, k.width)
    return ((ck.astype(np.float32) - ZERO_C_CK) / 100.0).astype(np.float32)


def apparent_temperature(temp_c: npt.NDArray[np.float64], emissivity: npt.NDArray[np.float64],
                         reflected_c: float) -> npt.NDArray[np.float64]:
    tk = temp_c + 273.15
    rk = reflected_c + 273.15
    return (emissivity * tk ** 4 + (1 - emissivity) * rk ** 4) ** 0.25 - 273.15


class SegmentationCamera:
    """Geom-id images from a robot camera at any resolution and vertical field of view.

    Renders through the robot's head camera with its `cam_fovy` swapped for the call (the
    thermal camera is co-located with the RGB-D camera), one renderer per image size.
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}
        self.option = mujoco.MjvOption()

    def _renderer(self, width: int, height: int) -> mujoco.Renderer:
        r = self._renderers.get((width, height))
        if r is None:
            m = self.model
            m.vis.global_.offwidth = max(m.vis.global_.offwidth, width)
            m.vis.global_.offheight = max(m.vis.global_.offheight, height)
            r = mujoco.Renderer(m, height, width)
            r.enable_segmentation_rendering()
            self._renderers[(width, height)] = r
        return r

    def render(self, data: mujoco.MjData, camera_id: int, intrinsics: CameraIntrinsics,
               smoke: bool = False) -> npt.NDArray[np.int32]:
        """(H, W) geom ids, -1 where no geom is seen. `smoke` draws smoke puffs too."""
        from fleet.hazards.render import SMOKE_GROUP

        m = self.model
        r = self._renderer(intrinsics.width, intrinsics.height)
        self.option.geomgroup[SMOKE_GROUP] = 1 if smoke else 0
        saved = float(m.cam_fovy[camera_id])
        m.cam_fovy[camera_id] = fovy_deg(intrinsics)
        try:
            mujoco.mj_camlight(m, data)
            r.update_scene(data, camera=camera_id, scene_option=self.option)
            seg = r.render()
        finally:
            m.cam_fovy[camera_id] = saved
        ids = seg[..., 0].copy()
        ids[seg[..., 1] != int(mujoco.mjtObj.mjOBJ_GEOM)] = -1
        return ids

    def close(self) -> None:
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()


class ThermalCamera:
    """Every robot's head thermal camera."""

    def __init__(self, model: mujoco.MjModel, config: ThermalConfig | None = None,
                 rng: np.random.Generator | None = None, segmentation: SegmentationCamera | None = None) -> None:
        self.config = config or ThermalConfig()
        self.intrinsics = lepton_intrinsics(self.config.width, self.config.height, self.config.hfov_deg)
        self.model = model
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.seg = segmentation or SegmentationCamera(model)
        self._geomgroup = np.array([1, 0, 1, 0, 0, 0], dtype=np.uint8)  # static world + robots + hazards
        k = self.intrinsics
        u, v = np.meshgrid(np.arange(k.width) + 0.5, np.arange(k.height) + 0.5)
        self._uv = (u, v)

    def temperature_image(self, data: mujoco.MjData, camera_id: int, geom_temp: npt.NDArray[np.float64],
                          emissivity: npt.NDArray[np.float64], ambient: float, puffs: list = (),
                          noise: bool = True, apparent: bool = True) -> npt.NDArray[np.float64]:
        """(H, W) degC: apparent (what the sensor reads) or true surface temperatures."""
        ids = self.seg.render(data, camera_id, self.intrinsics, smoke=False)
        lut_t = np.append(geom_temp, ambient)  # index -1 -> ambient
        img = lut_t[ids]
        if apparent:
            img = apparent_temperature(img, np.append(emissivity, 1.0)[ids], ambient)
        if puffs:
            img = self._blend_smoke(data, camera_id, img, puffs)
        if noise and self.config.noise_k > 0:
            img = img + self.rng.normal(0.0, self.config.noise_k, size=img.shape)
        return img

    def _blend_smoke(self, data: mujoco.MjData, camera_id: int, img: npt.NDArray[np.float64],
                     puffs: list) -> npt.NDArray[np.float64]:
        k = self.intrinsics
        pos, rot = camera_pose_cv(data, camera_id)
        cam = np.asarray(pos)
        out = img.copy()
        u, v = self._uv
        geomid = np.zeros(1, dtype=np.int32)
        for p in puffs:
            rel = rot.T @ (p.centre - cam)
            if rel[2] <= 0.2:
                continue
            vec = p.centre - cam
            dist = float(np.linalg.norm(vec))
            hit = mujoco.mj_ray(self.model, data, cam, vec / dist, self._geomgroup, 1, -1, geomid)
            if 0 <= hit < dist - p.radius:
                continue  # behind a wall or machine
            pu, pv = k.fx * rel[0] / rel[2] + k.cx, k.fy * rel[1] / rel[2] + k.cy
            pr = k.fx * p.radius / rel[2]
            inside = (u - pu) ** 2 + (v - pv) ** 2 <= pr * pr
            if inside.any():
                a = SMOKE_THERMAL_OPACITY * p.alpha
                out[inside] = (1 - a) * out[inside] + a * p.temp
        return out

    def capture(self, data: mujoco.MjData, robot: RobotIndex, stamp: float,
                geom_temp: npt.NDArray[np.float64], emissivity: npt.NDArray[np.float64],
                ambient: float, puffs: list = ()) -> ThermalFrame:
        """Render, encode (ValueError on a non-finite temperature) and wrap one frame."""
        img = self.temperature_image(data, robot.thermal_camera_id, geom_temp, emissivity, ambient, puffs)
        pos, rot = camera_pose_cv(data, robot.thermal_camera_id)
        return ThermalFrame(robot_id=robot.robot_id, stamp=stamp, intrinsics=self.intrinsics,
                            camera_position=pos, camera_rotation=tuple(float(v) for v in rot.ravel()),
                            centikelvin=encode_centikelvin(img))

    def close(self) -> None:
        self.seg.close()
