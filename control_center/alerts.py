"""Alerts that are never lost: ingest, receipts, incidents, escalation, webhooks, acknowledgement.

Zenoh callbacks only enqueue `Alert`s. In real time an ingest thread takes each in as it
arrives (an operator waits for it; the next 10 Hz tick would add up to 100 ms); under sync the
control center's loop drains them in `AlertService.step(now)`, sorted by robot and stamp
(`control_center.inbox`: an alert stamped at the tick being handled waits for the next, so a
run repeats from its seed). Each alert is stored (idempotently, on its `alert_id`) before its
`AlertReceipt` goes out, and a receipt goes out every time the alert
arrives, so a robot whose receipt was lost gets another on its next re-send (in real time a
re-send that arrives while an earlier copy still waits to be taken in is dropped: that copy's
receipt answers both, and under a storm the copies no longer crowd out new alerts). Alerts of one
hazard within `group_distance` metres and `group_window` seconds of an open incident are filed
under it; otherwise they open a new one. Every change of an incident is published as an
`IncidentUpdate`. An incident nobody acknowledged within `escalate_after` seconds becomes
"escalated": its priority rises and, with a webhook configured, a signed POST goes out from a
background thread (bounded queue, retries), never from the tick.

Acknowledgements and resolutions come from the web map, from `python -m control_center ack` /
`resolve` over the `safeguard/{site}/control_center/ack` and `.../resolve` queryables, or (no
control center running) straight into the database; `acknowledge` and `resolve` are
thread-safe. Whatever changes what the map shows calls the `on_change` callback at once.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import logging
import math
import queue
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import zenoh

from control_center.inbox import Inbox
from control_center.store import AckRow, AlertRow, AlertStore, IncidentRow
from control_center.timeline import TimelineEntry, incident_timeline
from shared.codec import WireError
from shared.keys import Keys
from shared.messages import ID_PATTERN, Alert, AlertAck, AlertReceipt, IncidentUpdate
from shared.transport import DropCounter, put, typed_handler

log = logging.getLogger(__name__)

GROUP_DISTANCE = 5.0
"""Metres: an alert this close to an open incident of its hazard joins it."""
GROUP_WINDOW = 120.0
"""Seconds: ... if it is stamped within this long of the incident's latest alert."""
ESCALATE_AFTER = 60.0
"""Seconds an incident may stay unacknowledged before it is escalated."""
MAX_OPERATOR = 64
MAX_NOTE = 1024
PANEL_ALERTS = 20
"""Most alerts the web map lists."""
MAX_UPDATE_ALERTS = 1024
"""The newest alert ids an `IncidentUpdate` lists (its field's limit)."""
VIEW_REFRESH = 1.0
"""Seconds after which the map's view is rebuilt even if nothing changed here (a CLI ack
written straight into the database by another process)."""


def ack_key(keys: Keys) -> str:
    """The control center's acknowledgement queryable."""
    return f"{keys.prefix}/control_center/ack"


def resolve_key(keys: Keys) -> str:
    """The control center's queryable that resolves incidents."""
    return f"{keys.prefix}/control_center/resolve"


def base_priority(severity: float) -> int:
    """1 (low) .. 3 (high) from a severity in 0..1; escalation adds 1."""
    return 1 + (severity >= 0.4) + (severity >= 0.7)


def check_operator(operator: str) -> str | None:
    """Why an operator name is unacceptable, or None."""
    if not operator.strip():
        return "operator name must not be empty"
    if len(operator) > MAX_OPERATOR:
        return f"operator name longer than {MAX_OPERATOR} characters"
    if any(not c.isprintable() for c in operator):
        return "operator name holds control characters"
    return None


def check_ack_request(alert_id: str, operator: str, note: str) -> str | None:
    """Why an acknowledgement request is malformed, or None."""
    return _check_operator_request("alert id", alert_id, operator, note)


def check_resolve_request(incident_id: str, operator: str, note: str) -> str | None:
    """Why a request to resolve an incident is malformed, or None."""
    return _check_operator_request("incident id", incident_id, operator, note)


def _check_operator_request(what: str, target: str, operator: str, note: str) -> str | None:
    if not isinstance(target, str) or not ID_PATTERN.match(target):
        return f"{what} {target!r} must match {ID_PATTERN.pattern}"
    if not isinstance(operator, str):
        return "operator must be a string"
    problem = check_operator(operator)
    if problem:
        return problem
    if not isinstance(note, str) or len(note) > MAX_NOTE:
        return f"note must be a string of at most {MAX_NOTE} characters"
    return None


