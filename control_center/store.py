"""The control center's durable record: incidents, alerts, receipts, acknowledgements,
notifications, the actions taken for incidents, and an audit log.

One SQLite file (`--db PATH`, default `./safeguard.db`) in WAL mode. Every write is its own
transaction, committed before the method returns, so whatever the control center has told
anyone (a receipt to a robot, an acknowledgement to an operator) is on disk first.

`synchronous=FULL`: in WAL mode NORMAL is safe against a crash of the process but may lose
the last transactions on a power cut or OS crash. A receipt tells the robot it may delete its
own copy of the alert, so the alert must survive anything once the receipt goes out; FULL
syncs the WAL on every commit. Alerts come at human rates, so the fsync costs nothing that
matters.

The store is used from several threads (the tick loop, the web map's callbacks, the ack
queryable); one lock serialises every call.
"""

from __future__ import annotations

import json
import sqlite3
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from shared.messages import Alert, Notification

SCHEMA_VERSION = 2
"""2 added incidents.resolved_by and resolved_at; a version-1 file is upgraded on open."""
DEFAULT_DB = "./safeguard.db"

_SCHEMA = """
CREATE TABLE IF NOT EXISTS schema_version (version INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS incidents (
    incident_id TEXT PRIMARY KEY,
    hazard TEXT NOT NULL,
    status TEXT NOT NULL,
    x REAL NOT NULL, y REAL NOT NULL, z REAL NOT NULL,
    severity REAL NOT NULL,
    priority INTEGER NOT NULL,
    opened REAL NOT NULL,
    last_alert REAL NOT NULL,
    updated REAL NOT NULL,
    acknowledged_by TEXT NOT NULL DEFAULT '',
    escalated_at REAL,
    resolved_by TEXT NOT NULL DEFAULT '',
    resolved_at REAL
);
CREATE TABLE IF NOT EXISTS alerts (
    alert_id TEXT PRIMARY KEY,
    robot_id TEXT NOT NULL,
    stamp REAL NOT NULL,
    hazard TEXT NOT NULL,
    severity REAL NOT NULL,
    stage INTEGER NOT NULL,
    x REAL NOT NULL, y REAL NOT NULL, z REAL NOT NULL,
    summary TEXT NOT NULL,
    rgb_jpeg BLOB NOT NULL,
    thermal_jpeg BLOB NOT NULL,
    trace TEXT NOT NULL,
    incident_id TEXT NOT NULL REFERENCES incidents(incident_id),
    received REAL NOT NULL,
    copies INTEGER NOT NULL DEFAULT 1
);
CREATE INDEX IF NOT EXISTS alerts_incident ON alerts(incident_id);
CREATE TABLE IF NOT EXISTS receipts (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    alert_id TEXT NOT NULL REFERENCES alerts(alert_id),
    incident_id TEXT NOT NULL,
    stamp REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS acknowledgements (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    alert_id TEXT NOT NULL REFERENCES alerts(alert_id),
    incident_id TEXT NOT NULL,
    operator TEXT NOT NULL,
    note TEXT NOT NULL,
    stamp REAL NOT NULL,
    source TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS operator_actions (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    stamp REAL NOT NULL,
    operator TEXT NOT NULL,
    action TEXT NOT NULL,
    target TEXT NOT NULL,
    detail TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS notifications (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    robot_id TEXT NOT NULL,
    channel TEXT NOT NULL,
    alert_id TEXT NOT NULL,
    stamp REAL NOT NULL,
    text TEXT NOT NULL,
    received REAL NOT NULL,
    UNIQUE (robot_id, channel, alert_id, stamp)
);
CREATE INDEX IF NOT EXISTS notifications_alert ON notifications(alert_id);
CREATE TABLE IF NOT EXISTS incident_actions (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    incident_id TEXT NOT NULL,
    stamp REAL NOT NULL,
    robot_id TEXT NOT NULL,
    action TEXT NOT NULL,
    detail TEXT NOT NULL
);
CREATE INDEX IF NOT EXISTS actions_incident ON incident_actions(incident_id);
CREATE TABLE IF NOT EXISTS audit_log (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    stamp REAL NOT NULL,
    event TEXT NOT NULL,
    detail TEXT NOT NULL
);
"""


class StoreError(RuntimeError):
    """The database cannot be used (newer schema, not a SafeGuard database)."""


@dataclass(frozen=True)
class IncidentRow:
    """One incident as stored."""

    incident_id: str
    hazard: str
    status: str
    position: tuple[float, float, float]
    severity: float
    priority: int
    opened: float
    last_alert: float
    updated: float
    acknowledged_by: str
    escalated_at: float | None
    resolved_by: str = ""
    resolved_at: float | None = None


