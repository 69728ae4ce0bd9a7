"""RouteField: one Dijkstra search answers the walking distance to many goals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot_agent.planning.astar import astar
from robot_agent.planning.occupancy import OccupancyGrid
from robot_agent.planning.route_field import RouteField, nearest_free_cell
from shared.facility import load_facility


def _field(grid: np.ndarray, start: tuple[float, float], res: float = 1.0) -> RouteField:
    f = RouteField(res, (0.0, 0.0))
    f.update(grid, start)
    return f


def test_distances_worked_by_hand_on_a_small_grid() -> None:
    # 5 x 5 cells of 1 m, a wall on column 2 from row 0 to row 3: the way round is over row 4.
    grid = np.zeros((5, 5), dtype=bool)
    grid[0:4, 2] = True
    f = _field(grid, (0.5, 0.5))  # cell (0, 0)
    straight, diagonal, round_the_wall, on_wall, off_grid = f.distances(
        [(1.5, 0.5), (1.5, 1.5), (3.5, 0.5), (2.5, 0.5), (9.0, 9.0)])
    assert straight == pytest.approx(1.0)
    assert diagonal == pytest.approx(math.sqrt(2))
    # One diagonal to (1, 1), down to (4, 1), along row 4 to (4, 3), up to (0, 3): no diagonal
    # may pass the wall's corner cell (3, 2), so 1 diagonal and 9 straight steps.
    assert round_the_wall == pytest.approx(math.sqrt(2) + 9.0)
    assert on_wall is None and off_grid is None


def test_no_corner_cutting_and_cut_off_cells_are_none() -> None:
    grid = np.array([[0, 1, 0],
                     [1, 0, 0],
                     [0, 0, 0]], dtype=bool)
    f = _field(grid, (0.5, 0.5))  # (0, 0) touches (1, 1) only at a corner between two walls
    assert f.distances([(1.5, 1.5), (2.5, 2.5)]) == [None, None]
    f.update(grid, (1.5, 1.5))
    assert f.distances([(2.5, 2.5)]) == [pytest.approx(math.sqrt(2))]


def test_a_start_in_a_blocked_cell_searches_from_the_nearest_free_one() -> None:
    grid = np.zeros((4, 4), dtype=bool)
    grid[0, 0] = True
    assert nearest_free_cell(grid, (0, 0)) == (0, 1)  # of the two 1 cell away, the first in row order
    assert nearest_free_cell(grid, (-3, 9)) == (0, 3)  # clamped onto the grid
    f = _field(grid, (0.5, 0.5))
    assert f.distances([(3.5, 0.5)]) == [pytest.approx(2.0)]


def test_nearest_cell_of_a_mask_by_walking_not_by_air() -> None:
    grid = np.zeros((5, 5), dtype=bool)
    grid[0:4, 2] = True
    f = _field(grid, (0.5, 0.5))
    allowed = np.zeros_like(grid)
    allowed[0, 3] = True  # 1 m of wall away, 3 m by air, a walk round the wall's end
    allowed[4, 0] = True  # 4 m straight down
    (xy, d) = f.nearest(allowed)
    assert xy == (0.5, 4.5) and d == pytest.approx(4.0)
    assert f.nearest(np.zeros_like(grid)) is None


def test_matches_astar_on_the_default_plant_and_caches_per_grid() -> None:
    facility = load_facility("default")
    grid = OccupancyGrid.from_polygons(*facility.bounds, facility.obstacle_footprints(), 0.1).inflated(0.45)
    start = facility.docks[0].position
    f = RouteField(grid.resolution, grid.origin)
    f.update(grid.data, start)
    goals = [c.position for c in facility.checkpoints[:6]]
    for goal, d in zip(goals, f.distances(goals)):
        reference = astar(grid.data, grid.world_to_cell(*start), grid.world_to_cell(*goal), 0.1)[1]
        assert d == pytest.approx(reference, abs=1e-6)
    graph = f._graph
    f.update(grid.data, goals[0])  # same grid array: the graph is kept, the search redone
    assert f._graph is graph and f.distances([goals[0]])[0] == pytest.approx(0.0)
