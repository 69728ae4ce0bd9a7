"""Inbox: (robot, stamp) order, and under lockstep only messages stamped before the tick."""

from __future__ import annotations

from control_center.inbox import Inbox
from shared.messages import Speech


def _say(robot: str, stamp: float, text: str = "halt") -> Speech:
    return Speech(robot_id=robot, stamp=stamp, text=text)


def test_sorted_by_robot_then_stamp_keeping_arrival_order_for_ties():
    inbox: Inbox[Speech] = Inbox()
    for m in (_say("g1_1", 2.0), _say("g1_0", 3.0, "a"), _say("g1_0", 1.0), _say("g1_0", 3.0, "b")):
        inbox.put(m)
    assert [(m.robot_id, m.stamp, m.text) for m in inbox.drain(10.0)] == [
        ("g1_0", 1.0, "halt"), ("g1_0", 3.0, "a"), ("g1_0", 3.0, "b"), ("g1_1", 2.0, "halt")]
    assert inbox.drain(11.0) == []


def test_lockstep_holds_messages_of_the_tick_and_later():
    inbox: Inbox[Speech] = Inbox(lockstep=True)
    for stamp in (0.9, 1.0, 1.1):
        inbox.put(_say("g1_0", stamp))
    assert [m.stamp for m in inbox.drain(1.0)] == [0.9]
    assert [m.stamp for m in inbox.drain(1.05)] == [1.0]
    assert [m.stamp for m in inbox.drain(2.0)] == [1.1]
