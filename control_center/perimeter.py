"""Intruder perimeter planning: track an intruder in a zone and send robots to block its exits.

`IntruderTrack` filters noisy (x, y) sightings with a constant-velocity Kalman filter and
predicts where the intruder will be. `exits` finds the openings (doorways) of a zone: the
runs of its boundary where a robot's centre may stand on the geodesic map's free grid.
`PerimeterPlanner.plan` (or the one-shot `plan_perimeter`) puts one guard point just outside
each opening, nearest openings to the predicted intruder position first, and assigns robots
to them by a linear assignment on walking distance; called per track update it keeps the
previous assignment unless the new one is cheaper by a margin, so robots do not swap back and
forth.

Pure logic, no zenoh. Not wired into the control center's tasks: a `PatrolTask` carries
checkpoint ids only, so a perimeter point cannot be sent as a goal without changing shared/.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter
from scipy.optimize import linear_sum_assignment
from scipy.sparse.csgraph import dijkstra

from control_center.geodesic import UNREACHABLE, GeodesicMap, geodesic_map
from shared.facility import Facility, Zone

BOUNDARY_STEP = 0.05
"""Metres between boundary samples when looking for openings."""
MIN_OPENING = 0.1
"""Free boundary runs shorter than this (metres) are not openings."""
STANDOFF = 0.8
"""How far outside an opening its guard point lies, metres."""
SWAP_MARGIN = 2.0
"""Metres of total walking distance a new assignment must save to replace the current one."""


class IntruderTrack:
    """Constant-velocity Kalman track of one intruder: state (x, y, vx, vy), measured (x, y).

    Args:
        measurement_noise: standard deviation of a sighting, metres.
        accel_noise: standard deviation of the unmodelled acceleration, m/s^2.
        initial_speed_std: prior standard deviation of each velocity component, m/s.
    """

    def __init__(self, *, measurement_noise: float = 0.3, accel_noise: float = 0.5,
                 initial_speed_std: float = 1.5) -> None:
        self.accel_noise = accel_noise
        self.kf = KalmanFilter(dim_x=4, dim_z=2)
        self.kf.H = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])
        self.kf.R = np.eye(2) * measurement_noise**2
        self._initial_speed_var = initial_speed_std**2
        self.stamp: float | None = None

    @staticmethod
    def _transition(dt: float) -> np.ndarray:
        return np.array([[1.0, 0, dt, 0], [0, 1.0, 0, dt], [0, 0, 1.0, 0], [0, 0, 0, 1.0]])

    def update(self, stamp: float, x: float, y: float) -> None:
        """Take in a sighting at time `stamp` (seconds)."""
        if self.stamp is None:
            self.kf.x = np.array([x, y, 0.0, 0.0])
            self.kf.P = np.diag([self.kf.R[0, 0], self.kf.R[1, 1],
                                 self._initial_speed_var, self._initial_speed_var])
            self.stamp = stamp
            return
        dt = max(stamp - self.stamp, 0.0)
        if dt > 0:
            self.kf.F = self._transition(dt)
            self.kf.Q = Q_discrete_white_noise(dim=2, dt=dt, var=self.accel_noise**2, block_size=2,
                                               order_by_dim=False)
            self.kf.predict()
        self.kf.update(np.array([x, y]))
        self.stamp = max(stamp, self.stamp)

    @property
    def position(self) -> tuple[float, float]:
        """The filtered position now."""
        self._require()
        return float(self.kf.x[0]), float(self.kf.x[1])

    @property
    def velocity(self) -> tuple[float, float]:
        """The filtered velocity, m/s."""
        self._require()
        return float(self.kf.x[2]), float(self.kf.x[3])

    def predict(self, horizon_s: float) -> tuple[float, float]:
        """Where the intruder will be `horizon_s` seconds after the latest sighting (state unchanged)."""
        self._require()
        x = self._transition(horizon_s) @ self.kf.x
        return float(x[0]), float(x[1])

    def _require(self) -> None:
        if self.stamp is None:
            raise ValueError("IntruderTrack has no sighting yet")


@dataclass(frozen=True)
class Opening:
    """A run of a zone's boundary that can be walked through.

    Attributes:
        centre: midpoint of the run along the boundary, (x, y).
        width: length of the run, metres (of free grid: the doorway less the robot's clearance).
        outward: unit normal of the boundary there, pointing out of the zone.
    """

    centre: tuple[float, float]
    width: float
    outward: tuple[float, float]

    def guard_point(self, gm: GeodesicMap, standoff: float = STANDOFF) -> tuple[float, float]:
        """Just outside the opening, where a robot blocks it; on it if outside is not free."""
        p = (self.centre[0] + self.outward[0] * standoff, self.centre[1] + self.outward[1] * standoff)
        return p if _is_free(gm, p) else self.centre


def _is_free(gm: GeodesicMap, p: Sequence[float]) -> bool:
    xmin, ymin, _, _ = gm.facility.bounds
    h, w = gm.free.shape
    i, j = math.floor((p[1] - ymin) / gm.resolution), math.floor((p[0] - xmin) / gm.resolution)
    return 0 <= i < h and 0 <= j < w and bool(gm.free[i, j])


def find_openings(zone: Zone, facility: Facility, gm: GeodesicMap | None = None) -> list[Opening]:
    """The openings of a zone's boundary, in boundary order."""
    gm = gm or geodesic_map(facility)
    pts = np.asarray(zone.polygon, float)
    samples: list[tuple[float, float, float, float]] = []  # x, y, nx, ny
    for a, b in zip(pts, np.roll(pts, -1, axis=0), strict=True):
        d = b - a
        length = float(np.hypot(*d))
        if length == 0:
            continue
        u = d / length
        normal = np.array([u[1], -u[0]])
        mid = (a + b) / 2
        if zone.contains(*(mid + normal * 0.05)):
            normal = -normal
        for t in np.arange(0.0, length, BOUNDARY_STEP):
            p = a + u * t
            samples.append((p[0], p[1], normal[0], normal[1]))
    free = [_is_free(gm, s[:2]) for s in samples]
    n = len(samples)
    if not any(free):
        return []
    if all(free):
        return [Opening(samples[n // 2][:2], n * BOUNDARY_STEP, samples[n // 2][2:])]
    start = free.index(False)  # begin at a blocked sample so no run wraps around
    runs: list[list[int]] = []
    current: list[int] = []
    for k in range(n):
        idx = (start + k) % n
        if free[idx]:
            current.append(idx)
        elif current:
            runs.append(current)
            current = []
    if current:
        runs.append(current)
    openings = []
    for run in sorted(runs, key=lambda r: r[len(r) // 2]):
        width = len(run) * BOUNDARY_STEP
        if width < MIN_OPENING:
            continue
        x, y, nx, ny = samples[run[len(run) // 2]]
        first, last = samples[run[0]], samples[run[-1]]
        if first[2:] == last[2:]:  # one straight edge: the midpoint of the run's ends
            x, y = (first[0] + last[0]) / 2, (first[1] + last[1]) / 2
        openings.append(Opening((float(x), float(y)), width, (float(nx), float(ny))))
    return openings


def exits(zone: Zone, facility: Facility) -> list[tuple[float, float]]:
    """Centres of the zone's openings: the points where it can be left."""
    return [o.centre for o in find_openings(zone, facility)]


class PerimeterPlanner:
    """Plans and re-plans guard points around one zone's exits.

    Args:
        zone: the zone the intruder is in.
        facility: the plant.
        standoff: how far outside each opening its guard point lies, metres.
        swap_margin: metres of total walking distance a new assignment must save before
            robots are moved off their current guard points.
    """

    def __init__(self, zone: Zone, facility: Facility, *, standoff: float = STANDOFF,
                 swap_margin: float = SWAP_MARGIN) -> None:
        self.zone, self.facility, self.swap_margin = zone, facility, swap_margin
        self.geodesic = geodesic_map(facility)
        self.openings = find_openings(zone, facility, self.geodesic)
        self.points = [o.guard_point(self.geodesic, standoff) for o in self.openings]
        # One Dijkstra from every guard point; the graph is undirected, so these fields give
        # the walking distance from any cell to each point.
        cells = [self.geodesic.cell_of(p) for p in self.points]
        graph = self.geodesic._graph
        self._fields = (dijkstra(graph, directed=False, indices=cells) if cells
                        else np.zeros((0, self.geodesic.free.size)))
        self.assignment: dict[str, int] = {}
        """robot id -> index into `points` of the current plan."""

    def distances_to_points(self, p: Sequence[float]) -> np.ndarray:
        """(n_points,) walking distances from a world point to every guard point, metres."""
        d = self._fields[:, self.geodesic.cell_of(p)] if len(self.points) else np.zeros(0)
        return np.where(np.isfinite(d), d, UNREACHABLE)

    def order(self, intruder_xy: Sequence[float]) -> list[int]:
        """Guard point indices, nearest first to the given intruder position (walking distance)."""
        d = self.distances_to_points(intruder_xy)
        return sorted(range(len(self.points)), key=lambda k: (d[k], k))

    def plan(self, track: IntruderTrack | Sequence[float], robot_positions: Mapping[str, Sequence[float]],
             horizon_s: float = 5.0) -> dict[str, tuple[float, float]]:
        """robot id -> guard point, at most one robot per opening; call per track update.

        With fewer robots than openings the openings nearest the predicted intruder position
        are guarded; robots beyond the number of openings get nothing.
        """
        target = track.predict(horizon_s) if isinstance(track, IntruderTrack) else tuple(track)
        ids = sorted(robot_positions)
        if not ids or not self.points:
            self.assignment = {}
            return {}
        chosen = self.order(target)[:len(ids)]
        cost = np.array([self.distances_to_points(robot_positions[r])[chosen] for r in ids])
        rows, cols = linear_sum_assignment(cost)
        best = {ids[r]: chosen[c] for r, c in zip(rows, cols, strict=True)}
        best_cost = float(cost[rows, cols].sum())
        kept = self._keep_previous(ids, chosen, cost)
        if kept is not None and kept[1] - best_cost < self.swap_margin:
            best = kept[0]
        self.assignment = best
        return {r: self.points[k] for r, k in best.items()}

    def _keep_previous(self, ids: list[str], chosen: list[int],
                       cost: np.ndarray) -> tuple[dict[str, int], float] | None:
        """The plan that leaves robots on their previous points still chosen, with its cost."""
        keep = {r: k for r, k in self.assignment.items() if r in ids and k in chosen}
        if not keep:
            return None
        rest_r = [i for i, r in enumerate(ids) if r not in keep]
        rest_c = [j for j, k in enumerate(chosen) if k not in keep.values()]
        plan = dict(keep)
        total = sum(float(cost[ids.index(r), chosen.index(k)]) for r, k in keep.items())
        if rest_r and rest_c:
            sub = cost[np.ix_(rest_r, rest_c)]
            rr, cc = linear_sum_assignment(sub)
            for r, c in zip(rr, cc, strict=True):
                plan[ids[rest_r[r]]] = chosen[rest_c[c]]
            total += float(sub[rr, cc].sum())
        return plan, total


def plan_perimeter(track: IntruderTrack, zone: Zone, facility: Facility,
                   robot_positions: Mapping[str, Sequence[float]], horizon_s: float = 5.0,
                   planner: PerimeterPlanner | None = None) -> dict[str, tuple[float, float]]:
    """robot id -> guard point blocking one of the zone's exits (see `PerimeterPlanner.plan`).

    Pass the same `planner` on every update to keep assignments stable between re-plans.
    """
    planner = planner or PerimeterPlanner(zone, facility)
    return planner.plan(track, robot_positions, horizon_s)
