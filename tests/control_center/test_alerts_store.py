"""Alert ingest on a real SQLite file: idempotency, grouping into incidents, escalation, acks, reopening."""

from __future__ import annotations

import pytest

from control_center.alerts import AlertService, build_view
from control_center.store import AlertStore
from shared.keys import Keys
from shared.messages import Alert


def _alert(alert_id: str, robot: str, hazard: str, xy: tuple[float, float], stamp: float,
           severity: float = 0.5, **kw: object) -> Alert:
    return Alert(alert_id=alert_id, robot_id=robot, stamp=stamp, hazard=hazard, severity=severity,
                 position=(xy[0], xy[1], 0.5), summary=f"{hazard} seen by {robot}", **kw)


@pytest.fixture
def service(tmp_path):
    store = AlertStore(tmp_path / "alerts.db")
    svc = AlertService(store, Keys(), escalate_after=60.0, realtime=False)
    yield svc
    svc.close()
    store.close()


def test_wal_and_schema(service):
    assert service.store.pragma("journal_mode") == "wal"
    assert service.store.pragma("synchronous") == 2  # FULL
    assert service.store.schema_version == 2


def test_same_alert_stored_once(service):
    a = _alert("g1_0-1", "g1_0", "fire", (10, 10), 100.0, rgb_jpeg=b"\xff\xd8jpeg", trace=["saw flames"])
    first = service.ingest(a, 100.0)
    for t in (101.0, 102.0, 103.0):
        assert service.ingest(a, t) == first
    rows = service.store.alerts()
    assert len(rows) == 1 and rows[0].copies == 4
    assert rows[0].rgb_jpeg == b"\xff\xd8jpeg" and rows[0].trace == ("saw flames",)
    assert service.store.receipts("g1_0-1") == 4  # a receipt for every arrival
    assert len(service.store.incidents()) == 1


def test_three_robots_one_fire_and_smoke_elsewhere(service):
    service.ingest(_alert("g1_0-1", "g1_0", "fire", (20.0, 10.0), 100.0, 0.6), 100.0)
    service.ingest(_alert("g1_1-1", "g1_1", "fire", (22.0, 11.0), 104.0, 0.9), 104.0)
    service.ingest(_alert("g1_2-7", "g1_2", "fire", (20.5, 12.5), 109.0, 0.4), 109.0)
    service.ingest(_alert("g1_2-8", "g1_2", "smoke", (40.0, 25.0), 110.0, 0.3), 110.0)
    service.ingest(_alert("g1_0-2", "g1_0", "smoke", (21.0, 10.0), 111.0, 0.3), 111.0)  # smoke ≠ fire
    incidents = {i.hazard + str(len(service.store.alert_ids(i.incident_id))): i
                 for i in service.store.incidents()}
    assert len(service.store.incidents()) == 3
    fire = incidents["fire3"]
    assert service.store.alert_ids(fire.incident_id) == ["g1_0-1", "g1_1-1", "g1_2-7"]
    assert service.store.robots(fire.incident_id) == ["g1_0", "g1_1", "g1_2"]
    assert fire.severity == 0.9 and fire.position[0] == pytest.approx(20.833, abs=1e-3)
    assert {i.incident_id for i in service.store.incidents()} == {"inc-00001", "inc-00002", "inc-00003"}


def test_time_window_and_distance_split_incidents(service):
    service.ingest(_alert("a-1", "g1_0", "fire", (0, 0), 100.0), 100.0)
    service.ingest(_alert("a-2", "g1_0", "fire", (6, 0), 101.0), 101.0)  # beyond 5 m
    service.ingest(_alert("a-3", "g1_0", "fire", (0, 1), 300.0), 300.0)  # beyond 120 s
    assert len(service.store.incidents()) == 3


def test_escalation_then_acknowledgement(service):
    inc = service.ingest(_alert("g1_0-1", "g1_0", "fire", (5, 5), 100.0, 0.8), 100.0)
    assert service.escalate(159.0) == []
    assert service.escalate(160.5) == [inc]
    escalated = service.store.incident(inc)
    assert escalated.status == "escalated" and escalated.priority == 4
    assert service.escalate(200.0) == []  # once
    ok = service.acknowledge("g1_0-1", "Ada", "on my way", now=201.0)
    assert ok.ok, ok.message
    again = service.acknowledge("g1_0-1", "Bob", now=202.0)
    assert not again.ok and "Ada" in again.message
    assert not service.acknowledge("g1_0-1", "   ").ok
    assert not service.acknowledge("nope", "Ada").ok
    assert not service.acknowledge("bad id!", "Ada").ok
    inc_row = service.store.incident(inc)
    assert inc_row.status == "acknowledged" and inc_row.acknowledged_by == "Ada"
    acks = service.store.acknowledgements()
    assert [(a.alert_id, a.operator, a.note, a.stamp) for a in acks] == [("g1_0-1", "Ada", "on my way", 201.0)]
    assert [a[1:3] for a in service.store.operator_actions()] == [("Ada", "acknowledge")]
    events = [e for _s, e, _d in service.store.audit_log()]
    assert events == ["incident_opened", "alert_stored", "incident_escalated", "alert_acknowledged"]
    assert service.escalate(1000.0) == []  # acknowledged incidents never escalate


def test_reopening_shows_everything(tmp_path):
    path = tmp_path / "alerts.db"
    with AlertStore(path) as store:
        svc = AlertService(store, Keys(), realtime=False)
        svc.ingest(_alert("g1_0-1", "g1_0", "fire", (5, 5), 100.0, thermal_jpeg=b"T" * 1000), 100.0)
        svc.ingest(_alert("g1_1-1", "g1_1", "intruder", (30, 5), 101.0), 101.0)
        assert svc.acknowledge("g1_1-1", "Ada", "seen", now=102.0).ok
        before = (store.alerts(), store.incidents(), store.acknowledgements(), store.audit_log())
    with AlertStore(path) as store:
        assert (store.alerts(), store.incidents(), store.acknowledgements(), store.audit_log()) == before
        svc = AlertService(store, Keys(), realtime=False)
        svc.ingest(_alert("g1_0-1", "g1_0", "fire", (5, 5), 100.0), 200.0)  # a re-send after restart
        assert len(store.alerts()) == 2
        svc.ingest(_alert("g1_0-2", "g1_0", "fire", (5, 6), 150.0), 200.0)
        assert len(store.incidents()) == 2  # the new fire alert joined the old incident
        view = build_view(store.alerts(), store.open_incidents())
        assert [a.alert_id for a in view.alerts] == ["g1_0-2", "g1_0-1", "g1_1-1"]
        assert view.alerts[-1].status == "acknowledged" and view.alerts[-1].acknowledged_by == "Ada"
