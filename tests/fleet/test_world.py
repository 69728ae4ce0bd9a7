"""The MuJoCo plant built from a facility: geometry, robots, index and collision bits."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from fleet.world import MAX_ROBOTS, WORLD_BIT, build_world, spawn_poses, triangulate
from shared.facility import load_facility, parse_facility
from shared.g1 import G1_BODY_RADIUS, G1_JOINT_NAMES
from tests.fleet.rooms import WALLED_ROOM

ROOM = WALLED_ROOM + """\
zones:
  - {id: ell, kind: restricted, polygon: [[6, 0], [10, 0], [10, 3], [8, 3], [8, 1.5], [6, 1.5]]}
checkpoints:
  - {id: cp, position: [5, 3]}
docks:
  - {id: d1, position: [2, 3]}
"""


@pytest.fixture(scope="module")
def plant():
    return build_world(load_facility("default"), ["g1_0", "g1_1", "g1_2"])


def _geom(model: mujoco.MjModel, name: str) -> int:
    gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
    assert gid >= 0, name
    return gid


def test_default_plant_compiles_with_three_robots_at_the_docks(plant) -> None:
    facility = load_facility("default")
    m = plant.model
    assert [r.robot_id for r in plant.index.robots] == ["g1_0", "g1_1", "g1_2"]
    d = mujoco.MjData(m)
    for robot, dock in zip(plant.index.robots, facility.docks):
        assert robot.spawn[:2] == dock.position
        # The free joint's qpos is the pelvis pose in the facility frame.
        np.testing.assert_allclose(d.qpos[robot.free_qpos: robot.free_qpos + 2], dock.position)
        yaw = robot.spawn[2]
        np.testing.assert_allclose(d.qpos[robot.free_qpos + 3: robot.free_qpos + 7],
                                   [math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)], atol=1e-9)
        assert m.jnt_type[m.jnt_qposadr.tolist().index(robot.free_qpos)] == mujoco.mjtJoint.mjJNT_FREE
        assert len(robot.joint_qpos) == len(G1_JOINT_NAMES) and (robot.joint_qpos >= 0).all()
        names = [m.joint(int(np.flatnonzero(m.jnt_qposadr == a)[0])).name for a in robot.joint_qpos]
        assert names == [f"{robot.robot_id}/{n}" for n in G1_JOINT_NAMES]
        assert m.camera(robot.camera_id).name == f"{robot.robot_id}/head_camera"
        pelvis = m.jnt_bodyid[m.jnt_qposadr.tolist().index(robot.free_qpos)]
        assert set(m.body_rootid[m.geom_bodyid[robot.geom_ids]]) == {pelvis}
    all_robot_geoms = np.concatenate([r.geom_ids for r in plant.index.robots])
    assert len(set(all_robot_geoms)) == len(all_robot_geoms)


def test_obstacles_are_walls_equipment_pipes_and_valves_not_floor_or_decals(plant) -> None:
    facility = load_facility("default")
    m, obstacles = plant.model, set(plant.index.obstacle_geom_ids.tolist())
    for w in facility.walls:
        assert _geom(m, f"wall/{w.id}") in obstacles
    for e in facility.equipment:
        assert _geom(m, f"equipment/{e.id}") in obstacles
    for p in facility.pipes:
        assert _geom(m, f"pipe/{p.id}/0") in obstacles
    valve_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"valve/{facility.pipes[0].valves[0].id}")
    assert set(np.flatnonzero(m.geom_bodyid == valve_body)) <= obstacles
    assert plant.index.floor_geom_id not in obstacles
    decals = [f"zone/{z.id}" for z in facility.zones] + [f"checkpoint/{c.id}" for c in facility.checkpoints]
    for name in decals:
        g = _geom(m, name)
        assert g not in obstacles and m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0
    for g in obstacles:
        assert m.geom_contype[g] == WORLD_BIT and m.geom_conaffinity[g] == WORLD_BIT


def test_elevated_equipment_and_pipes_sit_at_their_height(plant) -> None:
    facility = load_facility("default")
    d = mujoco.MjData(plant.model)
    mujoco.mj_kinematics(plant.model, d)
    beam = next(e for e in facility.equipment if e.elevation > 0)
    assert d.geom_xpos[_geom(plant.model, f"equipment/{beam.id}")][2] == pytest.approx(
        beam.elevation + beam.size[2] / 2)
    pipe = facility.pipes[0]
    assert d.geom_xpos[_geom(plant.model, f"pipe/{pipe.id}/0")][2] == pytest.approx(pipe.height)


def test_robots_collide_with_the_world_and_each_other_but_not_themselves(plant) -> None:
    m = plant.model
    a, b = plant.index.robots[0].geom_ids, plant.index.robots[1].geom_ids

    def collide(g1: int, g2: int) -> bool:
        return bool(m.geom_contype[g1] & m.geom_conaffinity[g2]
                    or m.geom_contype[g2] & m.geom_conaffinity[g1])

    wall = plant.index.obstacle_geom_ids[0]
    assert all(collide(g, wall) for g in a)
    assert all(collide(g, plant.index.floor_geom_id) for g in a)
    assert all(collide(g, h) for g in a for h in b)
    assert not any(collide(g, h) for g in a for h in a)


def test_extra_robots_stand_on_free_floor_near_the_docks() -> None:
    facility = load_facility("default")
    poses = spawn_poses(facility, len(facility.docks) + 4)
    xy = np.array([p[:2] for p in poses])
    gaps = np.linalg.norm(xy[:, None] - xy[None], axis=2) + np.eye(len(xy)) * 1e9
    assert gaps.min() >= 2 * G1_BODY_RADIUS
    assert all(facility.bounds[0] < x < facility.bounds[2] and facility.bounds[1] < y < facility.bounds[3]
               for x, y in xy)


def test_bad_robot_sets_are_refused() -> None:
    facility = parse_facility(ROOM)
    with pytest.raises(ValueError, match="at most"):
        build_world(facility, [f"r{i}" for i in range(MAX_ROBOTS + 1)])
    with pytest.raises(ValueError, match="unique"):
        build_world(facility, ["a", "a"])
    no_docks = parse_facility(ROOM.split("docks:")[0])
    with pytest.raises(ValueError, match="no docks"):
        build_world(no_docks, ["a"])


def test_non_convex_zone_is_triangulated_exactly() -> None:
    ell = np.array([[6, 0], [10, 0], [10, 3], [8, 3], [8, 1.5], [6, 1.5]], dtype=float)
    tris = triangulate(ell)
    assert len(tris) == len(ell) - 2
    def area2(a: int, b: int, c: int) -> float:
        (x1, y1), (x2, y2) = ell[b] - ell[a], ell[c] - ell[a]
        return abs(x1 * y2 - x2 * y1)

    area = sum(area2(*t) for t in tris) / 2
    assert area == pytest.approx(4 * 3 - 2 * 1.5)
    world = build_world(parse_facility(ROOM), ["g1_0"])
    assert mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_MESH, "zone/ell") >= 0
