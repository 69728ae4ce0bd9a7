"""HazardWatch: confirmed tracks become alerts once, intruders by the access rule."""

from __future__ import annotations

import pytest

from robot_agent.decision.hazard_watch import HazardWatch
from robot_agent.memory.personnel import Match
from robot_agent.perception.detection import Detection
from robot_agent.perception.pipeline import Sighting
from shared.facility import load_facility


@pytest.fixture(scope="module")
def facility():
    return load_facility("default")


def fire(x: float, y: float, s: float = 0.05) -> Sighting:
    return Sighting(Detection("fire", (60, 40, 90, 80), 0.9, 900), s, "", (x, y, 0.8), None)


def person(x: float, y: float, match: Match) -> Sighting:
    return Sighting(Detection("person", (70, 20, 85, 100), 0.9, 1000), 0.0, "", (x, y, 0.9), match)


UNKNOWN = Match(None, 0.31, None)
QA = Match("emp_007", 0.92, "quality_engineer", True)


def run(watch: HazardWatch, frames: list[list[Sighting]], t0: float = 0.0, dt: float = 0.2) -> list:
    alerts = []
    for i, f in enumerate(frames):
        alerts += watch.observe(t0 + i * dt, f)
    return alerts


def test_a_fire_is_alerted_once_after_confirmation_and_a_single_frame_alerts_nothing(facility) -> None:
    watch = HazardWatch(facility, "g1_0")
    assert run(watch, [[fire(10.0, 5.0)], [], [], [], [], []]) == []
    alerts = run(watch, [[fire(20.0, 5.0)]] * 10, t0=10.0)
    assert [a.hazard for a in alerts] == ["fire"]
    assert alerts[0].position[:2] == pytest.approx((20.0, 5.0), abs=0.05)
    assert alerts[0].severity == pytest.approx(0.05)
    # The next round passes the same fire: a new track, no new alert.
    assert run(watch, [[]] * 20 + [[fire(20.2, 5.1)]] * 10, t0=20.0) == []


def test_a_flame_too_small_to_count_is_an_incipient_fire_when_the_thermal_camera_found_it(facility) -> None:
    # S_fire 3e-4 is under the model's flame_visible (1e-3): from the RGB camera, no evidence;
    # from the thermal camera, heat, so the fire is alerted at stage 1 (incipient).
    rgb = Sighting(Detection("fire", (60, 40, 62, 42), 0.9, 6), 3e-4, "", (20.0, 17.0, 2.2), None)
    assert [a.stage for a in run(HazardWatch(facility, "g1_0"), [[rgb]] * 10)] == [0]
    thermal = Sighting(Detection("fire", (60, 40, 62, 42), 1.0, 10), 3e-4, "", (20.0, 17.0, 2.2), None, heat=True)
    assert [a.stage for a in run(HazardWatch(facility, "g1_0"), [[thermal]] * 10)] == [1]


def test_unknown_person_in_a_restricted_zone_is_an_intruder_and_a_known_one_is_not(facility) -> None:
    watch = HazardWatch(facility, "g1_0")
    noon = 12 * 3600.0
    assert run(watch, [[person(36.0, 36.0, QA)]] * 6, t0=noon) == []           # quality lab, allowed role, hours
    night = HazardWatch(facility, "g1_0")
    alerts = run(night, [[person(36.0, 36.0, QA)]] * 6, t0=23 * 3600.0)        # outside 7-19 h
    assert [a.hazard for a in alerts] == ["intruder"] and "only during" in alerts[0].summary
    stranger = HazardWatch(facility, "g1_0")
    alerts = run(stranger, [[person(36.0, 36.0, UNKNOWN)]] * 6, t0=noon)
    assert [a.hazard for a in alerts] == ["intruder"] and "quality_lab" in alerts[0].summary
    open_floor = HazardWatch(facility, "g1_0")
    assert run(open_floor, [[person(10.0, 10.0, UNKNOWN)]] * 6, t0=noon) == []


def test_a_person_last_seen_outside_a_zone_is_not_alerted_where_the_track_coasts_into_it(facility) -> None:
    noon = 12 * 3600.0
    walking = [[person(36.0, 27.0 + 0.4 * i, UNKNOWN)] for i in range(12)]  # 2 m/s north to (36, 31.4)
    watch = HazardWatch(facility, "g1_0")
    assert run(watch, walking + [[]] * 5, t0=noon) == []
    (coasted,) = watch.tracker.tracks(include_tentative=True)
    assert facility.zone_at(*coasted.position).id == "quality_lab"  # the filter walked them into the lab
    on_in = walking + [[person(36.0, 31.8 + 0.4 * i, UNKNOWN)] for i in range(4)]
    assert [a.hazard for a in run(HazardWatch(facility, "g1_0"), on_in, t0=noon)] == ["intruder"]  # seen there


def test_utc_offset_moves_the_access_hours(facility) -> None:
    watch = HazardWatch(facility, "g1_0", utc_offset_h=-6.0)
    assert watch.hour(12 * 3600.0) == pytest.approx(6.0)
    assert run(watch, [[person(36.0, 36.0, QA)]] * 6, t0=12 * 3600.0)  # 06:00 local: before 7 h


def test_identity_is_the_tracks_vote_and_unidentified_people_wait(facility) -> None:
    noon = 12 * 3600.0
    one_bad_crop = [[person(36.0, 36.0, QA)]] * 3 + [[person(36.0, 36.0, UNKNOWN)]] + [[person(36.0, 36.0, QA)]] * 3
    assert run(HazardWatch(facility, "g1_0"), one_bad_crop, t0=noon) == []
    far = Sighting(Detection("person", (70, 50, 74, 60), 0.9, 40), 0.0, "", (36.0, 36.0, 0.9), None)
    assert run(HazardWatch(facility, "g1_0"), [[far]] * 10, t0=noon) == []  # seen, not yet identified


def test_fire_stages_and_identity_votes_are_exposed_for_the_percepts(facility) -> None:
    noon = 12 * 3600.0
    watch = HazardWatch(facility, "g1_0")
    run(watch, [[fire(20.0, 5.0), person(36.0, 36.0, UNKNOWN)]] * 2, t0=noon)
    assert watch.identities() == {}  # two frames: fewer than the three votes a decision needs
    run(watch, [[fire(20.0, 5.0), person(36.0, 36.0, QA if i == 1 else UNKNOWN)] for i in range(4)], t0=noon + 0.4)
    (fire_id, stage), = watch.fire_stages.items()
    assert fire_id in {t.track_id for t in watch.tracker.tracks()} and stage.number >= 1
    (_, (who, votes)), = watch.identities().items()
    assert who == Match(None, 0.31, None, False) and votes == 5  # 5 of the 6 frames said unknown
    run(watch, [[]] * 40, t0=noon + 2.0)  # both tracks die: nothing is kept for them
    assert watch.fire_stages == {} and watch.identities() == {}
