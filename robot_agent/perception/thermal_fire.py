"""Fires in the thermal image, placed on the facility map (L1, beside the RGB detector).

A flame reads hundreds of degrees (a Lepton saturates at 382 degC); nothing else in a plant
comes near (the steam main runs at 150 degC, a stuck valve's hot spot at 126 degC). So a few
pixels at `flame_c` or more are a fire, seen at ranges and angles where the RGB camera cannot
place one: beyond the depth camera's 6 m, or a flame on a 2.2 m machine seen from 3 m, above
the RGB camera's view (the thermal camera looks 10 deg up).

The thermal image has no depth; the plant's plan gives the range. Each pixel's ray is cast
against the map's solids (`perception.map_rays`): a pixel on a machine reads that machine's
surface. A burning machine is hot all over (its surface `rise_k` or more above its nominal
temperature), and its flames stand above it: a flame pixel is given to the first hot machine
whose column (its box raised by `flame_reach_m`) the pixel's ray enters before it meets
anything solid. A machine with `min_pixels` flame pixels is a fire at its centre, on its top.
Flames over no hot machine burn on the floor: where the ray through the lowest flame pixels
meets the floor, if nothing solid comes first and it is within `floor_range_m`.

A hot powered machine in a frame without flames is an incipient fire: the paper's stage 1,
heat only (a smouldering motor or belt reads tens of kelvin over its nominal temperature before
any flame shows), placed on the machine, severity 0. Frames with flames give no such fires: a
flame heats the machines round it too. Unpowered structure is left out: the pipe rack's beam
carries the steam main, whose pixels its box takes on the plan.

Severity is the paper's S_fire = A_detection / A_frame x confidence (1: a saturated pixel is no
guess), with the flame area scaled by the thermal to RGB field of view, so both cameras' fires
speak the same measure to the four-stage model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from robot_agent.perception.localize import pixel_rays
from robot_agent.perception.map_rays import MapSolids, floor_hit
from shared.facility import Equipment, Facility
from shared.messages import CameraIntrinsics

RGB_FOV_DEG = (87.0, 58.0)
"""The head RGB-D camera's field of view (D455), against which a thermal flame's area is measured."""
_RGB_SR = np.radians(RGB_FOV_DEG[0]) * np.radians(RGB_FOV_DEG[1])
"""That field of view's solid angle, about (steradians)."""


@dataclass(frozen=True)
class ThermalFireConfig:
    flame_c: float = 200.0
    """A pixel this hot is flame (or a machine burning), degC."""
    rise_k: float = 25.0
    """A machine whose visible surface reads this far above its nominal temperature is burning, K."""
    flame_reach_m: float = 3.0
    """Flames stand up to this far above what burns."""
    min_pixels: int = 4
    """Fewer flame pixels than this are noise, not a fire."""
    min_surface_pixels: int = 3
    """A machine's surface temperature is read from at least this many of its pixels."""
    floor_range_m: float = 15.0
    """Farthest floor fire placed (a pixel spans about 10 cm of floor there)."""
    stride: int = 4
    """Every stride-th pixel, both ways, is cast to read the machines' surface temperatures."""
    max_flame_rays: int = 800
    """At most this many flame pixels are cast (evenly spread); the counts scale up from them."""

    def __post_init__(self) -> None:
        if not (self.flame_c > 0 and self.rise_k > 0 and self.flame_reach_m >= 0 and self.floor_range_m > 0):
            raise ValueError(f"thermal fire thresholds must be positive: {self}")
        if self.min_pixels < 1 or self.min_surface_pixels < 1 or self.stride < 1 or self.max_flame_rays < 1:
            raise ValueError(f"min_pixels, min_surface_pixels, stride and max_flame_rays must be at least 1: {self}")


@dataclass(frozen=True)
class ThermalFire:
    """A fire found in one thermal frame: where (facility frame, on the burning machine's top or
    the floor), on which equipment (None: the floor), its flame pixels and its severity."""

    position: tuple[float, float, float]
    equipment: str | None
    pixels: int
    severity: float
    box: tuple[int, int, int, int]
    """(u0, v0, u1, v1) of its flame pixels in the thermal image."""


