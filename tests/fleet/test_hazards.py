"""Hazards without rendering: fire stages, suppression, isolation, pipe hot spots, people, schedules."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from fleet.hazards import fire as F
from fleet.hazards.manager import Hazards
from fleet.hazards.people import PERSON_RADIUS, FloorGrid, Person
from fleet.hazards.pipes import PAPER_PEAK, PipeThermal, arc_length
from fleet.scenarios import ROSTER, SCENARIOS, make_scenario
from fleet.thermal import encode_centikelvin
from fleet.world import _distance_to_polygon, build_world
from shared.facility import load_facility, parse_facility

ROOM = """
name: room
bounds: {xmin: 0, ymin: 0, xmax: 12, ymax: 8}
walls:
  - {id: s, from: [0, 0], to: [12, 0], thickness: 0.2, height: 3}
  - {id: n, from: [0, 8], to: [12, 8], thickness: 0.2, height: 3}
  - {id: w, from: [0, 0], to: [0, 8], thickness: 0.2, height: 3}
  - {id: e, from: [12, 0], to: [12, 8], thickness: 0.2, height: 3}
zones:
  - {id: floor, kind: production, polygon: [[0, 0], [12, 0], [12, 8], [0, 8]]}
equipment:
  - {id: cabinet, kind: switchgear, center: [9, 4], size: [0.8, 1.5, 1.2], zone: floor, circuit: c1, nominal_temp: 35}
checkpoints:
  - {id: cp, position: [6, 4]}
docks:
  - {id: d1, position: [2, 4]}
suppression:
  - {id: sprinklers, zone: floor, agent: sprinkler}
circuits:
  - {id: c1, equipment: [cabinet]}