@dataclass(frozen=True)
class AlertRow:
    """One alert as stored, with its acknowledgement if any."""

    alert_id: str
    robot_id: str
    stamp: float
    hazard: str
    severity: float
    stage: int
    position: tuple[float, float, float]
    summary: str
    rgb_jpeg: bytes
    thermal_jpeg: bytes
    trace: tuple[str, ...]
    incident_id: str
    received: float
    copies: int
    acknowledged_by: str = ""
    ack_note: str = ""
    ack_stamp: float | None = None


@dataclass(frozen=True)
class AckRow:
    """One acknowledgement."""

    alert_id: str
    incident_id: str
    operator: str
    note: str
    stamp: float
    source: str


@dataclass(frozen=True)
class NotificationRow:
    """One notification a robot asked for, with the incident of its alert ("" until stored)."""

    robot_id: str
    channel: str
    alert_id: str
    stamp: float
    text: str
    received: float
    incident_id: str = ""


@dataclass(frozen=True)
class ActionRow:
    """One thing the control center did for an incident (a goal issued or released).

    Attributes:
        incident_id: the incident, "" when it was not known yet.
        stamp: fleet time.
        robot_id: the robot it concerned.
        action: what, e.g. "dispatch", "perimeter", "release".
        detail: the particulars, JSON-able.
    """

    incident_id: str
    stamp: float
    robot_id: str
    action: str
    detail: dict[str, Any]


