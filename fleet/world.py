"""The MuJoCo plant: a facility's floor, walls, equipment, pipes and decals, plus N G1 robots.

`build_world(facility, robot_ids)` turns a `shared.facility.Facility` into a compiled
`mujoco.MjModel` and a `WorldIndex` that tells the locomotion and sensor code where each
robot's state lives (qpos addresses, geoms, head camera) and which geoms are obstacles.

Collision bits (contype / conaffinity). MuJoCo collides geoms a and b when
`(contype_a & conaffinity_b) or (contype_b & conaffinity_a)`:
  - static world geoms (floor, walls, equipment, pipes, valves): contype = conaffinity = 1;
  - robot i's collidable geoms: contype = bit i+1, conaffinity = 1 | every other robot's bit;
  - decals (zones, checkpoints): 0 / 0.
So a robot touches the world and the other robots but never itself, which lets the kinematic
backend detect robot-robot penetration from MuJoCo's contacts alone. That caps a world at
MAX_ROBOTS robots (one contype bit each).
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import numpy.typing as npt

from fleet.hazards.pipes import pipe_segments
from fleet.hazards.render import add_hazard_bodies
from fleet.robot_model import attach_g1, find_root_body, load_g1_spec
from shared.facility import Equipment, Facility, Pipe, Zone
from shared.g1 import G1_BODY_RADIUS, G1_FREE_JOINT_NAME, G1_JOINT_NAMES

WORLD_BIT = 1
MAX_ROBOTS = 30
"""Robot i gets contype bit i+1; bits above 30 would reach the sign bit of MuJoCo's int."""

HEAD_CAMERA = "head_camera"
"""Name of the head camera inside a robot model (added at a default mount if missing)."""
THERMAL_CAMERA = "thermal_camera"
"""The radiometric camera, added to every robot model above the head camera."""
THERMAL_PITCH_DEG = 10.0
"""The thermal camera looks this far above the horizon: pipe racks run overhead (3-4 m); with
the Lepton's 43 deg vertical field it sees a rack at 3.4 m from 3.4 m away on, and a flame
half a metre tall 4 m ahead."""

NEAR_CLIP = 0.02
"""Metres; MuJoCo's default (1 % of the model extent) would clip walls a robot stands at."""
FAR_CLIP = 200.0
"""Metres; beyond any plant we model, kept small for depth-buffer precision."""

_WALL_RGBA = (0.62, 0.62, 0.60, 1.0)
_CHECKPOINT_RGBA = (0.1, 0.8, 0.9, 0.8)
_VALVE_RGBA = (0.8, 0.1, 0.1, 1.0)
_PIPE_RGBA = {
    "thermal_oil": (0.55, 0.30, 0.10, 1.0),
    "steam": (0.85, 0.85, 0.85, 1.0),
    "compressed_air": (0.20, 0.45, 0.85, 1.0),
    "water": (0.15, 0.65, 0.35, 1.0),
    "chemical": (0.90, 0.80, 0.10, 1.0),
}
_ZONE_RGBA = {
    "production": (0.5, 0.6, 0.7, 0.25),
    "chemical_storage": (0.95, 0.85, 0.1, 0.3),
    "electrical": (1.0, 0.5, 0.0, 0.3),
    "restricted": (0.9, 0.1, 0.1, 0.3),
    "dock": (0.2, 0.8, 0.3, 0.3),
    "office": (0.3, 0.4, 0.9, 0.3),
}
_DECAL_THICKNESS = 0.002
_SPAWN_CLEARANCE = 0.15
"""Metres of free floor kept around a robot's body radius when placing extra robots."""


