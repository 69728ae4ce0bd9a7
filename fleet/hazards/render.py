"""The hazards' bodies in the MuJoCo model: a fixed pool of mocap bodies, allocated once.

`add_hazard_bodies(spec)` adds, before compilation, `MAX_FIRES` fire slots (each
`FLAMES_PER_FIRE` emissive ellipsoids and `SMOKE_PER_FIRE` smoke puffs) and `MAX_PEOPLE`
person slots (a body with torso, arms, vest, head and helmet, and two legs). None of them
collides with anything (contype = conaffinity = 0). `HazardBodies(model)` finds them again
and writes their pose, size and colour into MjData / MjModel each tick, so the model is never
recompiled: a geom whose alpha is 0 is not drawn (nor in segmentation images), which is how
an idle slot hides; idle bodies also park below the floor.

Geom groups: flames and people are in group 2 (drawn by default); smoke is in group
`SMOKE_GROUP` (4), which the RGB camera turns on and the thermal camera leaves off (long-wave
infrared sees through smoke; the thermal image blends smoke in itself).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from fleet.hazards.fire import Fire
from fleet.hazards.people import Person

MAX_FIRES = 3
FLAMES_PER_FIRE = 5
SMOKE_PER_FIRE = 8
MAX_PEOPLE = 6
HAZARD_GROUP = 2
SMOKE_GROUP = 4
PARK_Z = -20.0
SMOKE_LIFE_S = 8.0
SMOKE_RISE = 0.7
"""m/s a smoke puff rises until the ceiling."""
CEILING = 4.0
SMOKE_ALPHA = {"light": 0.25, "medium": 0.45, "dense": 0.7}
_FLAME_RGB = [(1.0, 0.8, 0.3), (1.0, 0.35, 0.02), (0.95, 0.25, 0.0), (1.0, 0.45, 0.05), (0.9, 0.2, 0.0)]
FLAME_TEMPS = (900.0, 780.0, 700.0, 620.0, 750.0)
"""degC of each flame lobe (core first): the thermal camera's view of a flame."""

PERSON_PARTS = ("torso", "arm_l", "arm_r", "vest", "head", "helmet")


def _hidden(geom: mujoco.MjsGeom, group: int) -> mujoco.MjsGeom:
    geom.contype = 0
    geom.conaffinity = 0
    geom.group = group
    geom.mass = 0.0
    return geom


def add_hazard_bodies(spec: mujoco.MjSpec) -> None:
    """Pre-allocate the fire, smoke and person bodies (all hidden)."""
    spec.add_material(name="hazard/flame", emission=1.0, rgba=[1, 1, 1, 1], specular=0.0)
    spec.add_material(name="hazard/smoke", emission=0.0, rgba=[1, 1, 1, 1], specular=0.0, shininess=0.0)
    for i in range(MAX_FIRES):
        for k in range(FLAMES_PER_FIRE):
            b = spec.worldbody.add_body(name=f"hazard/fire{i}/flame{k}", mocap=True, pos=[0, 0, PARK_Z])
            _hidden(b.add_geom(name=f"hazard/fire{i}/flame{k}", type=mujoco.mjtGeom.mjGEOM_ELLIPSOID,
                               size=[0.1, 0.1, 0.2], material="hazard/flame", rgba=[1, 0.5, 0, 0]),
                    HAZARD_GROUP)
        for k in range(SMOKE_PER_FIRE):
            b = spec.worldbody.add_body(name=f"hazard/fire{i}/smoke{k}", mocap=True, pos=[0, 0, PARK_Z])
            _hidden(b.add_geom(name=f"hazard/fire{i}/smoke{k}", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                               size=[0.3, 0, 0], material="hazard/smoke", rgba=[0.3, 0.3, 0.3, 0]),
                    SMOKE_GROUP)
    cap, box, sph, ell = (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_BOX,
                          mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_ELLIPSOID)
    for i in range(MAX_PEOPLE):
        p = f"hazard/person{i}"
        b = spec.worldbody.add_body(name=f"{p}/body", mocap=True, pos=[0, 0, PARK_Z])
        parts = {
            "torso": dict(type=cap, pos=[0, 0, 1.13], size=[0.16, 0.18, 0]),
            "arm_l": dict(type=cap, pos=[0, 0.23, 1.12], size=[0.05, 0.24, 0]),
            "arm_r": dict(type=cap, pos=[0, -0.23, 1.12], size=[0.05, 0.24, 0]),
            "vest": dict(type=box, pos=[0, 0, 1.18], size=[0.17, 0.19, 0.2]),
            "head": dict(type=sph, pos=[0, 0, 1.58], size=[0.11, 0, 0]),
            "helmet": dict(type=ell, pos=[0, 0, 1.65], size=[0.13, 0.13, 0.075]),
        }
        for name, kw in parts.items():
            _hidden(b.add_geom(name=f"{p}/{name}", rgba=[0.5, 0.5, 0.5, 0], **kw), HAZARD_GROUP)
        for side in ("l", "r"):
            leg = spec.worldbody.add_body(name=f"{p}/leg_{side}", mocap=True, pos=[0, 0, PARK_Z])
            _hidden(leg.add_geom(name=f"{p}/leg_{side}", type=cap, pos=[0, 0, -0.42],
                                 size=[0.075, 0.36, 0], rgba=[0.2, 0.2, 0.3, 0]), HAZARD_GROUP)


