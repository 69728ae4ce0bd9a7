"""The intruder rule on the default plant's zones, plus a night-shift zone wrapping midnight."""

import dataclasses

import pytest

from robot_agent.memory.personnel import Match
from robot_agent.perception.access import check_access, within_hours
from shared.facility import AccessRule, Zone, load_facility

CHEMICAL = (50.0, 30.0)  # chemical_storage: chemical_operator, safety_officer, [6, 22)
SERVER = (5.0, 36.0)  # server_room: it_admin, [0, 24)
PRODUCTION = (10.0, 10.0)  # production_floor: no rule
OUTSIDE = (-5.0, -5.0)


@pytest.fixture(scope="module")
def facility():
    plant = load_facility("default")
    night = Zone("night_store", "restricted", ((100, 0), (110, 0), (110, 10), (100, 10)),
                 AccessRule(("guard",), (22.0, 6.0)))
    return dataclasses.replace(plant, zones=plant.zones + (night,))


def worker(role: str, authorized: bool = True) -> Match:
    return Match("emp_x", 0.9, role, authorized)


UNKNOWN = Match(None, 0.4, None)


@pytest.mark.parametrize("xy, hour, who, alert, zone", [
    (PRODUCTION, 3.0, UNKNOWN, False, "production_floor"),          # no rule: open to anyone
    (PRODUCTION, 3.0, None, False, "production_floor"),
    (OUTSIDE, 12.0, None, False, None),                             # in no zone
    (CHEMICAL, 12.0, worker("chemical_operator"), False, "chemical_storage"),
    (CHEMICAL, 6.0, worker("safety_officer"), False, "chemical_storage"),   # start is inclusive
    (CHEMICAL, 22.0, worker("chemical_operator"), True, "chemical_storage"),  # end is exclusive
    (CHEMICAL, 3.0, worker("chemical_operator"), True, "chemical_storage"),   # wrong hour
    (CHEMICAL, 12.0, worker("electrician"), True, "chemical_storage"),        # wrong role
    (CHEMICAL, 12.0, worker("chemical_operator", authorized=False), True, "chemical_storage"),
    (CHEMICAL, 12.0, UNKNOWN, True, "chemical_storage"),            # unknown during hours
    (CHEMICAL, 3.0, None, True, "chemical_storage"),                # unknown out of hours
    (SERVER, 3.0, worker("it_admin"), False, "server_room"),        # [0, 24]: always
    (SERVER, 23.99, "it_admin", False, "server_room"),              # a role: known, authorised
    (SERVER, 24.0, "it_admin", False, "server_room"),               # 24 h is midnight
    (SERVER, 12.0, "quality_engineer", True, "server_room"),
    ((105.0, 5.0), 23.0, "guard", False, "night_store"),            # [22, 6) wraps midnight
    ((105.0, 5.0), 2.0, "guard", False, "night_store"),
    ((105.0, 5.0), 22.0, "guard", False, "night_store"),
    ((105.0, 5.0), 6.0, "guard", True, "night_store"),
    ((105.0, 5.0), 12.0, "guard", True, "night_store"),
    ((105.0, 5.0), 23.0, UNKNOWN, True, "night_store"),
])
def test_truth_table(facility, xy, hour, who, alert, zone):
    decision = check_access(facility, xy, hour, who)
    assert (decision.alert, decision.zone) == (alert, zone), decision.reason


def test_reason_names_the_failing_condition(facility):
    assert "unknown" in check_access(facility, CHEMICAL, 12.0, None).reason
    assert "not authorised" in check_access(facility, CHEMICAL, 12.0, worker("chemical_operator", False)).reason
    assert "role electrician" in check_access(facility, CHEMICAL, 12.0, worker("electrician")).reason
    assert "[6, 22)" in check_access(facility, CHEMICAL, 23.0, worker("chemical_operator")).reason


@pytest.mark.parametrize("hour, hours, inside", [
    (0.0, (0, 24), True), (23.5, (0, 24), True), (5.0, (6, 6), False),
    (21.9, (22, 6), False), (0.0, (22, 6), True), (5.99, (22, 6), True), (28.0, (22, 6), True),
])
def test_within_hours(hour, hours, inside):
    assert within_hours(hour, hours) is inside


def test_rejects_non_finite_hour(facility):
    with pytest.raises(ValueError, match="hour"):
        check_access(facility, CHEMICAL, float("nan"), None)


def test_a_person_in_a_restricted_rooms_doorway_is_at_its_edge_not_in_it(facility):
    # The chemical storage's south door spans x 50-52 on y = 26; measured positions scatter by decimetres.
    for y in (26.0, 26.3):
        decision = check_access(facility, (51.0, y), 12.0, None)
        assert not decision.alert and decision.reason == "at the zone's edge"
    assert check_access(facility, (51.0, 26.6), 12.0, None).alert
    assert check_access(facility, (51.0, 26.3), 12.0, None, margin_m=0.0).alert


def test_a_person_hugging_a_restricted_rooms_wall_is_in_it(facility):
    # The quality lab (x 30-42, y 32-40) has one door, on its west wall at y 34-36.
    assert check_access(facility, (30.3, 38.5), 12.0, None).alert  # along the west wall, 2.5 m from the door
    assert check_access(facility, (36.0, 39.8), 12.0, None).alert  # against the north wall
    assert not check_access(facility, (30.3, 35.5), 12.0, None).alert  # in the doorway
