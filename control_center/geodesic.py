"""Walking distances through the plant: shortest paths on an inflated occupancy grid.

Straight lines lie about patrol cost: two checkpoints either side of a wall are close as the
crow flies and far on foot. We rasterize the floor outlines of everything a G1 cannot pass,
grow them by the robot's radius (so a free cell is a place the robot's centre may stand),
and run Dijkstra on the 8-connected free cells.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from functools import cache

import cv2
import numpy as np
import numpy.typing as npt
from scipy import ndimage
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import dijkstra

from shared.facility import Facility

log = logging.getLogger(__name__)

GRID_RESOLUTION = 0.2
"""Cell size, metres."""
ROBOT_RADIUS = 0.3
"""Obstacles grow by this much, metres: the G1's footprint radius."""
UNREACHABLE = 1e6
"""Distance, metres, that stands in for "no path" so the planner still sees a finite cost."""


class GeodesicMap:
    """Shortest walking distances between points of one facility.

    Attributes:
        facility: the plant.
        resolution: cell size, metres.
        free: (H, W) bool, True where the robot's centre may stand; row i spans
            y in [ymin + i*res, ymin + (i+1)*res), column j likewise in x.
        checkpoint_ids: ids in facility order, the rows of `checkpoint_fields`.
    """

    def __init__(
        self, facility: Facility, *, resolution: float = GRID_RESOLUTION, radius: float = ROBOT_RADIUS
    ) -> None:
        self.facility = facility
        self.resolution = resolution
        xmin, ymin, xmax, ymax = facility.bounds
        self._origin = np.array([xmin, ymin])
        self._shape = (math.ceil((ymax - ymin) / resolution), math.ceil((xmax - xmin) / resolution))
        self.free = self._rasterize(radius)
        # For each cell, the (row, col) of its nearest free cell.
        self._nearest_free = ndimage.distance_transform_edt(
            ~self.free, return_distances=False, return_indices=True)
        self._graph = self._build_graph()
        self.checkpoint_ids = tuple(c.id for c in facility.checkpoints)
        sources = [self.cell_of(c.position) for c in facility.checkpoints]
        # One Dijkstra from every checkpoint: the graph is undirected, so a field also gives
        # the distance from any robot's cell to that checkpoint.
        self.checkpoint_fields = dijkstra(self._graph, directed=False, indices=sources)
        self.checkpoint_fields.setflags(write=False)
        self._checkpoint_cells = np.array(sources)

    def _rasterize(self, radius: float) -> npt.NDArray[np.bool_]:
        occupied = np.zeros(self._shape, np.uint8)
        for poly in self.facility.obstacle_footprints():
            # Pixel j's centre is at x = xmin + (j + 0.5) * res; fillPoly works in pixels.
            px = np.round((poly - self._origin) / self.resolution - 0.5).astype(np.int32)
            cv2.fillPoly(occupied, [px], 1)
        # Distance between cell centres; an obstacle's edge lies half a cell nearer than its
        # nearest cell's centre.
        clearance = ndimage.distance_transform_edt(occupied == 0) * self.resolution
        return clearance - self.resolution / 2 >= radius - 1e-9

    def _build_graph(self) -> csr_matrix:
        h, w = self._shape
        free, index = self.free, np.arange(h * w).reshape(h, w)
        rows, cols, weights = [], [], []
        # Four of the eight neighbour directions; the graph is undirected, so that is all.
        for di, dj in ((0, 1), (1, 0), (1, 1), (1, -1)):
            r, c = slice(0, h - di), slice(max(0, -dj), w - max(0, dj))
            r2, c2 = slice(di, h), slice(max(0, dj), w - max(0, -dj))
            ok = free[r, c] & free[r2, c2]
            if di and dj:
                # No corner cutting: a diagonal step needs both orthogonal neighbours free.
                ok &= free[r2, c] & free[r, c2]
            rows.append(index[r, c][ok])
            cols.append(index[r2, c2][ok])
            weights.append(np.full(int(ok.sum()), self.resolution * math.hypot(di, dj)))
        return coo_matrix(
            (np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))),
            shape=(h * w, h * w),
        ).tocsr()

    def cell_of(self, point: Sequence[float]) -> int:
        """Flat index of the free cell nearest to a world (x, y) point.

        A point inside an inflated obstacle (a checkpoint hugging a wall, a robot brushing a
        machine) snaps to the closest free cell, so every point gets a finite distance.
        """
        h, w = self._shape
        ij = np.floor((np.asarray(point, float)[::-1] - self._origin[::-1]) / self.resolution)
        i, j = int(np.clip(ij[0], 0, h - 1)), int(np.clip(ij[1], 0, w - 1))
        if not self.free[i, j]:
            i, j = self._nearest_free[:, i, j]
        return int(i * w + j)

    def checkpoint_matrix(self) -> npt.NDArray[np.float64]:
        """(N, N) walking distances between the facility's checkpoints, metres."""
        m = self.checkpoint_fields[:, self._checkpoint_cells]
        # Dijkstra on an undirected graph is symmetric up to float rounding; make it exact.
        m = np.minimum(m, m.T)
        return np.where(np.isfinite(m), m, UNREACHABLE)

    def to_checkpoints(self, point: Sequence[float]) -> npt.NDArray[np.float64]:
        """(N,) walking distances from a world (x, y) point to every checkpoint, metres."""
        d = self.checkpoint_fields[:, self.cell_of(point)]
        return np.where(np.isfinite(d), d, UNREACHABLE)

    def field(self, point: Sequence[float]) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int32]]:
        """One Dijkstra from a world (x, y) point: (walking distance to every flat cell, metres,
        inf where unreachable; each cell's predecessor on its shortest path from the point, so
        following predecessors from a cell walks towards the point)."""
        return dijkstra(self._graph, directed=False, indices=self.cell_of(point), return_predecessors=True)

    def centre_of(self, cell: int) -> tuple[float, float]:
        """World (x, y) of a flat cell's centre."""
        i, j = divmod(int(cell), self._shape[1])
        return (float(self._origin[0] + (j + 0.5) * self.resolution),
                float(self._origin[1] + (i + 0.5) * self.resolution))

    def distance(self, a: Sequence[float], b: Sequence[float]) -> float:
        """Walking distance between two world points, metres (one Dijkstra; not for hot loops)."""
        d = dijkstra(self._graph, directed=False, indices=self.cell_of(a))[self.cell_of(b)]
        return float(d) if math.isfinite(d) else UNREACHABLE


@cache
def geodesic_map(facility: Facility) -> GeodesicMap:
    """The GeodesicMap of a facility, built once per facility and process."""
    gm = GeodesicMap(facility)
    unreachable = np.argwhere(gm.checkpoint_matrix() >= UNREACHABLE)
    if unreachable.size:
        log.warning("facility %s: checkpoints without a walkable path between them: %s",
                    facility.name, sorted({gm.checkpoint_ids[i] for i in unreachable.ravel()}))
    return gm
