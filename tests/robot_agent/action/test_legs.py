"""Legs: one owner's intent at a time turned into velocity commands over the real navigation stack."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot_agent.action.legs import ARRIVE_M, FACE_TOLERANCE, STILL, Intent, Legs
from robot_agent.planning.mppi import MPPI, MPPIConfig
from robot_agent.planning.navigator import Navigator
from robot_agent.planning.obstacle_layer import ObstacleLayer
from robot_agent.planning.occupancy import OccupancyGrid
from robot_agent.planning.zone_cells import ZoneCells
from shared.facility import load_facility

DT = 0.05
FACILITY = load_facility("default")


def _legs() -> Legs:
    static = OccupancyGrid.from_polygons(*FACILITY.bounds, FACILITY.obstacle_footprints(), 0.1)
    return Legs(Navigator(ObstacleLayer(static, 0.45), MPPI(MPPIConfig(seed=0, model_dt=DT))))


def _run(legs: Legs, owner: object, intent: Intent, pose: np.ndarray, steps: int) -> np.ndarray:
    """Closed loop on the ideal omnidirectional model until the intent has arrived."""
    v = STILL
    for _ in range(steps):
        v = legs.drive(owner, intent, tuple(pose), v)
        if intent.arrived:
            break
        c, s = math.cos(pose[2]), math.sin(pose[2])
        pose = pose + DT * np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])
    return pose


def test_walks_to_the_goal_then_turns_to_face_the_point() -> None:
    legs = _legs()
    goal, face = (24.0, 22.0), (24.0, 12.0)  # then look south, at the conveyor
    intent = Intent(goal=goal, face=face)
    pose = _run(legs, "response", intent, np.array([18.0, 22.0, 0.0]), 800)
    assert intent.arrived and intent.walked and not intent.blocked and intent.remaining_m == 0.0
    assert math.dist(pose[:2], goal) <= ARRIVE_M
    heading = math.atan2(face[1] - pose[1], face[0] - pose[0])
    assert abs((heading - pose[2] + math.pi) % (2 * math.pi) - math.pi) <= FACE_TOLERANCE
    assert legs.drive("response", intent, tuple(pose), STILL) == STILL  # done: it stands


def test_holding_stands_still_and_facing_turns_on_the_spot() -> None:
    legs = _legs()
    hold = Intent.hold()
    assert legs.drive("a", hold, (20.0, 22.0, 0.0), (0.5, 0.0, 0.0)) == STILL and hold.arrived
    turn = Intent(face=(20.0, 30.0))  # 90 degrees to the left
    vx, vy, wz = legs.drive("a", turn, (20.0, 22.0, 0.0), STILL)
    assert (vx, vy) == (0.0, 0.0) and wz > 0 and not turn.arrived


def test_the_navigator_follows_whoever_drives_and_resumes_a_walk() -> None:
    legs = _legs()
    a, b = Intent(goal=(30.0, 22.0)), Intent(goal=(10.0, 22.0))
    pose = (20.0, 22.0, 0.0)
    legs.drive("a", a, pose, STILL)
    assert legs.navigator.goal == (30.0, 22.0)
    legs.drive("b", b, pose, STILL)
    assert legs.navigator.goal == (10.0, 22.0)
    vx, _, _ = legs.drive("a", a, pose, STILL)  # a's walk again, planned afresh
    assert legs.navigator.goal == (30.0, 22.0) and a.remaining_m == pytest.approx(10.0, abs=0.5)


def test_a_goal_cut_off_by_a_closed_zone_is_reported_blocked() -> None:
    legs = _legs()
    zones = ZoneCells(legs.navigator.layer.static)
    floor = next(z for z in FACILITY.zones if z.id == "production_floor")
    legs.navigator.layer.keep_out(zones.cells([floor]))
    intent = Intent(goal=(27.0, 20.0))  # on the floor, seen from the pipe rack aisle
    assert legs.drive("a", intent, (20.0, 28.5, 0.0), STILL) == STILL
    assert intent.blocked and not intent.arrived
    assert legs.route_lengths((20.0, 28.5), [(27.0, 20.0), (30.0, 28.5)]) == [None, pytest.approx(10.0, abs=0.5)]
