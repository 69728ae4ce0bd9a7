from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robot_agent.planning.astar import astar
from robot_agent.planning.dstar_lite import DStarLite

Cell = tuple[int, int]
SQ2 = math.sqrt(2.0)


def reference_cost(grid: np.ndarray, start: Cell, goal: Cell, res: float = 1.0) -> float:
    """Dijkstra (networkx) on the 8-connected graph of free cells, no corner cutting."""
    rows, cols = grid.shape
    if grid[start] or grid[goal]:
        return math.inf
    graph = nx.Graph()
    free = lambda r, c: 0 <= r < rows and 0 <= c < cols and not grid[r, c]  # noqa: E731
    for r in range(rows):
        for c in range(cols):
            if not free(r, c):
                continue
            graph.add_node((r, c))
            for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
                if not free(r + dr, c + dc):
                    continue
                if dr and dc and not (free(r + dr, c) and free(r, c + dc)):
                    continue  # diagonal would cut an occupied corner
                graph.add_edge((r, c), (r + dr, c + dc), weight=res * (SQ2 if dr and dc else 1.0))
    try:
        return nx.dijkstra_path_length(graph, start, goal)
    except nx.NetworkXNoPath:
        return math.inf


def path_is_valid(
    grid: np.ndarray, path: list[Cell], start: Cell, goal: Cell, cost: float, res: float = 1.0
) -> bool:
    """Path runs start -> goal over free cells in legal steps whose costs sum to `cost`."""
    if path[0] != start or path[-1] != goal:
        return False
    total = 0.0
    for (r0, c0), (r1, c1) in zip(path, path[1:], strict=False):
        dr, dc = r1 - r0, c1 - c0
        if max(abs(dr), abs(dc)) != 1 or grid[r1, c1]:
            return False
        if dr and dc and (grid[r0 + dr, c0] or grid[r0, c0 + dc]):
            return False
        total += res * (SQ2 if dr and dc else 1.0)
    return not grid[start] and math.isclose(total, cost, rel_tol=1e-9)


def same_cost(a: float, b: float) -> bool:
    return (math.isinf(a) and math.isinf(b)) or math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)


