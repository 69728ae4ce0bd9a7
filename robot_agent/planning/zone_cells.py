"""Facility zones as cells of the planning grid: what a robot keeping out of a zone avoids (L5)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from robot_agent.planning.occupancy import OccupancyGrid
from shared.facility import Zone


class ZoneCells:
    """Each zone's cells on a grid, rasterized once.

    Args:
        grid: the planning grid (its shape, resolution and origin are used).
    """

    def __init__(self, grid: OccupancyGrid) -> None:
        self.grid = grid
        self._cells: dict[str, npt.NDArray[np.bool_]] = {}

    def _of(self, zone: Zone) -> npt.NDArray[np.bool_]:
        if zone.id not in self._cells:
            g = self.grid
            rows, cols = g.shape
            bounds = (g.origin[0], g.origin[1], g.origin[0] + cols * g.resolution, g.origin[1] + rows * g.resolution)
            self._cells[zone.id] = OccupancyGrid.from_polygons(*bounds, [np.asarray(zone.polygon, dtype=float)],
                                                               g.resolution).data
        return self._cells[zone.id]

    def cells(self, zones: Sequence[Zone]) -> npt.NDArray[np.bool_]:
        """Cells inside any of the zones."""
        out = np.zeros(self.grid.shape, dtype=bool)
        for z in zones:
            out |= self._of(z)
        return out

    def outside(self, zones: Sequence[Zone], margin_m: float) -> npt.NDArray[np.bool_]:
        """Cells at least `margin_m` from every cell of the zones."""
        inside = self.cells(zones)
        if not inside.any():
            return np.ones(self.grid.shape, dtype=bool)
        return OccupancyGrid(inside, self.grid.resolution, self.grid.origin).distance_field() >= margin_m
