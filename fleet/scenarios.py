"""Seeded hazard schedules: which hazard, where and when, for `fleet.sim --scenario NAME`.

  fire      one fire at a powered machine early in the run (a few seconds in), two workers
  thermal   the paper's stuck thermal-oil valve (15 % against 65 %) 2.5 to 3.5 minutes in, after
            the robots' first round (their first looks at the pipes are the baselines), two workers
  intruder  an intruder walks into a restricted zone and about inside it (until it leaves, 4 min
            on), two workers
  mixed     all three, staggered over the first two minutes
  patrol    (default) three workers, and now and then (every ~5 min on average) a fire, a
            stuck valve or an intruder

The same (name, facility, seed) always gives the same schedule (`Scenario.schedule()`).
With `actuator_fault_rate` P the scenario also fails actuators the response will want, each
with probability P: the suppression systems over a scheduled fire's zone go offline, a valve
scheduled to stick stops responding (`Scenario.actuator_faults`, drawn from a stream of their
own, so the schedule stays the same for any P).

The personnel roster lives here for now (`ROSTER`): the personnel list file format in
shared/ belongs to another issue; until it exists the simulator is the only user.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fleet.hazards.people import Appearance, FloorGrid, PersonSpec
from shared.facility import Facility

SCENARIOS = ("patrol", "fire", "thermal", "intruder", "mixed")

_HI_VIS_YELLOW = (0.85, 0.95, 0.1)
_HI_VIS_ORANGE = (1.0, 0.45, 0.05)
_WHITE = (0.95, 0.95, 0.95)
_YELLOW = (0.95, 0.8, 0.1)
_BLUE = (0.1, 0.3, 0.8)
_RED = (0.8, 0.1, 0.1)
_GREEN = (0.1, 0.6, 0.2)

ROSTER: tuple[PersonSpec, ...] = (
    PersonSpec("emp_001", "A. Novak", "machine_operator",
               Appearance(shirt=(0.1, 0.25, 0.6), trousers=(0.15, 0.15, 0.2), helmet=_WHITE, vest=_HI_VIS_YELLOW)),
    PersonSpec("emp_002", "B. Okafor", "machine_operator",
               Appearance(shirt=(0.1, 0.25, 0.6), trousers=(0.15, 0.15, 0.2), helmet=_YELLOW, vest=_HI_VIS_YELLOW)),
    PersonSpec("emp_003", "C. Tanaka", "maintenance_technician",
               Appearance(shirt=(0.9, 0.4, 0.1), trousers=(0.2, 0.2, 0.25), helmet=_BLUE, vest=_HI_VIS_ORANGE)),
    PersonSpec("emp_004", "D. Silva", "electrician",
               Appearance(shirt=(0.2, 0.2, 0.25), trousers=(0.2, 0.2, 0.25), helmet=_YELLOW, vest=_HI_VIS_ORANGE)),
    PersonSpec("emp_005", "E. Kowalski", "chemical_operator",
               Appearance(shirt=(0.9, 0.9, 0.9), trousers=(0.9, 0.9, 0.9), helmet=_WHITE, vest=_HI_VIS_YELLOW)),
    PersonSpec("emp_006", "F. Haddad", "safety_officer",
               Appearance(shirt=(0.1, 0.5, 0.2), trousers=(0.15, 0.15, 0.2), helmet=_RED, vest=_HI_VIS_YELLOW)),
    PersonSpec("emp_007", "G. Müller", "quality_engineer",
               Appearance(shirt=(0.95, 0.95, 0.95), trousers=(0.25, 0.25, 0.3), helmet=_GREEN, vest=_HI_VIS_YELLOW)),
    PersonSpec("emp_008", "H. Ivanova", "it_admin",
               Appearance(shirt=(0.3, 0.3, 0.35), trousers=(0.1, 0.1, 0.15), helmet=_WHITE, vest=_HI_VIS_YELLOW)),
)
"""Everyone allowed on the plant floor. Workers wear a helmet and a hi-vis vest."""


def intruder_appearance(rng: np.random.Generator) -> Appearance:
    """An appearance no roster entry has: street clothes, no helmet, no vest."""
    dark = rng.uniform(0.05, 0.25, size=3)
    legs = rng.uniform(0.1, 0.35, size=3) * np.array([0.6, 0.8, 1.4]).clip(0, 1)
    return Appearance(shirt=tuple(float(v) for v in dark), trousers=tuple(float(v) for v in legs.clip(0, 1)),
                      helmet=None, vest=None, height=float(rng.uniform(1.65, 1.9)))


@dataclass(frozen=True)
class FireEvent:
    at: float
    fire_id: str
    place: str | tuple[float, float]
    """An equipment id, or an (x, y) floor point."""
    alpha: float = 0.1876
    peak_kw: float = 800.0
    incipient_s: float = 20.0


@dataclass(frozen=True)
class ValveFaultEvent:
    at: float
    valve_id: str
    stuck_at: float = 0.15


@dataclass(frozen=True)
class PersonEvent:
    at: float
    spec: PersonSpec
    waypoints: tuple[tuple[float, float], ...]
    leave_at: float = math.inf
    loop_from: int = 0
    """Waypoints before this index are walked once, on the way in; the rest in a loop."""


@dataclass(frozen=True)
class ActuatorFaults:
    """Actuators that fail for a whole run; the BMS reports them and refuses to use them."""

    suppression_offline: tuple[str, ...] = ()
    """Suppression system ids that cannot discharge."""
    valves_unresponsive: tuple[str, ...] = ()
    """Valve ids whose actuator ignores setpoint and reset commands."""


@dataclass(frozen=True)
class Scenario:
    name: str
    seed: int
    fires: tuple[FireEvent, ...] = ()
    valve_faults: tuple[ValveFaultEvent, ...] = ()
    people: tuple[PersonEvent, ...] = ()
    roster: tuple[PersonSpec, ...] = field(default=ROSTER)
    actuator_faults: ActuatorFaults = field(default_factory=ActuatorFaults)

    def schedule(self) -> list[tuple[float, str, str, str]]:
        """Every event as (time, kind, id, where), in time order."""
        out = [(f.at, "fire", f.fire_id, str(f.place)) for f in self.fires]
        out += [(v.at, "valve_fault", v.valve_id, v.valve_id) for v in self.valve_faults]
        out += [(p.at, "intruder" if not p.spec.authorized else "worker", p.spec.person_id,
                 str(p.waypoints[-1])) for p in self.people]
        return sorted(out)


def _allowed_zones(facility: Facility, role: str | None) -> list:
    return [z for z in facility.zones if z.access is None or (role is not None and role in z.access.roles)]


def _worker(facility: Facility, grid: FloorGrid, rng: np.random.Generator, spec: PersonSpec,
            at: float = 0.0, stops: int = 3) -> PersonEvent | None:
    zones = [z for z in _allowed_zones(facility, spec.role) if z.access is None] or _allowed_zones(facility, spec.role)
    wps = []
    for _ in range(stops):
        z = zones[int(rng.integers(len(zones)))]
        p = grid.random_free_point(rng, z.polygon)
        if p is not None:
            wps.append(p)
    return PersonEvent(at, spec, tuple(wps)) if wps else None


def _intruder(facility: Facility, grid: FloorGrid, rng: np.random.Generator, n: int, at: float,
              stay: float = 240.0) -> PersonEvent | None:
    restricted = [z for z in facility.zones if z.access is not None]
    open_zones = [z for z in facility.zones if z.access is None]
    if not restricted or not open_zones:
        return None
    target = restricted[int(rng.integers(len(restricted)))]
    start = grid.random_free_point(rng, open_zones[int(rng.integers(len(open_zones)))].polygon)
    inside = [grid.random_free_point(rng, target.polygon) for _ in range(2)]
    wps = [p for p in (start, *inside) if p is not None]
    if len(wps) < 2:
        return None
    spec = PersonSpec(f"intruder_{n}", "unknown", None, intruder_appearance(rng), authorized=False)
    return PersonEvent(at, spec, tuple(wps), leave_at=at + stay, loop_from=1 if start is not None else 0)


def _fire(facility: Facility, rng: np.random.Generator, n: int, at: float) -> FireEvent:
    powered = [e for e in facility.equipment if e.circuit is not None and e.blocks_robot]
    if powered:
        place: str | tuple[float, float] = powered[int(rng.integers(len(powered)))].id
    else:
        xmin, ymin, xmax, ymax = facility.bounds
        place = (float(rng.uniform(xmin + 1, xmax - 1)), float(rng.uniform(ymin + 1, ymax - 1)))
    return FireEvent(at, f"fire_{n}", place, incipient_s=float(rng.uniform(10, 30)))


def _valve(facility: Facility, rng: np.random.Generator, at: float) -> ValveFaultEvent | None:
    valves = [v for p in facility.pipes for v in p.valves if v.setpoint > 0.2]
    if not valves:
        return None
    oil = [v for p in facility.pipes if p.medium == "thermal_oil" for v in p.valves if v.setpoint > 0.2]
    pool = oil or valves
    return ValveFaultEvent(at, pool[int(rng.integers(len(pool)))].id, stuck_at=0.15)


def _actuator_faults(facility: Facility, fires: list[FireEvent], valves: list[ValveFaultEvent], seed: int,
                     rate: float) -> ActuatorFaults:
    """Each actuator a scheduled hazard calls for fails with probability `rate`."""
    equipment = {e.id: e for e in facility.equipment}
    zones: set[str | None] = set()
    for f in fires:
        if isinstance(f.place, str):
            zones.add(equipment[f.place].zone)
        else:
            zone = facility.zone_at(*f.place)
            zones.add(zone.id if zone else None)
    systems = [s.id for s in facility.suppression if s.zone in zones]
    stuck = [v.valve_id for v in valves]
    failed = np.random.default_rng([seed, 0xFA17]).random(len(systems) + len(stuck)) < rate
    return ActuatorFaults(tuple(s for s, f in zip(systems, failed) if f),
                          tuple(v for v, f in zip(stuck, failed[len(systems):]) if f))


def make_scenario(name: str, facility: Facility, seed: int, horizon: float = 7200.0,
                  actuator_fault_rate: float = 0.0) -> Scenario:
    """The seeded schedule of scenario `name` on `facility` (ValueError for an unknown name)."""
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; choose one of {', '.join(SCENARIOS)}")
    if not 0.0 <= actuator_fault_rate <= 1.0:
        raise ValueError(f"actuator_fault_rate {actuator_fault_rate} outside 0..1")
    rng = np.random.default_rng([seed, 0x5CE7A])
    grid = FloorGrid(facility)
    n_workers = 3 if name == "patrol" else 2
    picks = rng.choice(len(ROSTER), size=min(n_workers, len(ROSTER)), replace=False)
    people = [w for w in (_worker(facility, grid, rng, ROSTER[int(i)]) for i in picks) if w is not None]
    fires: list[FireEvent] = []
    valves: list[ValveFaultEvent] = []

    def add_valve(at: float) -> None:
        v = _valve(facility, rng, at)
        if v is not None and v.valve_id not in {x.valve_id for x in valves}:
            valves.append(v)

    def add_intruder(at: float) -> None:
        p = _intruder(facility, grid, rng, sum(not q.spec.authorized for q in people), at)
        if p is not None:
            people.append(p)

    if name == "fire":
        fires.append(_fire(facility, rng, 0, float(rng.uniform(1.0, 5.0))))
    elif name == "thermal":
        add_valve(float(rng.uniform(150.0, 210.0)))
    elif name == "intruder":
        add_intruder(float(rng.uniform(2.0, 10.0)))
    elif name == "mixed":
        add_valve(float(rng.uniform(5.0, 30.0)))
        add_intruder(float(rng.uniform(30.0, 60.0)))
        fires.append(_fire(facility, rng, 0, float(rng.uniform(60.0, 120.0))))
    else:  # patrol: hazards now and then
        t = 0.0
        while True:
            t += float(rng.exponential(300.0))
            if t >= horizon:
                break
            kind = ("fire", "thermal", "intruder")[int(rng.integers(3))]
            if kind == "fire":
                fires.append(_fire(facility, rng, len(fires), t))
            elif kind == "thermal":
                add_valve(t)
            else:
                add_intruder(t)
    return Scenario(name, seed, tuple(fires), tuple(valves), tuple(people),
                    actuator_faults=_actuator_faults(facility, fires, valves, seed, actuator_fault_rate))
