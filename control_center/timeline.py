"""An incident's timeline: its alerts, acknowledgements, notifications and goals, in time order."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from control_center.store import ActionRow, AlertRow, NotificationRow

MAX_ENTRIES = 40
"""Most entries kept per incident (the latest)."""


@dataclass(frozen=True)
class TimelineEntry:
    """One line of an incident's timeline.

    Attributes:
        stamp: fleet time.
        kind: "alert", "ack", "notification", or a goal action ("dispatch", "perimeter", "release").
        text: the line, for operators.
    """

    stamp: float
    kind: str
    text: str


def incident_timeline(incident_id: str, alerts: Iterable[AlertRow], notifications: Iterable[NotificationRow],
                      actions: Iterable[ActionRow]) -> tuple[TimelineEntry, ...]:
    """The latest MAX_ENTRIES events of one incident, oldest first."""
    entries = []
    for a in alerts:
        if a.incident_id != incident_id:
            continue
        stage = f" stage {a.stage}" if a.stage else ""
        entries.append(TimelineEntry(a.stamp, "alert", f"alert {a.alert_id} from {a.robot_id}: {a.hazard}{stage} "
                                                       f"{a.severity:.0%} {a.summary}".rstrip()))
        if a.acknowledged_by and a.ack_stamp is not None:
            note = f": {a.ack_note}" if a.ack_note else ""
            entries.append(TimelineEntry(a.ack_stamp, "ack", f"{a.alert_id} acknowledged by {a.acknowledged_by}{note}"))
    for n in notifications:
        if n.incident_id == incident_id:
            entries.append(TimelineEntry(n.stamp, "notification",
                                         f"{n.robot_id} notified {n.channel.replace('_', ' ')}: {n.text}"))
    for act in actions:
        if act.incident_id == incident_id:
            entries.append(TimelineEntry(act.stamp, act.action, _action_text(act)))
    entries.sort(key=lambda e: e.stamp)
    return tuple(entries[-MAX_ENTRIES:])


def _action_text(act: ActionRow) -> str:
    if act.action == "release":
        return f"{act.robot_id} released from {act.detail.get('kind', 'its goal')} ({act.detail.get('reason', '')})"
    x, y = act.detail.get("goal", (0.0, 0.0))
    return f"{act.robot_id} sent ({act.action}) to ({x:.1f}, {y:.1f})"
