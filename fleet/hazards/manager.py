"""All hazards of a run: the scenario's schedule, fires, pipe temperatures and people.

`Hazards.update(data, t)` applies due events, advances every hazard to simulation time t and
writes the hazard bodies into the model (call `mj_kinematics` afterwards, as the locomotion
step does). `geom_temperatures()` is every geom's true surface temperature at that time, the
thermal camera's input; `emissivity` its emissivity.

Control (the BMS, fleet/bms.py, calls the plant's side of it over Zenoh): `ignite`,
`suppress(zone_id)`, `isolate(circuit_id)`, `restore(circuit_id)`, `stick_valve`,
`reset_valve(valve_id)`, `add_person`.
"""

from __future__ import annotations

import logging
import math

import mujoco
import numpy as np
import numpy.typing as npt

from fleet.hazards.fire import Fire
from fleet.hazards.people import (
    CLOTHING_TEMP,
    HELMET_TEMP,
    SKIN_TEMP,
    FloorGrid,
    Person,
    PersonSpec,
    StandingPerson,
)
from fleet.hazards.pipes import PipeThermal, arc_length
from fleet.hazards.render import MAX_FIRES, MAX_PEOPLE, HazardBodies, SmokePuff
from fleet.scenarios import Scenario
from fleet.world import World

log = logging.getLogger("fleet.hazards")

AMBIENT = 22.0
"""degC of air, floor and walls."""
ROBOT_TEMP = 33.0
"""degC of a G1's shell (motors and electronics inside)."""
EMISSIVITY_DEFAULT = 0.95
EMISSIVITY_PIPE = 0.9
"""Painted steel; a radiometric camera set to emissivity 1 reads a hot pipe a few K low."""
EMISSIVITY_VALVE = 0.8
EMISSIVITY_PERSON = 0.98