@dataclass
class SmokePuff:
    centre: np.ndarray
    radius: float
    alpha: float
    temp: float


def _quat_yaw_pitch(yaw: float, pitch: float) -> list[float]:
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    # q_yaw(z) * q_pitch(y)
    return [cy * cp, -sy * sp, cy * sp, sy * cp]


def flicker(t: float, k: int, fire_index: int) -> float:
    """A deterministic flicker in [-1, 1] (reproducible from the simulation time alone)."""
    return 0.6 * math.sin(2 * math.pi * (1.7 + 0.37 * k) * t + 1.3 * k + fire_index) \
        + 0.4 * math.sin(2 * math.pi * (3.1 + 0.23 * k) * t + 2.1 * k)


class HazardBodies:
    """Writes the hazards' state into the pre-allocated bodies."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model

        def mocap(name: str) -> int:
            bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
            if bid < 0:
                raise ValueError(f"model has no hazard body {name!r} (build it with fleet.world)")
            return int(model.body_mocapid[bid])

        def geom(name: str) -> int:
            return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)

        self.flame_mocap = [[mocap(f"hazard/fire{i}/flame{k}") for k in range(FLAMES_PER_FIRE)]
                            for i in range(MAX_FIRES)]
        self.flame_geom = [[geom(f"hazard/fire{i}/flame{k}") for k in range(FLAMES_PER_FIRE)]
                           for i in range(MAX_FIRES)]
        self.smoke_mocap = [[mocap(f"hazard/fire{i}/smoke{k}") for k in range(SMOKE_PER_FIRE)]
                            for i in range(MAX_FIRES)]
        self.smoke_geom = [[geom(f"hazard/fire{i}/smoke{k}") for k in range(SMOKE_PER_FIRE)]
                           for i in range(MAX_FIRES)]
        self.person_mocap = [(mocap(f"hazard/person{i}/body"), mocap(f"hazard/person{i}/leg_l"),
                              mocap(f"hazard/person{i}/leg_r")) for i in range(MAX_PEOPLE)]
        self.person_geom = [{part: geom(f"hazard/person{i}/{part}") for part in (*PERSON_PARTS, "leg_l", "leg_r")}
                            for i in range(MAX_PEOPLE)]
        self._person_slot: dict[str, int] = {}

    # ------------------------------------------------------------ fires

    def show_fire(self, data: mujoco.MjData, slot: int, fire: Fire | None, t: float,
                  ambient: float) -> tuple[dict[int, float], list[SmokePuff]]:
        """Place slot's flames and smoke; returns flame geom temperatures and the smoke puffs."""
        m = self.model
        temps: dict[int, float] = {}
        puffs: list[SmokePuff] = []
        visible = fire is not None and fire.visible
        base = np.array(fire.position if fire is not None else (0, 0, 0), dtype=float)
        D = fire.diameter if fire is not None else 0.0
        L = fire.flame_height if fire is not None else 0.0
        for k, (mid, gid) in enumerate(zip(self.flame_mocap[slot], self.flame_geom[slot])):
            if not visible:
                data.mocap_pos[mid] = (0, 0, PARK_Z)
                m.geom_rgba[gid, 3] = 0.0
                continue
            f = flicker(t, k, slot)
            # A yellow core inside orange-red lobes around it, all flickering.
            ring = 0.0 if k == 0 else 0.22 * D
            a = 2 * math.pi * (k - 1) / max(FLAMES_PER_FIRE - 1, 1) + 0.3 * f
            rxy = max(0.08 if k == 0 else 0.12, (0.22 if k == 0 else 0.36) * D) * (1 + 0.12 * f)
            rz = max(0.15, 0.5 * L * (0.75 if k == 0 else 0.85 - 0.1 * (k % 2)) * (1 + 0.18 * f))
            data.mocap_pos[mid] = (base[0] + ring * math.cos(a), base[1] + ring * math.sin(a), base[2] + 0.9 * rz)
            m.geom_size[gid] = (rxy, rxy, rz)
            m.geom_rbound[gid] = max(rxy, rz)
            m.geom_rgba[gid] = (*_FLAME_RGB[k], float(np.clip(0.85 + 0.1 * f, 0.0, 1.0)))
            temps[gid] = FLAME_TEMPS[k] + 40.0 * f
        density = fire.smoke_density if fire is not None and fire.burning else "none"
        alpha0 = SMOKE_ALPHA.get(density, 0.0)
        top = base[2] + max(L, 0.3)
        for k, (mid, gid) in enumerate(zip(self.smoke_mocap[slot], self.smoke_geom[slot])):
            if alpha0 <= 0.0:
                data.mocap_pos[mid] = (0, 0, PARK_Z)
                m.geom_rgba[gid, 3] = 0.0
                continue
            age = max(t - fire.ignite_at, 0.0)  # type: ignore[union-attr]
            u = (age / SMOKE_LIFE_S + k / SMOKE_PER_FIRE) % 1.0
            r = 0.3 + 0.25 * D + 1.1 * u
            z = min(top + SMOKE_RISE * SMOKE_LIFE_S * u, CEILING - 0.5 * r)
            spread = 0.2 + 2.5 * u * u
            a = 2.39996 * k + 0.2 * slot  # golden angle between puffs
            c = np.array([base[0] + spread * math.cos(a), base[1] + spread * math.sin(a), z])
            alpha = alpha0 * math.sin(math.pi * u) ** 0.5
            grey = 0.42 if density == "light" else (0.3 if density == "medium" else 0.18)
            data.mocap_pos[mid] = c
            m.geom_size[gid, 0] = r
            m.geom_rbound[gid] = r
            m.geom_rgba[gid] = (grey, grey, grey + 0.02, alpha)
            smoke_temp = ambient + min(fire.hrr / 8.0, 120.0) * (1.0 - 0.7 * u)  # type: ignore[union-attr]
            puffs.append(SmokePuff(c, r, alpha, smoke_temp))
        return temps, puffs

    # ------------------------------------------------------------ people

    def show_person(self, data: mujoco.MjData, slot: int, person: Person | None) -> None:
        m = self.model
        body, leg_l, leg_r = self.person_mocap[slot]
        g = self.person_geom[slot]
        if person is None or not person.active:
            for mid in (body, leg_l, leg_r):
                data.mocap_pos[mid] = (0, 0, PARK_Z)
            for gid in g.values():
                m.geom_rgba[gid, 3] = 0.0
            return
        app = person.spec.appearance
        cy, sy = math.cos(person.yaw), math.sin(person.yaw)
        data.mocap_pos[body] = (person.x, person.y, 0.0)
        data.mocap_quat[body] = (math.cos(person.yaw / 2), 0, 0, math.sin(person.yaw / 2))
        swing = 0.45 * math.sin(person.gait_phase)
        for mid, side, sgn in ((leg_l, 1.0, 1.0), (leg_r, -1.0, -1.0)):
            hx, hy = 0.0, 0.09 * side
            data.mocap_pos[mid] = (person.x + cy * hx - sy * hy, person.y + sy * hx + cy * hy, 0.84)
            data.mocap_quat[mid] = _quat_yaw_pitch(person.yaw, -sgn * swing)
        colours = {"torso": app.shirt, "arm_l": app.shirt, "arm_r": app.shirt, "head": app.skin,
                   "leg_l": app.trousers, "leg_r": app.trousers}
        for part, rgb in colours.items():
            m.geom_rgba[g[part]] = (*rgb, 1.0)
        m.geom_rgba[g["vest"]] = (*app.vest, 1.0) if app.vest is not None else (0, 0, 0, 0)
        m.geom_rgba[g["helmet"]] = (*app.helmet, 1.0) if app.helmet is not None else (0, 0, 0, 0)