@dataclass(frozen=True)
class RobotIndex:
    """Where one robot lives in the compiled model.

    Attributes:
        robot_id: the robot's id, also its name prefix without the trailing "/".
        free_qpos: qpos address of the free joint: x, y, z (m), then quaternion w, x, y, z,
            all in the facility frame (the robot's frame is attached at the world origin's
            orientation, so qpos is the pelvis pose directly).
        free_dof: qvel address of the free joint (linear then angular velocity).
        joint_qpos: (29,) qpos address of each joint in G1_JOINT_NAMES order, -1 where the
            model lacks that joint (a user's 23-DoF G1, say).
        geom_ids: every geom of the robot.
        camera_id: the head camera.
        thermal_camera_id: the thermal camera.
        spawn: (x, y, yaw) spawn pose, metres and radians.
    """

    robot_id: str
    free_qpos: int
    free_dof: int
    joint_qpos: npt.NDArray[np.int64]
    geom_ids: npt.NDArray[np.int64]
    camera_id: int
    thermal_camera_id: int
    spawn: tuple[float, float, float]


@dataclass(frozen=True)
class WorldIndex:
    """Ids in the compiled model that the simulator needs.

    Attributes:
        robots: one entry per robot, in the order of `build_world`'s robot_ids.
        obstacle_geom_ids: static geoms a robot must not penetrate (everything but the floor
            and the decals).
        floor_geom_id: the floor plane.
    """

    robots: tuple[RobotIndex, ...]
    obstacle_geom_ids: npt.NDArray[np.int64]
    floor_geom_id: int

    def robot(self, robot_id: str) -> RobotIndex:
        """The entry of `robot_id`; KeyError if there is none."""
        for r in self.robots:
            if r.robot_id == robot_id:
                return r
        raise KeyError(robot_id)


@dataclass(frozen=True)
class World:
    """A compiled plant with its robots.

    Attributes:
        model: the compiled model.
        index: where robots and obstacles are in it.
        facility: the facility it was built from.
    """

    model: mujoco.MjModel
    index: WorldIndex
    facility: Facility


def build_world(
    facility: Facility,
    robot_ids: Sequence[str],
    g1_model: str | Path | None = None,
) -> World:
    """Build and compile the plant with one G1 per id.

    Robots stand at the facility's docks in order, facing the plant's centre; robots beyond
    the number of docks stand on free floor next to the docks.

    Args:
        facility: the plant.
        robot_ids: robot ids, each becoming the name prefix "{id}/".
        g1_model: a G1 MJCF file; None uses the project's model (fleet/assets/g1.xml).

    Returns:
        The compiled world.

    Raises:
        ValueError: for duplicate ids, more than MAX_ROBOTS robots, no free floor for a
            robot, or a G1 model that cannot be loaded.
    """
    if len(set(robot_ids)) != len(robot_ids):
        raise ValueError(f"robot ids must be unique, got {list(robot_ids)}")
    if len(robot_ids) > MAX_ROBOTS:
        raise ValueError(f"at most {MAX_ROBOTS} robots fit one world, got {len(robot_ids)}")
    spawns = spawn_poses(facility, len(robot_ids))
    spec = mujoco.MjSpec()
    spec.modelname = f"plant_{facility.name}"
    _add_visual_settings(spec)
    _add_floor(spec, facility)
    _add_walls(spec, facility)
    for e in facility.equipment:
        _add_equipment(spec, e)
    for p in facility.pipes:
        _add_pipe(spec, p)
    for i, z in enumerate(facility.zones):
        _add_zone(spec, z, i)
    _add_checkpoints(spec, facility)
    _add_lights(spec, facility)
    add_hazard_bodies(spec)  # fire, smoke and people pools (fleet/hazards/render.py)

    robot_spec = load_g1_spec(g1_model)
    _ensure_head_camera(robot_spec)
    _add_thermal_camera(robot_spec)
    for rid, (x, y, yaw) in zip(robot_ids, spawns):
        attach_g1(spec, robot_spec, f"{rid}/", (x, y), yaw)
    _assign_robot_collision_bits(spec, robot_ids)
    model = spec.compile()
    model.vis.map.znear = NEAR_CLIP / model.stat.extent
    model.vis.map.zfar = FAR_CLIP / model.stat.extent
    return World(model, _index(model, robot_ids, spawns), facility)


# ---------------------------------------------------------------- spawn poses


