"""HeldGoal: the rules of docs/PROTOCOL.md ("Goals") for a GoalTask the control center sends."""

from __future__ import annotations

from robot_agent.decision.goals import PUSHED_OFF_M, HeldGoal
from shared.messages import GoalTask


def goal(task_id: str = "perimeter-1", robot_id: str = "g1_0", until: float = 0.0) -> GoalTask:
    return GoalTask(robot_id=robot_id, task_id=task_id, stamp=10.0, kind="perimeter", goal=(5.0, 4.0),
                    face=(6.0, 4.0), until=until)


def test_a_goal_is_taken_once_and_others_are_ignored() -> None:
    held = HeldGoal("g1_0")
    assert held.offer(goal(), now=10.0) and held.task is not None
    assert not held.offer(goal(), now=11.0)                      # a re-send of the goal held
    assert not held.offer(goal("perimeter-2", robot_id="g1_1"), now=11.0)
    assert not held.offer(goal("dispatch-3", until=9.0), now=11.0)   # its until has passed
    assert held.offer(goal("perimeter-2"), now=11.0) and held.task.task_id == "perimeter-2"


def test_release_and_until_end_the_goal() -> None:
    held = HeldGoal("g1_0")
    held.offer(goal(until=30.0), now=10.0)
    assert not held.expire(29.9) and held.task is not None
    assert held.expire(30.0) and held.task is None and held.intent((0.0, 0.0)) is None
    held.offer(goal("perimeter-2"), now=31.0)
    assert not held.expire(1e9)                                   # until 0: held until released
    held.release()
    assert held.task is None


def test_the_robot_walks_back_once_pushed_off_its_goal() -> None:
    held = HeldGoal("g1_0")
    held.offer(goal(), now=10.0)
    first = held.intent((0.0, 0.0))
    assert first.goal == (5.0, 4.0) and first.face == (6.0, 4.0) and not first.walked
    first.walked = first.arrived = True                           # the legs got it there
    assert held.intent((5.0 + PUSHED_OFF_M * 0.9, 4.0)) is first  # a little off: keeps holding
    again = held.intent((5.0 + PUSHED_OFF_M * 1.1, 4.0))
    assert again is not first and not again.walked and again.goal == (5.0, 4.0)
