"""2D occupancy grid of the factory floor: rasterization, inflation and distance queries.

Row index grows with world y, column index with world x; ``origin`` is the
world position of the outer corner of cell (0, 0).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np
import numpy.typing as npt
from scipy.ndimage import distance_transform_edt

from robot_agent.planning.astar import Cell

try:
    import cv2
except ImportError:  # opencv-python-headless is a dependency, but planning must not hinge on it
    cv2 = None

_CV2_SHIFT = 8  # fillPoly fixed-point bits: vertices keep 1/256-cell precision


def _rasterize_cv2(
    shape: tuple[int, int], polygons_px: Sequence[npt.NDArray[np.float64]]
) -> npt.NDArray[np.bool_]:
    """Marks the cells each polygon overlaps (vertices in cell units, cell centres at integers)."""
    image = np.zeros(shape, dtype=np.uint8)
    for poly in polygons_px:
        pts = np.round(poly * (1 << _CV2_SHIFT)).astype(np.int32)
        # One call per polygon: fillPoly on a list would XOR overlapping polygons.
        cv2.fillPoly(image, [pts], 1, lineType=cv2.LINE_8, shift=_CV2_SHIFT)
    return image.astype(bool)


def _rasterize_mpl(
    shape: tuple[int, int], polygons_px: Sequence[npt.NDArray[np.float64]]
) -> npt.NDArray[np.bool_]:
    """matplotlib fallback with the same semantics as :func:`_rasterize_cv2`.

    Interior cells come from a cell-centre containment test; boundary cells from
    dense samples along the edges, so thin slivers are not lost.
    """
    from matplotlib.path import Path

    rows, cols = shape
    out = np.zeros(shape, dtype=bool)
    for poly in polygons_px:
        lo = np.clip(np.floor(poly.min(axis=0)).astype(int), 0, [cols - 1, rows - 1])
        hi = np.clip(np.ceil(poly.max(axis=0)).astype(int), 0, [cols - 1, rows - 1])
        xs, ys = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1))
        inside = Path(poly).contains_points(np.column_stack([xs.ravel(), ys.ravel()]))
        out[ys.ravel()[inside], xs.ravel()[inside]] = True
        closed = np.vstack([poly, poly[:1]])
        for a, b in zip(closed[:-1], closed[1:], strict=True):
            t = np.linspace(0.0, 1.0, max(2, int(np.ceil(8 * np.abs(b - a).max())) + 1))
            # +0.5 maps the centre-at-integer frame to cell edges, then floor picks the cell.
            pts = np.floor(a + t[:, None] * (b - a) + 0.5).astype(int)
            ok = (pts[:, 0] >= 0) & (pts[:, 0] < cols) & (pts[:, 1] >= 0) & (pts[:, 1] < rows)
            out[pts[ok, 1], pts[ok, 0]] = True
    return out


_rasterize = _rasterize_cv2 if cv2 is not None else _rasterize_mpl


class OccupancyGrid:
    """Boolean occupancy grid with metric coordinates.

    Attributes:
        data: (rows, cols) boolean array, True where occupied. Mutate it only
            through :meth:`mark` so the cached distance field stays valid.
        resolution: Cell edge length in metres.
        origin: World (x, y) of the outer corner of cell (0, 0).
    """

    def __init__(
        self, data: npt.NDArray[np.bool_], resolution: float, origin: tuple[float, float] = (0.0, 0.0)
    ) -> None:
        """Wraps an occupancy array.

        Args:
            data: (rows, cols) array; nonzero means occupied. It is copied.
            resolution: Cell edge length in metres.
            origin: World (x, y) of the outer corner of cell (0, 0).
        """
        self.data = np.array(data, dtype=bool)
        self.resolution = float(resolution)
        self.origin = (float(origin[0]), float(origin[1]))
        self._distance: npt.NDArray[np.float32] | None = None

    @classmethod
    def from_polygons(
        cls,
        xmin: float,
        ymin: float,
        xmax: float,
        ymax: float,
        polygons: Sequence[npt.NDArray[np.floating]],
        resolution: float,
    ) -> OccupancyGrid:
        """Rasterizes obstacle polygons over the rectangle [xmin, xmax] x [ymin, ymax].

        Every cell a polygon overlaps is occupied; a cell that a polygon only
        touches along its high-x / high-y edge may be marked as well, which errs
        on the safe side. Polygons may be concave and may overlap.

        Args:
            xmin: World x of the grid's left edge.
            ymin: World y of the grid's bottom edge.
            xmax: World x of the right edge (rounded up to whole cells).
            ymax: World y of the top edge (rounded up to whole cells).
            polygons: (K, 2) arrays of world (x, y) vertices.
            resolution: Cell edge length in metres.

        Returns:
            The rasterized grid with origin (xmin, ymin).
        """
        shape = (math.ceil((ymax - ymin) / resolution - 1e-9), math.ceil((xmax - xmin) / resolution - 1e-9))
        offset = np.array([xmin, ymin])
        # Cell units with cell centres at integers, the convention of both rasterizers.
        polys_px = [(np.asarray(p, dtype=np.float64) - offset) / resolution - 0.5 for p in polygons]
        return cls(_rasterize(shape, polys_px), resolution, (xmin, ymin))

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols)."""
        return self.data.shape  # type: ignore[return-value]

    def in_bounds(self, row: int, col: int) -> bool:
        """Whether (row, col) is a cell of the grid."""
        rows, cols = self.data.shape
        return 0 <= row < rows and 0 <= col < cols

    def world_to_cell(self, x: float, y: float) -> Cell:
        """Cell (row, col) containing world point (x, y); may be out of bounds."""
        return (
            math.floor((y - self.origin[1]) / self.resolution),
            math.floor((x - self.origin[0]) / self.resolution),
        )

    def cell_to_world(self, row: int, col: int) -> tuple[float, float]:
        """World (x, y) of the centre of cell (row, col)."""
        return (
            self.origin[0] + (col + 0.5) * self.resolution,
            self.origin[1] + (row + 0.5) * self.resolution,
        )

    def cells_to_world(self, cells: Sequence[Cell] | npt.NDArray[np.integer]) -> npt.NDArray[np.float64]:
        """World (x, y) centres of many cells, e.g. a grid path for the local planner.

        Args:
            cells: N (row, col) cells.

        Returns:
            (N, 2) array of world (x, y).
        """
        rc = np.asarray(cells, dtype=np.float64).reshape(-1, 2)
        return (rc[:, ::-1] + 0.5) * self.resolution + np.asarray(self.origin)

    def is_free_world(self, x: float, y: float) -> bool:
        """Whether world point (x, y) lies in a free cell; points off the grid are not free."""
        row, col = self.world_to_cell(x, y)
        return self.in_bounds(row, col) and not self.data[row, col]

    def inflated(self, radius_m: float) -> OccupancyGrid:
        """A copy with every cell whose centre is within ``radius_m`` of an occupied centre occupied.

        Args:
            radius_m: Inflation radius in metres, typically robot radius plus margin.
        """
        return OccupancyGrid(self.distance_field() <= radius_m, self.resolution, self.origin)

    def distance_field(self) -> npt.NDArray[np.float32]:
        """Metres from each cell centre to the nearest occupied cell centre (0 on obstacles).

        Cached until :meth:`mark` changes a cell; do not modify the result. With
        no occupied cell at all every entry is inf.
        """
        if self._distance is None:
            if self.data.any():
                dist = distance_transform_edt(~self.data) * self.resolution
                self._distance = dist.astype(np.float32)
            else:
                self._distance = np.full(self.data.shape, np.inf, dtype=np.float32)
        return self._distance

    def mark(self, cells: Iterable[Cell], occupied: bool = True) -> list[Cell]:
        """Sets the occupancy of cells.

        Args:
            cells: (row, col) cells to set.
            occupied: New state for all of them.

        Returns:
            The cells whose state actually changed, in input order; for a
            planner: ``planner.update_cells(dict.fromkeys(changed, occupied))``.

        Raises:
            ValueError: If a cell lies outside the grid.
        """
        changed: list[Cell] = []
        for row, col in cells:
            if not self.in_bounds(row, col):
                raise ValueError(f"cell {(row, col)} outside grid of shape {self.data.shape}")
            if self.data[row, col] != occupied:
                self.data[row, col] = occupied
                changed.append((int(row), int(col)))
        if changed:
            self._distance = None
        return changed
