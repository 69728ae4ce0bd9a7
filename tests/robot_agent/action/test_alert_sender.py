"""The robot's AlertSender against a real AlertService over a real zenoh link: ids survive
restarts, the outbox survives an absent control center, receipts drain it, acks come back."""

from __future__ import annotations

import time

from control_center.alerts import AlertService
from control_center.store import AlertStore
from robot_agent.action.alerts import AlertSender
from shared.keys import Keys


def _until(predicate, step, timeout: float = 15.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        step()
        if predicate():
            return True
        time.sleep(0.05)
    return False


def test_outbox_sequence_receipts_and_acks(peer_link, tmp_path):
    center_session, robot_session = peer_link
    keys, state = Keys(), tmp_path / "state"
    sender = AlertSender(robot_session, keys, "g1_0", state_dir=state)
    assert not state.exists()  # nothing on disk until an alert is raised
    first = sender.raise_alert("fire", (1.0, 2.0, 0.0), stamp=time.time(), severity=0.7, summary="flames")
    second = sender.raise_alert("smoke", (9.0, 2.0, 0.0), stamp=time.time())
    assert (first, second) == ("g1_0-1", "g1_0-2")
    assert sorted(p.name for p in (state / "outbox").iterdir()) == ["g1_0-1.msgpack", "g1_0-2.msgpack"]
    sender.close()

    # A restarted robot continues the numbering and still holds both alerts.
    acks = []
    sender = AlertSender(robot_session, keys, "g1_0", state_dir=state, on_ack=acks.append)
    assert sender.unreceipted == ["g1_0-1", "g1_0-2"]
    third = sender.raise_alert("fire", (1.5, 2.0, 0.0), stamp=time.time())
    assert third == "g1_0-3"

    with AlertStore(tmp_path / "c.db") as store:
        service = AlertService(store, keys)
        service.attach(center_session)
        try:
            def step() -> None:
                service.step(time.time())
                sender.pump(time.time())
            assert _until(lambda: not sender.unreceipted, step), f"still waiting: {sender.unreceipted}"
            assert list((state / "outbox").glob("*.msgpack")) == []
            assert sorted(sender.receipts) == ["g1_0-1", "g1_0-2", "g1_0-3"]
            assert sender.receipts["g1_0-1"].incident_id == sender.receipts["g1_0-3"].incident_id
            assert service.acknowledge("g1_0-3", "Ada", "coming").ok
            assert _until(lambda: bool(acks), step)
            assert (acks[0].alert_id, acks[0].operator, acks[0].note) == ("g1_0-3", "Ada", "coming")
            assert sender.acks["g1_0-3"] == acks[0]
        finally:
            service.close()
    sender.close()
    assert (state / "next_seq").read_text().strip() == "4"


def test_other_robots_receipts_are_ignored(peer_link, tmp_path):
    _center, robot_session = peer_link
    sender = AlertSender(robot_session, Keys(), "g1", state_dir=tmp_path)
    assert sender._own.match("g1-7") and not sender._own.match("g1-0-7") and not sender._own.match("g1_0-7")
    sender.close()


def test_a_robot_decodes_only_its_own_receipts_and_acks(peer_link, tmp_path):
    """The fleet's receipts are not every robot's to decode: with 20 robots in a storm that was
    most of an agent's CPU. Its subscriptions match its own alerts' keys and no other robot's;
    bad payloads on its own keys show they reach the decoder (each one is a drop)."""
    center_session, robot_session = peer_link
    keys = Keys()
    sender = AlertSender(robot_session, keys, "g1_1", state_dir=tmp_path)
    own = [center_session.declare_publisher(k) for k in (keys.alert_receipt("g1_1-1"), keys.alert_ack("g1_1-1"))]
    others = [center_session.declare_publisher(build(other)) for other in ("g1_11-1", "g1_0-1", "g1-1")
              for build in (keys.alert_receipt, keys.alert_ack)]
    try:
        assert _until(lambda: all(p.matching_status.matching for p in own), lambda: None), "never subscribed"
        assert not any(p.matching_status.matching for p in others)
        for p in others + own:
            p.put(b"not msgpack")
        assert _until(lambda: sender.drops.count >= 2, lambda: None), "its own keys never arrived"
        assert sender.drops.count == 2
    finally:
        for p in own + others:
            p.undeclare()
        sender.close()
