from __future__ import annotations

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
