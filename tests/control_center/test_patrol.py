"""Patrol splitting: geodesic distances, the min-max mTSP search, assignment to robots."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from control_center import mtsp
from control_center.geodesic import GeodesicMap
from control_center.patrol import PatrolPlanner
from shared.facility import load_facility, parse_facility


def euclidean(points: list[tuple[float, float]]) -> np.ndarray:
    p = np.asarray(points, float)
    return np.linalg.norm(p[:, None] - p[None], axis=-1)


def facility_yaml(checkpoints: list[tuple[float, float]], walls: str = "", size=(40, 10)) -> str:
    cps = "\n".join(f"  - {{id: cp_{i}, position: [{x}, {y}]}}" for i, (x, y) in enumerate(checkpoints))
    return (f"name: test\nbounds: {{xmin: 0, ymin: 0, xmax: {size[0]}, ymax: {size[1]}}}\n"
            f"walls:\n{walls or '  []'}\ncheckpoints:\n{cps}\n").replace("walls:\n  []", "walls: []")


SQUARE = euclidean([(0, 0), (10, 0), (10, 10), (0, 10)])


# ---------------------------------------------------------------- hand-worked cases


def test_loop_length_closes_the_loop():
    assert mtsp.loop_length([0, 1, 2, 3], SQUARE) == pytest.approx(40.0)
    assert mtsp.loop_length([0, 2], SQUARE) == pytest.approx(2 * math.sqrt(200))
    assert mtsp.loop_length([3], SQUARE) == 0.0
    assert mtsp.loop_length([], SQUARE) == 0.0


def test_two_opt_uncrosses_a_bow_tie():
    # 0 -> 2 -> 1 -> 3 crosses itself: 10 + 2*14.14 + 10 = 48.3 m; the square is 40 m.
    assert mtsp.loop_length([0, 2, 1, 3], SQUARE) == pytest.approx(20 + 2 * math.sqrt(200))
    better = mtsp.improve_route([0, 2, 1, 3], SQUARE)
    assert mtsp.loop_length(better, SQUARE) == pytest.approx(40.0)
    assert sorted(better) == [0, 1, 2, 3]


def test_split_of_a_square_tour():
    # Two robots: each takes one side and walks it there and back (2 x 10 m).
    routes = mtsp.split_tour([0, 1, 2, 3], SQUARE, 2)
    assert sorted(map(sorted, routes)) in ([[0, 1], [2, 3]], [[0, 3], [1, 2]])
    assert max(mtsp.loop_length(r, SQUARE) for r in routes) == pytest.approx(20.0)
    # Four robots: one corner each, nothing to walk; six robots: two hold.
    assert max(mtsp.loop_length(r, SQUARE) for r in mtsp.split_tour([0, 1, 2, 3], SQUARE, 4)) == 0.0
    six = mtsp.split_tour([0, 1, 2, 3], SQUARE, 6)
    assert len(six) == 6 and sum(map(len, six)) == 4 and six.count([]) == 2


def test_two_far_clusters_go_one_to_each_robot():
    west = [(2, 2), (4, 3), (3, 6), (5, 8), (2, 8)]
    east = [(36, 2), (38, 4), (35, 6), (37, 8)]
    facility = parse_facility(facility_yaml(west + east))
    plan = PatrolPlanner(facility).plan({"r_east": (39.0, 5.0), "r_west": (1.0, 5.0)})
    assert sorted(plan.loops["r_west"]) == sorted(f"cp_{i}" for i in range(5))
    assert sorted(plan.loops["r_east"]) == sorted(f"cp_{i}" for i in range(5, 9))
    # Each loop starts at the checkpoint nearest its robot.
    assert plan.loops["r_west"][0] in ("cp_0", "cp_2")
    assert plan.loops["r_east"][0] == "cp_6"
    assert plan.longest == pytest.approx(max(plan.lengths.values()))


def test_geodesic_distance_goes_around_a_wall():
    # A wall from (10, 0) to (10, 7), 0.3 m thick; the gap above it is 3 m wide. From (5, 2)
    # to (15, 2) the robot (radius 0.3) must round the wall's end at about (10, 7.45):
    # 2 * hypot(5, 5.45) = 14.8 m, against 10 m as the crow flies.
    walls = "  - {id: w, from: [10, 0], to: [10, 7], thickness: 0.3}"
    facility = parse_facility(facility_yaml([(5, 2), (15, 2)], walls, size=(20, 10)))
    gm = GeodesicMap(facility)
    d = gm.checkpoint_matrix()[0, 1]
    assert d > 10.0
    assert d == pytest.approx(2 * math.hypot(5, 5.45), rel=0.04)
    assert gm.distance((5, 2), (15, 2)) == pytest.approx(d)
    # With no wall in the way the grid distance is the straight line, up to the grid.
    assert gm.distance((5, 8.5), (15, 8.5)) == pytest.approx(10.0, abs=0.21)


def test_geodesic_snaps_points_inside_obstacles_to_free_space():
    walls = "  - {id: w, from: [10, 0], to: [10, 7], thickness: 0.3}"
    gm = GeodesicMap(parse_facility(facility_yaml([(5, 2), (15, 2)], walls, size=(20, 10))))
    # A point on the wall itself still gets a finite distance to both checkpoints.
    d = gm.to_checkpoints((10.0, 3.0))
    assert np.all(d < 20.0)


# ---------------------------------------------------------------- search properties

points = st.lists(st.tuples(st.floats(0, 50), st.floats(0, 30)), min_size=1, max_size=14)


@settings(max_examples=40, deadline=None)
@given(pts=points, k=st.integers(1, 5), seed=st.integers(0, 2**16))
def test_every_stop_once_and_never_worse_than_the_tour_split(pts, k, seed):
    dist = euclidean(pts)
    routes = mtsp.min_max_routes(dist, k, seed=seed, restarts=2)
    assert len(routes) == k
    assert sorted(itertools.chain(*routes)) == list(range(len(pts)))
    baseline = mtsp.split_tour(mtsp.solve_tsp(dist, np.random.default_rng(seed)), dist, k)
    assert mtsp.objective(routes, dist)[0] <= mtsp.objective(baseline, dist)[0] + 1e-9


def _optimum_two_loops(dist: np.ndarray) -> float:
    # Brute force: every split into two sets, each toured optimally.
    n = len(dist)

    def tour(nodes: list[int]) -> float:
        if len(nodes) < 2:
            return 0.0
        first, rest = nodes[0], nodes[1:]
        return min(mtsp.loop_length([first, *p], dist) for p in itertools.permutations(rest))

    best = math.inf
    for mask in range(1 << (n - 1)):  # stop n-1 always in the second set: halves the work
        a = [i for i in range(n) if mask >> i & 1]
        b = [i for i in range(n) if not mask >> i & 1]
        best = min(best, max(tour(a), tour(b)))
    return best


@pytest.mark.parametrize("seed", range(4))
def test_matches_the_brute_force_optimum_on_small_instances(seed):
    pts = np.random.default_rng(100 + seed).uniform(0, 40, size=(7, 2))
    dist = euclidean(pts.tolist())
    found = mtsp.objective(mtsp.min_max_routes(dist, 2, seed=seed), dist)[0]
    assert found == pytest.approx(_optimum_two_loops(dist), rel=1e-9)


def test_deterministic_for_a_seed():
    facility = load_facility("default")
    robots = {"g1_0": (46.0, 15.0), "g1_1": (46.0, 18.0), "g1_2": (46.0, 21.0)}
    a = PatrolPlanner(facility, seed=7).plan(robots)
    b = PatrolPlanner(facility, seed=7).plan(robots)
    assert a == b


@pytest.mark.parametrize("n_robots", [1, 2, 3, 6])
def test_default_plant_split(n_robots):
    facility = load_facility("default")
    planner = PatrolPlanner(facility)
    robots = {f"g1_{i}": (46.0 + 3 * (i // 3), 15.0 + 3 * (i % 3)) for i in range(n_robots)}
    plan = planner.plan(robots)
    every = sorted(c.id for c in facility.checkpoints)
    assert sorted(itertools.chain(*plan.loops.values())) == every
    rng = np.random.default_rng(planner.seed)
    dist = planner.distances
    baseline = mtsp.split_tour(mtsp.solve_tsp(dist, rng), dist, n_robots)
    assert plan.longest <= mtsp.objective(baseline, dist)[0] + 1e-9
    # Sharing the work shortens the longest loop.
    if n_robots > 1:
        assert plan.longest < planner.plan({"g1_0": (46.0, 15.0)}).longest


@settings(max_examples=60, deadline=None)
@given(pts=st.lists(st.tuples(st.floats(0, 50), st.floats(0, 30)), min_size=2, max_size=12),
       cut=st.integers(1, 11), seed=st.integers(0, 1000))
def test_move_deltas_equal_recomputed_lengths(pts, cut, seed):
    # The inter-route search prices moves from deltas; they must equal the lengths it gets.
    dist = euclidean(pts)
    perm = np.random.default_rng(seed).permutation(len(pts))
    a, b = perm[: min(cut, len(pts) - 1)], perm[min(cut, len(pts) - 1):]
    la = mtsp.loop_length(a.tolist(), dist)
    after = mtsp._lengths_after_removal(a, la, dist)
    swap = mtsp._swap_lengths(a, b, la, dist)
    for p in range(len(a)):
        rest = [int(v) for i, v in enumerate(a) if i != p]
        assert after[p] == pytest.approx(mtsp.loop_length(rest, dist), abs=1e-9)
        for q, y in enumerate(b):
            assert swap[q, p] == pytest.approx(
                mtsp.loop_length(mtsp._insert_best(rest, int(y), dist), dist), abs=1e-9)
