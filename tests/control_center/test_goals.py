"""GoalBook: one goal per robot, owners, new tasks only when the goal moves, every change recorded."""

from __future__ import annotations

import pytest

from control_center.goals import GoalBook, GoalRequest
from control_center.store import AlertStore
from shared.codec import decode, encode
from shared.messages import GoalTask


@pytest.fixture
def book(tmp_path):
    with AlertStore(tmp_path / "g.db") as store:
        yield GoalBook(store, "ab12")


def test_hold_move_release(book):
    first = book.hold("g1_0", "perimeter/lab", GoalRequest("perimeter", (1.0, 2.0), (1.0, 3.0), "inc-00001"), 5.0)
    assert first is not None and first.task_id == "perimeter-ab12-1-g1_0" and first.stamp == 5.0
    assert decode(encode(first), GoalTask) == first
    # Within the tolerance nothing is re-sent; beyond it a new task id goes out.
    assert book.hold("g1_0", "perimeter/lab", GoalRequest("perimeter", (1.3, 2.0), (1.0, 3.0), "inc-00001"), 6.0) is None
    moved = book.hold("g1_0", "perimeter/lab", GoalRequest("perimeter", (4.0, 2.0), (4.0, 3.0), "inc-00001"), 7.0)
    assert moved is not None and moved.task_id != first.task_id and book.task("g1_0") == moved
    assert book.owned_by("perimeter/lab") == ["g1_0"] and book.owned_by("dispatch/inc-00001") == []
    assert book.available("g1_0", "perimeter/lab") and not book.available("g1_0", "dispatch/inc-00001")
    with pytest.raises(ValueError, match="held by perimeter/lab"):
        book.hold("g1_0", "dispatch/inc-00001", GoalRequest("dispatch", (0.0, 0.0), (1.0, 1.0)), 8.0)
    assert book.release("g1_0", 9.0, "intruder gone") and not book.release("g1_0", 9.5, "again")
    assert book.task("g1_0") is None and book.held == {}
    actions = book.store.actions("inc-00001")
    assert [(a.action, a.stamp) for a in actions] == [("perimeter", 5.0), ("perimeter", 7.0), ("release", 9.0)]
    assert actions[-1].detail == {"task_id": moved.task_id, "owner": "perimeter/lab", "kind": "perimeter",
                                  "reason": "intruder gone"}
    assert [e for _, e, _ in book.store.audit_log()] == ["goal_perimeter", "goal_perimeter", "goal_release"]


def test_goal_task_validates():
    with pytest.raises(ValueError, match="kind"):
        GoalTask(robot_id="g1_0", task_id="t1", stamp=0.0, kind="party", goal=(0.0, 0.0), face=(1.0, 0.0))
    with pytest.raises(ValueError, match="incident_id"):
        GoalTask(robot_id="g1_0", task_id="t1", stamp=0.0, kind="dock", goal=(0.0, 0.0), face=(1.0, 0.0),
                 incident_id="inc/1")
