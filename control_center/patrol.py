"""Patrol planning: split a facility's checkpoints among the live robots.

The split minimises the longest patrol loop (min-max multiple TSP, `control_center.mtsp`)
on walking distances through the plant (`control_center.geodesic`). Each loop then goes to
the robot nearest to it (a linear assignment on robot-to-loop distance) and is rotated to
start at the checkpoint nearest that robot, so nobody crosses the plant to begin.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from control_center import mtsp
from control_center.geodesic import GeodesicMap, geodesic_map
from shared.facility import Facility


@dataclass(frozen=True)
class PatrolPlan:
    """One patrol assignment for the whole fleet.

    Attributes:
        loops: robot id -> checkpoint ids in visiting order (closed back to the first);
            empty when the robot has nothing to patrol (more robots than checkpoints).
        lengths: robot id -> walking length of its loop, metres.
    """

    loops: Mapping[str, tuple[str, ...]]
    lengths: Mapping[str, float]

    @property
    def longest(self) -> float:
        """The longest loop, metres: what the split minimises."""
        return max(self.lengths.values(), default=0.0)


class PatrolPlanner:
    """Plans patrol loops for a facility; deterministic given the seed.

    Args:
        facility: the plant whose checkpoints are patrolled.
        seed: fixes the search's random choices.
        restarts: clustering seeds tried besides the single-tour split.
    """

    def __init__(self, facility: Facility, *, seed: int = 0, restarts: int = 6) -> None:
        self.facility = facility
        self.seed = seed
        self.restarts = restarts
        self.geodesic: GeodesicMap = geodesic_map(facility)
        self.distances = self.geodesic.checkpoint_matrix()
        self._ids = self.geodesic.checkpoint_ids

    def plan(self, robots: Mapping[str, tuple[float, float]]) -> PatrolPlan:
        """Split the checkpoints among `robots` (id -> current (x, y)).

        The split depends only on how many robots there are; which robot walks which loop
        depends on where they stand.
        """
        ids = sorted(robots)
        if not ids:
            return PatrolPlan({}, {})
        routes = mtsp.min_max_routes(self.distances, len(ids), seed=self.seed, restarts=self.restarts)
        # to_cp[r, c]: walking distance from robot r to checkpoint c.
        to_cp = np.array([self.geodesic.to_checkpoints(robots[r]) for r in ids])
        cost = np.array([[to_cp[r, route].min() if route else 0.0 for route in routes]
                         for r in range(len(ids))])
        rows, cols = linear_sum_assignment(cost)
        loops, lengths = {}, {}
        for r, c in zip(rows, cols, strict=True):
            route = routes[c]
            if route:
                start = int(np.argmin(to_cp[r, route]))
                route = route[start:] + route[:start]
            loops[ids[r]] = tuple(self._ids[i] for i in route)
            lengths[ids[r]] = mtsp.loop_length(route, self.distances)
        return PatrolPlan(loops, lengths)
