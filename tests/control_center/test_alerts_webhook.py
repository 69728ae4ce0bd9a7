"""Escalation webhooks: HMAC signatures that verify, and a real local HTTP receiver."""

from __future__ import annotations

import json
import time

import pytest

from control_center.alerts import AlertService, WebhookSender, sign_webhook, verify_webhook
from control_center.store import AlertStore
from shared.keys import Keys
from shared.messages import Alert

SECRET = "s3cret-for-tests"


def test_signature_verifies_and_rejects():
    body = b'{"event":"incident.escalated"}'
    ts = "1700000000"
    sig = sign_webhook(SECRET, ts, body)
    assert len(sig) == 64
    assert verify_webhook(SECRET, ts, body, sig, now=1700000010.0)
    assert verify_webhook(SECRET.encode(), int(ts), body.decode(), sig.upper(), now=1700000010.0)
    assert not verify_webhook(SECRET, ts, body + b" ", sig, now=1700000010.0)  # tampered body
    assert not verify_webhook("other secret", ts, body, sig, now=1700000010.0)
    assert not verify_webhook(SECRET, "1700000001", body, sig, now=1700000010.0)  # other timestamp
    assert not verify_webhook(SECRET, ts, body, sig, now=1700000000.0 + 301)  # replayed too late
    assert not verify_webhook(SECRET, ts, body, sig, now=1700000000.0 - 301)
    assert verify_webhook(SECRET, ts, body, sig, now=1700000000.0 + 299)
    assert not verify_webhook(SECRET, "not-a-time", body, sig, now=1700000000.0)
    assert not verify_webhook(SECRET, ts, body, "00" * 32, now=1700000000.0)


def test_escalation_webhook_reaches_a_real_receiver(tmp_path, webhook_receiver):
    url, receiver = webhook_receiver
    receiver.fail_first.set()
    sender = WebhookSender(url, SECRET, backoff=0.05)
    store = AlertStore(tmp_path / "hook.db")
    svc = AlertService(store, Keys(), escalate_after=60.0, realtime=False, webhook=sender)
    try:
        inc = svc.ingest(Alert(alert_id="g1_0-1", robot_id="g1_0", stamp=10.0, hazard="fire", severity=0.7,
                               position=(1.0, 2.0, 0.0)), 10.0)
        assert svc.escalate(80.0) == [inc]  # queues the POST; the sender's thread delivers it
        headers, body = receiver.received.get(timeout=15)
    finally:
        svc.close()
        store.close()
    assert verify_webhook(SECRET, headers["x-safeguard-timestamp"], body, headers["x-safeguard-signature"],
                          now=time.time())
    event = json.loads(body)
    assert event["event"] == "incident.escalated" and event["site"] == "default"
    assert event["incident"]["incident_id"] == inc and event["incident"]["status"] == "escalated"
    assert sender.delivered == 1


def test_full_queue_drops_instead_of_blocking():
    sender = WebhookSender("http://127.0.0.1:9/", SECRET, max_queue=2, retries=0)
    try:
        results = [sender.send({"event": f"e{i}"}) for i in range(50)]
        assert results.count(False) >= 40 and sender.dropped == results.count(False)
    finally:
        sender.close()
    with pytest.raises(ValueError):
        WebhookSender("ftp://example/", SECRET)