class AlertStore:
    """The SQLite store; open it once per process and `close` it at the end.

    Args:
        path: the database file; created with its tables if missing.
    """

    def __init__(self, path: str | Path = DEFAULT_DB) -> None:
        self.path = Path(path)
        if self.path.parent and not self.path.parent.exists():
            self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.RLock()
        # isolation_level=None: we open and commit every transaction ourselves.
        self._db = sqlite3.connect(str(self.path), check_same_thread=False, isolation_level=None,
                                   timeout=10.0)
        try:
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=FULL")
            self._db.execute("PRAGMA foreign_keys=ON")
            for statement in _SCHEMA.split(";"):
                if statement.strip():
                    self._db.execute(statement)
            with self._tx() as db:
                rows = db.execute("SELECT version FROM schema_version").fetchall()
                if not rows:
                    db.execute("INSERT INTO schema_version (version) VALUES (?)", (SCHEMA_VERSION,))
                elif rows[0][0] == 1:
                    _upgrade_from_1(db)
                elif rows[0][0] != SCHEMA_VERSION:
                    raise StoreError(f"{self.path}: schema version {rows[0][0]}, this code reads "
                                     f"{SCHEMA_VERSION}")
        except sqlite3.DatabaseError as exc:
            self._db.close()
            raise StoreError(f"{self.path}: {exc}") from exc
        except BaseException:
            self._db.close()
            raise

    # ------------------------------------------------------------- plumbing

    @contextmanager
    def _tx(self) -> Iterator[sqlite3.Connection]:
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                yield self._db
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
            self._db.execute("COMMIT")

    def close(self) -> None:
        with self._lock:
            self._db.close()

    def __enter__(self) -> AlertStore:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    @property
    def schema_version(self) -> int:
        with self._lock:
            return int(self._db.execute("SELECT version FROM schema_version").fetchone()[0])

    def pragma(self, name: str) -> Any:
        """A PRAGMA's value (journal_mode, synchronous ...), for checks."""
        if not name.isidentifier():
            raise ValueError(name)
        with self._lock:
            return self._db.execute(f"PRAGMA {name}").fetchone()[0]

    # ------------------------------------------------------------- incidents

    def new_incident_id(self) -> str:
        with self._lock:
            n = self._db.execute("SELECT COUNT(*) FROM incidents").fetchone()[0]
        return f"inc-{n + 1:05d}"

    def open_incidents(self, hazard: str | None = None) -> list[IncidentRow]:
        """Incidents not resolved, oldest first, optionally of one hazard."""
        sql = "SELECT * FROM incidents WHERE status != 'resolved'"
        args: tuple[Any, ...] = ()
        if hazard is not None:
            sql += " AND hazard = ?"
            args = (hazard,)
        with self._lock:
            return [_incident(r) for r in self._db.execute(sql + " ORDER BY opened, incident_id", args)]

    def incidents(self) -> list[IncidentRow]:
        with self._lock:
            return [_incident(r) for r in self._db.execute("SELECT * FROM incidents ORDER BY opened, incident_id")]

    def incident(self, incident_id: str) -> IncidentRow | None:
        with self._lock:
            row = self._db.execute("SELECT * FROM incidents WHERE incident_id = ?", (incident_id,)).fetchone()
        return None if row is None else _incident(row)

    def incident_of_alert(self, alert_id: str) -> IncidentRow | None:
        """The incident an alert is filed under, None if the alert is not stored."""
        with self._lock:
            row = self._db.execute("SELECT i.* FROM incidents i JOIN alerts a ON a.incident_id = i.incident_id"
                                   " WHERE a.alert_id = ?", (alert_id,)).fetchone()
        return None if row is None else _incident(row)

    def update_incident(self, inc: IncidentRow, event: str, detail: dict[str, Any]) -> None:
        """Write an incident's new state and an audit line in one transaction."""
        with self._tx() as db:
            _put_incident(db, inc)
            _audit(db, inc.updated, event, detail)

    # ------------------------------------------------------------- alerts

    def alert(self, alert_id: str) -> AlertRow | None:
        with self._lock:
            row = self._db.execute(_ALERT_SELECT + " WHERE a.alert_id = ?", (alert_id,)).fetchone()
        return None if row is None else _alert(row)

    def alerts(self) -> list[AlertRow]:
        """Every alert, oldest first."""
        with self._lock:
            return [_alert(r) for r in self._db.execute(_ALERT_SELECT + " ORDER BY a.stamp, a.alert_id")]

    def alert_ids(self, incident_id: str, newest: int | None = None) -> list[str]:
        """An incident's alert ids, oldest first; only the `newest` ones if given (an incident
        of thousands of alerts is not read whole for each one it files)."""
        sql = "SELECT alert_id, stamp FROM alerts WHERE incident_id = ? ORDER BY stamp DESC, alert_id DESC"
        with self._lock:
            rows = self._db.execute(sql + " LIMIT ?", (incident_id, -1 if newest is None else newest)).fetchall()
        return [r[0] for r in reversed(rows)]

    def alert_count(self, incident_id: str) -> int:
        """How many alerts an incident holds."""
        with self._lock:
            return int(self._db.execute("SELECT COUNT(*) FROM alerts WHERE incident_id = ?",
                                        (incident_id,)).fetchone()[0])

    def robots(self, incident_id: str) -> list[str]:
        with self._lock:
            rows = self._db.execute("SELECT DISTINCT robot_id FROM alerts WHERE incident_id = ? ORDER BY robot_id",
                                    (incident_id,)).fetchall()
        return [r[0] for r in rows]

    def count_copy(self, alert_id: str) -> None:
        """Count one more arrival of an alert already stored."""
        with self._tx() as db:
            db.execute("UPDATE alerts SET copies = copies + 1 WHERE alert_id = ?", (alert_id,))

    def add_alert(self, alert: Alert, incident: IncidentRow, received: float, new_incident: bool) -> bool:
        """Store a new alert, its incident's new state and the receipt about to go out together
        (one commit, one fsync); False if already stored."""
        with self._tx() as db:
            if db.execute("SELECT 1 FROM alerts WHERE alert_id = ?", (alert.alert_id,)).fetchone():
                return False
            _put_incident(db, incident)
            db.execute(
                "INSERT INTO alerts (alert_id, robot_id, stamp, hazard, severity, stage, x, y, z, summary,"
                " rgb_jpeg, thermal_jpeg, trace, incident_id, received) VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)",
                (alert.alert_id, alert.robot_id, alert.stamp, alert.hazard, alert.severity, alert.stage,
                 *alert.position, alert.summary, alert.rgb_jpeg, alert.thermal_jpeg, json.dumps(list(alert.trace)),
                 incident.incident_id, received))
            db.execute("INSERT INTO receipts (alert_id, incident_id, stamp) VALUES (?,?,?)",
                       (alert.alert_id, incident.incident_id, received))
            if new_incident:
                _audit(db, received, "incident_opened", {"incident_id": incident.incident_id,
                                                         "hazard": incident.hazard})
            _audit(db, received, "alert_stored", {"alert_id": alert.alert_id, "robot_id": alert.robot_id,
                                                  "incident_id": incident.incident_id})
        return True

    def add_receipt(self, alert_id: str, incident_id: str, stamp: float) -> None:
        with self._tx() as db:
            db.execute("INSERT INTO receipts (alert_id, incident_id, stamp) VALUES (?,?,?)",
                       (alert_id, incident_id, stamp))

    def receipts(self, alert_id: str | None = None) -> int:
        with self._lock:
            if alert_id is None:
                return self._db.execute("SELECT COUNT(*) FROM receipts").fetchone()[0]
            return self._db.execute("SELECT COUNT(*) FROM receipts WHERE alert_id = ?", (alert_id,)).fetchone()[0]

    # ------------------------------------------------------------- acknowledgements

    def acknowledgements(self, alert_id: str | None = None) -> list[AckRow]:
        sql = "SELECT alert_id, incident_id, operator, note, stamp, source FROM acknowledgements"
        args: tuple[Any, ...] = ()
        if alert_id is not None:
            sql, args = sql + " WHERE alert_id = ?", (alert_id,)
        with self._lock:
            return [AckRow(*r) for r in self._db.execute(sql + " ORDER BY id", args)]

    def add_ack(self, ack: AckRow, incident: IncidentRow | None) -> bool:
        """Store an acknowledgement, the operator action, the audit line and the incident's new
        state in one transaction; False (and nothing written) if the alert was acknowledged."""
        with self._tx() as db:
            if db.execute("SELECT 1 FROM acknowledgements WHERE alert_id = ?", (ack.alert_id,)).fetchone():
                return False
            db.execute("INSERT INTO acknowledgements (alert_id, incident_id, operator, note, stamp, source)"
                       " VALUES (?,?,?,?,?,?)",
                       (ack.alert_id, ack.incident_id, ack.operator, ack.note, ack.stamp, ack.source))
            db.execute("INSERT INTO operator_actions (stamp, operator, action, target, detail) VALUES (?,?,?,?,?)",
                       (ack.stamp, ack.operator, "acknowledge", ack.alert_id,
                        json.dumps({"note": ack.note, "source": ack.source})))
            if incident is not None:
                _put_incident(db, incident)
            _audit(db, ack.stamp, "alert_acknowledged", {"alert_id": ack.alert_id, "incident_id": ack.incident_id,
                                                         "operator": ack.operator, "source": ack.source})
        return True

    def resolve(self, inc: IncidentRow, note: str, source: str) -> bool:
        """Store a resolved incident (`inc`, with `resolved_by` and `resolved_at`), the operator
        action and the audit line in one transaction; False (nothing written) if it was resolved."""
        assert inc.resolved_at is not None and inc.resolved_by
        with self._tx() as db:
            row = db.execute("SELECT status FROM incidents WHERE incident_id = ?", (inc.incident_id,)).fetchone()
            if row is None or row[0] == "resolved":
                return False
            _put_incident(db, inc)
            db.execute("INSERT INTO operator_actions (stamp, operator, action, target, detail) VALUES (?,?,?,?,?)",
                       (inc.resolved_at, inc.resolved_by, "resolve", inc.incident_id,
                        json.dumps({"note": note, "source": source})))
            _audit(db, inc.resolved_at, "incident_resolved", {"incident_id": inc.incident_id,
                                                               "operator": inc.resolved_by, "source": source})
        return True

    def operator_actions(self) -> list[tuple[float, str, str, str, str]]:
        with self._lock:
            return list(self._db.execute(
                "SELECT stamp, operator, action, target, detail FROM operator_actions ORDER BY id"))

    # ------------------------------------------------------------- notifications and actions

    def add_notification(self, n: Notification, received: float) -> bool:
        """Store a notification once per (robot, channel, alert, stamp); False if it was stored."""
        with self._tx() as db:
            cur = db.execute(
                "INSERT OR IGNORE INTO notifications (robot_id, channel, alert_id, stamp, text, received)"
                " VALUES (?,?,?,?,?,?)", (n.robot_id, n.channel, n.alert_id, n.stamp, n.text, received))
            if cur.rowcount == 0:
                return False
            _audit(db, received, "notification_stored", {"robot_id": n.robot_id, "channel": n.channel,
                                                         "alert_id": n.alert_id})
        return True

    def notifications(self, incident_id: str | None = None) -> list[NotificationRow]:
        """Notifications oldest first, optionally only those about one incident's alerts."""
        sql = ("SELECT n.robot_id, n.channel, n.alert_id, n.stamp, n.text, n.received, COALESCE(a.incident_id, '')"
               " FROM notifications n LEFT JOIN alerts a ON a.alert_id = n.alert_id")
        args: tuple[Any, ...] = ()
        if incident_id is not None:
            sql, args = sql + " WHERE a.incident_id = ?", (incident_id,)
        with self._lock:
            return [NotificationRow(*r) for r in self._db.execute(sql + " ORDER BY n.stamp, n.id", args)]

    def add_action(self, action: ActionRow) -> None:
        """Record an action with its incident, and in the audit log."""
        detail = json.dumps(action.detail, sort_keys=True)
        with self._tx() as db:
            db.execute("INSERT INTO incident_actions (incident_id, stamp, robot_id, action, detail) VALUES (?,?,?,?,?)",
                       (action.incident_id, action.stamp, action.robot_id, action.action, detail))
            _audit(db, action.stamp, f"goal_{action.action}", {"incident_id": action.incident_id,
                                                               "robot_id": action.robot_id, **action.detail})

    def actions(self, incident_id: str) -> list[ActionRow]:
        """An incident's actions, oldest first."""
        with self._lock:
            rows = self._db.execute("SELECT incident_id, stamp, robot_id, action, detail FROM incident_actions"
                                    " WHERE incident_id = ? ORDER BY stamp, id", (incident_id,)).fetchall()
        return [ActionRow(i, s, r, a, json.loads(d)) for i, s, r, a, d in rows]

    # ------------------------------------------------------------- audit

    def audit(self, stamp: float, event: str, detail: dict[str, Any]) -> None:
        with self._tx() as db:
            _audit(db, stamp, event, detail)

    def audit_log(self) -> list[tuple[float, str, dict[str, Any]]]:
        with self._lock:
            return [(s, e, json.loads(d)) for s, e, d in
                    self._db.execute("SELECT stamp, event, detail FROM audit_log ORDER BY id")]


