"""The incident timeline: alerts, acknowledgements, notifications and goals of one incident, in time order."""

from __future__ import annotations

from control_center.alerts import AlertService, AlertsView
from control_center.store import ActionRow, AlertStore
from control_center.timeline import incident_timeline
from control_center.webmap import timeline_markdown
from shared.keys import Keys
from shared.messages import Alert, Notification


def test_timeline_of_one_incident(tmp_path):
    with AlertStore(tmp_path / "t.db") as store:
        svc = AlertService(store, Keys(), realtime=False)
        inc = svc.ingest(Alert(alert_id="g1_0-1", robot_id="g1_0", stamp=10.0, hazard="fire", severity=0.6, stage=2,
                               position=(1.0, 1.0, 0.0), summary="smoke at cnc_01"), 10.0)
        other = svc.ingest(Alert(alert_id="g1_1-1", robot_id="g1_1", stamp=11.0, hazard="thermal", severity=0.5,
                                 position=(40.0, 30.0, 3.0)), 11.0)
        store.add_notification(Notification(robot_id="g1_0", channel="security", alert_id="g1_0-1", stamp=12.0,
                                            text="fire, send someone"), 12.0)
        store.add_notification(Notification(robot_id="g1_1", channel="maintenance", alert_id="g1_1-1", stamp=12.5,
                                            text="hot pipe"), 12.5)
        store.add_action(ActionRow(inc, 13.0, "g1_2", "dispatch", {"goal": [3.0, 4.0]}))
        store.add_action(ActionRow(inc, 20.0, "g1_2", "release", {"kind": "dispatch", "reason": "response done"}))
        assert svc.acknowledge("g1_0-1", "Ada", "on it", now=15.0).ok
        entries = incident_timeline(inc, store.alerts(), store.notifications(), store.actions(inc))
        assert [(e.stamp, e.kind) for e in entries] == [(10.0, "alert"), (12.0, "notification"), (13.0, "dispatch"),
                                                         (15.0, "ack"), (20.0, "release")]
        assert entries[1].text == "g1_0 notified security: fire, send someone"
        assert entries[2].text == "g1_2 sent (dispatch) to (3.0, 4.0)"
        assert entries[3].text == "g1_0-1 acknowledged by Ada: on it"
        assert entries[4].text == "g1_2 released from dispatch (response done)"
        view = svc.view()
        assert set(view.timelines) == {inc, other} and view.timelines[inc] == entries
        markdown = timeline_markdown(view)
        assert f"**{inc}** · fire · acknowledged" in markdown and "hot pipe" in markdown
        assert timeline_markdown(AlertsView()) == "_No open incidents._"