# ------------------------------------------------------------- webhook


def _bytes(value: str | bytes) -> bytes:
    return value.encode("utf-8") if isinstance(value, str) else bytes(value)


def sign_webhook(secret: str | bytes, timestamp: str | int, body: str | bytes) -> str:
    """Hex HMAC-SHA256 of f"{timestamp}.{body}" under `secret`."""
    message = _bytes(str(timestamp)) + b"." + _bytes(body)
    return hmac.new(_bytes(secret), message, hashlib.sha256).hexdigest()


def verify_webhook(secret: str | bytes, timestamp: str | int, body: str | bytes, signature: str,
                   now: float, tolerance_s: float = 300) -> bool:
    """For receivers: True only if `signature` signs (timestamp, body) under `secret` and the
    timestamp (Unix seconds) is within `tolerance_s` of `now` (replays of old requests fail)."""
    try:
        stamp = float(str(timestamp))
    except ValueError:
        return False
    if not math.isfinite(stamp) or abs(now - stamp) > tolerance_s:
        return False
    if not isinstance(signature, str):
        return False
    return hmac.compare_digest(sign_webhook(secret, str(timestamp), body), signature.strip().lower())


class WebhookSender:
    """POSTs JSON events to one URL from a background thread; `send` never blocks.

    Each request carries `X-SafeGuard-Timestamp` (Unix seconds) and `X-SafeGuard-Signature`
    (`sign_webhook(secret, timestamp, body)`), re-signed on every attempt. A failed delivery is
    retried `retries` times with exponential backoff; events beyond `max_queue` waiting are
    dropped with a warning (and counted).
    """

    def __init__(self, url: str, secret: str | bytes, *, max_queue: int = 100, retries: int = 4,
                 backoff: float = 0.5, timeout: float = 5.0) -> None:
        if not url.startswith(("http://", "https://")):
            raise ValueError(f"webhook URL {url!r} must be http:// or https://")
        self.url, self._secret = url, _bytes(secret)
        self.retries, self.backoff, self.timeout = retries, backoff, timeout
        self.delivered = self.failed = self.dropped = 0
        self._queue: queue.Queue[dict[str, Any]] = queue.Queue(maxsize=max_queue)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="webhook", daemon=True)
        self._thread.start()

    def send(self, event: dict[str, Any]) -> bool:
        """Queue an event; False if the queue is full and it was dropped."""
        try:
            self._queue.put_nowait(event)
            return True
        except queue.Full:
            self.dropped += 1
            log.warning("webhook queue full; dropped %s", event.get("event"))
            return False

    def close(self, timeout: float = 2.0) -> None:
        self._stop.set()
        self._thread.join(timeout)

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                event = self._queue.get(timeout=0.2)
            except queue.Empty:
                continue
            body = json.dumps(event, sort_keys=True, separators=(",", ":")).encode("utf-8")
            for attempt in range(self.retries + 1):
                if self._post(body):
                    self.delivered += 1
                    break
                if attempt == self.retries or self._stop.wait(self.backoff * 2 ** attempt):
                    self.failed += 1
                    log.warning("webhook %s undelivered after %d attempts", event.get("event"), attempt + 1)
                    break

    def _post(self, body: bytes) -> bool:
        stamp = str(int(time.time()))
        request = urllib.request.Request(self.url, data=body, method="POST", headers={
            "Content-Type": "application/json",
            "X-SafeGuard-Timestamp": stamp,
            "X-SafeGuard-Signature": sign_webhook(self._secret, stamp, body),
        })
        try:
            with urllib.request.urlopen(request, timeout=self.timeout) as response:  # noqa: S310 - operator's URL
                return 200 <= response.status < 300
        except (urllib.error.URLError, OSError, ValueError) as exc:
            log.info("webhook POST to %s failed: %s", self.url, exc)
            return False


# ------------------------------------------------------------- what the map shows


@dataclass(frozen=True)
class AlertView:
    """One alert as the web map lists it."""

    alert_id: str
    robot_id: str
    stamp: float
    hazard: str
    severity: float
    stage: int
    summary: str
    rgb_jpeg: bytes
    thermal_jpeg: bytes
    incident_id: str
    status: str
    acknowledged_by: str = ""
    resolved_by: str = ""
    """Who resolved its incident, "" while the incident is not resolved."""


