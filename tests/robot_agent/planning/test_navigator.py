"""The agent's navigation stack on the default plant: dock to checkpoints without touching anything."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot_agent.planning.dstar_lite import DStarLite
from robot_agent.planning.mppi import MPPI, MPPIConfig
from robot_agent.planning.navigator import FRESH_SEARCH_CELLS, Navigator
from robot_agent.planning.obstacle_layer import ObstacleLayer
from robot_agent.planning.occupancy import OccupancyGrid
from robot_agent.planning.zone_cells import ZoneCells
from shared.facility import load_facility

DT = 0.05


def _stack(facility, seed: int = 0) -> Navigator:
    static = OccupancyGrid.from_polygons(*facility.bounds, facility.obstacle_footprints(), 0.1)
    return Navigator(ObstacleLayer(static, 0.45), MPPI(MPPIConfig(seed=seed, model_dt=DT)))


def _drive(nav: Navigator, pose: np.ndarray, goal: tuple[float, float], steps: int,
           clearance_floor: list[float]) -> np.ndarray:
    """Closed loop on the ideal omnidirectional model; records the smallest clearance."""
    nav.set_goal(goal, tuple(pose[:2]))
    v = (0.0, 0.0, 0.0)
    dist = nav.layer.static.distance_field()
    for _ in range(steps):
        if math.hypot(goal[0] - pose[0], goal[1] - pose[1]) < 0.5:
            break
        v = nav.step(tuple(pose), v) or (0.0, 0.0, 0.0)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        pose = pose + DT * np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])
        r, col = nav.layer.static.world_to_cell(pose[0], pose[1])
        clearance_floor.append(float(dist[r, col]))
    return pose


@pytest.mark.slow
def test_reaches_checkpoints_through_doors_without_touching_anything() -> None:
    facility = load_facility("default")
    nav = _stack(facility)
    pose = np.array([*facility.docks[0].position, 0.0])
    clearances: list[float] = []
    # Dock bay -> chemical storage (through its south door) -> electrical room (west door).
    for cp in ("cp_chem_tanks", "cp_elec"):
        goal = facility.checkpoint(cp).position
        pose = _drive(nav, pose, goal, 1500, clearances)
        assert math.hypot(goal[0] - pose[0], goal[1] - pose[1]) < 0.5, cp
    assert min(clearances) > 0.3 - 0.1  # body radius, less one cell of grid discretisation


def test_sensed_obstacle_blocks_and_then_frees_the_route() -> None:
    facility = load_facility("default")
    nav = _stack(facility)
    start, goal = (20.0, 22.0), (30.0, 22.0)
    nav.set_goal(goal, start)
    assert nav.step((*start, 0.0), (0.0, 0.0, 0.0)) is not None
    straight = nav.path_xy.copy()
    assert np.abs(straight[:, 1] - 22.0).max() < 0.2  # open floor: a straight line
    # A 1 m wide obstacle the map lacks appears across the line.
    ys = np.linspace(21.5, 22.5, 11)
    points = np.stack([np.full_like(ys, 25.0), ys], axis=1)
    changed = nav.layer.update(points, stamp=1.0)
    assert changed and all(changed.values())
    nav.map_changed(changed)
    nav.step((*start, 0.0), (0.0, 0.0, 0.0))
    detour = nav.path_xy
    assert np.abs(detour[:, 1] - 22.0).max() > 0.8
    # Not seen again for longer than the layer's memory: the cells are freed, the line returns.
    changed = nav.layer.update(np.zeros((0, 2)), stamp=10.0)
    assert changed and not any(changed.values())
    nav.map_changed(changed)
    nav.step((*start, 0.0), (0.0, 0.0, 0.0))
    assert np.abs(nav.path_xy[:, 1] - 22.0).max() < 0.2


def test_returns_near_mapped_walls_are_not_new_obstacles() -> None:
    facility = load_facility("default")
    nav = _stack(facility)
    wall_points = np.stack([np.full(20, 44.0), np.linspace(0.5, 4.5, 20)], axis=1)  # elec_west_a
    assert nav.layer.update(wall_points, stamp=0.0) == {}


def test_a_zone_closed_and_reopened_is_routed_round_and_then_through_again() -> None:
    # The production floor is 88,000 cells: the navigator searches afresh instead of repairing.
    facility = load_facility("default")
    nav = _stack(facility)
    zones = ZoneCells(nav.layer.static)
    start, goal = (46.0, 15.0), (5.0, 28.5)  # the dock bay to the pipe rack aisle's west end
    nav.set_goal(goal, start)
    nav.step((*start, 0.0), (0.0, 0.0, 0.0))
    open_route = nav.path_xy.copy()
    floor = [z for z in facility.zones if z.id == "production_floor"]
    assert any(floor[0].contains(x, y) for x, y in open_route)  # the short way crosses the floor
    changed = nav.layer.keep_out(zones.cells(floor))
    assert len(changed) >= FRESH_SEARCH_CELLS
    nav.map_changed(changed)
    nav.step((*start, 0.0), (0.0, 0.0, 0.0))
    closed_route = nav.path_xy.copy()
    cells = [nav.layer.static.world_to_cell(x, y) for x, y in closed_route[:-1]]
    assert cells and not any(nav.layer.inflated[c] for c in cells)  # round the floor, not across
    fresh = DStarLite(nav.layer.inflated, nav.layer.static.world_to_cell(*start),
                      nav.layer.static.world_to_cell(*goal), nav.layer.static.resolution)
    assert len(fresh.path()) == len(closed_route)
    nav.map_changed(nav.layer.keep_out(None))
    nav.step((*start, 0.0), (0.0, 0.0, 0.0))
    assert np.allclose(nav.path_xy, open_route)
