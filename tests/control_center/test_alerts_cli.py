"""`python -m control_center alerts` and `ack` against a real database, with and without a
running control center."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from control_center.alerts import AlertService
from control_center.store import AlertStore
from shared.keys import Keys
from shared.messages import Alert, AlertAck
from shared.transport import DropCounter, put, typed_handler
from tests.support import procs


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "control_center", *args], cwd=procs.REPO,
                          capture_output=True, text=True, timeout=60)


def _seed(db) -> None:
    with AlertStore(db) as store:
        svc = AlertService(store, Keys(), realtime=False)
        svc.ingest(Alert(alert_id="g1_0-1", robot_id="g1_0", stamp=12.0, hazard="fire", severity=0.8,
                         position=(1.0, 2.0, 0.0), summary="flames at the press"), 12.0)
        svc.ingest(Alert(alert_id="g1_1-4", robot_id="g1_1", stamp=13.0, hazard="smoke", severity=0.3,
                         position=(30.0, 2.0, 0.0)), 13.0)


def test_alerts_lists_and_offline_ack_writes_the_db(tmp_path, free_port):
    db = tmp_path / "cli.db"
    _seed(db)
    out = _cli("alerts", "--db", str(db))
    assert out.returncode == 0, out.stderr
    assert "g1_0-1" in out.stdout and "fire" in out.stdout and "g1_1" in out.stdout
    listed = json.loads(_cli("alerts", "--db", str(db), "--json").stdout)
    assert [(r["alert_id"], r["status"], r["acknowledged_by"]) for r in listed] == [
        ("g1_0-1", "open", ""), ("g1_1-4", "open", "")]

    # Nobody listens on this port: the ack goes straight into the database, and says so.
    port = str(free_port())
    ack = _cli("ack", "g1_0-1", "--operator", "Ada Lovelace", "--note", "extinguisher", "--db", str(db),
               "--connect", f"tcp/127.0.0.1:{port}", "--timeout", "1")
    assert ack.returncode == 0, ack.stderr
    assert "directly" in ack.stdout
    listed = json.loads(_cli("alerts", "--db", str(db), "--json").stdout)
    assert listed[0]["status"] == "acknowledged" and listed[0]["acknowledged_by"] == "Ada Lovelace"
    with AlertStore(db) as store:
        assert [(a.operator, a.note, a.source) for a in store.acknowledgements()] == [
            ("Ada Lovelace", "extinguisher", "cli-offline")]
        assert store.incident(listed[0]["incident_id"]).status == "acknowledged"

    again = _cli("ack", "g1_0-1", "--operator", "Bob", "--db", str(db), "--connect", f"tcp/127.0.0.1:{port}",
                 "--timeout", "1")
    assert again.returncode == 1 and "already acknowledged by Ada Lovelace" in again.stderr


@pytest.mark.parametrize("args, message", [
    (("ack", "g1_0/1", "--operator", "Ada"), "alert id"),
    (("ack", "g1_0-1", "--operator", "  "), "operator name must not be empty"),
    (("ack", "g1_0-1", "--operator", "x" * 65), "longer than 64"),
])
def test_ack_validates(args, message):
    out = _cli(*args)
    assert out.returncode == 2 and message in out.stderr


def test_alerts_without_db_fails(tmp_path):
    out = _cli("alerts", "--db", str(tmp_path / "missing.db"))
    assert out.returncode == 2 and "no database" in out.stderr


@pytest.mark.slow
def test_ack_through_a_running_center(start_center, connect, free_port, wait_until, tmp_path):
    port, db = free_port(), tmp_path / "live.db"
    start_center("--headless", "--mode", "peer", "--listen", f"tcp/127.0.0.1:{port}", "--db", str(db))
    session, keys = connect(port), Keys()
    acks: list[AlertAck] = []
    sub = session.declare_subscriber(keys.alert_ack("*"), typed_handler(AlertAck, lambda _k, m: acks.append(m),
                                                                        DropCounter()))
    alert = Alert(alert_id="g1_3-9", robot_id="g1_3", stamp=5.0, hazard="intruder", position=(3.0, 4.0, 0.0))
    put(session, keys.alert("g1_3-9"), alert)

    def stored() -> bool:
        with AlertStore(db) as store:
            return store.alert("g1_3-9") is not None

    wait_until(stored, what="the alert in the database")
    ack = _cli("ack", "g1_3-9", "--operator", "Grace", "--connect", f"tcp/127.0.0.1:{port}", "--db", str(db))
    assert ack.returncode == 0, ack.stdout + ack.stderr
    assert "control center" in ack.stdout and "directly" not in ack.stdout
    wait_until(lambda: bool(acks), what="the AlertAck on the wire")
    assert acks[0].operator == "Grace" and acks[0].alert_id == "g1_3-9"
    missing = _cli("ack", "g1_3-404", "--operator", "Grace", "--connect", f"tcp/127.0.0.1:{port}")
    assert missing.returncode == 1 and "no alert g1_3-404" in missing.stdout
    sub.undeclare()
