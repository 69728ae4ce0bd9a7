"""Escalation webhooks: HMAC signatures that verify, and a real local HTTP receiver."""

from __future__ import annotations

import http.server
import json
import queue
import threading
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


class _Receiver(http.server.BaseHTTPRequestHandler):
    received: queue.Queue = queue.Queue()
    fail_first = threading.Event()

    def do_POST(self) -> None:  # noqa: N802 - http.server's name
        body = self.rfile.read(int(self.headers["Content-Length"]))
        if self.fail_first.is_set():  # the first attempt fails: the sender must retry
            self.fail_first.clear()
            self.send_response(503)
            self.end_headers()
            return
        self.received.put((dict(self.headers), body))
        self.send_response(204)
        self.end_headers()

    def log_message(self, *_args: object) -> None:
        pass


@pytest.fixture
def receiver():
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), _Receiver)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.server_address[1]}/hooks/safeguard"
    server.shutdown()
    server.server_close()


def test_escalation_webhook_reaches_a_real_receiver(tmp_path, receiver):
    _Receiver.fail_first.set()
    sender = WebhookSender(receiver, SECRET, backoff=0.05)
    store = AlertStore(tmp_path / "hook.db")
    svc = AlertService(store, Keys(), escalate_after=60.0, realtime=False, webhook=sender)
    try:
        inc = svc.ingest(Alert(alert_id="g1_0-1", robot_id="g1_0", stamp=10.0, hazard="fire", severity=0.7,
                               position=(1.0, 2.0, 0.0)), 10.0)
        assert svc.escalate(80.0) == [inc]  # queues the POST; the sender's thread delivers it
        headers, body = _Receiver.received.get(timeout=15)
    finally:
        svc.close()
        store.close()
    headers = {k.lower(): v for k, v in headers.items()}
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
