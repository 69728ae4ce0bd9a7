"""The kinematic locomotion backend: limits, walls, other robots, turning and the gait."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from fleet.locomotion import KinematicLocomotion, make_locomotion
from fleet.world import World, build_world
from shared.facility import load_facility, parse_facility
from shared.g1 import (
    G1_DEFAULT_JOINT_POS,
    G1_MAX_FORWARD_SPEED,
    G1_MAX_LINEAR_ACCEL,
    G1_MAX_YAW_ACCEL,
    G1_STANDING_HEIGHT,
)
from tests.fleet.rooms import WALLED_ROOM

DT = 0.05

# A 10 m x 6 m room: robots at the docks face the centre (east, yaw 0) or each other.
ROOM = WALLED_ROOM + """\
equipment:
  - {id: box, kind: machine, center: [5, 5.2], size: [1, 1, 1]}
checkpoints:
  - {id: cp, position: [5, 3]}
docks:
  - {id: d1, position: [2, 3]}
  - {id: d2, position: [8, 3]}
"""
EAST_WALL_FACE = 10 - 0.1


def _setup(robots: int = 1) -> tuple[World, mujoco.MjData, KinematicLocomotion]:
    world = build_world(parse_facility(ROOM), [f"g1_{i}" for i in range(robots)])
    data = mujoco.MjData(world.model)
    loc = make_locomotion("kinematic", world, data, rng=np.random.default_rng(0))
    assert isinstance(loc, KinematicLocomotion)
    return world, data, loc


def _penetration(world: World, data: mujoco.MjData) -> float:
    """Deepest contact between a robot and an obstacle or another robot (m, >= 0)."""
    mujoco.mj_kinematics(world.model, data)
    mujoco.mj_collision(world.model, data)
    robot_geoms = {int(g): r.robot_id for r in world.index.robots for g in r.geom_ids}
    obstacles = set(world.index.obstacle_geom_ids.tolist())
    deepest = 0.0
    for c in data.contact[: data.ncon]:
        a, b = (int(g) for g in c.geom)
        owners = {robot_geoms.get(a), robot_geoms.get(b)} - {None}
        robot_on_obstacle = bool(owners) and (a in obstacles or b in obstacles)
        if robot_on_obstacle or len(owners) == 2:
            deepest = max(deepest, -float(c.dist))
    return deepest


def test_forward_speed_and_acceleration_are_limited() -> None:
    _, _, loc = _setup()
    loc.command("g1_0", 5.0, 0.0, 0.0)  # beyond the G1's top speed
    speeds = []
    for _ in range(60):
        loc.step(DT)
        speeds.append(loc.state("g1_0").vx)
        if loc.state("g1_0").x > EAST_WALL_FACE - 2.5:
            break
    dv = np.diff([0.0, *speeds])
    assert dv.max() <= G1_MAX_LINEAR_ACCEL * DT + 1e-9
    assert max(speeds) == pytest.approx(G1_MAX_FORWARD_SPEED)
    assert speeds[0] == pytest.approx(G1_MAX_LINEAR_ACCEL * DT)
    s = loc.state("g1_0")
    assert s.z == G1_STANDING_HEIGHT and s.y == pytest.approx(3.0) and s.yaw == pytest.approx(0.0)
    # Distance is the integral of the (ramping) speed.
    assert loc.distance("g1_0") == pytest.approx(sum(speeds) * DT, rel=1e-6)
    assert loc.collisions("g1_0") == 0


def test_driving_into_a_wall_stops_the_robot_without_penetrating() -> None:
    world, data, loc = _setup()
    loc.command("g1_0", 1.0, 0.0, 0.0)
    xs = []
    for _ in range(240):  # 12 s: far more than the 8 m to the wall
        loc.step(DT)
        xs.append(loc.state("g1_0").x)
        assert _penetration(world, data) <= 1e-4
    assert loc.collisions("g1_0") > 0
    assert max(xs) < EAST_WALL_FACE
    assert xs[-1] > EAST_WALL_FACE - 1.0  # it got there and stands at the wall
    # Each collision zeroes the velocity, so pushing on only creeps at the acceleration limit.
    assert loc.state("g1_0").vx <= 2 * G1_MAX_LINEAR_ACCEL * DT
    # The probe does see penetration: 20 cm further on, the robot would be in the wall.
    data.qpos[world.index.robots[0].free_qpos] += 0.2
    assert _penetration(world, data) > 0.01


def test_robots_walking_into_each_other_stop_and_both_count_it() -> None:
    world, data, loc = _setup(robots=2)
    assert loc.state("g1_1").yaw == pytest.approx(math.pi, abs=1e-9) or \
        loc.state("g1_1").yaw == pytest.approx(-math.pi, abs=1e-9)
    for rid in ("g1_0", "g1_1"):
        loc.command(rid, 0.8, 0.0, 0.0)
    for _ in range(160):
        loc.step(DT)
        assert _penetration(world, data) <= 1e-4
    a, b = loc.state("g1_0"), loc.state("g1_1")
    assert 0.2 < b.x - a.x < 1.5
    assert loc.collisions("g1_0") > 0 and loc.collisions("g1_1") > 0


def test_turning_follows_the_yaw_rate_within_its_acceleration_limit() -> None:
    _, _, loc = _setup()
    loc.command("g1_0", 0.0, 0.0, 1.0)
    for _ in range(40):  # 2 s
        loc.step(DT)
    ramp = 1.0 / G1_MAX_YAW_ACCEL
    # Yaw rate ramps linearly to 1 rad/s, then holds: 2 s minus the half ramp lost.
    assert loc.state("g1_0").yaw == pytest.approx(2.0 - ramp / 2, abs=0.03)
    assert loc.state("g1_0").wz == pytest.approx(1.0)
    s = loc.state("g1_0")
    assert (s.x, s.y) == pytest.approx((2.0, 3.0))


def test_lateral_motion_is_in_the_body_frame() -> None:
    _, _, loc = _setup()
    loc.command("g1_0", 0.0, 0.5, 0.0)  # leftwards while facing east: north
    for _ in range(20):
        loc.step(DT)
    s = loc.state("g1_0")
    assert s.y > 3.2 and s.x == pytest.approx(2.0)


def test_legs_swing_while_walking_and_stand_still_when_stopped() -> None:
    world, data, loc = _setup()
    robot = world.index.robots[0]
    np.testing.assert_allclose(data.qpos[robot.joint_qpos], G1_DEFAULT_JOINT_POS)
    loc.command("g1_0", 1.0, 0.0, 0.0)
    knees = []
    for _ in range(20):
        loc.step(DT)
        knees.append(data.qpos[robot.joint_qpos[3]])
        z = data.qpos[robot.free_qpos + 2]
        assert z == G1_STANDING_HEIGHT
    assert np.ptp(knees) > 0.2
    loc.command("g1_0", 0.0, 0.0, 0.0)
    for _ in range(40):
        loc.step(DT)
    np.testing.assert_allclose(data.qpos[robot.joint_qpos], G1_DEFAULT_JOINT_POS)


def test_unknown_backend_is_refused() -> None:
    world = build_world(parse_facility(ROOM), ["g1_0"])
    with pytest.raises(ValueError, match="unknown locomotion backend"):
        make_locomotion("hovercraft", world, mujoco.MjData(world.model))


def test_more_robots_than_docks_all_spawn_on_free_floor() -> None:
    facility = load_facility("default")
    ids = [f"g1_{i}" for i in range(len(facility.docks) + 3)]
    world = build_world(facility, ids)
    loc = make_locomotion("kinematic", world, mujoco.MjData(world.model))  # raises if any overlap
    for rid in ids:
        loc.command(rid, 0.3, 0.0, 0.0)
    loc.step(DT)
    assert len({(round(loc.state(r).x, 3), round(loc.state(r).y, 3)) for r in ids}) == len(ids)
