"""Each robot's head lidar: a planar 360 degree scan cast with MuJoCo rays (`LidarScan`).

The real G1 carries a Livox MID-360 in its head. The simulator casts one horizontal plane of
it: `beams` rays from above the head (`height`, clear of the robot's own body, whose top is at
1.33 m) through the static plant, the robots and the people. Smoke takes no part in the cast; a
beam that meets a flame reads no return, as hot gas scatters a real one. A person's torso is in the plane, and so
are the machines, racks and walls. Ranges get Gaussian noise (`noise_m`, the MID-360's 2 cm)
from a seeded stream, so `--sync` runs repeat.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
import numpy.typing as npt

from fleet.hazards.render import HAZARD_GROUP
from shared.messages import LIDAR_NO_RETURN, MAX_LIDAR_BEAMS, LidarScan


@dataclass(frozen=True)
class LidarConfig:
    """Attributes:
        beams: rays per scan, evenly spaced over 360 degrees.
        range_max: metres; farther returns are dropped.
        height: the scan plane above the floor, metres.
        noise_m: standard deviation of the range noise, metres.
    """

    beams: int = 720
    range_max: float = 20.0
    height: float = 1.35
    noise_m: float = 0.02

    def __post_init__(self) -> None:
        if not 8 <= self.beams <= MAX_LIDAR_BEAMS:
            raise ValueError(f"lidar beams {self.beams} outside 8..{MAX_LIDAR_BEAMS}")
        if not (0.5 <= self.range_max <= 65.0 and 0.1 <= self.height <= 3.0 and 0.0 <= self.noise_m <= 0.5):
            raise ValueError(f"lidar range_max {self.range_max} m (0.5..65), height {self.height} m (0.1..3) "
                             f"or noise {self.noise_m} m (0..0.5) out of range")


class Lidar:
    """Casts robots' scans in one compiled model.

    Args:
        model: the compiled world.
        config: the scan's geometry and noise.
        rng: the noise stream.
    """

    def __init__(self, model: mujoco.MjModel, config: LidarConfig, rng: np.random.Generator) -> None:
        self.model = model
        self.config = config
        self._rng = rng
        self._angles = np.linspace(-math.pi, math.pi, config.beams, endpoint=False)
        # Static plant (group 0) and people (group 2); hazards' flames share group 2 and are
        # dropped after the cast by geom id.
        self._groups = np.zeros(6, np.uint8)
        self._groups[[0, HAZARD_GROUP]] = 1
        self._flames = np.array([g for g in range(model.ngeom)
                                 if (name := mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or "")
                                 and name.startswith("hazard/fire")], dtype=np.int32)
        self._geomid = np.zeros(config.beams, np.int32)
        self._dist = np.zeros(config.beams)

    def ranges(self, data: mujoco.MjData, x: float, y: float, yaw: float) -> npt.NDArray[np.float64]:
        """(beams,) ranges in metres from (x, y) at the scan's height, beam 0 at yaw - pi;
        inf where nothing was hit within range_max."""
        cfg = self.config
        a = self._angles + yaw
        vec = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1).ravel()
        mujoco.mj_multiRay(self.model, data, np.array([x, y, cfg.height]), vec, self._groups, 1, -1,
                           self._geomid, self._dist, None, cfg.beams, cfg.range_max)
        dist = self._dist + self._rng.normal(0.0, cfg.noise_m, cfg.beams)
        miss = (self._geomid < 0) | np.isin(self._geomid, self._flames) | (dist > cfg.range_max)
        return np.where(miss, np.inf, np.maximum(dist, 0.0))

    def scan(self, data: mujoco.MjData, robot_id: str, x: float, y: float, yaw: float, stamp: float) -> LidarScan:
        """The scan of the robot standing at (x, y) facing yaw (the head turns with the body)."""
        r = self.ranges(data, x, y, yaw)
        mm = np.where(np.isfinite(r), np.clip(np.round(r * 1000.0), 1, 65535), LIDAR_NO_RETURN)
        return LidarScan(robot_id=robot_id, stamp=stamp, origin=(x, y, self.config.height), yaw=yaw,
                         angle_min=-math.pi, angle_increment=2 * math.pi / self.config.beams,
                         range_max=self.config.range_max, ranges_mm=mm.astype("<u2").tobytes())
