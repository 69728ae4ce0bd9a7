"""Goes to a goal: D* Lite over the layered map for the route, MPPI for the velocity (L5)."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import numpy.typing as npt

from robot_agent.planning.dstar_lite import DStarLite
from robot_agent.planning.mppi import MPPI
from robot_agent.planning.obstacle_layer import ObstacleLayer
from robot_agent.planning.route_field import nearest_free_cell

Cell = tuple[int, int]
Twist = tuple[float, float, float]

FRESH_SEARCH_CELLS = 30_000
"""A map change this large is searched afresh rather than repaired. D* Lite's repair visits
every changed cell and its neighbours: closing or reopening the production floor for a
discharge (88,000 cells at 0.1 m) took 0.6-2.2 s on one core of the 2-core test machine, with
the agent's control loop and its state reports stalled, where a fresh search took 0.01-0.8 s.
A zone of 15,000 cells is repaired in 0.1-0.4 s, about as fast as searched afresh."""


class Navigator:
    """Holds one D* Lite search per goal and replans it incrementally as the map changes."""

    def __init__(self, layer: ObstacleLayer, mppi: MPPI, lookahead_m: float = 4.0,
                 fresh_search_cells: float = FRESH_SEARCH_CELLS) -> None:
        """Args:
            layer: the map the planners use.
            mppi: the local planner.
            lookahead_m: how much of the global path MPPI follows at once, metres.
            fresh_search_cells: see FRESH_SEARCH_CELLS (inf: always repair).
        """
        self.layer = layer
        self.mppi = mppi
        self.lookahead_m = lookahead_m
        self.fresh_search_cells = fresh_search_cells
        self.goal: tuple[float, float] | None = None
        self._dstar: DStarLite | None = None
        self._path_start: Cell | None = None
        """Start cell `path_xy` was extracted from; None when it must be extracted again."""
        self.path_xy: npt.NDArray[np.float64] = np.zeros((0, 2))

    def set_goal(self, goal_xy: tuple[float, float], pose_xy: tuple[float, float]) -> None:
        """Start a new search towards `goal_xy` from the robot's position."""
        grid = self.layer.static
        self.goal = goal_xy
        self._dstar = DStarLite(self.layer.inflated, self._free_cell(pose_xy),
                                self._free_cell(goal_xy), grid.resolution)
        self._path_start = None
        self.mppi.reset()

    def clear_goal(self) -> None:
        self.goal, self._dstar, self._path_start = None, None, None
        self.path_xy = np.zeros((0, 2))

    def map_changed(self, changed: Mapping[Cell, bool]) -> None:
        """Tell the search which inflated cells the obstacle layer changed."""
        if self._dstar is None or not changed:
            return
        if len(changed) >= self.fresh_search_cells:
            self._dstar = DStarLite(self.layer.inflated, self._dstar.start, self._dstar.goal,
                                    self.layer.static.resolution)
        else:
            self._dstar.update_cells(changed)
        self._path_start = None

    def step(self, pose: tuple[float, float, float], velocity: Twist) -> Twist | None:
        """One control period: the velocity command, or None when no route exists now."""
        if self._dstar is None or self.goal is None:
            return None
        start = self._free_cell(pose[:2])
        if start != self._path_start:  # the route only changes when the start cell or the map does
            self._dstar.update_start(start)
            self._path_start = start
            if not math.isfinite(self._dstar.path_cost()):
                self.path_xy = np.zeros((0, 2))
            else:
                self.path_xy = self.layer.static.cells_to_world(self._dstar.path())
                self.path_xy[-1] = self.goal  # the exact goal, not its cell centre
        if len(self.path_xy) == 0:
            return None
        steps = max(2, int(self.lookahead_m / self.layer.static.resolution))
        command, _ = self.mppi.compute(pose, velocity, self.path_xy[:steps], self.goal, self.layer.local)
        return command

    def _free_cell(self, xy: tuple[float, float]) -> Cell:
        """The cell under `xy`, or the nearest cell free in the inflated map (route_field.nearest_free_cell)."""
        return nearest_free_cell(self.layer.inflated, self.layer.static.world_to_cell(*xy))
