"""Glance: the robot turns to a person the lidar sees near a restricted room and walks near until
the camera names them."""

from __future__ import annotations

import math

import pytest

from robot_agent.decision.glance import CHECK_S, GLANCE_M, GLANCE_MAX_S, IDENTIFY_M, LIVE_S, LOST_S, Glance
from robot_agent.decision.hazard_watch import HazardWatch
from robot_agent.decision.shadow import MIN_VOTES
from shared.facility import load_facility
from tests.robot_agent.decision.test_hazard_watch import QA, UNKNOWN, person

ROBOT = (36.0, 27.0)
"""In the pipe rack aisle, south of the quality lab (x 30-42, y 32-40)."""
FACILITY = load_facility("default")


@pytest.fixture
def watch() -> HazardWatch:
    return HazardWatch(FACILITY, "g1_0")


def test_a_person_behind_the_robot_is_faced_neared_and_let_go_once_named_a_worker(watch: HazardWatch) -> None:
    glance = Glance("g1_0", FACILITY)
    glance.observe(0.0, [(24.0, 28.0)], peers={})
    intent = glance.update(0.0, watch, ROBOT)
    assert intent is not None and intent.face == (24.0, 28.0)
    assert math.dist(intent.goal, (24.0, 28.0)) == pytest.approx(IDENTIFY_M - 1.0)
    for i in range(3):  # the camera names the worker standing there
        glance.observe(0.1 * i, [(24.0, 28.0)], peers={})
        watch.observe(0.1 * i, [person(24.2, 28.1, QA)])
    assert glance.update(0.3, watch, ROBOT) is None
    glance.observe(0.4, [(24.1, 28.0)], peers={})  # the same track: not looked at again
    assert glance.update(0.4, watch, ROBOT) is None


def test_an_unknown_person_is_looked_at_until_the_shadow_has_the_votes_it_needs(watch: HazardWatch) -> None:
    glance = Glance("g1_0", FACILITY)
    t = 0.0
    for i in range(MIN_VOTES):
        glance.observe(t, [(30.0, 28.0)], peers={})
        watch.observe(t, [person(30.0, 28.0, UNKNOWN)])
        if i < MIN_VOTES - 1:  # three votes name nobody yet: keep looking
            assert glance.update(t, watch, ROBOT) is not None
        t += 0.2
    assert glance.update(t, watch, ROBOT) is None and glance.target is None


def test_what_the_camera_faces_from_near_without_a_person_is_no_person(watch: HazardWatch) -> None:
    glance = Glance("g1_0", FACILITY)
    glance.observe(0.0, [(38.0, 28.0)], peers={})
    intent = glance.update(0.0, watch, ROBOT)
    assert intent.goal is None  # near enough already: only the turn
    intent.arrived = True  # the legs have turned the robot to it
    assert glance.update(0.5, watch, ROBOT) is intent
    assert glance.update(0.5 + CHECK_S, watch, ROBOT) is None


def test_peers_far_things_things_far_from_restricted_rooms_and_lost_tracks_are_not_looked_at(
        watch: HazardWatch) -> None:
    glance = Glance("g1_0", FACILITY)
    glance.observe(0.0, [(37.0, 28.0), (ROBOT[0] + GLANCE_M + 1.0, 27.0)], peers={"g1_1": (37.3, 28.2)})
    assert len(glance.tracks) == 1  # the other robot is no track
    assert glance.update(0.0, watch, ROBOT) is None  # too far to be worth the walk
    glance.observe(0.1, [(26.0, 18.0)], peers={})  # mid production floor: 14 m from the lab
    assert glance.update(0.1, watch, ROBOT) is None
    glance.observe(0.2, [(36.0, 23.0)], peers={})  # 9 m from the lab and 8.5 m from the chemical storage
    assert glance.update(0.2, watch, ROBOT) is not None
    glance.observe(LOST_S + 0.5, [], peers={})  # lost, too far from a room to look for inside one
    assert glance.target is None and glance.look is None and glance.update(LOST_S + 0.5, watch, ROBOT) is None


