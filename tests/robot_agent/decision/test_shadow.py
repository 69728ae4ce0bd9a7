"""Shadow: an unknown person on the open floor is kept in sight until they are an intruder."""

from __future__ import annotations

import math

import pytest

from robot_agent.decision.hazard_watch import HazardWatch
from robot_agent.decision.shadow import LOOK_DWELL_S, LOOKS, LOST_S, MAX_SHADOW_S, MIN_VOTES, SEARCH_S, SHADOW_RANGE_M, Shadow
from robot_agent.memory.personnel import Match
from shared.facility import load_facility
from tests.robot_agent.decision.test_hazard_watch import QA, UNKNOWN, person

ROBOT = (30.0, 15.0)
FACILITY = load_facility("default")


@pytest.fixture
def watch() -> HazardWatch:
    return HazardWatch(FACILITY, "g1_0")


def test_an_unknown_person_walking_the_open_floor_is_approached_faced_and_then_alerted_in_the_zone(
        watch: HazardWatch) -> None:
    shadow = Shadow("g1_0", FACILITY)
    t, alerts = 0.0, []
    for x in (37.0, 37.5, 38.0):  # production floor, open: unknown for the watch, no alert
        alerts += watch.observe(t, [person(x, 6.0, UNKNOWN)])
        t += 0.2
    assert shadow.update(t, watch, ROBOT) is None  # three votes are not yet worth leaving the patrol
    for x in (38.5, 39.0):
        alerts += watch.observe(t, [person(x, 6.0, UNKNOWN)])
        t += 0.2
    assert alerts == []
    intent = shadow.update(t, watch, ROBOT)
    assert intent is not None and shadow.track_id is not None
    assert intent.face == pytest.approx((39.0, 6.0), abs=0.5)
    assert math.dist(intent.goal, intent.face) == pytest.approx(SHADOW_RANGE_M, abs=0.3)
    assert shadow.update(t, watch, ROBOT) is intent  # the same walk while they stand
    for x in (40.0, 41.0, 42.0):  # on towards the electrical room: the walk is re-aimed
        alerts += watch.observe(t, [person(x, 6.0, UNKNOWN)])
        t += 0.5
    moved = shadow.update(t, watch, ROBOT)
    assert moved is not intent and moved.face[0] > 41.0
    for x in (44.5, 45.0, 45.5):  # through the door: still tracked, so alerted at once
        alerts += watch.observe(t, [person(x, 6.0, UNKNOWN)])
        t += 0.5
    assert [a.hazard for a in alerts] == ["intruder"] and alerts[0].track_id == shadow.track_id
    shadow.alerted("smoke", "g1_0-smoke-0")  # another hazard's alert: still shadowing
    assert shadow.track_id == alerts[0].track_id
    shadow.alerted("intruder", alerts[0].track_id)
    assert shadow.track_id is None and shadow.update(t, watch, ROBOT) is None  # not taken up again


def test_a_known_worker_is_not_shadowed_and_a_lost_person_is_searched_for_then_let_go(watch: HazardWatch) -> None:
    shadow = Shadow("g1_0", FACILITY)
    for i in range(3):
        watch.observe(i * 0.2, [person(20.0, 20.0, QA)])
    assert shadow.update(0.6, watch, ROBOT) is None
    for i in range(MIN_VOTES):
        watch.observe(1.0 + i * 0.2, [person(10.0, 5.0, UNKNOWN)])
    assert shadow.update(1.9, watch, ROBOT) is not None
    searching = shadow.update(1.8 + LOST_S + 0.5, watch, ROBOT)  # out of sight: on to where they were
    assert searching is not None and searching.face == pytest.approx((10.0, 5.0), abs=0.5)
    assert shadow.update(1.8 + SEARCH_S + 0.5, watch, ROBOT) is None  # nobody turned up: back to the patrol
    assert shadow.track_id is None


