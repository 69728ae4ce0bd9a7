"""Resolving incidents: who and when in SQLite and the audit log, the map's view, the CLI through a
running control center (its dispatched backup released, `IncidentUpdate` `resolved` on the wire),
and a version-1 database upgraded in place."""

from __future__ import annotations

import sqlite3
import subprocess
import sys

import pytest

from control_center.alerts import AlertService
from control_center.store import _SCHEMA, AlertStore
from shared.keys import Keys
from shared.messages import Alert
from tests.control_center.test_dispatch import CHECKPOINTS, dispatch_a_backup
from tests.support import procs


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "control_center", *args], cwd=procs.REPO,
                          capture_output=True, text=True, timeout=60)


def _smoke(alert_id: str, stamp: float) -> Alert:
    return Alert(alert_id=alert_id, robot_id="g1_0", stamp=stamp, hazard="smoke", severity=0.4,
                 position=(10.0, 10.0, 0.5), summary="smoke by the press")


@pytest.fixture
def service(tmp_path):
    store = AlertStore(tmp_path / "r.db")
    svc = AlertService(store, Keys(), realtime=False)
    yield svc
    svc.close()
    store.close()


def test_resolve_records_who_and_when_and_closes_the_incident(service):
    incident = service.ingest(_smoke("g1_0-1", 10.0), 10.0)
    assert service.acknowledge("g1_0-1", "Ada", now=12.0).ok
    result = service.resolve(incident, " Grace ", "it was steam", now=20.0)
    assert result.ok and result.message == f"incident {incident} resolved by Grace"
    inc = service.store.incident(incident)
    assert (inc.status, inc.resolved_by, inc.resolved_at, inc.acknowledged_by) == ("resolved", "Grace", 20.0, "Ada")
    assert service.store.open_incidents() == []
    assert [a[:4] for a in service.store.operator_actions()] == [
        (12.0, "Ada", "acknowledge", "g1_0-1"), (20.0, "Grace", "resolve", incident)]
    assert service.store.audit_log()[-1] == (20.0, "incident_resolved", {
        "incident_id": incident, "operator": "Grace", "source": "web"})
    view = service.view()
    assert view.incidents == () and incident not in view.timelines  # its marker goes from the map
    assert [(a.alert_id, a.status, a.resolved_by) for a in view.alerts] == [("g1_0-1", "resolved", "Grace")]
    # Once resolved it stays so, and the next smoke there is a new incident.
    again = service.resolve(incident, "Ada", now=21.0)
    assert not again.ok and "already resolved by Grace" in again.message
    assert service.ingest(_smoke("g1_0-2", 22.0), 22.0) != incident


def test_resolved_alerts_sort_below_the_rest(service):
    first = service.ingest(_smoke("g1_0-1", 10.0), 10.0)
    service.ingest(Alert(alert_id="g1_1-1", robot_id="g1_1", stamp=11.0, hazard="fire", severity=0.2,
                         position=(40.0, 20.0, 0.5)), 11.0)
    assert service.resolve(first, "Grace", now=12.0).ok
    assert [a.alert_id for a in service.view().alerts] == ["g1_1-1", "g1_0-1"]


@pytest.mark.parametrize("incident_id, operator, note, message", [
    ("inc/1", "Ada", "", "incident id"),
    ("inc-00001", "  ", "", "operator name must not be empty"),
    ("inc-00001", "x" * 65, "", "longer than 64"),
    ("inc-00001", "Ada", "n" * 1025, "note must be"),
    ("inc-00404", "Ada", "", "no incident inc-00404"),
])
def test_resolve_refuses_bad_requests(service, incident_id, operator, note, message):
    service.ingest(_smoke("g1_0-1", 10.0), 10.0)
    result = service.resolve(incident_id, operator, note, now=11.0)
    assert not result.ok and message in result.message
    assert service.store.incident("inc-00001").status == "open"