def spawn_poses(facility: Facility, count: int) -> list[tuple[float, float, float]]:
    """(x, y, yaw) for `count` robots: docks first, then free floor in rings around them.

    Raises:
        ValueError: if the facility has no docks, or no free floor is left near them.
    """
    if count and not facility.docks:
        raise ValueError(f"facility {facility.name!r} has no docks to spawn robots at")
    xmin, ymin, xmax, ymax = facility.bounds
    centre = ((xmin + xmax) / 2, (ymin + ymax) / 2)
    obstacles = facility.obstacle_footprints()
    placed: list[tuple[float, float]] = [d.position for d in facility.docks[:count]]
    need = 2 * G1_BODY_RADIUS + _SPAWN_CLEARANCE
    ring_step = need
    for dock in _cycle_docks(facility, count - len(placed)):
        spot = _free_spot_near(dock, placed, obstacles, facility.bounds, need, ring_step)
        if spot is None:
            raise ValueError(f"no free floor near dock {dock!r} for another robot")
        placed.append(spot)
    return [(x, y, math.atan2(centre[1] - y, centre[0] - x)) for x, y in placed]


def _cycle_docks(facility: Facility, n: int) -> list[tuple[float, float]]:
    return [facility.docks[i % len(facility.docks)].position for i in range(max(n, 0))]


def _free_spot_near(
    dock: tuple[float, float],
    placed: list[tuple[float, float]],
    obstacles: list[npt.NDArray[np.float64]],
    bounds: tuple[float, float, float, float],
    need: float,
    ring_step: float,
) -> tuple[float, float] | None:
    for ring in range(1, 8):
        r = ring * ring_step
        n = max(6, int(2 * math.pi * r / ring_step))
        for k in range(n):
            a = 2 * math.pi * k / n
            p = (dock[0] + r * math.cos(a), dock[1] + r * math.sin(a))
            if not (bounds[0] + need <= p[0] <= bounds[2] - need
                    and bounds[1] + need <= p[1] <= bounds[3] - need):
                continue
            if any(math.dist(p, q) < need for q in placed):
                continue
            if all(_distance_to_polygon(p, poly) >= need / 2 + _SPAWN_CLEARANCE for poly in obstacles):
                return p
    return None


def _distance_to_polygon(p: tuple[float, float], poly: npt.NDArray[np.float64]) -> float:
    """Distance from a point to a polygon (0 inside)."""
    pt = np.asarray(p)
    a, b = poly, np.roll(poly, -1, axis=0)
    d = b - a
    t = np.clip(np.einsum("ij,ij->i", pt - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-12), 0, 1)
    edge = float(np.min(np.linalg.norm(pt - (a + t[:, None] * d), axis=1)))
    # Even-odd rule: a ray to +x crosses the outline an odd number of times from inside.
    crosses = ((a[:, 1] > p[1]) != (b[:, 1] > p[1])) & (
        p[0] < a[:, 0] + (p[1] - a[:, 1]) * d[:, 0] / np.where(d[:, 1] == 0, 1e-12, d[:, 1]))
    return 0.0 if np.count_nonzero(crosses) % 2 else edge


# ---------------------------------------------------------------- static plant


def _yaw_quat(yaw: float) -> list[float]:
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


def _static(geom: mujoco.MjsGeom) -> mujoco.MjsGeom:
    geom.contype = WORLD_BIT
    geom.conaffinity = WORLD_BIT
    return geom


def _decal(geom: mujoco.MjsGeom) -> mujoco.MjsGeom:
    geom.contype = 0
    geom.conaffinity = 0
    geom.group = 1  # so a viewer can hide decals
    return geom


def _add_visual_settings(spec: mujoco.MjSpec) -> None:
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.25, 0.25, 0.25]
    spec.visual.headlight.specular = [0.0, 0.0, 0.0]
    spec.visual.rgba.haze = [0.15, 0.17, 0.2, 1.0]


