"""Perimeter planning on the default plant: exits, Kalman prediction, assignment, stability."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from control_center.perimeter import (
    IntruderTrack,
    PerimeterPlanner,
    exits,
    plan_perimeter,
)
from shared.facility import load_facility

FACILITY = load_facility("default")
ZONES = {z.id: z for z in FACILITY.zones}
CHEM_WEST, CHEM_SOUTH = (44.0, 32.0), (51.0, 26.0)


def _near(p, q, tol=0.5) -> bool:
    return math.dist(p, q) <= tol


@pytest.fixture(scope="module")
def chem() -> PerimeterPlanner:
    return PerimeterPlanner(ZONES["chemical_storage"], FACILITY)


def _door_of(planner: PerimeterPlanner, point) -> tuple[float, float]:
    k = planner.points.index(point)
    return planner.openings[k].centre


def test_exits_are_the_doors_and_nothing_else():
    lab = exits(ZONES["quality_lab"], FACILITY)
    assert len(lab) == 1 and _near(lab[0], (30.0, 35.0))
    chem = exits(ZONES["chemical_storage"], FACILITY)
    assert len(chem) == 2
    assert sorted(any(_near(e, d) for e in chem) for d in (CHEM_WEST, CHEM_SOUTH)) == [True, True]


def test_guard_points_lie_just_outside_the_doors(chem):
    for o, p in zip(chem.openings, chem.points, strict=True):
        assert not ZONES["chemical_storage"].contains(*p)
        assert 0.0 < math.dist(p, o.centre) <= 1.0


def _walk(track, start, velocity, n, noise, rng, t0=0.0, dt=0.2):
    for k in range(n):
        t = t0 + k * dt
        x, y = start[0] + velocity[0] * t, start[1] + velocity[1] * t
        track.update(t, x + rng.normal(0, noise), y + rng.normal(0, noise))
    return t0 + (n - 1) * dt


def test_kalman_prediction_of_constant_velocity_walk():
    rng = np.random.default_rng(1)
    track = IntruderTrack(measurement_noise=0.1)
    start, v = (56.0, 38.0), (-0.8, -0.6)
    t = _walk(track, start, v, 10, 0.1, rng)
    for horizon in (0.0, 1.0):
        truth = (start[0] + v[0] * (t + horizon), start[1] + v[1] * (t + horizon))
        assert math.dist(track.predict(horizon), truth) < 0.3, horizon


def test_two_robots_one_per_door_optimal(chem):
    rng = np.random.default_rng(2)
    track = IntruderTrack()
    _walk(track, (56.0, 36.0), (-0.5, -0.4), 10, 0.1, rng)
    robots = {"g1_0": (40.0, 22.0), "g1_1": (38.0, 34.0)}
    plan = plan_perimeter(track, ZONES["chemical_storage"], FACILITY, robots,
                          planner=PerimeterPlanner(ZONES["chemical_storage"], FACILITY))
    assert set(plan) == set(robots)
    doors = {r: _door_of(chem, p) for r, p in plan.items()}
    assert sorted(any(_near(d, door) for d in doors.values()) for door in (CHEM_WEST, CHEM_SOUTH)) == [True, True]
    # Brute force over all permutations of the two guard points.
    ids = sorted(robots)
    cost = lambda perm: sum(chem.distances_to_points(robots[r])[k] for r, k in zip(ids, perm))
    best = min(itertools.permutations(range(len(chem.points))), key=cost)
    got = tuple(chem.points.index(plan[r]) for r in ids)
    assert cost(got) == pytest.approx(cost(best))
    # The robot in the pipe-rack aisle by the west door takes the west door.
    assert _near(doors["g1_1"], CHEM_WEST)


def test_one_robot_takes_the_door_nearest_the_predicted_intruder():
    rng = np.random.default_rng(3)
    for start, v, door in (((58.0, 38.0), (-0.6, -0.6), CHEM_SOUTH),   # heading for the south door
                           ((58.0, 30.0), (-1.2, 0.2), CHEM_WEST)):    # heading for the west door
        planner = PerimeterPlanner(ZONES["chemical_storage"], FACILITY)
        track = IntruderTrack()
        _walk(track, start, v, 10, 0.05, rng)
        plan = planner.plan(track, {"g1_0": (30.0, 20.0)}, horizon_s=5.0)
        assert list(plan) == ["g1_0"]
        assert _near(_door_of(planner, plan["g1_0"]), door), (start, track.predict(5.0))


def test_replanning_keeps_both_doors_and_does_not_swap():
    planner = PerimeterPlanner(ZONES["chemical_storage"], FACILITY)
    rng = np.random.default_rng(4)
    track = IntruderTrack()
    robots = {"g1_0": [47.0, 20.0], "g1_1": [40.0, 31.0]}
    history = []
    t = 0.0
    for k in range(30):  # the intruder walks from the north-west corner toward the south door
        t = k * 0.3
        track.update(t, 46.0 + 0.15 * t + rng.normal(0, 0.1), 38.0 - 1.2 * t + rng.normal(0, 0.1))
        plan = planner.plan(track, {r: tuple(p) for r, p in robots.items()})
        assert len(set(plan.values())) == 2  # both doors guarded
        history.append(dict(plan))
        for r, goal in plan.items():  # robots walk 0.4 m toward their points each update
            p = np.array(robots[r])
            d = np.array(goal) - p
            robots[r] = list(p + d * min(1.0, 0.4 / max(np.linalg.norm(d), 1e-9)))
    assert all(h == history[0] for h in history)


def test_hysteresis_stops_swaps_for_small_gains():
    planner = PerimeterPlanner(ZONES["chemical_storage"], FACILITY, swap_margin=2.0)
    # Two robots about equally far from both doors, in the aisle south-west of the zone.
    a, b = (46.0, 28.0), (46.2, 28.2)
    first = planner.plan((52.0, 33.0), {"g1_0": a, "g1_1": b})
    flipped = planner.plan((52.0, 33.0), {"g1_0": b, "g1_1": a})
    assert flipped == first  # swapping would save well under the margin
    # A big gain does move them: put each robot right at the other's door.
    far = {r: planner.points[1 - planner.points.index(p)] for r, p in first.items()}
    moved = planner.plan((52.0, 33.0), far)
    assert moved == {r: far[r] for r in far}


def test_the_map_gets_each_intruders_trail_and_predicted_path(tmp_path):
    from control_center.goals import GoalBook
    from control_center.intruders import HORIZON, PerimeterService
    from control_center.store import AlertStore
    from shared.keys import Keys
    from shared.messages import IntruderSighting

    keys = Keys()
    with AlertStore(tmp_path / "c.db") as store:
        service, book = PerimeterService(FACILITY, keys, store), GoalBook(store, "t")
        assert service.views() == ()
        for k in range(10):  # walking east at 1 m/s through the chemical store
            service.on_sighting(keys.intruder("g1_0"), IntruderSighting(
                robot_id="g1_0", alert_id="g1_0-1", zone="chemical_storage", stamp=100.0 + k,
                position=(48.0 + k * 1.0, 32.0), velocity=(1.0, 0.0)))
            service.step(100.0 + k, {}, book)
        (view,) = service.views()
        assert view.zone == "chemical_storage" and len(view.trail) == 10
        assert [round(x) for x, _ in view.trail[-3:]] == [55, 56, 57]
        assert len(view.predicted) == int(HORIZON)
        xs = [x for x, _ in view.predicted]
        assert xs == sorted(xs) and xs[0] == pytest.approx(58.0, abs=0.3) and xs[-1] == pytest.approx(62.0, abs=0.6)
        assert all(y == pytest.approx(32.0, abs=0.1) for _, y in view.predicted)
        service.step(100.0 + 9 + service.lost_after + 1, {}, book)  # lost: the perimeter and its view go
        assert service.views() == ()
