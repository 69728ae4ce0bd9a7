"""Walking distances from one cell to every cell of an occupancy grid: one Dijkstra search (L5).

The decision layer asks for the walking distance to up to a few hundred candidate points at
once (standoff rings around a fire), and the keep-out rule for the nearest point outside a
zone; one single-source search answers them all, where an A* per goal would repeat the work.
The grid's graph is the planners' (8-connected, no corner cutting, diagonal steps sqrt(2)
long); it is built once per grid array and reused until the map changes.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from scipy import sparse
from scipy.sparse.csgraph import dijkstra

from robot_agent.planning.astar import Cell

FREE_CELL_REACH = 15
"""Cells searched around a start that lies in an occupied (inflated) cell for a free one."""


def nearest_free_cell(occupied: npt.NDArray[np.bool_], cell: Cell, reach: int = FREE_CELL_REACH) -> Cell:
    """`cell` clamped to the grid, or the nearest free cell within `reach` cells when it is occupied.

    The robot may stand inside the inflation band (close to a wall, or beside another robot
    just sensed); a search from an occupied cell would find no route. With no free cell
    near, the clamped cell itself.
    """
    rows, cols = occupied.shape
    row, col = min(max(cell[0], 0), rows - 1), min(max(cell[1], 0), cols - 1)
    if not occupied[row, col]:
        return row, col
    r0, r1, c0, c1 = max(row - reach, 0), min(row + reach + 1, rows), max(col - reach, 0), min(col + reach + 1, cols)
    free = np.argwhere(~occupied[r0:r1, c0:c1])
    if len(free) == 0:
        return row, col
    d = np.hypot(free[:, 0] + r0 - row, free[:, 1] + c0 - col)
    r, c = free[int(np.argmin(d))]
    return int(r + r0), int(c + c0)


def grid_graph(occupied: npt.NDArray[np.bool_], resolution: float) -> sparse.csr_matrix:
    """The free cells' 8-connected graph, each undirected edge once, weights in metres.

    Vertex r * cols + c is cell (r, c). A diagonal step needs both cells beside it free.
    """
    rows, cols = occupied.shape
    free = ~occupied
    n = rows * cols
    bands, offsets = [], []
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        c_lo, c_hi = max(0, -dc), cols - max(0, dc)
        ok = free[:rows - dr, c_lo:c_hi] & free[dr:, c_lo + dc:c_hi + dc]
        if dr and dc:  # no corner cutting
            ok &= free[dr:, c_lo:c_hi] & free[:rows - dr, c_lo + dc:c_hi + dc]
        edge = np.zeros((rows, cols))
        edge[:rows - dr, c_lo:c_hi] = ok * (math.hypot(dr, dc) * resolution)
        offset = dr * cols + dc
        bands.append(edge.ravel()[:n - offset])
        offsets.append(offset)
    graph = sparse.diags(bands, offsets, shape=(n, n), format="csr")
    graph.eliminate_zeros()  # a zero band entry is a missing edge, not a free step
    return graph


class RouteField:
    """Walking distances (metres) from a start cell over an occupancy grid; None where unreachable.

    `update(occupied, start)` searches again only when the grid array (by identity: the
    obstacle layer swaps in a new array when it changes) or the start cell changed.
    """

    def __init__(self, resolution: float, origin: tuple[float, float]) -> None:
        self.resolution = resolution
        self.origin = origin
        self._grid: npt.NDArray[np.bool_] | None = None
        self._graph: sparse.csr_matrix | None = None
        self._start: Cell | None = None
        self._dist: npt.NDArray[np.float64] | None = None

    def cell(self, xy: tuple[float, float]) -> Cell:
        return (math.floor((xy[1] - self.origin[1]) / self.resolution),
                math.floor((xy[0] - self.origin[0]) / self.resolution))

    def update(self, occupied: npt.NDArray[np.bool_], start_xy: tuple[float, float]) -> None:
        """Distances from the free cell nearest `start_xy` on `occupied` (True: blocked)."""
        if occupied is not self._grid:
            self._grid, self._graph, self._start = occupied, grid_graph(occupied, self.resolution), None
        start = nearest_free_cell(occupied, self.cell(start_xy))
        if start != self._start:
            cols = occupied.shape[1]
            self._start = start
            self._dist = dijkstra(self._graph, directed=False, indices=start[0] * cols + start[1]).reshape(
                occupied.shape)

    def distances(self, goals: list[tuple[float, float]]) -> list[float | None]:
        """Walking distance to each goal; None for a goal off the grid, on a blocked cell or cut off."""
        if self._dist is None or self._grid is None:
            raise RuntimeError("RouteField.update first")
        rows, cols = self._grid.shape
        out: list[float | None] = []
        for g in goals:
            r, c = self.cell(g)
            d = self._dist[r, c] if 0 <= r < rows and 0 <= c < cols and not self._grid[r, c] else math.inf
            out.append(float(d) if math.isfinite(d) else None)
        return out

    def nearest(self, allowed: npt.NDArray[np.bool_]) -> tuple[tuple[float, float], float] | None:
        """The reachable cell of `allowed` (a mask of the grid's shape) nearest by walking, as
        (its centre, the distance); None when none is reachable."""
        if self._dist is None:
            raise RuntimeError("RouteField.update first")
        d = np.where(allowed, self._dist, np.inf)
        i = int(np.argmin(d))
        if not math.isfinite(d.flat[i]):
            return None
        r, c = divmod(i, d.shape[1])
        return (self.origin[0] + (c + 0.5) * self.resolution, self.origin[1] + (r + 0.5) * self.resolution), float(
            d.flat[i])
