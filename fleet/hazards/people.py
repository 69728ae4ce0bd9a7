"""People on the plant floor: workers from the personnel roster and intruders.

A person walks a loop of waypoints on free floor at walking speed, after walking once along
an entry path to the loop's start when there is one (an intruder walking in to a zone and then
about inside it). Paths come from A* on a
0.2 m occupancy grid of the facility's obstacle footprints grown by the person's radius
(8-connected, no corner cutting), shortened by line-of-sight, so a person never enters an
obstacle. Body surface temperatures: skin 34 degC, clothing 30 degC (what a thermal camera
sees of a clothed person), a helmet 27 degC.
"""

from __future__ import annotations

import heapq
import itertools
import math
from dataclasses import dataclass, field

import cv2
import numpy as np
import numpy.typing as npt

from shared.facility import Facility

PERSON_RADIUS = 0.3
GRID_RES = 0.2
SKIN_TEMP = 34.0
CLOTHING_TEMP = 30.0
HELMET_TEMP = 27.0
WALK_SPEED = 1.2


@dataclass(frozen=True)
class Appearance:
    """What a camera sees: colours are RGB 0..1."""

    shirt: tuple[float, float, float]
    trousers: tuple[float, float, float]
    skin: tuple[float, float, float] = (0.85, 0.67, 0.52)
    helmet: tuple[float, float, float] | None = None
    vest: tuple[float, float, float] | None = None
    height: float = 1.75


@dataclass(frozen=True)
class PersonSpec:
    """Who someone is. `authorized` False and `role` None for an intruder."""

    person_id: str
    name: str
    role: str | None
    appearance: Appearance
    authorized: bool = True


@dataclass
class Person:
    spec: PersonSpec
    path: npt.NDArray[np.float64]
    """(K, 2) closed loop of floor points the person walks, in order."""
    entry: npt.NDArray[np.float64] | None = None
    """(J, 2) open path walked once before the loop, ending at the loop's start; None: none."""
    appear_at: float = 0.0
    leave_at: float = math.inf
    speed: float = WALK_SPEED
    phase0: float = 0.0
    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    gait_phase: float = 0.0
    active: bool = False
    _cum: npt.NDArray[np.float64] = field(default=None, repr=False)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        closed = np.vstack([self.path, self.path[:1]])
        self._cum = _arc_lengths(closed)
        self._closed = closed
        self._entry_cum = _arc_lengths(self.entry) if self.entry is not None else np.zeros(1)
        self.update(self.appear_at)
        self.active = False

    def update(self, t: float) -> None:
        """Place the person at time t (walking the loop from its start at appear_at)."""
        self.active = self.appear_at <= t < self.leave_at
        walked = max(t - self.appear_at, 0.0) * self.speed
        entry_len, total = self._entry_cum[-1], self._cum[-1]
        if self.entry is not None and walked < entry_len:
            points, cum, s = self.entry, self._entry_cum, walked
        elif total <= 1e-9:
            self.x, self.y = self.path[0]
            self.gait_phase = 0.0
            return
        else:
            points, cum, s = self._closed, self._cum, (walked - entry_len) % total
        k = min(int(np.searchsorted(cum, s, side="right") - 1), len(points) - 2)
        a, b = points[k], points[k + 1]
        u = (s - cum[k]) / max(cum[k + 1] - cum[k], 1e-9)
        self.x, self.y = (a + u * (b - a)).tolist()
        self.yaw = math.atan2(b[1] - a[1], b[0] - a[0])
        stride = 1.4  # metres per gait cycle
        self.gait_phase = 2 * math.pi * (max(t - self.appear_at, 0.0) * self.speed / stride) + self.phase0