def _add_floor(spec: mujoco.MjSpec, facility: Facility) -> None:
    xmin, ymin, xmax, ymax = facility.bounds
    spec.add_texture(
        name="floor_grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, width=64, height=64,
        rgb1=[0.32, 0.33, 0.35], rgb2=[0.42, 0.43, 0.45],
        mark=mujoco.mjtMark.mjMARK_EDGE, markrgb=[0.6, 0.6, 0.55])
    mat = spec.add_material(name="floor_grid", texuniform=True, texrepeat=[0.5, 0.5], reflectance=0.0)
    # The checker texture holds 2x2 squares, so half a repeat per metre gives 1 m squares.
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "floor_grid"
    margin = 2.0
    _static(spec.worldbody.add_geom(
        name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, material="floor_grid",
        pos=[(xmin + xmax) / 2, (ymin + ymax) / 2, 0.0],
        size=[(xmax - xmin) / 2 + margin, (ymax - ymin) / 2 + margin, 0.1]))


def _add_walls(spec: mujoco.MjSpec, facility: Facility) -> None:
    for w in facility.walls:
        (x0, y0), (x1, y1) = w.start, w.end
        length = math.hypot(x1 - x0, y1 - y0)
        # Extend by half the thickness at both ends so that walls meeting at a corner close it,
        # matching the footprint the maps use only up to that overlap.
        _static(spec.worldbody.add_geom(
            name=f"wall/{w.id}", type=mujoco.mjtGeom.mjGEOM_BOX, rgba=list(_WALL_RGBA),
            pos=[(x0 + x1) / 2, (y0 + y1) / 2, w.height / 2],
            quat=_yaw_quat(math.atan2(y1 - y0, x1 - x0)),
            size=[length / 2 + w.thickness / 2, w.thickness / 2, w.height / 2]))


def kind_rgba(kind: str) -> tuple[float, float, float, float]:
    """A stable colour per equipment kind: hue from a hash of the name, so no kind is named here."""
    hue = (zlib.crc32(kind.encode()) % 360) / 360.0
    r, g, b = _hsv_to_rgb(hue, 0.55, 0.8)
    return (r, g, b, 1.0)


def _hsv_to_rgb(h: float, s: float, v: float) -> tuple[float, float, float]:
    i = int(h * 6) % 6
    f = h * 6 - int(h * 6)
    p, q, t = v * (1 - s), v * (1 - f * s), v * (1 - (1 - f) * s)
    return [(v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q)][i]


def _add_equipment(spec: mujoco.MjSpec, e: Equipment) -> None:
    length, width, height = e.size
    pos = [e.center[0], e.center[1], e.elevation + height / 2]
    if e.shape == "cylinder":
        geom = spec.worldbody.add_geom(
            type=mujoco.mjtGeom.mjGEOM_CYLINDER, pos=pos, size=[length / 2, height / 2, 0.0])
    else:
        geom = spec.worldbody.add_geom(
            type=mujoco.mjtGeom.mjGEOM_BOX, pos=pos, quat=_yaw_quat(e.yaw),
            size=[length / 2, width / 2, height / 2])
    geom.name = f"equipment/{e.id}"
    geom.rgba = list(kind_rgba(e.kind))
    _static(geom)


def _add_pipe(spec: mujoco.MjSpec, p: Pipe) -> None:
    rgba = list(_PIPE_RGBA[p.medium])
    # Short pieces (one centred on each valve) so each can carry its own temperature.
    for k, (a, b) in enumerate(pipe_segments(p)):
        _static(spec.worldbody.add_geom(
            name=f"pipe/{p.id}/{k}", type=mujoco.mjtGeom.mjGEOM_CAPSULE, rgba=rgba,
            fromto=[a[0], a[1], p.height, b[0], b[1], p.height], size=[p.diameter / 2, 0, 0]))
    for v in p.valves:
        body = spec.worldbody.add_body(name=f"valve/{v.id}", pos=[v.position[0], v.position[1], p.height])
        # Housing around the pipe, a stem and a hand wheel on top.
        _static(body.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[p.diameter * 0.9, 0, 0],
                              rgba=list(_VALVE_RGBA)))
        _static(body.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, rgba=[0.3, 0.3, 0.3, 1.0],
                              pos=[0, 0, p.diameter / 2 + 0.05], size=[0.015, 0.05, 0.0]))
        _static(body.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, rgba=list(_VALVE_RGBA),
                              pos=[0, 0, p.diameter / 2 + 0.1], size=[max(0.08, p.diameter), 0.012, 0.0]))


