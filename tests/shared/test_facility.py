"""The facility loader: the default plant is complete, and broken files name field and line."""

from __future__ import annotations

import math

import pytest

from shared.facility import FacilityError, load_facility, parse_facility

MINIMAL = """\
name: tiny
bounds: {xmin: 0, ymin: 0, xmax: 10, ymax: 8}
walls:
  - {id: w1, from: [0, 0], to: [10, 0]}
zones:
  - {id: z1, kind: restricted, polygon: [[0, 0], [5, 0], [5, 5]], access: {roles: [it_admin], hours: [8, 18]}}
equipment:
  - {id: m1, kind: cnc_machine, center: [3, 3], size: [2, 1, 2], zone: z1, circuit: c1}
pipes:
  - id: p1
    medium: steam
    points: [[1, 7], [9, 7]]
    nominal_temp: 150
    valves:
      - {id: v1, position: [4, 7]}
checkpoints:
  - {id: cp1, position: [8, 4]}
circuits:
  - {id: c1, equipment: [m1]}
"""


def test_default_plant_has_what_the_design_asks_for() -> None:
    f = load_facility("default")
    xmin, ymin, xmax, ymax = f.bounds
    assert (xmax - xmin, ymax - ymin) == (60, 40)
    kinds = {e.kind for e in f.equipment}
    assert {"cnc_machine", "conveyor", "chemical_tank", "manifold"} <= kinds
    assert {"thermal_oil", "steam", "compressed_air"} <= {p.medium for p in f.pipes}
    assert all(p.valves for p in f.pipes)
    assert sum(z.kind == "restricted" for z in f.zones) >= 2
    assert len(f.checkpoints) >= 12
    assert f.docks and f.suppression and f.circuits
    # Every checkpoint and dock stands on free floor.
    for c in (*f.checkpoints, *f.docks):
        for e in f.equipment:
            if e.blocks_robot:
                assert not _inside(e.footprint(), c.position), (c.id, e.id)


def _inside(poly, pt) -> bool:
    from shared.facility import Zone

    return Zone("probe", "production", tuple(map(tuple, poly)), None).contains(*pt)


def test_minimal_file_parses() -> None:
    f = parse_facility(MINIMAL, "tiny.yaml")
    assert f.zones[0].access.hours == (8.0, 18.0)
    assert f.pipes[0].valves[0].setpoint == 0.65
    assert f.zone_at(1, 0.5).id == "z1"
    assert f.zone_at(9, 7) is None


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        ("size: [2, 1, 2]", "size: [2, 1]", r"tiny.yaml:8: equipment\[0\].size: expected \[length"),
        ("medium: steam", "medium: lava", r"tiny.yaml:11: pipes\[0\].medium: 'lava' not one of"),
        ("position: [8, 4]", "position: [80, 4]", r"tiny.yaml:17: checkpoints\[0\].position: .*outside the bounds"),
        ("position: [4, 7]", "position: [4, 3]", r"tiny.yaml:15: pipes\[0\].valves\[0\].position: valve is not on its pipe"),
        ("zone: z1, circuit", "zone: z9, circuit", r"tiny.yaml:8: equipment\[0\].zone: unknown zone 'z9'"),
        ("nominal_temp: 150", "nominal_temp: hot", r"tiny.yaml:13: pipes\[0\].nominal_temp: expected a number"),
        ("{id: cp1,", "{id: m1,", r"tiny.yaml:17: checkpoints\[0\].id: duplicate id 'm1'"),
        ("hours: [8, 18]", "hours: [8, 30]", r"tiny.yaml:6: zones\[0\].access.hours"),
        ("name: tiny", "name: tiny\ncolour: red", r"tiny.yaml:2: facility.colour: unknown field"),
        ("checkpoints:\n  - {id: cp1, position: [8, 4]}", "checkpoints: []", r"facility.checkpoints: a facility needs at least one"),
        ("bounds: {xmin: 0,", "bounds: {xmin: [0],", r"tiny.yaml:2: bounds.xmin: expected a number"),
    ],
)
def test_broken_files_name_the_field_and_line(old: str, new: str, match: str) -> None:
    assert old in MINIMAL
    with pytest.raises(FacilityError, match=match):
        parse_facility(MINIMAL.replace(old, new, 1), "tiny.yaml")


def test_missing_field_and_bad_yaml() -> None:
    with pytest.raises(FacilityError, match=r"walls\[0\].to: missing required field"):
        parse_facility(MINIMAL.replace(", to: [10, 0]", ""), "tiny.yaml")
    with pytest.raises(FacilityError, match="not valid YAML"):
        parse_facility("name: [unclosed", "x.yaml")
    with pytest.raises(FacilityError, match="expected a mapping"):
        parse_facility("- just a list", "x.yaml")


def test_unknown_facility_name_lists_known_ones() -> None:
    with pytest.raises(FacilityError, match="known: .*default"):
        load_facility("no_such_plant")


def test_a_zones_distance_is_zero_inside_and_to_the_nearest_edge_outside() -> None:
    room = load_facility("default").zone_at(50.0, 6.0)  # the electrical room, x 44-60, y 0-12
    assert room.id == "electrical_room"
    assert room.distance(50.0, 6.0) == 0.0
    assert room.distance(43.3, 8.0) == pytest.approx(0.7)  # west of its wall
    assert room.distance(40.0, 15.0) == pytest.approx(5.0)  # off its north-west corner: 3-4-5


def test_a_doorway_is_the_stretch_of_a_zones_outline_that_no_wall_lines() -> None:
    facility = load_facility("default")
    room = facility.zone_at(50.0, 6.0)  # the electrical room: its west door spans y 5-7 on x = 44
    assert facility.doorway_distance(room, 44.3, 6.0) == pytest.approx(0.3, abs=0.05)  # in the door
    assert facility.doorway_distance(room, 44.3, 9.0) == pytest.approx(math.hypot(0.3, 2.0), abs=0.06)
    assert facility.doorway_distance(room, 59.5, 0.5) == pytest.approx(math.hypot(15.5, 4.5), abs=0.06)
