from __future__ import annotations

import math

import numpy as np
import pytest

from robot_agent.planning import occupancy
from robot_agent.planning.occupancy import OccupancyGrid


def _box(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)


@pytest.fixture(params=["cv2", "matplotlib"])
def rasterizer(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    """Runs a test once per rasterization backend."""
    if request.param == "cv2":
        pytest.importorskip("cv2")
        monkeypatch.setattr(occupancy, "_rasterize", occupancy._rasterize_cv2)
    else:
        pytest.importorskip("matplotlib")
        monkeypatch.setattr(occupancy, "_rasterize", occupancy._rasterize_mpl)
    return request.param


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points p (N, 2) to segment ab."""
    d = b - a
    t = np.clip(((p - a) @ d) / (d @ d), 0.0, 1.0)
    return np.hypot(*(p - (a + t[:, None] * d)).T)


def test_unaligned_box_marks_exactly_the_overlapped_cells(rasterizer: str) -> None:
    grid = OccupancyGrid.from_polygons(0.0, 0.0, 3.0, 2.0, [_box(1.02, 0.52, 1.98, 1.48)], 0.1)
    assert grid.shape == (20, 30)
    expected = np.zeros((20, 30), dtype=bool)
    expected[5:15, 10:20] = True
    np.testing.assert_array_equal(grid.data, expected)


def test_aligned_box_may_only_add_cells_touching_its_high_edges(rasterizer: str) -> None:
    grid = OccupancyGrid.from_polygons(0.0, 0.0, 3.0, 2.0, [_box(1.0, 0.5, 2.0, 1.5)], 0.1)
    overlap = np.zeros((20, 30), dtype=bool)
    overlap[5:15, 10:20] = True
    touching = np.zeros_like(overlap)
    touching[5:16, 10:21] = True
    assert np.all(grid.data[overlap])
    assert not np.any(grid.data & ~touching)


def test_overlapping_polygons_union(rasterizer: str) -> None:
    polys = [_box(0.22, 0.22, 1.28, 1.28), _box(0.72, 0.72, 1.78, 1.78)]
    grid = OccupancyGrid.from_polygons(0.0, 0.0, 2.0, 2.0, polys, 0.1)
    assert not grid.is_free_world(1.0, 1.0)  # inside both
    assert not grid.is_free_world(0.3, 0.3) and not grid.is_free_world(1.7, 1.7)
    assert grid.is_free_world(1.7, 0.3)


def test_concave_polygon_keeps_its_notch_free(rasterizer: str) -> None:
    l_shape = np.array([[0.5, 0.5], [2.5, 0.5], [2.5, 1.0], [1.0, 1.0], [1.0, 2.5], [0.5, 2.5]])
    grid = OccupancyGrid.from_polygons(0.0, 0.0, 3.0, 3.0, [l_shape], 0.1)
    assert grid.is_free_world(2.0, 2.0)  # in the notch
    assert not grid.is_free_world(2.0, 0.75) and not grid.is_free_world(0.75, 2.0)


def test_random_star_polygons_agree_away_from_the_boundary(rasterizer: str) -> None:
    """Cells farther than one cell from the boundary are occupied iff their centre is inside."""
    from matplotlib.path import Path

    rng = np.random.default_rng(7)
    res = 0.1
    for _ in range(6):
        k = int(rng.integers(3, 12))
        angles = np.sort(rng.uniform(0, 2 * np.pi, k))
        radii = rng.uniform(0.3, 1.8, k)  # random radii make it concave
        poly = np.column_stack([2.0 + radii * np.cos(angles), 2.0 + radii * np.sin(angles)])
        grid = OccupancyGrid.from_polygons(0.0, 0.0, 4.0, 4.0, [poly], res)
        rows, cols = np.indices(grid.shape)
        centres = grid.cells_to_world(np.column_stack([rows.ravel(), cols.ravel()]))
        edges = zip(poly, np.roll(poly, -1, axis=0), strict=True)
        boundary = np.min([_segment_distance(centres, a, b) for a, b in edges], axis=0)
        inside = Path(poly).contains_points(centres)
        far = boundary > res
        np.testing.assert_array_equal(grid.data.ravel()[far], inside[far])


def test_polygon_partly_outside_the_grid_is_clipped(rasterizer: str) -> None:
    grid = OccupancyGrid.from_polygons(0.0, 0.0, 1.0, 1.0, [_box(-1.0, -1.0, 0.48, 0.48)], 0.1)
    assert grid.data[:5, :5].all()
    assert grid.data.sum() == 25


def test_cell_world_conversions_with_offset_origin() -> None:
    grid = OccupancyGrid(np.zeros((4, 6), dtype=bool), 0.5, origin=(-1.0, 2.0))
    assert grid.world_to_cell(-1.0, 2.0) == (0, 0)
    assert grid.world_to_cell(-0.01, 2.99) == (1, 1)
    assert grid.world_to_cell(-1.01, 1.99) == (-1, -1)
    assert grid.cell_to_world(1, 2) == pytest.approx((0.25, 2.75))
    for r in range(4):
        for c in range(6):
            assert grid.world_to_cell(*grid.cell_to_world(r, c)) == (r, c)
    np.testing.assert_allclose(grid.cells_to_world([(1, 2), (3, 5)]), [[0.25, 2.75], [1.75, 3.75]])


def test_is_free_world() -> None:
    data = np.zeros((3, 3), dtype=bool)
    data[1, 2] = True
    grid = OccupancyGrid(data, 1.0)
    assert grid.is_free_world(0.5, 0.5)
    assert not grid.is_free_world(2.5, 1.5)
    assert not grid.is_free_world(-0.1, 0.5) and not grid.is_free_world(0.5, 3.0)


def test_distance_field_is_metric_and_cached() -> None:
    data = np.zeros((5, 7), dtype=bool)
    data[2, 3] = True
    grid = OccupancyGrid(data, 0.1)
    field = grid.distance_field()
    assert field.dtype == np.float32
    rows, cols = np.indices(data.shape)
    np.testing.assert_allclose(field, 0.1 * np.hypot(rows - 2, cols - 3), rtol=1e-6)
    assert grid.distance_field() is field


def test_distance_field_without_obstacles_is_inf() -> None:
    assert np.all(np.isinf(OccupancyGrid(np.zeros((3, 4), dtype=bool), 0.1).distance_field()))


def test_inflated_is_a_disk_and_leaves_the_original() -> None:
    data = np.zeros((9, 9), dtype=bool)
    data[4, 4] = True
    grid = OccupancyGrid(data, 0.1, origin=(1.0, 1.0))
    big = grid.inflated(0.25)
    offsets = [(dr, dc) for dr in range(-4, 5) for dc in range(-4, 5) if dr * dr + dc * dc <= 6.25]
    expected = np.zeros_like(data)
    for dr, dc in offsets:
        expected[4 + dr, 4 + dc] = True
    np.testing.assert_array_equal(big.data, expected)
    assert big.data.sum() == 21
    assert big.origin == grid.origin and big.resolution == grid.resolution
    assert grid.data.sum() == 1


def test_mark_reports_changes_and_refreshes_the_distance_field() -> None:
    grid = OccupancyGrid(np.zeros((4, 4), dtype=bool), 1.0)
    assert grid.distance_field()[0, 0] == math.inf
    assert grid.mark([(0, 0), (1, 1), (0, 0)]) == [(0, 0), (1, 1)]
    assert grid.mark([(1, 1), (2, 2)]) == [(2, 2)]
    assert grid.distance_field()[3, 3] == pytest.approx(math.sqrt(2))
    assert grid.mark([(2, 2), (3, 3)], occupied=False) == [(2, 2)]
    assert grid.distance_field()[3, 3] == pytest.approx(math.hypot(2, 2))
    with pytest.raises(ValueError):
        grid.mark([(4, 0)])
    with pytest.raises(ValueError):
        grid.mark([(-1, 0)])
