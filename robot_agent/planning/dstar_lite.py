"""D* Lite incremental replanning on an 8-connected occupancy grid.

Implements the optimized D* Lite of Koenig & Likhachev (2002, Fig. 4). The
search runs backwards from the goal, so ``g(s)`` estimates the cost from ``s``
to the goal and ``rhs(s) = min_{s' in Succ(s)} c(s, s') + g(s')`` is its
one-step lookahead. A vertex is consistent when ``g == rhs``. When cells change
only the inconsistent vertices that can affect the start are re-expanded, which
is what makes a replan after a local change much cheaper than a new search.

The open list is a ``heapq`` with lazy deletion: a vertex's live entry is the
one its ``_open`` dict slot points to; superseded entries are skipped when they
surface, and the heap is rebuilt from the live entries when they pile up.

g, rhs and keys are exact integers (GridGraph's cost units). With float costs,
equal path lengths summed in different orders differ in the last bit; a key tie
then gets decided by k1 instead of k2 and the search stops too early, leaving a
start cost that is too low.

The paper's procedures (calculate_key, update_vertex, compute_shortest_path)
are public and take flat vertex indices (GridGraph.index); callers normally
only need update_start, update_cells, path and path_cost.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Mapping

import numpy as np
import numpy.typing as npt

from robot_agent.planning.astar import Cell, Cost, GridGraph

Key = tuple[Cost | float, Cost | float]
"""[k1; k2], compared lexicographically; inf where g and rhs are both inf."""
_Entry = tuple[Cost | float, Cost | float, int]  # (k1, k2, vertex)


class DStarLite:
    """Incremental shortest paths from a moving start to a fixed goal.

    Costs and the corner-cutting rule are those of :class:`GridGraph`. Typical use::

        planner = DStarLite(occupied, start, goal, resolution=0.1)
        cells = planner.path()
        planner.update_start(cells[3])
        planner.update_cells({(12, 40): True})
        cells = planner.path()  # replans incrementally
    """

    def __init__(self, grid: npt.NDArray[np.bool_], start: Cell, goal: Cell, resolution: float = 1.0) -> None:
        """Initializes the search (the paper's Initialize()); no vertex is expanded yet.

        Args:
            grid: (rows, cols) boolean grid, True where occupied. It is copied.
            start: Start cell (row, col).
            goal: Goal cell (row, col).
            resolution: Metres per cell.
        """
        self._graph = GridGraph(grid, resolution)
        n = self._graph.size
        # Exact integer costs (see GridGraph), or inf.
        self._g: list[Cost | float] = [math.inf] * n
        self._rhs: list[Cost | float] = [math.inf] * n
        self._heap: list[_Entry] = []
        self._open: dict[int, _Entry] = {}
        self._km: Cost = 0
        self._start = self._graph.index(start)
        self._goal = self._graph.index(goal)
        self._rhs[self._goal] = 0
        self._push(self._goal, self.calculate_key(self._goal))

    @property
    def start(self) -> Cell:
        """Current start cell."""
        return self._graph.cell(self._start)

    @property
    def goal(self) -> Cell:
        """Goal cell."""
        return self._graph.cell(self._goal)

    def calculate_key(self, s: int) -> Key:
        """Priority of vertex ``s``: [min(g, rhs) + h(start, s) + km; min(g, rhs)]."""
        m = min(self._g[s], self._rhs[s])
        return m + self._graph.heuristic(self._start, s) + self._km, m

    def update_vertex(self, u: int) -> None:
        """Puts ``u`` in the open list iff it is inconsistent (its rhs must be current)."""
        if self._g[u] != self._rhs[u]:
            self._push(u, self.calculate_key(u))  # insert, or supersede the old key
        else:
            self._open.pop(u, None)

    def compute_shortest_path(self) -> None:
        """Expands vertices until the start is consistent and no open key is below its key."""
        g, rhs, graph, goal = self._g, self._rhs, self._graph, self._goal
        while True:
            top = self._top()
            if top is None:
                return
            if not ((top[0], top[1]) < self.calculate_key(self._start) or rhs[self._start] > g[self._start]):
                return
            heapq.heappop(self._heap)
            u = top[2]
            k_new = self.calculate_key(u)
            if (top[0], top[1]) < k_new:
                # Key was a lower bound from before km grew: requeue with the true key.
                self._push(u, k_new)
            elif g[u] > rhs[u]:
                # Overconsistent: settle g = rhs and relax predecessors through u.
                del self._open[u]
                gu = g[u] = rhs[u]
                for s, c in graph.neighbors(u):
                    if s != goal and c + gu < rhs[s]:
                        rhs[s] = c + gu
                        self.update_vertex(s)
            else:
                # Underconsistent: g was too optimistic. Reset it and recompute the
                # rhs of every predecessor whose best successor was u.
                g_old = g[u]
                g[u] = math.inf
                for s, c in graph.neighbors(u):
                    if s != goal and rhs[s] == c + g_old:
                        rhs[s] = self._best_successor_cost(s)
                        self.update_vertex(s)
                self.update_vertex(u)

    def update_start(self, new_start: Cell) -> None:
        """Moves the start (the robot); open keys stay valid lower bounds via km.

        Args:
            new_start: The robot's new cell.
        """
        s = self._graph.index(new_start)
        # h(old, s) + h(s, new) >= h(old, s'): adding h(old, new) to km keeps
        # every queued key a lower bound of its key under the new start.
        self._km += self._graph.heuristic(self._start, s)
        self._start = s

    def update_cells(self, changed: Mapping[Cell, bool]) -> None:
        """Applies occupancy changes; the next query replans incrementally.

        Args:
            changed: Cell -> new occupancy (True = occupied). Cells whose
                occupancy is unchanged are ignored.
        """
        touched: set[int] = set()
        for cell, occupied in changed.items():
            if self._graph.set_occupied(cell, occupied):
                # A cell bounds the edges of its 8 neighbours, including diagonals
                # between two neighbours that it guards against corner cutting.
                touched.update(self._graph.block(self._graph.index(cell)))
        for u in touched:
            if u != self._goal:
                # Recomputing rhs from scratch covers cost increases and decreases alike.
                self._rhs[u] = self._best_successor_cost(u)
            self.update_vertex(u)

    def path_cost(self) -> float:
        """Cost in metres of a shortest start-to-goal path (replanning if needed); inf if none."""
        if not self._graph.free[self._start]:
            return math.inf
        self.compute_shortest_path()
        return self._graph.metres(self._rhs[self._start])

    def path(self) -> list[Cell]:
        """A shortest path as cells from start to goal inclusive; [] if the goal is unreachable.

        Descends greedily from the start to the successor minimizing c(s, s') + g(s').
        """
        if math.isinf(self.path_cost()):
            return []
        g = self._g
        u = self._start
        cells = [self._graph.cell(u)]
        while u != self._goal:
            u = min(self._graph.neighbors(u), key=lambda vc: vc[1] + g[vc[0]])[0]
            cells.append(self._graph.cell(u))
        return cells

    def _best_successor_cost(self, s: int) -> Cost | float:
        """min_{s'} c(s, s') + g(s'): the rhs of a non-goal vertex."""
        g = self._g
        return min([c + g[v] for v, c in self._graph.neighbors(s)], default=math.inf)

    def _push(self, u: int, key: Key) -> None:
        entry = (key[0], key[1], u)
        self._open[u] = entry
        heapq.heappush(self._heap, entry)
        # Superseded entries with large keys may never surface; rebuild before
        # they dominate memory. Amortized O(1) per push.
        if len(self._heap) > 4 * len(self._open) + 1024:
            self._heap = list(self._open.values())
            heapq.heapify(self._heap)

    def _top(self) -> _Entry | None:
        """Live entry with the smallest key, discarding superseded ones; None if empty."""
        heap, live = self._heap, self._open
        while heap:
            entry = heap[0]
            if live.get(entry[2]) is entry:
                return entry
            heapq.heappop(heap)
        return None