def _add_zone(spec: mujoco.MjSpec, zone: Zone, order: int) -> None:
    poly = np.asarray(zone.polygon, dtype=float)
    if _signed_area(poly) < 0:
        poly = poly[::-1]
    # Each zone sits a hair above the previous one so overlapping decals do not z-fight.
    z0 = 0.001 + order * 0.0005
    n = len(poly)
    verts = np.concatenate([np.c_[poly, np.full(n, z0)], np.c_[poly, np.full(n, z0 + _DECAL_THICKNESS)]])
    faces = []
    for a, b, c in triangulate(poly):
        faces += [n + a, n + b, n + c, a, c, b]  # top counter-clockwise, bottom reversed
    for i in range(n):
        j = (i + 1) % n
        faces += [i, j, n + j, i, n + j, n + i]
    spec.add_mesh(name=f"zone/{zone.id}", uservert=verts.ravel().tolist(), userface=faces,
                  inertia=mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL)
    _decal(spec.worldbody.add_geom(
        name=f"zone/{zone.id}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"zone/{zone.id}",
        rgba=list(_ZONE_RGBA[zone.kind]), mass=0.0))


def _add_checkpoints(spec: mujoco.MjSpec, facility: Facility) -> None:
    for c in facility.checkpoints:
        _decal(spec.worldbody.add_geom(
            name=f"checkpoint/{c.id}", type=mujoco.mjtGeom.mjGEOM_CYLINDER, rgba=list(_CHECKPOINT_RGBA),
            pos=[c.position[0], c.position[1], 0.006], size=[0.25, 0.003, 0.0]))


def _add_lights(spec: mujoco.MjSpec, facility: Facility) -> None:
    xmin, ymin, xmax, ymax = facility.bounds
    cx, cy = (xmin + xmax) / 2, (ymin + ymax) / 2
    # Two directional lights from different sides light every vertical face; no shadows,
    # which would double the software-rendering cost.
    for direction, diffuse in (([0.4, 0.3, -1.0], 0.55), ([-0.5, -0.2, -0.8], 0.3)):
        spec.worldbody.add_light(
            type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, pos=[cx, cy, 10.0], dir=direction,
            diffuse=[diffuse] * 3, specular=[0.05] * 3, castshadow=False)


def _signed_area(poly: npt.NDArray[np.float64]) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def triangulate(poly: npt.NDArray[np.float64]) -> list[tuple[int, int, int]]:
    """Ear-clipping triangulation of a simple counter-clockwise polygon, (K, 2) -> index triples."""
    remaining = list(range(len(poly)))
    triangles: list[tuple[int, int, int]] = []

    def cross(o: int, a: int, b: int) -> float:
        return float((poly[a, 0] - poly[o, 0]) * (poly[b, 1] - poly[o, 1])
                     - (poly[a, 1] - poly[o, 1]) * (poly[b, 0] - poly[o, 0]))

    def inside(p: int, a: int, b: int, c: int) -> bool:
        return cross(a, b, p) >= 0 and cross(b, c, p) >= 0 and cross(c, a, p) >= 0

    while len(remaining) > 3:
        for k in range(len(remaining)):
            a, b, c = remaining[k - 1], remaining[k], remaining[(k + 1) % len(remaining)]
            # An ear: a convex corner whose triangle holds no other vertex.
            if cross(a, b, c) > 1e-12 and not any(
                    inside(p, a, b, c) for p in remaining if p not in (a, b, c)):
                triangles.append((a, b, c))
                remaining.pop(k)
                break
        else:  # degenerate (collinear or self-touching) outline: fan the rest
            first = remaining[0]
            triangles += [(first, b, c) for b, c in zip(remaining[1:], remaining[2:])]
            return triangles
    triangles.append((remaining[0], remaining[1], remaining[2]))
    return triangles


# ---------------------------------------------------------------- robots


def _ensure_head_camera(robot: mujoco.MjSpec) -> None:
    """Give a user's G1 model a head camera if it lacks one (the D435 mount on the torso)."""
    if any(c.name == HEAD_CAMERA for c in robot.cameras):
        return
    _add_camera(robot, HEAD_CAMERA, 0.0, -15.0, 58.0)


