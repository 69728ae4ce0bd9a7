from __future__ import annotations

import math

from robot_agent.decision.patrol import Patrol
from shared.facility import load_facility
from shared.messages import PatrolTask


def test_patrol_loops_over_its_route_and_skips_unknown_checkpoints() -> None:
    patrol = Patrol(load_facility("default"), give_up_s=10.0)
    unknown = patrol.assign(PatrolTask(robot_id="g1_0", task_id="t1", stamp=0.0,
                                       checkpoints=["cp_lab", "nope", "cp_server"]), now=0.0)
    assert unknown == ["nope"]
    assert patrol.goal.id == "cp_lab"
    x, y = patrol.goal.position
    assert patrol.reached(x + 0.5, y) and not patrol.reached(x + 1.0, y)
    patrol.advance(now=1.0)
    assert patrol.goal.id == "cp_server"
    assert not patrol.overdue(now=10.0) and patrol.overdue(now=11.5)
    patrol.advance(now=2.0)
    assert patrol.goal.id == "cp_lab"


def test_an_empty_task_means_hold() -> None:
    patrol = Patrol(load_facility("default"))
    patrol.assign(PatrolTask(robot_id="g1_0", task_id="t2", stamp=0.0, checkpoints=[]), now=0.0)
    assert patrol.goal is None and not patrol.overdue(now=1e6)


def test_a_checkpoint_looks_at_the_valves_of_its_zone_one_heading_each() -> None:
    facility = load_facility("default")
    patrol = Patrol(facility)
    mid = facility.checkpoint("cp_rack_mid")  # (19, 28.5): steam valve 1 m east, oil valves 7 m west and 11 m east
    east_first = patrol.looks(mid, 0.0)
    assert east_first == [(20.0, 28.5), (12.0, 28.0)]  # oil_02 lies along the eastward look: no look of its own
    assert patrol.looks(mid, math.pi) == [(12.0, 28.0), (20.0, 28.5)]  # the smaller turn first
    assert patrol.looks(facility.checkpoint("cp_lab"), 0.0) == []  # valves behind the lab's wall: not its zone
    assert patrol.looks(facility.checkpoint("cp_chem_door"), 0.0) == [(52.0, 30.0)]
