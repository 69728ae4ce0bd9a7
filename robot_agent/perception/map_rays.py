"""Camera rays against the facility map's solids: what a pixel looks at, by the plan of the plant.

The map (`shared.facility`) gives every wall, piece of equipment and pipe as a box (cylinders
as their bounding boxes: a tank's corners are a few centimetres off). A pixel's ray, from a
frame's camera pose and intrinsics, is cast against all of them at once (the slab test, in each
box's own frame); the first box it enters is what the pixel sees, unless something off the map
(a person, a robot, a flame) stands in front. The thermal fire finder
(`perception.thermal_fire`) uses it to tell which machine a hot pixel is on, and which machine
a flame stands over.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from shared.facility import Facility

Floats = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Box:
    """One solid of the map: its centre (x, y, z), half extents along its own axes, and yaw (rad)."""

    center: tuple[float, float, float]
    half: tuple[float, float, float]
    yaw: float


class MapSolids:
    """The facility's walls, equipment and pipes as boxes; `equipment[i]` is box i's equipment id
    (None for walls and pipes)."""

    def __init__(self, facility: Facility) -> None:
        boxes: list[Box] = []
        self.equipment: list[str | None] = []
        for e in facility.equipment:
            boxes.append(Box((e.center[0], e.center[1], e.elevation + e.size[2] / 2),
                             (e.size[0] / 2, e.size[1] / 2, e.size[2] / 2), e.yaw))
            self.equipment.append(e.id)
        for w in facility.walls:
            boxes.append(_segment_box(w.start, w.end, w.thickness, w.height / 2, w.height / 2))
            self.equipment.append(None)
        for p in facility.pipes:
            for a, b in zip(p.points[:-1], p.points[1:]):
                boxes.append(_segment_box(a, b, p.diameter, p.height, p.diameter / 2))
                self.equipment.append(None)
        self.boxes = tuple(boxes)
        self._center = np.array([b.center for b in boxes], dtype=np.float64).reshape(-1, 3)
        self._half = np.array([b.half for b in boxes], dtype=np.float64).reshape(-1, 3)
        self._cos = np.cos([b.yaw for b in boxes]).astype(np.float64)
        self._sin = np.sin([b.yaw for b in boxes]).astype(np.float64)

    def entry(self, origin: Floats, dirs: Floats, rise: float = 0.0, which: npt.ArrayLike | None = None) -> Floats:
        """(N, M) ray parameter at which each ray enters each box (inf: it misses it).

        Args:
            origin: (3,) the camera's position.
            dirs: (N, 3) ray directions (any length: the parameter is in their units).
            rise: raise every box's top by this much (metres): the column a flame on it fills.
            which: indices of the boxes to test; None tests all.
        """
        idx = np.arange(len(self.boxes)) if which is None else np.asarray(which, dtype=np.int64)
        center, half = self._center[idx].copy(), self._half[idx].copy()
        center[:, 2] += rise / 2
        half[:, 2] += rise / 2
        c, s = self._cos[idx], self._sin[idx]
        rel = origin[None, :] - center  # (M, 3)
        # Into each box's frame: rotate by -yaw about z.
        o = np.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1], rel[:, 2]], axis=1)
        dx, dy, dz = dirs[:, 0:1], dirs[:, 1:2], dirs[:, 2:3]
        d = np.stack([c[None] * dx + s[None] * dy, -s[None] * dx + c[None] * dy, np.broadcast_to(dz, (len(dirs), len(idx)))],
                     axis=2)  # (N, M, 3)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / d
            t1 = (-half[None] - o[None]) * inv
            t2 = (half[None] - o[None]) * inv
        # A ray parallel to a slab: inside it, any t; outside, none.
        parallel = d == 0.0
        inside = np.abs(o[None]) <= half[None]
        lo = np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
        hi = np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
        t_in, t_out = lo.max(axis=2), hi.min(axis=2)
        t_in = np.maximum(t_in, 0.0)
        return np.where(t_out >= t_in, t_in, np.inf)

    def ahead(self, origin: Floats, forward: Floats) -> npt.NDArray[np.int64]:
        """Indices of the boxes not wholly behind a camera at `origin` looking along `forward`:
        the only ones its rays can meet (most of a plant is behind or beside a camera)."""
        radius = np.linalg.norm(self._half, axis=1)
        return np.nonzero((self._center - origin[None, :]) @ forward >= -radius)[0]

    def first_hit(self, origin: Floats, dirs: Floats, which: npt.ArrayLike | None = None
                  ) -> tuple[npt.NDArray[np.int64], Floats]:
        """Per ray, the first box it enters (-1: none) and the parameter there (inf: none),
        among the boxes `which` (None: all)."""
        idx = np.arange(len(self.boxes)) if which is None else np.asarray(which, dtype=np.int64)
        if not len(idx):
            return np.full(len(dirs), -1), np.full(len(dirs), np.inf)
        t = self.entry(origin, dirs, which=idx)
        nearest = np.argmin(t, axis=1)
        first = t[np.arange(len(dirs)), nearest]
        return np.where(np.isfinite(first), idx[nearest], -1), first


def floor_hit(origin: Floats, dirs: Floats) -> Floats:
    """Per ray, the parameter at which it meets the floor (z = 0); inf for rays level or rising."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -origin[2] / dirs[:, 2]
    return np.where((dirs[:, 2] < 0) & np.isfinite(t), t, np.inf)


def _segment_box(a: tuple[float, float], b: tuple[float, float], width: float, z: float, half_height: float) -> Box:
    """The box along segment a-b, `width` across, centred at height z."""
    length = math.dist(a, b)
    return Box(((a[0] + b[0]) / 2, (a[1] + b[1]) / 2, z), (length / 2, width / 2, half_height),
               math.atan2(b[1] - a[1], b[0] - a[0]))