def _add_thermal_camera(robot: mujoco.MjSpec) -> None:
    """The Lepton on the torso, 6 cm above the D435 mount, tilted up at the pipe racks."""
    if not any(c.name == THERMAL_CAMERA for c in robot.cameras):
        _add_camera(robot, THERMAL_CAMERA, 0.06, THERMAL_PITCH_DEG, 43.0)


def _add_camera(robot: mujoco.MjSpec, name: str, rise: float, pitch_deg: float, fovy: float) -> None:
    """A camera on the torso (the root body where there is none) looking along body +x,
    pitched `pitch_deg` up (negative: down), `rise` metres above the head-camera mount."""
    torso = robot.body("torso_link")
    if torso is not None:
        mount, pos = torso, [0.0576, 0.0175, 0.4299 + rise]
    else:
        mount, pos = find_root_body(robot), [0.06, 0.0, 0.45 + rise]
    cam = mount.add_camera(name=name, pos=pos, fovy=fovy)
    # x right, y up as MuJoCo cameras are; the camera looks along -z.
    s, c = math.sin(math.radians(-pitch_deg)), math.cos(math.radians(-pitch_deg))
    cam.alt.type = mujoco.mjtOrientation.mjORIENTATION_XYAXES
    cam.alt.xyaxes = [0, -1, 0, s, 0, c]


def _robot_geoms(spec: mujoco.MjSpec, robot_id: str) -> list[mujoco.MjsGeom]:
    root = _robot_root(spec, robot_id)
    return list(root.find_all(mujoco.mjtObj.mjOBJ_GEOM))


def _robot_root(spec: mujoco.MjSpec, robot_id: str) -> mujoco.MjsBody:
    prefix = f"{robot_id}/"
    for body in spec.worldbody.bodies:
        if body.name.startswith(prefix):
            return body
    raise ValueError(f"robot {robot_id!r} was not attached")


def _assign_robot_collision_bits(spec: mujoco.MjSpec, robot_ids: Sequence[str]) -> None:
    bits = [1 << (i + 1) for i in range(len(robot_ids))]
    everyone = sum(bits)
    for rid, bit in zip(robot_ids, bits):
        for geom in _robot_geoms(spec, rid):
            if geom.contype or geom.conaffinity:  # visual-only geoms stay out of collisions
                geom.contype = bit
                geom.conaffinity = WORLD_BIT | (everyone & ~bit)


def _index(model: mujoco.MjModel, robot_ids: Sequence[str],
           spawns: list[tuple[float, float, float]]) -> WorldIndex:
    robots = []
    body_root = model.body_rootid
    for rid, spawn in zip(robot_ids, spawns):
        free = model.joint(f"{rid}/{G1_FREE_JOINT_NAME}")
        if model.jnt_type[free.id] != mujoco.mjtJoint.mjJNT_FREE:
            raise ValueError(f"{rid}: {G1_FREE_JOINT_NAME} is not a free joint")
        joint_qpos = np.full(len(G1_JOINT_NAMES), -1, dtype=np.int64)
        for k, name in enumerate(G1_JOINT_NAMES):
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{rid}/{name}")
            if jid >= 0:
                joint_qpos[k] = model.jnt_qposadr[jid]
        root = model.jnt_bodyid[free.id]
        robots.append(RobotIndex(
            robot_id=rid,
            free_qpos=int(model.jnt_qposadr[free.id]),
            free_dof=int(model.jnt_dofadr[free.id]),
            joint_qpos=joint_qpos,
            geom_ids=np.flatnonzero(body_root[model.geom_bodyid] == root),
            camera_id=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, f"{rid}/{HEAD_CAMERA}"),
            thermal_camera_id=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, f"{rid}/{THERMAL_CAMERA}"),
            spawn=spawn,
        ))
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    static = np.ones(model.ngeom, dtype=bool)
    for r in robots:
        static[r.geom_ids] = False
    static[floor] = False
    collidable = (model.geom_contype != 0) | (model.geom_conaffinity != 0)
    return WorldIndex(tuple(robots), np.flatnonzero(static & collidable), floor)