class ThermalFireFinder:
    """Finds fires in thermal frames of one facility."""

    def __init__(self, facility: Facility, config: ThermalFireConfig | None = None) -> None:
        self.config = config or ThermalFireConfig()
        self.solids = MapSolids(facility)
        self._equipment = {e.id: e for e in facility.equipment}
        self._hot_c = min((e.nominal_temp for e in facility.equipment if e.circuit is not None),
                          default=np.inf) + self.config.rise_k
        """A frame without flames and nothing this hot holds no incipient fire: no powered machine reads hot."""

    def find(self, temp_c: npt.NDArray[np.float32], intrinsics: CameraIntrinsics,
             position: tuple[float, float, float], rotation: tuple[float, ...]) -> list[ThermalFire]:
        """The fires in one validated thermal image (degC, (H, W)) taken from the given camera pose."""
        cfg = self.config
        vs, us = np.nonzero(temp_c >= cfg.flame_c)
        flames = len(vs) >= cfg.min_pixels
        if not flames and float(temp_c.max()) < self._hot_c:
            return []
        origin = np.asarray(position, dtype=np.float64)
        ahead = self.solids.ahead(origin, np.asarray(rotation, dtype=np.float64).reshape(3, 3)[:, 2])
        hot = self._burning(temp_c, intrinsics, origin, rotation, ahead)
        if not flames:
            machines = ((self._equipment[self.solids.equipment[i]], pixels) for i, pixels in hot.items())
            return [self._incipient(e, *pixels) for e, pixels in machines if e.circuit is not None]
        burning = list(hot)
        weight = max(1, -(-len(vs) // cfg.max_flame_rays))  # each cast ray stands for this many flame pixels
        us, vs = us[::weight], vs[::weight]
        dirs = pixel_rays(intrinsics, rotation, us, vs)
        _, solid_t = self.solids.first_hit(origin, dirs, ahead)
        owner = np.full(len(vs), -1)
        if burning:
            column_t = self.solids.entry(origin, dirs, rise=cfg.flame_reach_m, which=burning)
            column_t = np.where(column_t <= solid_t[:, None] + 1e-6, column_t, np.inf)
            nearest = np.argmin(column_t, axis=1)
            owner = np.where(np.isfinite(column_t[np.arange(len(vs)), nearest]), np.asarray(burning)[nearest], -1)
        fires = []
        for box_index in sorted(set(owner[owner >= 0].tolist())):
            mine = owner == box_index
            if mine.sum() * weight >= cfg.min_pixels:
                e = self._equipment[self.solids.equipment[box_index]]
                fires.append(self._fire((e.center[0], e.center[1], e.elevation + e.size[2]), e.id,
                                        us[mine], vs[mine], weight, intrinsics))
        floor = owner < 0
        # Flames a machine fire leaves unexplained (its heat on the floor round it) are not another fire.
        if not fires and floor.sum() * weight >= cfg.min_pixels:
            fires += self._floor_fire(us[floor], vs[floor], weight, origin, dirs[floor], solid_t[floor], intrinsics)
        return fires

    def _burning(self, temp_c: npt.NDArray[np.float32], intrinsics: CameraIntrinsics, origin: npt.NDArray[np.float64],
                 rotation: tuple[float, ...], ahead: npt.NDArray[np.int64]) \
            -> dict[int, tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]]:
        """Box index -> its sampled pixels (u, v), of the machines whose visible surface reads
        `rise_k` above nominal."""
        cfg = self.config
        h, w = temp_c.shape
        vs, us = np.mgrid[0:h:cfg.stride, 0:w:cfg.stride]
        us, vs = us.ravel(), vs.ravel()
        hit, _ = self.solids.first_hit(origin, pixel_rays(intrinsics, rotation, us, vs), ahead)
        seen = temp_c[vs, us]
        out = {}
        for i in sorted(set(hit[hit >= 0].tolist())):
            eid = self.solids.equipment[i]
            mine = hit == i
            if eid is not None and mine.sum() >= cfg.min_surface_pixels \
                    and float(np.median(seen[mine])) >= self._equipment[eid].nominal_temp + cfg.rise_k:
                out[i] = (us[mine], vs[mine])
        return out

    def _incipient(self, e: Equipment, us: npt.NDArray[np.int64], vs: npt.NDArray[np.int64]) -> ThermalFire:
        """A hot machine with no flame: a fire on its top, its sampled pixels standing for its area."""
        return ThermalFire((float(e.center[0]), float(e.center[1]), float(e.elevation + e.size[2])), e.id,
                           len(us) * self.config.stride ** 2, 0.0,
                           (int(us.min()), int(vs.min()), int(us.max()), int(vs.max())))

    def _floor_fire(self, us: npt.NDArray[np.int64], vs: npt.NDArray[np.int64], weight: int, origin: npt.NDArray[np.float64],
                    dirs: npt.NDArray[np.float64], solid_t: npt.NDArray[np.float64],
                    intrinsics: CameraIntrinsics) -> list[ThermalFire]:
        """A fire on the floor where the lowest flame pixels' rays meet it, if nothing solid comes first."""
        low = vs >= vs.max() - 1
        t = floor_hit(origin, dirs[low])
        ok = np.isfinite(t) & (t <= solid_t[low] + 1e-6)
        if not ok.any():
            return []
        points = origin[None, :] + dirs[low][ok] * t[ok][:, None]
        x, y = float(np.median(points[:, 0])), float(np.median(points[:, 1]))
        if np.hypot(x - origin[0], y - origin[1]) > self.config.floor_range_m:
            return []
        return [self._fire((x, y, 0.0), None, us, vs, weight, intrinsics)]

    @staticmethod
    def _fire(position: tuple[float, float, float], equipment: str | None, us: npt.NDArray[np.int64],
              vs: npt.NDArray[np.int64], weight: int, k: CameraIntrinsics) -> ThermalFire:
        pixels = len(us) * weight
        severity = min(pixels / (k.fx * k.fy) / _RGB_SR, 1.0)  # a pixel spans about 1 / (fx fy) steradians
        return ThermalFire((float(position[0]), float(position[1]), float(position[2])), equipment, pixels,
                           float(severity), (int(us.min()), int(vs.min()), int(us.max()), int(vs.max())))
