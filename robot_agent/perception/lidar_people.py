"""People in a lidar scan: person-sized clusters of returns the plant's map does not explain (L1).

The head camera sees 87 degrees; the lidar sees all round, to 20 m. What it cannot tell is who
or what a return is, so this module only says where something stands that is not on the map:
returns more than `map_margin_m` from every mapped obstacle (walls, machines, racks: the
facility's footprints), split into clusters where neighbouring beams' points lie more than
`gap_m` apart, kept when a cluster is as wide as a person (`width_m`). The camera then names
them (`robot_agent.decision.glance`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.ndimage import distance_transform_edt

from robot_agent.planning.occupancy import OccupancyGrid
from shared.messages import LIDAR_NO_RETURN, LidarScan


class LidarScanError(ValueError):
    """A scan that cannot be read: its beams do not cover 360 degrees."""


@dataclass(frozen=True)
class LidarPeopleConfig:
    """Attributes:
        map_margin_m: returns nearer than this to a mapped obstacle are that obstacle (the map's
            footprints are exact to its resolution; a machine's panels stand a little proud).
        gap_m: neighbouring returns farther apart than this belong to different things.
        width_m: (min, max) width of a cluster that may be a person, metres.
        min_beams: fewer returns than this are noise.
    """

    map_margin_m: float = 0.35
    gap_m: float = 0.35
    width_m: tuple[float, float] = (0.1, 1.0)
    min_beams: int = 2


def scan_points(scan: LidarScan) -> npt.NDArray[np.float64]:
    """(N, 2) facility-frame points of the scan's returns; LidarScanError for a malformed scan."""
    mm = np.frombuffer(scan.ranges_mm, dtype="<u2")
    if mm.size < 8 or not math.isclose(mm.size * scan.angle_increment, 2 * math.pi, rel_tol=1e-3):
        raise LidarScanError(f"{mm.size} beams {scan.angle_increment:.5f} rad apart do not cover 360 degrees")
    hit = mm != LIDAR_NO_RETURN
    r = mm[hit] / 1000.0
    a = scan.yaw + scan.angle_min + np.flatnonzero(hit) * scan.angle_increment
    return np.stack([scan.origin[0] + r * np.cos(a), scan.origin[1] + r * np.sin(a)], axis=1)


class LidarPeople:
    """Finds the unmapped person-sized things in scans, against one static map.

    Args:
        static: the plant's occupancy grid (True where something stands).
        config: the clustering thresholds.
    """

    def __init__(self, static: OccupancyGrid, config: LidarPeopleConfig | None = None) -> None:
        self.config = config or LidarPeopleConfig()
        self._grid = static
        # Metres from each cell to the nearest mapped obstacle (0 inside one).
        self._clearance = distance_transform_edt(~static.data) * static.resolution

    def find(self, scan: LidarScan) -> list[tuple[float, float]]:
        """Centres of the scan's person-sized clusters of unmapped returns, nearest first."""
        cfg = self.config
        points = scan_points(scan)
        if not len(points):
            return []
        unmapped = self._clearance_at(points) > cfg.map_margin_m
        # A cluster starts at an unmapped return whose neighbour before it is mapped or far; the
        # scan wraps round, so the arrays are rolled to begin at a start.
        jump = np.linalg.norm(points - np.roll(points, 1, axis=0), axis=1) > cfg.gap_m
        starts = unmapped & (~np.roll(unmapped, 1) | jump)
        if not starts.any():  # nothing unmapped, or one unbroken ring of it: no person either way
            return []
        shift = -int(np.argmax(starts))
        labels = np.cumsum(np.roll(starts, shift))
        keep = np.roll(unmapped, shift)
        rolled = np.roll(points, shift, axis=0)
        out = [p for k in range(1, int(labels[-1]) + 1) for p in self._person(rolled[keep & (labels == k)])]
        origin = scan.origin[:2]
        return sorted(out, key=lambda p: math.dist(p, origin))

    def _person(self, cluster: npt.NDArray[np.float64]) -> list[tuple[float, float]]:
        lo, hi = self.config.width_m
        width = float(np.linalg.norm(cluster[-1] - cluster[0])) if len(cluster) > 1 else 0.0
        if len(cluster) < self.config.min_beams or not lo <= width <= hi:
            return []
        x, y = cluster.mean(axis=0)
        return [(float(x), float(y))]

    def _clearance_at(self, points: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        g = self._grid
        col = np.floor((points[:, 0] - g.origin[0]) / g.resolution).astype(int)
        row = np.floor((points[:, 1] - g.origin[1]) / g.resolution).astype(int)
        inside = (row >= 0) & (row < g.data.shape[0]) & (col >= 0) & (col < g.data.shape[1])
        out = np.zeros(len(points))  # off the map counts as mapped: the plant's outer walls
        out[inside] = self._clearance[row[inside], col[inside]]
        return out