@st.composite
def grids(draw: st.DrawFn, max_side: int = 18) -> tuple[np.ndarray, Cell, Cell]:
    rows = draw(st.integers(1, max_side))
    cols = draw(st.integers(1, max_side))
    density = draw(st.sampled_from([0.0, 0.1, 0.25, 0.4]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    grid = rng.random((rows, cols)) < density
    start = (draw(st.integers(0, rows - 1)), draw(st.integers(0, cols - 1)))
    goal = (draw(st.integers(0, rows - 1)), draw(st.integers(0, cols - 1)))
    if draw(st.booleans()):  # mostly plannable, sometimes a blocked end
        grid[start] = grid[goal] = False
    return grid, start, goal


# --- hand-worked cases ---


def test_open_3x3_diagonal_costs_two_root_two() -> None:
    grid = np.zeros((3, 3), dtype=bool)
    planner = DStarLite(grid, (0, 0), (2, 2), resolution=0.1)
    assert planner.path_cost() == pytest.approx(2 * SQ2 * 0.1)
    assert planner.path() == [(0, 0), (1, 1), (2, 2)]
    assert astar(grid, (0, 0), (2, 2), 0.1) == ([(0, 0), (1, 1), (2, 2)], pytest.approx(2 * SQ2 * 0.1))


def test_blocked_centre_forbids_corner_cutting() -> None:
    grid = np.zeros((3, 3), dtype=bool)
    grid[1, 1] = True
    # Every diagonal touches the centre, so only the four straight sides remain.
    assert DStarLite(grid, (0, 0), (2, 2)).path_cost() == pytest.approx(4.0)
    assert astar(grid, (0, 0), (2, 2))[1] == pytest.approx(4.0)


def test_diagonal_between_blocked_and_free_corner_is_forbidden() -> None:
    grid = np.array([[False, True], [False, False]])
    planner = DStarLite(grid, (0, 0), (1, 1))
    assert planner.path_cost() == pytest.approx(2.0)
    assert planner.path() == [(0, 0), (1, 0), (1, 1)]


def test_wall_makes_goal_unreachable() -> None:
    grid = np.zeros((5, 5), dtype=bool)
    grid[:, 2] = True
    planner = DStarLite(grid, (2, 0), (2, 4))
    assert planner.path_cost() == math.inf
    assert planner.path() == []
    assert astar(grid, (2, 0), (2, 4)) == ([], math.inf)


def test_start_equals_goal_and_blocked_ends() -> None:
    grid = np.zeros((4, 4), dtype=bool)
    planner = DStarLite(grid, (1, 2), (1, 2))
    assert planner.path_cost() == 0.0 and planner.path() == [(1, 2)]
    grid[0, 0] = True
    assert DStarLite(grid, (0, 0), (3, 3)).path_cost() == math.inf
    assert DStarLite(grid, (3, 3), (0, 0)).path_cost() == math.inf
    assert astar(grid, (0, 0), (0, 0)) == ([], math.inf)


def test_corridor_replan_after_blocking_and_unblocking() -> None:
    grid = np.zeros((3, 7), dtype=bool)
    grid[1, 1:6] = True  # an island in the middle row, lanes above and below
    planner = DStarLite(grid, (1, 0), (1, 6))
    # The island's corners forbid the diagonals off the middle row: 1 + 6 + 1.
    assert planner.path_cost() == pytest.approx(8.0)
    planner.update_cells({(0, 3): True})  # close the top lane
    assert planner.path_cost() == pytest.approx(8.0)
    assert all(r == 2 for r, _ in planner.path()[1:-1])
    planner.update_cells({(2, 3): True})  # and the bottom lane
    assert planner.path_cost() == math.inf and planner.path() == []
    planner.update_cells({(1, c): False for c in range(1, 6)})  # the island goes away
    assert planner.path_cost() == pytest.approx(6.0)
    assert planner.path() == [(1, c) for c in range(7)]


def test_update_start_moves_along_the_path() -> None:
    grid = np.zeros((6, 6), dtype=bool)
    planner = DStarLite(grid, (0, 0), (5, 5))
    path = planner.path()
    planner.update_start(path[2])
    assert planner.start == path[2] and planner.goal == (5, 5)
    assert planner.path_cost() == pytest.approx(3 * SQ2)
    assert planner.path() == path[2:]


def test_out_of_bounds_cells_are_rejected() -> None:
    grid = np.zeros((3, 3), dtype=bool)
    with pytest.raises(ValueError):
        DStarLite(grid, (0, 0), (3, 0))
    planner = DStarLite(grid, (0, 0), (2, 2))
    with pytest.raises(ValueError):
        planner.update_cells({(0, -1): True})
    with pytest.raises(ValueError):
        planner.update_start((5, 5))


# --- against the networkx reference ---


@settings(max_examples=200, deadline=None)
@given(grids(max_side=24))
def test_cost_matches_reference(case: tuple[np.ndarray, Cell, Cell]) -> None:
    grid, start, goal = case
    expected = reference_cost(grid, start, goal, 0.1)
    planner = DStarLite(grid, start, goal, resolution=0.1)
    assert same_cost(planner.path_cost(), expected)
    a_path, a_cost = astar(grid, start, goal, 0.1)
    assert same_cost(a_cost, expected)
    if math.isfinite(expected):
        assert path_is_valid(grid, planner.path(), start, goal, expected, 0.1)
        assert path_is_valid(grid, a_path, start, goal, expected, 0.1)
    else:
        assert planner.path() == [] and a_path == []


@settings(max_examples=100, deadline=None)
@given(grids(max_side=20), st.data())
def test_incremental_replan_matches_scratch_and_reference(
    case: tuple[np.ndarray, Cell, Cell], data: st.DataObject
) -> None:
    grid, start, goal = case
    grid = grid.copy()
    planner = DStarLite(grid, start, goal)
    planner.path_cost()
    rows, cols = grid.shape
    for _ in range(data.draw(st.integers(1, 8))):
        path = planner.path()
        kind = data.draw(st.sampled_from(["move", "block_path", "toggle"]))
        changed: dict[Cell, bool] = {}
        if kind == "move" and len(path) > 1:
            planner.update_start(path[data.draw(st.integers(1, len(path) - 1))])
        elif kind == "block_path" and len(path) > 2:
            for i in data.draw(st.lists(st.integers(1, len(path) - 1), min_size=1, max_size=3)):
                changed[path[i]] = True
        else:
            for _ in range(data.draw(st.integers(1, 8))):
                cell = (data.draw(st.integers(0, rows - 1)), data.draw(st.integers(0, cols - 1)))
                changed[cell] = not grid[cell]
        for cell, occupied in changed.items():
            grid[cell] = occupied
        planner.update_cells(changed)
        start = planner.start
        expected = reference_cost(grid, start, goal)
        cost = planner.path_cost()
        assert same_cost(cost, expected)
        assert same_cost(DStarLite(grid, start, goal).path_cost(), expected)
        if math.isfinite(expected):
            assert path_is_valid(grid, planner.path(), start, goal, expected)


@pytest.mark.parametrize("seed", range(4))
def test_robot_walk_with_obstacles_appearing_ahead(seed: int) -> None:
    """A robot on a warehouse-like grid meets obstacles on its path and replans each time.

    Long paths sum many diagonal and straight steps in different orders, the
    case where floating-point costs used to break ties in D* Lite's keys.
    """
    rng = np.random.default_rng(seed)
    grid = np.zeros((60, 80), dtype=bool)
    for _ in range(25):
        r, c = rng.integers(0, 55), rng.integers(0, 75)
        grid[r : r + rng.integers(2, 6), c : c + rng.integers(2, 12)] = True
    start, goal = (1, 1), (58, 78)
    grid[start] = grid[goal] = False
    planner = DStarLite(grid, start, goal, resolution=0.1)
    assert same_cost(planner.path_cost(), reference_cost(grid, start, goal, 0.1))
    for _ in range(12):
        path = planner.path()
        if len(path) < 12:
            break
        planner.update_start(path[3])
        blob = {(r + dr, c + dc): True for r, c in path[8:10] for dr in (-1, 0, 1) for dc in (-1, 0, 1)}
        blob = {cell: True for cell in blob if 0 <= cell[0] < 60 and 0 <= cell[1] < 80 and cell != goal}
        cleared = {tuple(int(v) for v in rng.integers(0, (60, 80))): False for _ in range(5)}
        changed = {**cleared, **blob}
        for cell, occupied in changed.items():
            grid[cell] = occupied
        planner.update_cells(changed)
        expected = reference_cost(grid, planner.start, goal, 0.1)
        assert same_cost(planner.path_cost(), expected)
        if math.isinf(expected):
            break
        assert path_is_valid(grid, planner.path(), planner.start, goal, expected, 0.1)


def test_churn_far_from_the_robot_keeps_the_open_list_bounded() -> None:
    """Cells toggling behind the robot re-queue vertices that are never expanded."""
    grid = np.zeros((40, 40), dtype=bool)
    planner = DStarLite(grid, (39, 0), (0, 39))
    planner.path_cost()  # search the far corner while the robot is still there
    planner.update_start((0, 0))
    far = [(30, c) for c in range(0, 40, 3)]
    for i in range(301):  # ends with the cells occupied
        planner.update_cells({cell: i % 2 == 0 for cell in far})
        assert planner.path_cost() == pytest.approx(39.0)
    assert len(planner._heap) <= 4 * len(planner._open) + 1024
    for cell in far:
        grid[cell] = True
    planner.update_start((39, 0))
    assert same_cost(planner.path_cost(), reference_cost(grid, (39, 0), (0, 39)))
