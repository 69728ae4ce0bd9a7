"""Obstacles the map lacks, seen by the depth camera, as a layer over the static map."""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

from robot_agent.planning.occupancy import OccupancyGrid

Cell = tuple[int, int]


class ObstacleLayer:
    """Static map plus recently seen unmapped obstacles, for both planners.

    The global planner gets the layer inflated by the robot's radius; the local planner gets
    the raw obstacles, whose distance field gives clearance. A sensed cell expires when it has
    not been seen for `memory_s`, so people and other robots that walk away free the way again.
    """

    def __init__(self, static: OccupancyGrid, inflation: float, memory_s: float = 3.0,
                 map_tolerance: float = 0.25) -> None:
        """Args:
            static: occupancy of the facility map.
            inflation: robot radius plus margin, metres.
            memory_s: how long a sensed obstacle is kept without being seen again.
            map_tolerance: returns this close to a mapped obstacle are that obstacle, metres.
        """
        self.static = static
        self.memory_s = memory_s
        res = static.resolution
        radius_cells = int(np.ceil(inflation / res))
        self._disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius_cells + 1,) * 2)
        self._static_inflated = static.inflated(inflation).data
        self._near_map = static.distance_field() < map_tolerance
        self._last_seen = np.full(static.shape, -np.inf)
        self.sensed = np.zeros(static.shape, dtype=bool)
        self._dynamic = np.zeros(static.shape, dtype=bool)
        self._keep_out = np.zeros(static.shape, dtype=bool)
        self.inflated = self._static_inflated.copy()
        self.local = OccupancyGrid(static.data, res, static.origin)

    def update(self, points_xy: npt.NDArray[np.float64], stamp: float,
               exclude_xy: tuple[float, float] | None = None, exclude_radius: float = 0.5) -> dict[Cell, bool]:
        """Add the obstacle points seen at `stamp`; returns the inflated cells that changed.

        Args:
            points_xy: (N, 2) world points from the depth camera.
            stamp: time of the observation.
            exclude_xy: the robot's own position, whose body is not an obstacle.
            exclude_radius: metres around `exclude_xy` to ignore.
        """
        if exclude_xy is not None and len(points_xy):
            far = np.hypot(points_xy[:, 0] - exclude_xy[0], points_xy[:, 1] - exclude_xy[1]) > exclude_radius
            points_xy = points_xy[far]
        res, (ox, oy) = self.static.resolution, self.static.origin
        cols = np.floor((points_xy[:, 0] - ox) / res).astype(int)
        rows = np.floor((points_xy[:, 1] - oy) / res).astype(int)
        rows_n, cols_n = self.static.shape
        ok = (rows >= 0) & (rows < rows_n) & (cols >= 0) & (cols < cols_n)
        rows, cols = rows[ok], cols[ok]
        unmapped = ~self._near_map[rows, cols]
        self._last_seen[rows[unmapped], cols[unmapped]] = stamp
        sensed = self._last_seen > stamp - self.memory_s
        if np.array_equal(sensed, self.sensed):
            return {}
        self.sensed = sensed
        self._dynamic = cv2.dilate(sensed.astype(np.uint8), self._disk).astype(bool)
        self.local = OccupancyGrid(self.static.data | sensed, res, self.static.origin)
        return self._combine()

    def keep_out(self, cells: npt.NDArray[np.bool_] | None) -> dict[Cell, bool]:
        """Cells the global planner must not route through (a zone closed for a suppression
        discharge), on top of the inflated map, until the next call; None lifts them. Returns
        the inflated cells that changed."""
        keep_out = np.zeros(self.static.shape, dtype=bool) if cells is None else np.asarray(cells, dtype=bool)
        if np.array_equal(keep_out, self._keep_out):
            return {}
        self._keep_out = keep_out
        return self._combine()

    def _combine(self) -> dict[Cell, bool]:
        inflated = self._static_inflated | self._dynamic | self._keep_out
        rows, cols = np.nonzero(inflated != self.inflated)
        self.inflated = inflated
        return dict(zip(zip(rows.tolist(), cols.tolist()), inflated[rows, cols].tolist()))
