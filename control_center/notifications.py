"""Notifications: robots ask for people to be called; the control center stores and forwards.

A robot publishes a `Notification` on `notify/{channel}` (security, emergency_services,
operators, maintenance). Each tick `NotificationService.step` stores every new one in SQLite
(once per (robot, channel, alert, stamp): a repeat is ignored), where the incident timeline
finds it through its alert, and forwards it as a signed webhook POST to the URL routed for
its channel, so a security desk or an emergency-services gateway receives it. The POST is
`WebhookSender`'s: HMAC-SHA256 over timestamp and body, retried, never from the tick.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from typing import Any

import zenoh

from control_center.alerts import WebhookSender
from control_center.inbox import Inbox
from control_center.store import AlertStore
from shared.codec import WireError
from shared.keys import Keys
from shared.messages import Notification
from shared.transport import DropCounter, typed_handler

log = logging.getLogger(__name__)


class NotificationService:
    """Stores and forwards the fleet's notifications.

    Args:
        store: the database.
        keys: the site's keys.
        routes: channel -> the webhook that receives that channel's notifications; channels
            without one are stored only.
        lockstep: sync mode (see `control_center.inbox`).
        on_stored: called after each new notification is stored (the map's view refresh).
    """

    def __init__(self, store: AlertStore, keys: Keys, *, routes: Mapping[str, WebhookSender] | None = None,
                 lockstep: bool = False, on_stored: Callable[[], None] | None = None) -> None:
        self.store, self.keys = store, keys
        self.routes = dict(routes or {})
        self.on_stored = on_stored
        self.drops = DropCounter()
        self._inbox: Inbox[Notification] = Inbox(lockstep=lockstep)
        self._subscriber: zenoh.Subscriber | None = None

    def attach(self, session: zenoh.Session) -> None:
        """Subscribe to `notify/*` (undeclared by `close`)."""
        self._subscriber = session.declare_subscriber(
            self.keys.notify("*"), typed_handler(Notification, self.on_notification, self.drops))

    def on_notification(self, key: str, n: Notification) -> None:
        """Enqueue a notification that arrived on `key` (thread-safe)."""
        if Keys.last_chunk(key) != n.channel:
            self.drops.drop(key, WireError(f"channel {n.channel!r} does not match the key"))
            return
        self._inbox.put(n)

    def step(self, now: float) -> list[Notification]:
        """Store and forward what arrived; returns the notifications new to the store."""
        stored = []
        for n in self._inbox.drain(now):
            if not self.store.add_notification(n, now):
                continue
            stored.append(n)
            log.info("notification for %s from %s about %s: %s", n.channel, n.robot_id, n.alert_id, n.text)
            sender = self.routes.get(n.channel)
            if sender is not None:
                sender.send(self.event(n))
        if stored and self.on_stored is not None:
            self.on_stored()
        return stored

    def event(self, n: Notification) -> dict[str, Any]:
        """The webhook body of a notification, with its alert's incident ("" if not filed yet)."""
        alert = self.store.alert(n.alert_id)
        return {"event": f"notification.{n.channel}", "site": self.keys.site, "notification": {
            "robot_id": n.robot_id, "channel": n.channel, "alert_id": n.alert_id, "stamp": n.stamp,
            "text": n.text, "incident_id": alert.incident_id if alert else ""}}

    def close(self) -> None:
        """Undeclare the subscriber and stop the webhook senders."""
        if self._subscriber is not None:
            self._subscriber.undeclare()
            self._subscriber = None
        for sender in set(self.routes.values()):
            sender.close()
