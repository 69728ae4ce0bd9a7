"""LidarPeople: person-sized returns the plant's map does not explain, in scans the simulator casts."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from fleet.hazards.manager import Hazards
from fleet.hazards.people import PersonSpec
from fleet.lidar import Lidar, LidarConfig
from fleet.scenarios import intruder_appearance
from fleet.world import build_world
from robot_agent.perception.lidar_people import LidarPeople, LidarScanError
from robot_agent.planning.occupancy import OccupancyGrid
from shared.facility import load_facility
from shared.messages import LidarScan

FACILITY = load_facility("default")


@pytest.fixture(scope="module")
def plant() -> tuple[mujoco.MjModel, mujoco.MjData, Hazards, Lidar, LidarPeople]:
    world = build_world(FACILITY, ["g1_0"])
    data = mujoco.MjData(world.model)
    hazards = Hazards(world)  # no scenario: nobody on the floor until a test places them
    hazards.update(data, 0.0)
    mujoco.mj_kinematics(world.model, data)
    static = OccupancyGrid.from_polygons(*FACILITY.bounds, FACILITY.obstacle_footprints(), 0.1)
    return world.model, data, hazards, Lidar(world.model, LidarConfig(), np.random.default_rng(0)), LidarPeople(static)


def _free(static: OccupancyGrid, x: float, y: float) -> bool:
    return not static.data[static.world_to_cell(x, y)]


def test_the_empty_plant_holds_no_person_from_anywhere(plant) -> None:
    model, data, _, lidar, people = plant
    rng = np.random.default_rng(3)
    static = OccupancyGrid.from_polygons(*FACILITY.bounds, FACILITY.obstacle_footprints(), 0.1)
    scans = 0
    while scans < 150:
        x, y = rng.uniform(1, 59), rng.uniform(1, 39)
        if _free(static, x, y):
            scans += 1
            assert people.find(lidar.scan(data, "g1_0", x, y, rng.uniform(-3, 3), 1.0)) == [], (x, y)


def test_a_person_on_the_floor_is_found_where_they_stand_and_a_wall_hides_them(plant) -> None:
    model, data, hazards, lidar, people = plant
    spec = PersonSpec("intruder_t", "unknown", None, intruder_appearance(np.random.default_rng(0)), authorized=False)
    hazards.add_standing_person(spec, 30.0, 28.5, 0.0)  # the pipe rack aisle
    hazards.update(data, 0.0)
    mujoco.mj_kinematics(model, data)
    try:
        for x, y in [(20.0, 28.5), (38.0, 29.0), (30.0, 23.5)]:  # west, east, south of them
            found = people.find(lidar.scan(data, "g1_0", x, y, 0.3, 1.0))
            assert len(found) == 1 and math.dist(found[0], (30.0, 28.5)) < 0.4, (x, y, found)
        assert people.find(lidar.scan(data, "g1_0", 36.0, 36.0, 0.0, 1.0)) == []  # inside the quality lab
    finally:
        hazards.remove_person("intruder_t")
        hazards.update(data, 0.0)
        mujoco.mj_kinematics(model, data)


def test_the_same_seed_casts_the_same_noise() -> None:
    world = build_world(FACILITY, ["g1_0"])
    data = mujoco.MjData(world.model)
    mujoco.mj_kinematics(world.model, data)
    a, b = (Lidar(world.model, LidarConfig(), np.random.default_rng(7)) for _ in range(2))
    assert a.scan(data, "g1_0", 10.0, 21.0, 0.0, 0.0) == b.scan(data, "g1_0", 10.0, 21.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="beams"):
        LidarConfig(beams=4)


def test_a_scan_short_of_360_degrees_is_refused(plant) -> None:
    *_, people = plant
    bad = LidarScan(robot_id="g1_0", stamp=0.0, origin=(1.0, 1.0, 1.35), yaw=0.0, angle_min=-math.pi,
                    angle_increment=0.01, range_max=20.0, ranges_mm=b"\x10\x27" * 100)
    with pytest.raises(LidarScanError, match="360"):
        people.find(bad)