_ALERT_SELECT = (
    "SELECT a.alert_id, a.robot_id, a.stamp, a.hazard, a.severity, a.stage, a.x, a.y, a.z, a.summary,"
    " a.rgb_jpeg, a.thermal_jpeg, a.trace, a.incident_id, a.received, a.copies,"
    " k.operator, k.note, k.stamp FROM alerts a LEFT JOIN acknowledgements k ON k.alert_id = a.alert_id"
)


def _alert(r: tuple[Any, ...]) -> AlertRow:
    return AlertRow(alert_id=r[0], robot_id=r[1], stamp=r[2], hazard=r[3], severity=r[4], stage=r[5],
                    position=(r[6], r[7], r[8]), summary=r[9], rgb_jpeg=bytes(r[10]), thermal_jpeg=bytes(r[11]),
                    trace=tuple(json.loads(r[12])), incident_id=r[13], received=r[14], copies=r[15],
                    acknowledged_by=r[16] or "", ack_note=r[17] or "", ack_stamp=r[18])


def _incident(r: tuple[Any, ...]) -> IncidentRow:
    return IncidentRow(incident_id=r[0], hazard=r[1], status=r[2], position=(r[3], r[4], r[5]), severity=r[6],
                       priority=r[7], opened=r[8], last_alert=r[9], updated=r[10], acknowledged_by=r[11],
                       escalated_at=r[12], resolved_by=r[13], resolved_at=r[14])