def test_offline_resolve_writes_the_db(tmp_path, free_port):
    db = tmp_path / "cli.db"
    with AlertStore(db) as store:
        AlertService(store, Keys(), realtime=False).ingest(_smoke("g1_0-1", 10.0), 10.0)
    out = _cli("resolve", "inc-00001", "--operator", "Grace", "--db", str(db), "--timeout", "0.5",
               "--connect", f"tcp/127.0.0.1:{free_port()}")
    assert out.returncode == 0, out.stdout + out.stderr
    assert "wrote to" in out.stdout and "resolved by Grace" in out.stdout
    with AlertStore(db) as store:
        assert store.incident("inc-00001").resolved_by == "Grace"
    assert _cli("resolve", "inc/1", "--operator", "Grace").returncode == 2


def test_a_version_1_database_is_upgraded(tmp_path):
    db = tmp_path / "v1.db"
    v1 = _SCHEMA.replace("    escalated_at REAL,\n    resolved_by TEXT NOT NULL DEFAULT '',\n    resolved_at REAL\n",
                         "    escalated_at REAL\n")
    assert v1 != _SCHEMA
    with sqlite3.connect(db) as conn:
        conn.executescript(v1)
        conn.execute("INSERT INTO schema_version VALUES (1)")
        conn.execute("INSERT INTO incidents VALUES ('inc-00001','fire','open',1,2,0,0.5,2,10,10,10,'',NULL)")
    with AlertStore(db) as store:
        assert store.schema_version == 2
        inc = store.incident("inc-00001")
        assert (inc.status, inc.resolved_by, inc.resolved_at) == ("open", "", None)
        assert AlertService(store, Keys(), realtime=False).resolve("inc-00001", "Ada", now=11.0).ok
    with AlertStore(db) as store:
        assert store.incident("inc-00001").resolved_by == "Ada"


@pytest.mark.slow
def test_resolve_through_a_running_center_releases_its_backup(start_center, connect, make_robot, publish_states,
                                                               free_port, wait_until, tmp_path):
    port, db = free_port(), tmp_path / "live.db"
    center = start_center("--headless", "--mode", "peer", "--listen", f"tcp/127.0.0.1:{port}", "--db", str(db))
    session, keys = connect(port), Keys()
    updates, sub, backup, finder = dispatch_a_backup(session, keys, make_robot, publish_states, wait_until)
    incident = backup.holding.incident_id
    wait_until(lambda: finder.task is not None and sorted(finder.task.checkpoints) == CHECKPOINTS,
               what="the finder patrolling alone")

    out = _cli("resolve", incident, "--operator", "Grace", "--note", "out", "--connect", f"tcp/127.0.0.1:{port}",
               "--db", str(db))
    assert out.returncode == 0, out.stdout + out.stderr
    assert f"control center: incident {incident} resolved by Grace" in out.stdout
    wait_until(lambda: any(u.status == "resolved" for u in updates), what="the resolved IncidentUpdate")
    resolved = [u for u in updates if u.status == "resolved"]
    assert len(resolved) == 1 and (resolved[0].incident_id, resolved[0].resolved_by) == (incident, "Grace")
    assert resolved[0].alert_ids == ["g1_9-1"]
    wait_until(lambda: backup.holding is None and backup.task is not None and finder.task is not None
               and sorted(backup.task.checkpoints + finder.task.checkpoints) == CHECKPOINTS,
               what="the backup back on patrol")
    again = _cli("resolve", incident, "--operator", "Ada", "--connect", f"tcp/127.0.0.1:{port}")
    assert again.returncode == 1 and "already resolved by Grace" in again.stdout
    sub.undeclare()
    assert center.stop() == 0
    with AlertStore(db) as store:
        inc = store.incident(incident)
        assert (inc.status, inc.resolved_by) == ("resolved", "Grace")
        assert [(a.robot_id, a.action, a.detail.get("reason")) for a in store.actions(incident)] == [
            ("g1_1", "dispatch", None), ("g1_1", "release", "incident resolved")]
        assert any(e == "incident_resolved" and d["operator"] == "Grace" and d["source"] == "cli"
                   for _s, e, d in store.audit_log())