@dataclass(frozen=True)
class AlertsView:
    """The alert panel's and hazard markers' input."""

    alerts: tuple[AlertView, ...] = ()
    incidents: tuple[IncidentRow, ...] = ()
    timelines: Mapping[str, tuple[TimelineEntry, ...]] = field(default_factory=dict)
    """incident id -> its timeline, for every incident in `incidents`."""


@dataclass(frozen=True)
class AckResult:
    """The outcome of an acknowledgement or a resolution."""

    ok: bool
    message: str
    incident_id: str = ""


# ------------------------------------------------------------- the service


class AlertService:
    """Alert ingest, incident grouping, escalation and acknowledgement over one store.

    Args:
        store: the database.
        keys: the site's keys.
        session: where receipts, acks and incident updates go; None (the CLI's offline
            acknowledgement) publishes nothing.
        realtime: alerts are taken in as they arrive (from `attach` on), and acknowledgement
            stamps are `time.time()`; under sync, alerts wait for `step` and stamps are the last
            tick's time.
        webhook: escalations are POSTed here when given.
    """

    def __init__(self, store: AlertStore, keys: Keys, *, session: zenoh.Session | None = None,
                 group_distance: float = GROUP_DISTANCE, group_window: float = GROUP_WINDOW,
                 escalate_after: float = ESCALATE_AFTER, realtime: bool = True,
                 webhook: WebhookSender | None = None) -> None:
        self.store, self.keys, self.session = store, keys, session
        self.group_distance, self.group_window, self.escalate_after = group_distance, group_window, escalate_after
        self.realtime, self.webhook = realtime, webhook
        self.drops = DropCounter()
        self._inbox: Inbox[Alert] = Inbox(lockstep=not realtime)
        self._waiting: set[str] = set()
        """Real time: ids of the alerts in the inbox."""
        self._waiting_lock = threading.Lock()
        """Under sync an alert stamped at this tick waits for the next: the robot raised it during
        the tick we are handling, so whether it arrived yet is a race."""
        self._lock = threading.RLock()
        self._now = 0.0
        self._version = 0
        self._view: AlertsView | None = None
        self._view_built = -math.inf
        self._view_version = -1
        self._decls: list[Any] = []
        self._filed: list[tuple[Alert, str]] = []
        self._on_change: Callable[[], None] | None = None
        self._stop = threading.Event()
        self._ingester: threading.Thread | None = None

    def on_change(self, callback: Callable[[], None]) -> None:
        """Call `callback()` (quickly, under this service's lock) whenever what the map shows changed."""
        self._on_change = callback

    # ------------------------------------------------------------- zenoh side

    def attach(self, session: zenoh.Session) -> None:
        """Subscribe to alerts and serve the ack queryable (undeclared by `close`)."""
        self.session = session
        self._decls += [
            session.declare_subscriber(self.keys.alert("*"), typed_handler(Alert, self.on_alert, self.drops)),
            session.declare_queryable(ack_key(self.keys), lambda q: self._serve(q, "alert_id", self.acknowledge)),
            session.declare_queryable(resolve_key(self.keys),
                                      lambda q: self._serve(q, "incident_id", self.resolve)),
        ]
        if self.realtime and self._ingester is None:
            self._ingester = threading.Thread(target=self._ingest_on_arrival, name="alert-ingest", daemon=True)
            self._ingester.start()

    def on_alert(self, key: str, alert: Alert) -> None:
        """Enqueue an alert that arrived on `key` (thread-safe)."""
        if Keys.last_chunk(key) != alert.alert_id:
            self.drops.drop(key, WireError(f"alert_id {alert.alert_id!r} does not match the key"))
            return
        if self.realtime:
            with self._waiting_lock:
                if alert.alert_id in self._waiting:
                    return
                self._waiting.add(alert.alert_id)
        self._inbox.put(alert)

    def _serve(self, query: zenoh.Query, target: str, act: Callable[..., AckResult]) -> None:
        """Answer an operator query {target: id, "operator", "note"} with `act`'s result as JSON."""
        try:
            request = json.loads(query.payload.to_bytes()) if query.payload is not None else None
            if not isinstance(request, dict):
                raise ValueError("the request must be a JSON object")
            result = act(request.get(target), request.get("operator"), request.get("note", ""), source="cli")
        except (ValueError, UnicodeDecodeError) as exc:
            result = AckResult(False, f"bad request: {exc}")
        reply = {"ok": result.ok, "message": result.message, "incident_id": result.incident_id}
        query.reply(query.key_expr, json.dumps(reply).encode("utf-8"))

    def _ingest_on_arrival(self) -> None:
        while not self._stop.is_set():
            alert = self._inbox.get(timeout=0.2)
            if alert is None:
                continue
            try:
                self.ingest(alert, time.time())
            except Exception:  # noqa: BLE001 - unreceipted, so the robot sends it again; keep ingesting
                log.exception("alert %s not taken in", alert.alert_id)

    def close(self) -> None:
        for d in self._decls:
            d.undeclare()
        self._decls.clear()
        self._stop.set()
        if self._ingester is not None:
            self._ingester.join(timeout=5.0)
        if self.webhook is not None:
            self.webhook.close()

    # ------------------------------------------------------------- loop side

    def step(self, now: float) -> list[tuple[Alert, str]]:
        """Take in every alert that arrived (in real time the ingest thread does, once
        attached), then escalate what is overdue.

        Returns:
            (alert, incident id) of each alert stored for the first time since the last step.
        """
        with self._lock:
            self._now = now
            # Not the ingest thread's share: a storm's backlog taken in here held the tick up
            # for seconds, and the fleet's states waited meanwhile.
            for alert in self._inbox.drain(now) if self._ingester is None else ():
                self.ingest(alert, now)
            self.escalate(now)
            filed, self._filed = self._filed, []
            return filed

    def ingest(self, alert: Alert, now: float) -> str:
        """Store an alert (once), receipt it (every time) and file it; returns its incident id."""
        with self._waiting_lock:  # from now on a re-send is queued again, and answered again
            self._waiting.discard(alert.alert_id)
        with self._lock:
            stored = self.store.alert(alert.alert_id)
            if stored is not None:
                self.store.count_copy(alert.alert_id)
                self._receipt(alert.alert_id, stored.incident_id, now)
                if stored.acknowledged_by:  # its ack may have been lost too
                    for ack in self.store.acknowledgements(alert.alert_id)[:1]:
                        self._publish_ack(ack)
                return stored.incident_id
            incident, new = self._file(alert, now)
            if not self.store.add_alert(alert, incident, now, new):  # pragma: no cover - one writer
                stored = self.store.alert(alert.alert_id)
                return stored.incident_id if stored else incident.incident_id
            log.info("alert %s (%s, %.2f, robot %s) filed under %s%s", alert.alert_id, alert.hazard,
                     alert.severity, alert.robot_id, incident.incident_id, " (new)" if new else "")
            self._receipt(alert.alert_id, incident.incident_id, now, stored=True)
            self._publish_incident(incident)
            self._filed.append((alert, incident.incident_id))
            return incident.incident_id

    def _file(self, alert: Alert, now: float) -> tuple[IncidentRow, bool]:
        best: tuple[float, IncidentRow] | None = None
        for inc in self.store.open_incidents(alert.hazard):
            d = math.dist(inc.position[:2], alert.position[:2])
            if d <= self.group_distance and abs(alert.stamp - inc.last_alert) <= self.group_window:
                if best is None or d < best[0]:
                    best = (d, inc)
        if best is None:
            return IncidentRow(
                incident_id=self.store.new_incident_id(), hazard=alert.hazard, status="open",
                position=tuple(alert.position), severity=alert.severity,  # type: ignore[arg-type]
                priority=base_priority(alert.severity), opened=now, last_alert=alert.stamp, updated=now,
                acknowledged_by="", escalated_at=None), True
        inc = best[1]
        n = self.store.alert_count(inc.incident_id)
        position = tuple((p * n + q) / (n + 1) for p, q in zip(inc.position, alert.position, strict=True))
        severity = max(inc.severity, alert.severity)
        return replace(inc, position=position, severity=severity,  # type: ignore[arg-type]
                       priority=base_priority(severity) + (inc.escalated_at is not None),
                       last_alert=max(inc.last_alert, alert.stamp), updated=now), False

    def escalate(self, now: float) -> list[str]:
        """Escalate every open, unacknowledged incident older than `escalate_after`."""
        escalated = []
        with self._lock:
            for inc in self.store.open_incidents():
                if inc.status != "open" or now - inc.opened < self.escalate_after:
                    continue
                inc = replace(inc, status="escalated", escalated_at=now, priority=inc.priority + 1, updated=now)
                self.store.update_incident(inc, "incident_escalated", {
                    "incident_id": inc.incident_id, "age_s": round(now - inc.opened, 3)})
                log.warning("incident %s (%s) unacknowledged for %.0f s: escalated", inc.incident_id,
                            inc.hazard, now - inc.opened)
                update = self._publish_incident(inc)
                escalated.append(inc.incident_id)
                if self.webhook is not None:
                    self.webhook.send({"event": "incident.escalated", "incident": _incident_json(update),
                                       "site": self.keys.site})
        return escalated

    # ------------------------------------------------------------- operators

    def acknowledge(self, alert_id: str, operator: str, note: str = "", *, source: str = "web",
                    now: float | None = None) -> AckResult:
        """Acknowledge an alert for `operator`: store it, publish `AlertAck` and the incident."""
        problem = check_ack_request(alert_id, operator, note)
        if problem:
            return AckResult(False, problem)
        operator = operator.strip()
        with self._lock:
            stamp = self._stamp(now)
            alert = self.store.alert(alert_id)
            if alert is None:
                return AckResult(False, f"no alert {alert_id}")
            if alert.acknowledged_by:
                return AckResult(False, f"alert {alert_id} was already acknowledged by {alert.acknowledged_by}",
                                 alert.incident_id)
            inc = self.store.incident(alert.incident_id)
            if inc is not None and inc.status != "resolved":
                inc = replace(inc, status="acknowledged", acknowledged_by=inc.acknowledged_by or operator,
                              updated=stamp)
            ack = AckRow(alert_id, alert.incident_id, operator, note, stamp, source)
            if not self.store.add_ack(ack, inc):
                return AckResult(False, f"alert {alert_id} was already acknowledged", alert.incident_id)
            log.info("alert %s acknowledged by %s (%s)", alert_id, operator, source)
            self._publish_ack(ack)
            if inc is not None:
                self._publish_incident(inc)
            self.changed()
            return AckResult(True, f"alert {alert_id} acknowledged by {operator}", alert.incident_id)

    def resolve(self, incident_id: str, operator: str, note: str = "", *, source: str = "web",
                now: float | None = None) -> AckResult:
        """Resolve an incident for `operator`: store who and when, publish its `IncidentUpdate`.

        Its dispatched backups and perimeter guards are released on the next tick.
        """
        problem = check_resolve_request(incident_id, operator, note)
        if problem:
            return AckResult(False, problem)
        operator = operator.strip()
        with self._lock:
            stamp = self._stamp(now)
            inc = self.store.incident(incident_id)
            if inc is None:
                return AckResult(False, f"no incident {incident_id}")
            if inc.status == "resolved":
                return AckResult(False, f"incident {incident_id} was already resolved by {inc.resolved_by}",
                                 incident_id)
            inc = replace(inc, status="resolved", resolved_by=operator, resolved_at=stamp, updated=stamp)
            if not self.store.resolve(inc, note, source):
                return AckResult(False, f"incident {incident_id} was already resolved", incident_id)
            log.info("incident %s resolved by %s (%s)", incident_id, operator, source)
            self._publish_incident(inc)
            return AckResult(True, f"incident {incident_id} resolved by {operator}", incident_id)

    def _stamp(self, now: float | None) -> float:
        return now if now is not None else (time.time() if self.realtime else self._now)

    # ------------------------------------------------------------- publishing

    def _receipt(self, alert_id: str, incident_id: str, now: float, *, stored: bool = False) -> None:
        if not stored:  # a new alert's receipt row was written with it
            self.store.add_receipt(alert_id, incident_id, now)
        if self.session is not None:
            put(self.session, self.keys.alert_receipt(alert_id),
                AlertReceipt(alert_id=alert_id, incident_id=incident_id, stamp=now))

    def _publish_ack(self, ack: AckRow) -> None:
        if self.session is not None:
            put(self.session, self.keys.alert_ack(ack.alert_id), AlertAck(
                alert_id=ack.alert_id, incident_id=ack.incident_id, operator=ack.operator, note=ack.note,
                stamp=ack.stamp))

    def _publish_incident(self, inc: IncidentRow) -> IncidentUpdate:
        self.changed()
        update = IncidentUpdate(
            incident_id=inc.incident_id, hazard=inc.hazard, status=inc.status, position=inc.position,
            severity=inc.severity, alert_ids=self.store.alert_ids(inc.incident_id, MAX_UPDATE_ALERTS),
            robots=self.store.robots(inc.incident_id)[-256:], stamp=inc.updated,
            acknowledged_by=inc.acknowledged_by, resolved_by=inc.resolved_by)
        if self.session is not None:
            put(self.session, self.keys.incident(inc.incident_id), update)
        return update

    def changed(self) -> None:
        """Something the map shows changed (here, or elsewhere: a notification, a goal)."""
        with self._lock:
            self._version += 1
            if self._on_change is not None:
                self._on_change()

    # ------------------------------------------------------------- the map's view

    def view(self) -> AlertsView:
        """What the map shows; rebuilt when something changed (or after VIEW_REFRESH s)."""
        with self._lock:
            fresh = time.monotonic() - self._view_built < VIEW_REFRESH
            if self._view is not None and fresh and self._view_version == self._version:
                return self._view
            alerts, incidents = self.store.alerts(), self.store.incidents()
            notifications = self.store.notifications()
            timelines = {i.incident_id: incident_timeline(i.incident_id, alerts, notifications,
                                                          self.store.actions(i.incident_id))
                         for i in incidents if i.status != "resolved"}
            self._view = build_view(alerts, incidents, timelines)
            self._view_version, self._view_built = self._version, time.monotonic()
            return self._view