def _arc_lengths(points: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Cumulative length along a polyline, from 0."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])


class StandingPerson(Person):
    """A person holding one pose mid-stride (x, y, yaw, gait_phase as constructed, or as set
    later), who never walks: data-set rendering poses people this way."""

    def update(self, t: float) -> None:
        self.active = self.appear_at <= t < self.leave_at


class FloorGrid:
    """Free floor for a person: the facility's obstacle footprints grown by PERSON_RADIUS."""

    def __init__(self, facility: Facility, resolution: float = GRID_RES,
                 radius: float = PERSON_RADIUS) -> None:
        self.res = resolution
        xmin, ymin, xmax, ymax = facility.bounds
        self.origin = (xmin, ymin)
        self.shape = (int(math.ceil((ymax - ymin) / resolution)), int(math.ceil((xmax - xmin) / resolution)))
        occ = np.zeros(self.shape, dtype=np.uint8)
        for poly in facility.obstacle_footprints():
            cells = np.round((poly - self.origin) / resolution - 0.5).astype(np.int32)
            cv2.fillPoly(occ, [cells.reshape(-1, 1, 2)], 1)
        occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = 1
        dist = cv2.distanceTransform((1 - occ).astype(np.uint8), cv2.DIST_L2, 5) * resolution
        # A cell is free when its centre is more than `radius` (plus half a cell) from any obstacle.
        self.free = dist > radius + resolution * 0.75
        self.footprints = facility.obstacle_footprints()

    def cell(self, x: float, y: float) -> tuple[int, int]:
        return (int((y - self.origin[1]) / self.res), int((x - self.origin[0]) / self.res))

    def point(self, cell: tuple[int, int]) -> tuple[float, float]:
        r, c = cell
        return (self.origin[0] + (c + 0.5) * self.res, self.origin[1] + (r + 0.5) * self.res)

    def is_free(self, x: float, y: float) -> bool:
        r, c = self.cell(x, y)
        return 0 <= r < self.shape[0] and 0 <= c < self.shape[1] and bool(self.free[r, c])

    def nearest_free(self, x: float, y: float, max_r: float = 3.0) -> tuple[float, float] | None:
        r0, c0 = self.cell(x, y)
        n = int(max_r / self.res)
        best, best_d = None, math.inf
        for r in range(max(r0 - n, 0), min(r0 + n + 1, self.shape[0])):
            for c in range(max(c0 - n, 0), min(c0 + n + 1, self.shape[1])):
                if self.free[r, c]:
                    d = (r - r0) ** 2 + (c - c0) ** 2
                    if d < best_d:
                        best, best_d = (r, c), d
        return None if best is None else self.point(best)

    def line_free(self, a: tuple[float, float], b: tuple[float, float]) -> bool:
        n = max(2, int(math.dist(a, b) / (self.res / 2)) + 1)
        for u in np.linspace(0.0, 1.0, n):
            if not self.is_free(a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1])):
                return False
        return True

    def path(self, a: tuple[float, float], b: tuple[float, float]) -> list[tuple[float, float]] | None:
        """Shortest free path from a to b (both must be free), line-of-sight shortened."""
        start, goal = self.cell(*a), self.cell(*b)
        if not (self.is_free(*a) and self.is_free(*b)):
            return None
        if self.line_free(a, b):
            return [a, b]
        free = self.free
        h = lambda c: math.hypot(c[0] - goal[0], c[1] - goal[1])  # noqa: E731
        g = {start: 0.0}
        came: dict[tuple[int, int], tuple[int, int]] = {}
        heap = [(h(start), start)]
        steps = [(-1, 0, 1.0), (1, 0, 1.0), (0, -1, 1.0), (0, 1, 1.0),
                 (-1, -1, math.sqrt(2)), (-1, 1, math.sqrt(2)), (1, -1, math.sqrt(2)), (1, 1, math.sqrt(2))]
        rows, cols = self.shape
        while heap:
            _, cur = heapq.heappop(heap)
            if cur == goal:
                break
            gc = g[cur]
            for dr, dc, cost in steps:
                nr, nc = cur[0] + dr, cur[1] + dc
                if not (0 <= nr < rows and 0 <= nc < cols) or not free[nr, nc]:
                    continue
                if dr and dc and not (free[cur[0] + dr, cur[1]] and free[cur[0], cur[1] + dc]):
                    continue
                ng = gc + cost
                if ng < g.get((nr, nc), math.inf):
                    g[(nr, nc)] = ng
                    came[(nr, nc)] = cur
                    heapq.heappush(heap, (ng + h((nr, nc)), (nr, nc)))
        if goal not in g:
            return None
        cells = [goal]
        while cells[-1] != start:
            cells.append(came[cells[-1]])
        pts = [a] + [self.point(c) for c in reversed(cells[1:-1])] + [b]
        # Line-of-sight shortcutting.
        out = [pts[0]]
        k = 0
        while k < len(pts) - 1:
            j = len(pts) - 1
            while j > k + 1 and not self.line_free(pts[k], pts[j]):
                j -= 1
            out.append(pts[j])
            k = j
        return out

    def loop(self, waypoints: list[tuple[float, float]]) -> npt.NDArray[np.float64]:
        """A closed walking loop through free versions of the waypoints."""
        free_wps = self._free(waypoints)
        if len(free_wps) == 1:
            return np.asarray(free_wps, dtype=float)
        pts = self._chain(free_wps + free_wps[:1])
        return np.asarray(pts or free_wps[:1], dtype=float)

    def entry(self, waypoints: list[tuple[float, float]], loop_start: tuple[float, float]
              ) -> npt.NDArray[np.float64] | None:
        """An open walking path through free versions of the waypoints to `loop_start` (a
        loop's first point); None without waypoints or a way."""
        if not waypoints:
            return None
        pts = self._chain(self._free(waypoints) + [loop_start])
        return np.asarray([*pts, loop_start], dtype=float) if pts else None

    def _free(self, waypoints: list[tuple[float, float]]) -> list[tuple[float, float]]:
        free_wps = [p for p in (w if self.is_free(*w) else self.nearest_free(*w) for w in waypoints) if p is not None]
        if not free_wps:
            raise ValueError(f"no free floor near any of {waypoints}")
        return free_wps

    def _chain(self, points: list[tuple[float, float]]) -> list[tuple[float, float]]:
        """Free paths from each point to the next, joined (each leg's last point left off)."""
        pts: list[tuple[float, float]] = []
        for a, b in itertools.pairwise(points):
            seg = self.path(a, b)
            if seg is not None:
                pts += seg[:-1]
        return pts

    def random_free_point(self, rng: np.random.Generator, polygon: npt.ArrayLike | None = None,
                          tries: int = 200) -> tuple[float, float] | None:
        """A free floor point, inside `polygon` when given."""
        if polygon is not None:
            poly = np.asarray(polygon, dtype=float)
            lo, hi = poly.min(axis=0), poly.max(axis=0)
            path = poly.astype(np.float32).reshape(-1, 1, 2)
        else:
            lo = np.array(self.origin)
            hi = lo + np.array([self.shape[1], self.shape[0]]) * self.res
            path = None
        for _ in range(tries):
            x, y = rng.uniform(lo, hi)
            if path is not None and cv2.pointPolygonTest(path, (float(x), float(y)), False) < 0:
                continue
            if self.is_free(x, y):
                return (float(x), float(y))
        return None