"""


def _stages(fire: F.Fire, times) -> list[int]:
    out = []
    for t in times:
        fire.step(t)
        out.append(fire.stage)
    return out


def test_fire_goes_through_the_four_stages_and_burns_out() -> None:
    fire = F.Fire("f", (0, 0, 0), ignite_at=5.0, incipient_s=10.0, peak_kw=500.0, burn_s=30.0, decay_tau_s=10.0)
    fire.step(4.0)
    assert fire.stage == F.NOT_BURNING and not fire.ignited
    fire.step(10.0)
    assert fire.stage == F.INCIPIENT and fire.hrr > 0 and not fire.visible and fire.flame_height == 0
    assert fire.smoke_density == "none" and fire.surface_rise([[1, 0, 0.5]])[0] > 0  # heat only
    fire.step(20.0)
    assert fire.stage == F.GROWTH and fire.visible and fire.flame_height > 0 and fire.smoke_density == "light"
    q20 = fire.hrr
    fire.step(25.0)
    assert fire.hrr > q20  # t-squared growth
    assert fire.hrr == pytest.approx(fire.incipient_kw + fire.alpha * 10.0 ** 2)
    fire.step(80.0)
    assert fire.stage == F.FULLY_DEVELOPED and fire.hrr == 500.0 and fire.smoke_density == "dense"
    stages = _stages(fire, np.arange(81.0, 400.0, 1.0))
    assert F.DECAY in stages and fire.out and fire.stage == F.NOT_BURNING
    # Monotone: never back to an earlier stage before going out.
    seen = [s for s in stages if s]
    assert seen == sorted(seen)


def test_suppression_in_the_zone_puts_the_fire_out_and_isolation_stops_growth() -> None:
    facility = parse_facility(ROOM)
    world = build_world(facility, ["g1_0"])
    data = mujoco.MjData(world.model)
    hz = Hazards(world)
    floor_fire = hz.ignite((5.0, 6.0), fire_id="floor", incipient_s=2.0)
    electrical = hz.ignite("cabinet", fire_id="elec", incipient_s=2.0)
    assert electrical.circuit == "c1" and electrical.zone == "floor" and floor_fire.circuit is None
    for t in np.arange(0.0, 20.0, 0.5):
        hz.update(data, float(t))
    assert floor_fire.stage == F.GROWTH and electrical.stage == F.GROWTH
    assert hz.isolate("c1") == ["elec"]
    q_iso = electrical.hrr
    growth = []
    for t in np.arange(20.0, 40.0, 0.5):
        hz.update(data, float(t))
        growth.append(electrical.hrr)
    assert max(growth) <= q_iso + 1e-9 and electrical.stage == F.DECAY
    assert floor_fire.hrr > q_iso  # the other fire kept growing
    with pytest.raises(KeyError):
        hz.suppress("nowhere")
    assert sorted(hz.suppress("floor")) == ["elec", "floor"]
    for t in np.arange(40.0, 120.0, 0.5):
        hz.update(data, float(t))
    assert floor_fire.out and electrical.out
    assert hz.state()["fires"]["floor"]["out"]


def test_fire_heats_nearby_surfaces_more_than_far_ones() -> None:
    fire = F.Fire("f", (0, 0, 0), ignite_at=0.0, incipient_s=1.0)
    fire.step(60.0)
    near, far = fire.surface_rise([[1.5, 0, 1.0], [8.0, 0, 1.0]])
    assert near > 50 and 0 < far < near


def test_stuck_valve_hot_spot_peaks_at_the_valve_then_relaxes_after_reset() -> None:
    facility = load_facility()
    pipes = PipeThermal(facility)
    pipes.stick_valve("valve_oil_01", t=10.0)  # 15 % against its 65 % setpoint
    assert pipes.valve_opening("valve_oil_01", 20.0) == 0.15
    pipe = pipes.pipes["pipe_thermal_oil"]
    s = np.linspace(0, 40, 801)
    early = pipes.profile(pipe.id, s, 70.0).max()
    late = pipes.profile(pipe.id, s, 610.0)
    s_valve = arc_length(pipe.points, [(12.0, 28.0)])[0]
    assert 65.0 < early < late.max()
    assert late.max() == pytest.approx(PAPER_PEAK, abs=0.1)
    assert abs(s[np.argmax(late)] - s_valve) < 0.1
    assert late[np.argmin(abs(s - 35.0))] == pytest.approx(65.0, abs=0.01)  # far from the valve
    assert pipes.reset_valve("valve_oil_01", 610.0)
    assert pipes.valve_opening("valve_oil_01", 611.0) == 0.65
    temps = [pipes.valve_temperature("valve_oil_01", 610.0 + dt) for dt in (0, 60, 120, 300)]
    assert temps == sorted(temps, reverse=True)
    assert temps[1] < 65 + 0.4 * (PAPER_PEAK - 65)  # exponential, tau 60 s
    assert temps[3] < 65.5  # ~5 minutes
    assert not pipes.reset_valve("valve_oil_02", 700.0)


def test_pipe_geoms_carry_the_hot_spot_in_the_world() -> None:
    world = build_world(load_facility(), ["g1_0"])
    data = mujoco.MjData(world.model)
    hz = Hazards(world)
    hz.stick_valve("valve_oil_01", at=0.0)
    hz.update(data, 900.0)
    mujoco.mj_kinematics(world.model, data)
    temps = hz.geom_temperatures(data)
    gids, _ = hz._pipe_geoms["pipe_thermal_oil"]
    hottest = gids[np.argmax(temps[gids])]
    assert temps[hottest] == pytest.approx(PAPER_PEAK, abs=0.1)
    assert np.allclose(data.geom_xpos[hottest][:2], (12.0, 28.0), atol=0.05)
    assert temps[gids].min() == pytest.approx(65.0, abs=0.1)


def test_people_walk_free_floor_without_entering_obstacles() -> None:
    facility = load_facility()
    grid = FloorGrid(facility)
    path = grid.loop([(3.0, 3.0), (34.0, 21.0), (19.0, 28.5), (36.0, 35.0)])
    person = Person(ROSTER[0], path)
    obstacles = facility.obstacle_footprints()
    travelled = 0.0
    prev = None
    for t in np.arange(0.0, 150.0, 0.25):
        person.update(float(t))
        p = (person.x, person.y)
        clearance = min(_distance_to_polygon(p, poly) for poly in obstacles)
        assert clearance >= PERSON_RADIUS - 1e-6, (t, p, clearance)
        if prev is not None:
            travelled += math.dist(prev, p)
        prev = p
    assert travelled > 100.0


def test_same_seed_same_schedule_and_every_scenario_builds() -> None:
    facility = load_facility()
    for name in SCENARIOS:
        a, b = make_scenario(name, facility, seed=3), make_scenario(name, facility, seed=3)
        assert a.schedule() == b.schedule() and a.schedule()
    assert make_scenario("patrol", facility, 3).schedule() != make_scenario("patrol", facility, 4).schedule()
    kinds = {k for _, k, _, _ in make_scenario("mixed", facility, 0).schedule()}
    assert kinds == {"fire", "valve_fault", "intruder", "worker"}
    intruders = [p for p in make_scenario("intruder", facility, 1).people if not p.spec.authorized]
    assert intruders and intruders[0].spec.appearance not in {r.appearance for r in ROSTER}
    assert intruders[0].spec.appearance.helmet is None
    with pytest.raises(ValueError):
        make_scenario("earthquake", facility, 0)
    import simulate_fleet
    assert sorted(simulate_fleet.SCENARIOS) == sorted(SCENARIOS)


def test_thermal_encoding_rejects_nan() -> None:
    img = np.full((120, 160), 22.0)
    raw = np.frombuffer(encode_centikelvin(img), "<u2")
    assert raw.size == 160 * 120 and raw[0] == 29515
    img[3, 4] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        encode_centikelvin(img)
    assert np.frombuffer(encode_centikelvin(np.array([[900.0]])), "<u2")[0] == 65535  # saturates


def test_an_intruder_walks_in_once_and_stays_in_the_restricted_zone_until_it_leaves() -> None:
    # Seed 2 walked its intruder in and straight out again (a loop through its start): it was in
    # the electrical room for 9 of the trial's 120 s, where no robot saw it.
    facility = load_facility()
    scenario = make_scenario("intruder", facility, 2)
    event = next(p for p in scenario.people if not p.spec.authorized)
    world = build_world(facility, ["g1_0"])
    data = mujoco.MjData(world.model)
    hz = Hazards(world, scenario)
    zones, entered = [], None
    for t in np.arange(0.0, event.leave_at + 5.0, 0.5):
        hz.update(data, float(t))
        person = hz.people.get(event.spec.person_id)
        zone = facility.zone_at(person.x, person.y) if person is not None and person.active else None
        zones.append(zone.id if zone else None)
        if entered is None and zone is not None and zone.access is not None:
            entered = len(zones) - 1
    assert entered is not None and zones[0] != zones[entered] == "electrical_room"
    inside = zones[entered:-int(5.0 / 0.5) - 1]
    assert len(inside) * 0.5 > 150.0 and set(inside) == {"electrical_room"}
    assert zones[-1] is None  # gone once it left
