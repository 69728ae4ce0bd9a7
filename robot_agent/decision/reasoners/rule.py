"""The paper's rule-based baseline: thresholds and fixed reactions, no reasoning, no alternatives.

- fire or smoke above the visibility threshold: discharge the first suppression system of
  the zone, call emergency services (no power isolation, no retreat, no hazmat check);
- a pipe hot spot above tau_warning: reset the valve nearest the alerted place, call
  maintenance;
- an intruder: challenge from where the robot stands, alert security.

Whatever a tool answers, the reaction goes on to its end; it hands the incident over
("handed_over") without checking that it worked.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

from robot_agent.decision.context import Incident
from robot_agent.decision.reasoners.base import Call, Decision, Finish, Step
from robot_agent.decision.reasoners.history import History
from robot_agent.decision.reasoners.planner_intruder import CHALLENGE
from robot_agent.understanding.fire_stage import FireStageConfig

VISIBLE = FireStageConfig().flame_visible
ALERT = "actuation_alert"


def _fixed(h: History, reactions: list[Call]) -> Decision:
    """The first reaction not yet run; done after the last."""
    for reaction in reactions:
        if not h.tried(reaction.tool, **reaction.arguments):
            return reaction
    return Finish("Fixed reaction complete.", "handed_over")


def _act_at(h: History, inc: Incident, radius: float, first: Callable[[Mapping[str, Any]], Call | None],
            channel: str, what: str) -> Decision:
    """Read the map at the place, run the first actuator it lists there, then call `channel`."""
    x, y = inc.xy
    site = h.data("knowledge_facility_map")
    if site is None:
        return Call("Rule: what the map lists at the place.", "knowledge_facility_map", {"x": x, "y": y, "radius_m": radius})
    act = first(site)
    return _fixed(h, ([act] if act else []) + [Call(f"Rule: call {channel}.", ALERT,
                                                    {"to": channel, "text": f"{what} at ({x:.1f}, {y:.1f})."})])


def fire(h: History, inc: Incident) -> Decision:
    look = h.data("perception_fire_smoke")
    if look is None:
        return Call("Rule: check the detector.", "perception_fire_smoke", {"x": inc.xy[0], "y": inc.xy[1]})
    frame = look["frame"]
    if max(frame["max_fire_severity"], frame["max_smoke_severity"]) < VISIBLE and not look["fire_tracks"] \
            and not look["smoke_tracks"]:
        return Finish(f"Rule: S below {VISIBLE:g}, no track: no fire.", "false_alarm")
    return _act_at(h, inc, 5.0, lambda site: next((
        Call(f"Rule: discharge {s['system_id']}.", "actuation_fire_suppression",
             {"system_id": s["system_id"], "action": "discharge"}) for s in site["suppression"]), None),
        "emergency_services", "Fire")


def thermal(h: History, inc: Incident) -> Decision:
    scan = h.data("perception_thermal_scan")
    if scan is None and not h.tried("perception_thermal_scan"):
        return Call("Rule: scan against the baseline.", "perception_thermal_scan", {})
    if scan is not None and not scan["hot_spots"]:
        return Finish("Rule: no hot spot over tau_warning.", "false_alarm")
    return _act_at(h, inc, 3.0, lambda site: next((
        Call(f"Rule: reset {v['valve_id']}.", "actuation_remote_valve", {"valve_id": v["valve_id"], "action": "reset"})
        for v in site["valves"]), None), "maintenance", "Pipe hot spot")


def intruder(h: History, inc: Incident) -> Decision:
    x, y = inc.xy
    return _fixed(h, [Call("Rule: verbal challenge.", "actuation_speaker", {"text": CHALLENGE}),
                      Call("Rule: alert security.", ALERT,
                           {"to": "security", "text": f"Intruder at ({x:.1f}, {y:.1f})."})])


REACTIONS = {"fire": fire, "smoke": fire, "thermal": thermal, "intruder": intruder}


class RuleReasoner:
    """Thresholds and fixed reactions per hazard."""

    name = "rule"

    def decide(self, incident: Incident, steps: Sequence[Step], now: float) -> Decision:
        reaction = REACTIONS.get(incident.hazard)
        if reaction is None:
            return Finish(f"Rule: no reaction for {incident.hazard}.", "unresolved")
        return reaction(History(steps), incident)