def test_a_walking_person_is_one_track_and_is_given_up_on_after_the_longest_look(watch: HazardWatch) -> None:
    glance = Glance("g1_0", FACILITY)
    t = 0.0
    while t < GLANCE_MAX_S + 1.0:
        glance.observe(t, [(30.0, 26.0 + 0.2 * t)], peers={})  # dawdling north, scans at 10 Hz
        intent = glance.update(t, watch, ROBOT)
        t += 0.1
    assert len(glance.tracks) == 1 and glance.tracks[0].done and intent is None


def test_a_named_worker_out_from_behind_a_machine_is_not_looked_at_again(watch: HazardWatch) -> None:
    glance = Glance("g1_0", FACILITY)
    for i in range(3):
        glance.observe(0.1 * i, [(30.0, 28.0)], peers={})
        watch.observe(0.1 * i, [person(30.0, 28.0, QA)])
    assert glance.update(0.3, watch, ROBOT) is None
    glance.observe(5.0, [], peers={})  # behind a machine: the track is dropped
    glance.observe(8.0, [(34.0, 30.0)], peers={})  # 4.5 m on, 7.8 s later: the same worker, likely
    assert glance.update(8.0, watch, ROBOT) is None
    glance.observe(8.1, [(48.0, 33.0)], peers={})  # nobody could have walked there
    assert glance.update(8.1, watch, ROBOT) is not None


def test_a_track_another_robot_stands_nearer_is_left_to_it(watch: HazardWatch) -> None:
    glance = Glance("g1_0", FACILITY)
    glance.observe(0.0, [(30.0, 28.0)], peers={"g1_1": (32.0, 28.0)})
    assert glance.update(0.0, watch, ROBOT) is None
    glance.observe(0.1, [(30.0, 28.0)], peers={"g1_1": (10.0, 15.0)})  # it walked away
    assert glance.update(0.1, watch, ROBOT) is not None
    glance.observe(0.2, [(30.0, 28.0)], peers={"g1_1": (30.0 + 5.5, 28.0)})  # about as near (6.1 m), id after: go on
    assert glance.update(0.2, watch, ROBOT) is not None
    glance.observe(0.3, [(30.0, 28.0)], peers={"g1_1": (31.0, 28.0)})  # one much nearer comes by: hand over
    assert glance.update(0.3, watch, ROBOT) is None and glance.tracks[0].done


def test_of_two_robots_about_as_near_the_one_whose_id_sorts_first_looks(watch: HazardWatch) -> None:
    beside = (ROBOT[0] - 0.8, ROBOT[1])  # walking side by side, 0.8 m apart
    takes = []
    for me, peer, at, other in [("g1_0", "g1_1", ROBOT, beside), ("g1_1", "g1_0", beside, ROBOT)]:
        glance = Glance(me, FACILITY)
        glance.observe(0.0, [(30.0, 28.0)], peers={peer: other})
        takes.append(glance.update(0.0, watch, at) is not None)
    assert takes == [True, False]  # g1_1 is 0.8 m nearer, not HANDOFF_M: g1_0 looks


def test_a_person_lost_beside_the_quality_lab_before_being_named_is_looked_for_inside(watch: HazardWatch) -> None:
    glance = Glance("g1_0", FACILITY)
    robot = (37.0, 24.0)
    glance.observe(0.0, [(31.0, 31.0)], peers={})  # in the aisle, 1 m from the lab's wall
    assert glance.update(0.0, watch, robot) is not None
    glance.observe(LOST_S + 0.5, [], peers={})  # gone round the wall
    intent = glance.update(LOST_S + 0.5, watch, robot)
    assert glance.look is not None and glance.look.zone.id == "quality_lab"
    assert intent.goal == FACILITY.checkpoint("cp_lab").position


def test_the_people_a_response_reads_are_the_tracks_seen_in_the_last_scans_named_or_not() -> None:
    glance = Glance("g1_0", FACILITY)
    glance.observe(0.0, [(24.0, 28.0), (30.0, 26.0)], peers={"g1_1": (40.0, 20.0)})
    glance.tracks[0].done = True  # named: the response still wants to know where they stand
    glance.observe(LIVE_S, [(30.1, 26.0), (40.3, 20.1)], peers={"g1_1": (40.0, 20.0)})  # (40.3, 20.1) is g1_1
    assert glance.people(LIVE_S) == [(24.0, 28.0), (30.1, 26.0)]
    assert glance.people(2 * LIVE_S) == [(30.1, 26.0)]