class Hazards:
    """The hazards of one world, driven by a scenario and by the control methods."""

    def __init__(self, world: World, scenario: Scenario | None = None, ambient: float = AMBIENT) -> None:
        self.world = world
        self.facility = world.facility
        self.model = world.model
        self.ambient = ambient
        self.scenario = scenario
        self.t = 0.0
        self.bodies = HazardBodies(world.model)
        self.pipes = PipeThermal(world.facility)
        self.fires: dict[str, Fire] = {}
        self.isolated: set[str] = set()
        """Circuits whose power is isolated now."""
        self.people: dict[str, Person] = {}
        self._fire_slot: dict[str, int] = {}
        self._person_slot: dict[str, int] = {}
        self._grid: FloorGrid | None = None
        self._pending = sorted(
            [(e.at, "fire", e) for e in (scenario.fires if scenario else ())]
            + [(e.at, "valve", e) for e in (scenario.valve_faults if scenario else ())]
            + [(e.at, "person", e) for e in (scenario.people if scenario else ())],
            key=lambda x: (x[0], x[1]))
        self.puffs: list[SmokePuff] = []
        self._flame_temps: dict[int, float] = {}
        self._static_setup()

    # ------------------------------------------------------------ static temperatures

    def _static_setup(self) -> None:
        m = self.model
        n = m.ngeom
        self.base_temp = np.full(n, self.ambient)
        self.emissivity = np.full(n, EMISSIVITY_DEFAULT)
        self._pipe_geoms: dict[str, tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]] = {}
        self._valve_geoms: dict[str, npt.NDArray[np.int64]] = {}
        self._equipment_geom: dict[str, int] = {}
        self.geom_owner: list[tuple[str, str] | None] = [None] * n
        """Per geom (kind, id) for ground truth: fire, smoke, person, robot, or None."""
        equipment = {e.id: e for e in self.facility.equipment}
        pipe_idx: dict[str, list[int]] = {}
        for g in range(n):
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
            body = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(m.geom_bodyid[g])) or ""
            if name.startswith("equipment/"):
                eid = name.split("/", 1)[1]
                self.base_temp[g] = equipment[eid].nominal_temp
                self._equipment_geom[eid] = g
            elif name.startswith("pipe/"):
                pipe_idx.setdefault(name.split("/")[1], []).append(g)
                self.emissivity[g] = EMISSIVITY_PIPE
            elif body.startswith("valve/"):
                self._valve_geoms.setdefault(body.split("/", 1)[1], []).append(g)  # type: ignore[arg-type]
                self.emissivity[g] = EMISSIVITY_VALVE
            elif name.startswith("hazard/fire"):
                fire_slot = name.split("/")[1]
                self.geom_owner[g] = ("smoke" if "/smoke" in name else "fire", fire_slot)
                self.emissivity[g] = 1.0
            elif name.startswith("hazard/person"):
                self.geom_owner[g] = ("person", name.split("/")[1])
                self.emissivity[g] = EMISSIVITY_PERSON
        for r in self.world.index.robots:
            self.base_temp[r.geom_ids] = ROBOT_TEMP
            for g in r.geom_ids:
                self.geom_owner[int(g)] = ("robot", r.robot_id)
        for pid, gids in pipe_idx.items():
            arr = np.asarray(gids, dtype=np.int64)
            s = arc_length(self.pipes.pipes[pid].points, m.geom_pos[arr, :2])
            self._pipe_geoms[pid] = (arr, s)
            self.base_temp[arr] = self.pipes.pipes[pid].nominal_temp
        self._valve_geoms = {k: np.asarray(v, dtype=np.int64) for k, v in self._valve_geoms.items()}
        self._hazard_geoms = np.array([g for g in range(n) if self.geom_owner[g] and self.geom_owner[g][0] in ("fire", "smoke", "person")], dtype=np.int64)
        # Heated by fires: walls, equipment and pipes (not the floor, nor its decals, which span
        # whole zones and would take one zone-wide temperature).
        self._heatable = np.array([g for g in range(n) if self.geom_owner[g] is None
                                   and m.geom_bodyid[g] == 0 and m.geom_type[g] != mujoco.mjtGeom.mjGEOM_PLANE
                                   and (m.geom_contype[g] or m.geom_conaffinity[g])]
                                  + [g for g in range(n) if m.geom_bodyid[g] != 0 and
                                     (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(m.geom_bodyid[g])) or "").startswith("valve/")],
                                  dtype=np.int64)
        for i in range(MAX_PEOPLE):
            for part, gid in self.bodies.person_geom[i].items():
                self.base_temp[gid] = {"head": SKIN_TEMP, "helmet": HELMET_TEMP}.get(part, CLOTHING_TEMP)

    # ------------------------------------------------------------ control

    def ignite(self, place: str | tuple[float, float], at: float | None = None, fire_id: str | None = None,
               **params: float) -> Fire:
        """Start a fire at an equipment id or an (x, y) floor point, now or at time `at`.

        An equipment fire burns on top of it, in its zone, fed by its circuit (an electrical
        fire); a floor fire burns in the zone that contains the point and has no circuit.
        `params` go to `Fire` (alpha, peak_kw, incipient_s, burn_s, ...).
        """
        fire_id = fire_id or f"fire_{len(self.fires)}"
        if fire_id in self.fires:
            raise ValueError(f"fire {fire_id!r} exists")
        if isinstance(place, str):
            eq = next((e for e in self.facility.equipment if e.id == place), None)
            if eq is None:
                raise KeyError(f"no equipment {place!r}")
            pos = (eq.center[0], eq.center[1], eq.elevation + eq.size[2])
            fire = Fire(fire_id, pos, self.t if at is None else at, zone=eq.zone, circuit=eq.circuit,
                        equipment=eq.id, **params)
        else:
            x, y = float(place[0]), float(place[1])
            zone = self.facility.zone_at(x, y)
            fire = Fire(fire_id, (x, y, 0.0), self.t if at is None else at,
                        zone=zone.id if zone else None, **params)
        if fire.circuit in self.isolated:  # a machine without power starts no growing fire
            fire.isolate(fire.ignite_at)
        self.fires[fire_id] = fire
        fire.step(self.t)
        return fire

    def suppress(self, zone_id: str) -> list[str]:
        """Discharge the zone's suppression system; returns the ids of the fires it hits.

        KeyError for an unknown zone; nothing happens (and [] comes back) where the zone has
        no suppression system.
        """
        if all(z.id != zone_id for z in self.facility.zones):
            raise KeyError(f"no zone {zone_id!r}")
        if not any(s.zone == zone_id for s in self.facility.suppression):
            log.warning("zone %s has no suppression system", zone_id)
            return []
        hit = [f.fire_id for f in self.fires.values() if f.zone == zone_id and f.burning]
        for fid in hit:
            self.fires[fid].suppress(self.t)
        return hit

    def isolate(self, circuit_id: str) -> list[str]:
        """Isolate a power circuit; returns the ids of the electrical fires it fed (KeyError if unknown)."""
        if all(c.id != circuit_id for c in self.facility.circuits):
            raise KeyError(f"no circuit {circuit_id!r}")
        self.isolated.add(circuit_id)
        hit = self.fires_fed_by(circuit_id)
        for fid in hit:
            self.fires[fid].isolate(self.t)
        return hit

    def restore(self, circuit_id: str) -> None:
        """Energise an isolated circuit again (KeyError if unknown); fires it fed stay isolated."""
        if all(c.id != circuit_id for c in self.facility.circuits):
            raise KeyError(f"no circuit {circuit_id!r}")
        self.isolated.discard(circuit_id)

    def fires_fed_by(self, circuit_id: str) -> list[str]:
        """The ids of the fires burning now on the circuit's equipment."""
        return [f.fire_id for f in self.fires.values() if f.circuit == circuit_id and f.burning]

    def stick_valve(self, valve_id: str, stuck_at: float = 0.15, at: float | None = None) -> None:
        self.pipes.stick_valve(valve_id, self.t if at is None else at, stuck_at)

    def reset_valve(self, valve_id: str) -> bool:
        """A remote BMS reset of the valve now: its hot spot relaxes over ~5 minutes."""
        return self.pipes.reset_valve(valve_id, self.t)

    def add_person(self, spec: PersonSpec, waypoints: list[tuple[float, float]] | tuple,
                   at: float | None = None, leave_at: float = math.inf, loop_from: int = 0) -> Person:
        """A person walking the waypoints from `loop_from` on in a loop, after walking once
        through the ones before it."""
        if self._grid is None:
            self._grid = FloorGrid(self.facility)
        path = self._grid.loop(list(waypoints[loop_from:]))
        entry = self._grid.entry(list(waypoints[:loop_from]), tuple(path[0]))
        seed = sum(map(ord, spec.person_id))
        person = Person(spec, path, entry, appear_at=self.t if at is None else at, leave_at=leave_at,
                        speed=1.0 + 0.1 * (seed % 5), phase0=(seed % 7) * 0.9)
        self.people[spec.person_id] = person
        person.update(self.t)
        return person

    def add_standing_person(self, spec: PersonSpec, x: float, y: float, yaw: float,
                            gait_phase: float = 0.0) -> StandingPerson:
        """A person who stands at (x, y) from now on, facing `yaw`, legs at `gait_phase`; move
        them by setting the returned person's fields (shown at the next `update`)."""
        person = StandingPerson(spec, np.array([[x, y]]), appear_at=self.t, x=x, y=y, yaw=yaw,
                                gait_phase=gait_phase)
        self.people[spec.person_id] = person
        person.update(self.t)
        return person

    def remove_person(self, person_id: str) -> None:
        """Take a person off the floor for good (hidden at the next `update`)."""
        del self.people[person_id]
        self._person_slot.pop(person_id, None)

    # ------------------------------------------------------------ time

    def update(self, data: mujoco.MjData, t: float) -> None:
        """Apply due events and advance every hazard to time t; writes the hazard bodies."""
        self.t = t
        while self._pending and self._pending[0][0] <= t:
            _, kind, ev = self._pending.pop(0)
            if kind == "fire":
                self.ignite(ev.place, at=ev.at, fire_id=ev.fire_id, alpha=ev.alpha, peak_kw=ev.peak_kw,
                            incipient_s=ev.incipient_s)
            elif kind == "valve":
                self.stick_valve(ev.valve_id, ev.stuck_at, at=ev.at)
            else:
                self.add_person(ev.spec, ev.waypoints, at=ev.at, leave_at=ev.leave_at, loop_from=ev.loop_from)
        for f in self.fires.values():
            f.step(t)
        # Fire slots: a burning fire keeps its slot; one that went out gives it back.
        for fid, slot in list(self._fire_slot.items()):
            if not self.fires[fid].burning:
                del self._fire_slot[fid]
        for fid, f in self.fires.items():
            if f.burning and fid not in self._fire_slot:
                free = sorted(set(range(MAX_FIRES)) - set(self._fire_slot.values()))
                if free:
                    self._fire_slot[fid] = free[0]
                else:
                    log.warning("fire %s has no free render slot", fid)
        by_slot = {slot: self.fires[fid] for fid, slot in self._fire_slot.items()}
        self.puffs = []
        self._flame_temps = {}
        for slot in range(MAX_FIRES):
            temps, puffs = self.bodies.show_fire(data, slot, by_slot.get(slot), t, self.ambient)
            self._flame_temps.update(temps)
            self.puffs += puffs
        for p in self.people.values():
            p.update(t)
        for pid, slot in list(self._person_slot.items()):
            if not self.people[pid].active:
                del self._person_slot[pid]
        for pid, p in self.people.items():
            if p.active and pid not in self._person_slot:
                free = sorted(set(range(MAX_PEOPLE)) - set(self._person_slot.values()))
                if free:
                    self._person_slot[pid] = free[0]
        by_pslot = {slot: self.people[pid] for pid, slot in self._person_slot.items()}
        for slot in range(MAX_PEOPLE):
            self.bodies.show_person(data, slot, by_pslot.get(slot))

    def slot_of(self, kind: str, slot_name: str) -> str | None:
        """The hazard id shown by a render slot ("fire0", "person2"), or None when idle."""
        idx = int(slot_name.lstrip("firepson"))
        table = self._fire_slot if kind in ("fire", "smoke") else self._person_slot
        return next((hid for hid, s in table.items() if s == idx), None)

    # ------------------------------------------------------------ temperatures

    def geom_temperatures(self, data: mujoco.MjData) -> npt.NDArray[np.float64]:
        """True surface temperature (degC) of every geom now."""
        temp = self.base_temp.copy()
        t = self.t
        for pid, (gids, s) in self._pipe_geoms.items():
            temp[gids] = self.pipes.profile(pid, s, t)
        for vid, gids in self._valve_geoms.items():
            temp[gids] = self.pipes.valve_temperature(vid, t)
        burning = [f for f in self.fires.values() if f.burning]
        if burning and len(self._heatable):
            pts = data.geom_xpos[self._heatable]
            rise = sum(f.surface_rise(pts) for f in burning)
            temp[self._heatable] = np.maximum(temp[self._heatable], self.ambient + rise)
            for f in burning:  # the burning machine itself
                g = self._equipment_geom.get(f.equipment or "")
                if g is not None and f.stage >= 1:
                    temp[g] = max(temp[g], self.ambient + min(40.0 + f.hrr, 450.0))
        for g, v in self._flame_temps.items():
            temp[g] = v
        return temp

    def state(self) -> dict:
        """A summary of every hazard now (ground truth; never on the wire)."""
        return {
            "t": self.t,
            "fires": {fid: {"stage": f.stage, "hrr_kw": f.hrr, "zone": f.zone, "circuit": f.circuit,
                            "position": f.position, "smoke": f.smoke_density, "out": f.out}
                      for fid, f in self.fires.items()},
            "valves": {vid: {"opening": self.pipes.valve_opening(vid, self.t),
                             "temperature": self.pipes.valve_temperature(vid, self.t)}
                       for vid in self.pipes.valves},
            "people": {pid: {"active": p.active, "position": (p.x, p.y), "role": p.spec.role,
                             "authorized": p.spec.authorized, "name": p.spec.name}
                       for pid, p in self.people.items()},
        }
