"""Notifications end to end: a robot's Notification over real zenoh is stored once with its
incident, shown in the web map's incident timeline and POSTed, signed, to a real HTTP receiver."""

from __future__ import annotations

import json
import queue
import time

import pytest

from control_center.__main__ import parse_notify_urls
from control_center.alerts import verify_webhook
from control_center.center import CenterConfig, ControlCenter
from shared.keys import Keys
from shared.messages import Alert, Notification
from shared.transport import TransportConfig, put

SECRET = b"notify-secret"


def _step_until(center: ControlCenter, predicate, timeout: float = 15.0, what: str = "condition") -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        center.step(time.time())
        if predicate():
            return
        time.sleep(0.05)
    pytest.fail(f"timed out waiting for {what}")


def test_notification_is_stored_shown_and_webhooked(tmp_path, free_port, connect, webhook_receiver):
    url, receiver = webhook_receiver
    port = free_port()
    config = CenterConfig(transport=TransportConfig(mode="peer", listen=(f"tcp/127.0.0.1:{port}",)),
                          ui_port=free_port(), db=str(tmp_path / "n.db"), webhook_secret=SECRET,
                          notify_urls={"emergency_services": url})
    with ControlCenter(config) as center:
        session, keys = connect(port), Keys()
        time.sleep(0.5)  # the subscriptions reach the peer
        alert = Alert(alert_id="g1_0-7", robot_id="g1_0", stamp=time.time(), hazard="fire", severity=0.9, stage=3,
                      position=(20.0, 10.0, 0.5), summary="fire at cnc_03")
        put(session, keys.alert(alert.alert_id), alert)
        _step_until(center, lambda: center.store.alert("g1_0-7") is not None, what="the alert stored")
        incident = center.store.alert("g1_0-7").incident_id
        note = Notification(robot_id="g1_0", channel="emergency_services", alert_id="g1_0-7", stamp=time.time(),
                            text="stage 3 fire at cnc_03, suppression discharged")
        for _ in range(3):  # a repeat is stored once and forwarded once
            put(session, keys.notify("emergency_services"), note)
        # The same message on another channel's key is dropped: key and content must agree.
        put(session, keys.notify("maintenance"), note)
        # A channel without a URL is stored, not forwarded.
        put(session, keys.notify("operators"), Notification(robot_id="g1_0", channel="operators",
                                                            alert_id="g1_0-7", stamp=note.stamp, text="fyi"))
        _step_until(center, lambda: len(center.store.notifications()) == 2, what="two notifications stored")
        headers, body = receiver.received.get(timeout=15)
        assert verify_webhook(SECRET, headers["x-safeguard-timestamp"], body, headers["x-safeguard-signature"],
                              now=time.time())
        event = json.loads(body)
        assert event["event"] == "notification.emergency_services" and event["site"] == "default"
        assert event["notification"] == {"robot_id": "g1_0", "channel": "emergency_services", "alert_id": "g1_0-7",
                                         "stamp": note.stamp, "text": note.text, "incident_id": incident}
        rows = center.store.notifications(incident)
        assert [(r.channel, r.text) for r in rows] == [("emergency_services", note.text), ("operators", "fyi")]
        assert center.notifications.drops.count == 1
        assert center.webmap is not None
        timeline = center.webmap._state.timeline  # the handle every browser's panel mirrors
        _step_until(center, lambda: note.text in timeline.content, what="the timeline showing it")
        assert f"**{incident}**" in timeline.content and "g1_0 notified emergency services" in timeline.content
        assert "alert g1_0-7 from g1_0: fire stage 3" in timeline.content
        for _ in range(10):
            center.step(time.time())
        with pytest.raises(queue.Empty):
            receiver.received.get(timeout=1.0)  # the repeats were not forwarded
        assert [e for _, e, _ in center.store.audit_log()].count("notification_stored") == 2


def test_notify_urls_are_validated():
    assert parse_notify_urls(["security=http://desk/a", "emergency_services=https://gw/b"]) == {
        "security": "http://desk/a", "emergency_services": "https://gw/b"}
    for bad in (["police=http://x"], ["security"], ["security=ftp://x"], ["security=http://a", "security=http://b"]):
        with pytest.raises(ValueError):
            parse_notify_urls(bad)