def _upgrade_from_1(db: sqlite3.Connection) -> None:
    # Version 1 files (before incidents could be resolved) lack who resolved an incident and when.
    db.execute("ALTER TABLE incidents ADD COLUMN resolved_by TEXT NOT NULL DEFAULT ''")
    db.execute("ALTER TABLE incidents ADD COLUMN resolved_at REAL")
    db.execute("UPDATE schema_version SET version = ?", (SCHEMA_VERSION,))


def _put_incident(db: sqlite3.Connection, inc: IncidentRow) -> None:
    db.execute(
        "INSERT INTO incidents (incident_id, hazard, status, x, y, z, severity, priority, opened, last_alert,"
        " updated, acknowledged_by, escalated_at, resolved_by, resolved_at) VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)"
        " ON CONFLICT(incident_id) DO UPDATE SET status=excluded.status, x=excluded.x, y=excluded.y,"
        " z=excluded.z, severity=excluded.severity, priority=excluded.priority, last_alert=excluded.last_alert,"
        " updated=excluded.updated, acknowledged_by=excluded.acknowledged_by, escalated_at=excluded.escalated_at,"
        " resolved_by=excluded.resolved_by, resolved_at=excluded.resolved_at",
        (inc.incident_id, inc.hazard, inc.status, *inc.position, inc.severity, inc.priority, inc.opened,
         inc.last_alert, inc.updated, inc.acknowledged_by, inc.escalated_at, inc.resolved_by, inc.resolved_at))


def _audit(db: sqlite3.Connection, stamp: float, event: str, detail: dict[str, Any]) -> None:
    db.execute("INSERT INTO audit_log (stamp, event, detail) VALUES (?,?,?)",
               (stamp, event, json.dumps(detail, sort_keys=True)))