def alert_status(row: AlertRow, incident: IncidentRow | None) -> str:
    """An alert's status: its incident's resolution, else its own acknowledgement, else its
    incident's status."""
    if incident is not None and incident.status == "resolved":
        return "resolved"
    if row.acknowledged_by:
        return "acknowledged"
    return incident.status if incident is not None else "open"


def sort_alerts(rows: list[AlertView]) -> list[AlertView]:
    """Unresolved first; of those unacknowledged first; then most severe; then newest."""
    return sorted(rows, key=lambda a: (bool(a.resolved_by), bool(a.acknowledged_by), -a.severity, -a.stamp,
                                       a.alert_id))


def build_view(alerts: list[AlertRow], incidents: list[IncidentRow],
               timelines: Mapping[str, tuple[TimelineEntry, ...]] | None = None) -> AlertsView:
    """The map's view of `alerts`, with their `incidents` (the view keeps the unresolved ones,
    with their timelines, if given)."""
    by_id = {i.incident_id: i for i in incidents}
    views = []
    for a in alerts:
        inc = by_id.get(a.incident_id)
        views.append(AlertView(
            alert_id=a.alert_id, robot_id=a.robot_id, stamp=a.stamp, hazard=a.hazard, severity=a.severity,
            stage=a.stage, summary=a.summary, rgb_jpeg=a.rgb_jpeg, thermal_jpeg=a.thermal_jpeg,
            incident_id=a.incident_id, status=alert_status(a, inc), acknowledged_by=a.acknowledged_by,
            resolved_by=inc.resolved_by if inc is not None else ""))
    unresolved = tuple(i for i in incidents if i.status != "resolved")
    return AlertsView(tuple(sort_alerts(views)[:PANEL_ALERTS]), unresolved, dict(timelines or {}))


