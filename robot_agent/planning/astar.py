"""A* on an 8-connected occupancy grid, plus the grid graph it shares with D* Lite.

The grid graph flattens the occupancy grid into a Python list with a one-cell
occupied border, so a neighbour is ``index + offset`` with no bounds checks.
Plain lists beat numpy element access by a wide margin in pure-Python search
loops, which is where these planners spend their time.

Edge costs are integers in units of 2**-40 straight steps. Integer sums are
exact, so equal-length paths compare equal whatever order they were summed in;
with floats such last-bit differences break D* Lite's key ties and its
``rhs == c + g`` tests. The diagonal cost is sqrt(2) to about 1e-13.
"""

from __future__ import annotations

import heapq
import math

import numpy as np
import numpy.typing as npt

Cell = tuple[int, int]
"""A grid cell as (row, col)."""

Cost = int
"""Path length in units of :data:`STRAIGHT`; unreachable is ``math.inf``."""

STRAIGHT: Cost = 1 << 40
DIAGONAL: Cost = round(math.sqrt(2.0) * STRAIGHT)


class GridGraph:
    """8-connected graph over the free cells of an occupancy grid.

    Straight steps cost :data:`STRAIGHT`, diagonal steps :data:`DIAGONAL`
    (``sqrt(2)`` times as much); :meth:`metres` converts a cost. A diagonal
    step is allowed only when both orthogonal cells it passes between are
    free, so paths never cut the corner of an occupied cell.

    Vertices are flat indices into the padded grid; use :meth:`index` and
    :meth:`cell` to convert from and to (row, col).

    Attributes:
        rows: Grid height in cells.
        cols: Grid width in cells.
        resolution: Metres per cell, the length of a straight step.
        free: Free flag per padded flat index (the border is never free).
    """

    def __init__(self, occupied: npt.NDArray[np.bool_], resolution: float = 1.0) -> None:
        """Builds the graph.

        Args:
            occupied: (rows, cols) boolean grid, True where a cell is blocked.
            resolution: Metres per cell.
        """
        self.rows, self.cols = occupied.shape
        self.resolution = float(resolution)
        self._stride = self.cols + 2
        padded = np.ones((self.rows + 2, self._stride), dtype=bool)
        padded[1:-1, 1:-1] = occupied
        self.free: list[bool] = (~padded).ravel().tolist()
        s, straight, diagonal = self._stride, STRAIGHT, DIAGONAL
        # (offset, cost, side offset a, side offset b): a step u -> u+offset needs
        # u+a and u+b free too. For straight steps both sides are the target itself.
        self._moves: list[tuple[int, Cost, int, int]] = [
            (1, straight, 1, 1),
            (-1, straight, -1, -1),
            (s, straight, s, s),
            (-s, straight, -s, -s),
            (s + 1, diagonal, s, 1),
            (s - 1, diagonal, s, -1),
            (-s + 1, diagonal, -s, 1),
            (-s - 1, diagonal, -s, -1),
        ]

    @property
    def size(self) -> int:
        """Number of padded flat indices (valid vertex ids are below this)."""
        return len(self.free)

    def index(self, cell: Cell) -> int:
        """Flat vertex index of an in-bounds (row, col) cell.

        Raises:
            ValueError: If the cell lies outside the grid.
        """
        r, c = cell
        if not (0 <= r < self.rows and 0 <= c < self.cols):
            raise ValueError(f"cell {cell} outside the {self.rows}x{self.cols} grid")
        return (r + 1) * self._stride + c + 1

    def cell(self, index: int) -> Cell:
        """(row, col) of a flat vertex index."""
        r, c = divmod(index, self._stride)
        return r - 1, c - 1

    def neighbors(self, u: int) -> list[tuple[int, Cost]]:
        """Successors of ``u`` with finite edge cost, as (vertex, cost) pairs.

        The graph is undirected, so these are also the predecessors.
        """
        free = self.free
        if not free[u]:
            return []
        return [(u + d, c) for d, c, a, b in self._moves if free[u + d] and free[u + a] and free[u + b]]

    def block(self, u: int) -> list[int]:
        """``u`` and all 8 adjacent vertices, whatever their occupancy."""
        s = self._stride
        return [u + dr * s + dc for dr in (-1, 0, 1) for dc in (-1, 0, 1)]

    def heuristic(self, a: int, b: int) -> Cost:
        """Octile distance between two vertices: exact on an empty grid, so consistent."""
        ra, ca = divmod(a, self._stride)
        rb, cb = divmod(b, self._stride)
        dr, dc = abs(ra - rb), abs(ca - cb)
        # min(dr, dc) diagonals, then |dr - dc| straight steps.
        return (dr + dc) * STRAIGHT + (DIAGONAL - 2 * STRAIGHT) * min(dr, dc)

    def metres(self, cost: Cost | float) -> float:
        """A cost in metres (inf stays inf)."""
        return cost * self.resolution / STRAIGHT

    def set_occupied(self, cell: Cell, occupied: bool) -> bool:
        """Sets a cell's occupancy; returns whether it changed."""
        i = self.index(cell)
        if self.free[i] != occupied:
            return False
        self.free[i] = not occupied
        return True


def astar(
    grid: npt.NDArray[np.bool_], start: Cell, goal: Cell, resolution: float = 1.0
) -> tuple[list[Cell], float]:
    """Shortest 8-connected path from ``start`` to ``goal`` by A* with the octile heuristic.

    Args:
        grid: (rows, cols) boolean grid, True where occupied.
        start: Start cell (row, col).
        goal: Goal cell (row, col).
        resolution: Metres per cell.

    Returns:
        The path as cells from start to goal inclusive and its cost in metres;
        ``([], inf)`` when the goal is unreachable or either end is occupied.
    """
    graph = GridGraph(grid, resolution)
    s, t = graph.index(start), graph.index(goal)
    if not (graph.free[s] and graph.free[t]):
        return [], math.inf
    g: dict[int, Cost] = {s: 0}
    parent: dict[int, int] = {s: s}
    # Entries (f, -g, vertex): among equal f, prefer the deeper vertex, which
    # cuts expansions on open floor where many cells tie.
    heap: list[tuple[Cost, Cost, int]] = [(graph.heuristic(s, t), 0, s)]
    while heap:
        _, neg_g, u = heapq.heappop(heap)
        if u == t:
            break
        gu = -neg_g
        if gu > g[u]:
            continue  # stale entry; u was reached more cheaply since it was pushed
        for v, c in graph.neighbors(u):
            gv = gu + c
            if gv < g.get(v, math.inf):
                g[v] = gv
                parent[v] = u
                heapq.heappush(heap, (gv + graph.heuristic(v, t), -gv, v))
    else:
        return [], math.inf
    path = [t]
    while path[-1] != s:
        path.append(parent[path[-1]])
    return [graph.cell(i) for i in reversed(path)], graph.metres(g[t])