def test_a_person_seen_again_where_the_lost_one_walked_to_is_taken_up(watch: HazardWatch) -> None:
    shadow = Shadow("g1_0", FACILITY)
    t = 0.0
    for i in range(6):  # walking east at 1 m/s
        watch.observe(t, [person(10.0 + t, 5.0, UNKNOWN)])
        t += 0.2
    shadow.update(t, watch, ROBOT)
    first = shadow.track_id
    t += 5.0  # behind a machine for 5 s; the old track is gone
    for _ in range(8):
        watch.observe(t, [])
        t += 0.2
    watch.observe(t, [person(10.0 + t, 5.0, Match(None, 0.5, None))])  # seen again, not yet identified
    intent = shadow.update(t, watch, ROBOT)
    assert shadow.track_id not in (None, first)
    assert intent.face == pytest.approx((10.0 + t, 5.0), abs=0.5)


def test_shadowing_ends_after_its_time_even_with_the_person_in_view(watch: HazardWatch) -> None:
    shadow = Shadow("g1_0", FACILITY)
    t = 0.0
    while t < MAX_SHADOW_S + MIN_VOTES + 3.0:
        watch.observe(t, [person(10.0, 5.0, UNKNOWN)])
        intent = shadow.update(t, watch, (12.0, 5.0))
        if MIN_VOTES <= t < MAX_SHADOW_S:  # unknown after MIN_VOTES frames
            assert intent is not None and intent.goal is None  # within range: it only watches
        t += 1.0
    assert intent is None


def test_a_person_lost_beside_a_restricted_zone_is_looked_for_inside_it_all_round(watch: HazardWatch) -> None:
    shadow = Shadow("g1_0", FACILITY)
    t = 0.0
    for _ in range(MIN_VOTES + 1):  # south along the electrical room's west wall, towards its door
        watch.observe(t, [person(43.3, 12.0 - t, UNKNOWN)])
        t += 0.2
    assert shadow.update(t, watch, (47.0, 18.0)) is not None
    t += SEARCH_S + 0.5  # round the wall, out of the robot's sight
    walk = shadow.update(t, watch, (44.5, 14.0))
    assert shadow.look is not None and shadow.look.zone.id == "electrical_room"
    assert walk.goal == FACILITY.checkpoint("cp_elec").position and walk.face is None
    shadow.alerted("smoke", "g1_0-smoke-0")
    assert shadow.look is not None  # a smoke alert does not end the look
    walk.walked = walk.arrived = True  # as the legs mark a walk that got there
    post, headings = FACILITY.checkpoint("cp_elec").position, []
    while (look := shadow.update(t, watch, post)) is not None:
        if look.face is not None and not look.arrived:
            headings.append(round(math.degrees(math.atan2(look.face[1] - post[1], look.face[0] - post[0]))) % 360)
            look.arrived = True  # the turn is done: the robot holds the heading
        t += LOOK_DWELL_S / 2
    assert headings == [round(360 * k / LOOKS) for k in range(LOOKS)]  # all round, each held
    assert shadow.track_id is None and shadow.look is None  # nobody inside: back to the patrol


def test_a_person_lost_far_from_every_restricted_zone_is_not_looked_for_in_one(watch: HazardWatch) -> None:
    shadow = Shadow("g1_0", FACILITY)
    for i in range(MIN_VOTES + 1):
        watch.observe(i * 0.2, [person(20.0, 12.0, UNKNOWN)])  # mid production floor, 13 m from any
    assert shadow.update(1.2, watch, ROBOT) is not None
    assert shadow.update(1.2 + SEARCH_S + 0.5, watch, ROBOT) is None and shadow.look is None


def test_an_intruder_alert_while_looking_into_a_zone_hands_over_to_the_protocol(watch: HazardWatch) -> None:
    shadow = Shadow("g1_0", FACILITY)
    for i in range(MIN_VOTES + 1):
        watch.observe(i * 0.2, [person(43.3, 12.0 - i * 0.2, UNKNOWN)])
    shadow.update(1.2, watch, (47.0, 18.0))
    shadow.update(1.2 + SEARCH_S + 0.5, watch, (44.5, 14.0))
    assert shadow.look is not None
    shadow.alerted("intruder", "g1_0-person-9")  # somebody inside, on a track of their own
    assert shadow.track_id is None and shadow.look is None