def _incident_json(update: IncidentUpdate) -> dict[str, Any]:
    return {"incident_id": update.incident_id, "hazard": update.hazard, "status": update.status,
            "position": list(update.position), "severity": update.severity, "alert_ids": list(update.alert_ids),
            "robots": list(update.robots), "stamp": update.stamp, "acknowledged_by": update.acknowledged_by,
            "resolved_by": update.resolved_by}


def request_ack(session: zenoh.Session, keys: Keys, alert_id: str, operator: str, note: str,
                timeout: float = 2.0) -> dict[str, Any] | None:
    """Ask a running control center to acknowledge; its reply, or None if none answered."""
    return _request(session, ack_key(keys), {"alert_id": alert_id, "operator": operator, "note": note}, timeout)


def request_resolve(session: zenoh.Session, keys: Keys, incident_id: str, operator: str, note: str,
                    timeout: float = 2.0) -> dict[str, Any] | None:
    """Ask a running control center to resolve an incident; its reply, or None if none answered."""
    return _request(session, resolve_key(keys), {"incident_id": incident_id, "operator": operator, "note": note},
                    timeout)


def _request(session: zenoh.Session, key: str, request: dict[str, str], timeout: float) -> dict[str, Any] | None:
    payload = json.dumps(request).encode("utf-8")
    for reply in session.get(key, payload=payload, timeout=timeout):
        if reply.ok is not None:
            try:
                answer = json.loads(reply.ok.payload.to_bytes())
            except ValueError:
                continue
            if isinstance(answer, dict):
                return answer
    return None

