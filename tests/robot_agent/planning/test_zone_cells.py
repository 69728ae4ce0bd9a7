"""ZoneCells: facility zones rasterized onto the planning grid."""

from __future__ import annotations

from robot_agent.planning.occupancy import OccupancyGrid
from robot_agent.planning.zone_cells import ZoneCells
from shared.facility import load_facility

FACILITY = load_facility("default")


def test_zone_cells_and_the_margin_outside_them() -> None:
    grid = OccupancyGrid.from_polygons(*FACILITY.bounds, FACILITY.obstacle_footprints(), 0.1)
    zones = ZoneCells(grid)
    floor = next(z for z in FACILITY.zones if z.id == "production_floor")
    inside, outside = zones.cells([floor]), zones.outside([floor], 1.0)
    assert inside[grid.world_to_cell(27.0, 12.5)] and not inside[grid.world_to_cell(50.0, 20.0)]
    assert not outside[grid.world_to_cell(20.0, 25.5)] and outside[grid.world_to_cell(20.0, 26.5)]
    assert zones.outside([], 1.0).all()
