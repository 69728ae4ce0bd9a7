"""The planner's pipe protocol (the paper's Scenario 2 response) for thermal incidents.

Stay at the checkpoint (its baselines are for this view), scan against the baseline, profile
the pipe, follow its trend and time to critical, find the root cause at the profile's peak,
then act: a valve is reset remotely; a valve that does not respond gets a setpoint command,
then its upstream valve is closed, and maintenance is called; a pump or an unexplained peak
calls maintenance. Then watch every 30 s until two profiles in a row are back under the
warning threshold (the paper's valve cools within five minutes of its reset).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from robot_agent.decision.context import Incident
from robot_agent.decision.reasoners.base import Call, Decision, Finish, Wait
from robot_agent.decision.reasoners.history import History
from robot_agent.decision.reasoners.moves import LOCOMOTION, fmt

RECHECK_S = 30.0
NORMAL_LOOKS = 2
LOST_LOOKS = 3
"""Failed profiles in a row (the pipe out of view) after which the robot gives the pipe up."""
SPOT_RADIUS_M = 3.0
MAP = "perception_thermal_mapping"
VALVE = "actuation_remote_valve"
ALERT = "actuation_alert"
HAZARD = "reasoning_thermal_hazard"


def pipe_of(h: History, inc: Incident) -> str | Decision | None:
    """The pipe the incident is on: the scan's hot spot at the alerted place, else the map's nearest pipe."""
    earlier = h.last(MAP)
    if earlier is not None:
        return earlier.arguments["pipe_id"]
    scan = h.data("perception_thermal_scan")
    spots = [s for s in (scan or {}).get("hot_spots", [])
             if ((s["position"][0] - inc.xy[0]) ** 2 + (s["position"][1] - inc.xy[1]) ** 2) ** 0.5 <= SPOT_RADIUS_M]
    if spots:
        return max(spots, key=lambda s: s["delta_c"])["pipe_id"]
    site = h.data("knowledge_facility_map", standoff_m=0.0)
    if site is None and not h.tried("knowledge_facility_map", standoff_m=0.0):
        return Call(f"Which pipe runs at {fmt(inc.xy)}?", "knowledge_facility_map",
                    {"x": inc.xy[0], "y": inc.xy[1], "radius_m": SPOT_RADIUS_M, "standoff_m": 0.0})
    pipes = (site or {}).get("pipes", [])
    return pipes[0]["pipe_id"] if pipes else None


def respond(h: History, inc: Incident, now: float) -> Decision:
    if not h.tried(LOCOMOTION, action="hold"):
        return Call("Stay at this checkpoint: the pipe's baseline was taken from this view.", LOCOMOTION,
                    {"action": "hold"})
    if not h.tried("perception_thermal_scan"):
        return Call("Compare the thermal image with this view's baseline.", "perception_thermal_scan", {})
    pipe = pipe_of(h, inc)
    if not isinstance(pipe, str):
        return pipe or Finish(f"No pipe runs at {fmt(inc.xy)}: nothing of mine to fix there.", "unresolved")
    profile = h.data(MAP, fresh=True, pipe_id=pipe)
    if profile is None and not h.tried(MAP, fresh=True, pipe_id=pipe):
        return Call(f"Profile {pipe} along its axis: where is it hottest?", MAP, {"pipe_id": pipe})
    if profile is None:
        return _lost(h, inc, pipe)
    if not h.tried("perception_thermal_trend", fresh=True, pipe_id=pipe):
        return Call(f"Fold this look into {pipe}'s hot-spot trend.", "perception_thermal_trend", {"pipe_id": pipe})
    known = h.data("knowledge_thermal_baselines", pipe_id=pipe)
    if known is None and not h.tried("knowledge_thermal_baselines", pipe_id=pipe):
        return Call(f"What is normal for {pipe}, and where are its valves?", "knowledge_thermal_baselines",
                    {"pipe_id": pipe})
    trend = h.data("perception_thermal_trend", pipe_id=pipe)
    if trend is not None and not h.tried("reasoning_time_to_critical"):
        return Call("How long until it is critical?", "reasoning_time_to_critical", {"hot_spot": trend["hot_spot"]})
    peak = profile["peak"]
    hazard = h.data(HAZARD)
    if hazard is None and not h.tried(HAZARD):
        return Call(f"What sits at the peak {fmt(peak['position'])}: the root cause?", HAZARD,
                    {"pipe_id": pipe, "x": peak["position"][0], "y": peak["position"][1], "delta_c": peak["delta_c"]})
    tau = float((known or {}).get("tau_warning_c", 15.0))
    since = _normal_since(h, pipe, tau)
    if since is not None:
        return _wrap_up(h, pipe, tau, since)
    act = _act(h, pipe, hazard or {}, known or {})
    if act is not None:
        return act
    ttc = h.data("reasoning_time_to_critical")
    if ttc is not None and ttc["urgency"] in ("critical_now", "immediate") and not h.tried(ALERT, to="operators"):
        return Call(f"{pipe} is critical within minutes: call the operators.", ALERT,
                    {"to": "operators", "text": f"{pipe} hot spot {peak['delta_c']:g} degC over normal, critical "
                                                f"{'now' if ttc['seconds'] == 0 else 'in under 5 min'}."})
    return Wait(f"{pipe} peaks {peak['delta_c']:g} degC over its reference; look again in {RECHECK_S:g} s.", RECHECK_S)


def _act(h: History, pipe: str, hazard: Mapping[str, Any], known: Mapping[str, Any]) -> Decision | None:
    """The root cause's remedy, and the alternatives when it fails; None when all is done."""
    cause = hazard.get("root_cause") or {}
    if cause.get("kind") != "valve":
        if not h.tried(ALERT, to="maintenance"):
            what = f"{cause['kind']} {cause['id']}" if cause else "no valve or pump at the peak"
            return Call(f"Root cause: {hazard.get('condition', what)}; nothing to reset remotely: call maintenance.",
                        ALERT, {"to": "maintenance", "text": f"{pipe} runs hot ({what}); inspection needed."})
        return None
    valve = cause["id"]
    if not h.tried(VALVE, valve_id=valve, action="status"):
        return Call(f"Root cause: {hazard['condition']}. Read {valve} from the BMS.", VALVE,
                    {"valve_id": valve, "action": "status"})
    if not h.tried(VALVE, valve_id=valve, action="reset"):
        return Call(f"Reset {valve} remotely: back to its setpoint.", VALVE, {"valve_id": valve, "action": "reset"})
    if h.succeeded(VALVE, valve_id=valve, action="reset"):
        return None
    setpoint = float(hazard.get("valve_setpoint") or 0.5)
    if not h.tried(VALVE, valve_id=valve, action="setpoint"):
        return Call(f"The reset of {valve} failed: command its setpoint {setpoint:g} directly.", VALVE,
                    {"valve_id": valve, "action": "setpoint", "value": setpoint})
    if h.succeeded(VALVE, valve_id=valve, action="setpoint"):
        return None
    upstream = _upstream(known, valve)
    if upstream is not None and not h.tried(VALVE, valve_id=upstream, action="setpoint"):
        return Call(f"{valve} does not respond: close {upstream} upstream of it to take the flow off the stuck valve.",
                    VALVE, {"valve_id": upstream, "action": "setpoint", "value": 0.0})
    if not h.tried(ALERT, to="maintenance"):
        return Call(f"{valve} does not respond to the BMS: call maintenance for a manual intervention.", ALERT,
                    {"to": "maintenance", "text": f"Valve {valve} on {pipe} is stuck and does not respond to "
                                                  "remote reset; manual intervention needed."})
    return None


def _upstream(known: Mapping[str, Any], valve: str) -> str | None:
    """The valve just upstream of `valve` on its pipe (lower arc length), None if it is the first."""
    valves = known.get("valves", [])
    s = next((v["s_m"] for v in valves if v["valve_id"] == valve), None)
    before = [v for v in valves if s is not None and v["s_m"] < s]
    return before[-1]["valve_id"] if before else None


def _normal_since(h: History, pipe: str, tau: float) -> int | None:
    """Index of the first of the last NORMAL_LOOKS profiles when all are under `tau`, else None."""
    looks = [s for s in h.calls(MAP, pipe_id=pipe) if s.ok][-NORMAL_LOOKS:]
    if len(looks) == NORMAL_LOOKS and all(s.data["peak"]["delta_c"] <= tau for s in looks):
        return looks[0].index
    return None


def _lost(h: History, inc: Incident, pipe: str) -> Decision:
    recent = h.calls(MAP, pipe_id=pipe)[-LOST_LOOKS:]
    if len(recent) == LOST_LOOKS and not any(s.ok for s in recent):
        if not h.tried(ALERT, to="maintenance"):
            return Call(f"{pipe} stays out of my thermal view: hand it to maintenance.", ALERT,
                        {"to": "maintenance", "text": f"{pipe} hot spot at {fmt(inc.xy)} needs inspection; "
                                                      "the robot lost sight of it."})
        return Finish(f"I cannot see {pipe} from here any more; maintenance has it.", "handed_over")
    if not h.tried(LOCOMOTION, fresh=True, action="face"):
        return Call(f"{pipe} is out of my thermal view: turn to the hot spot.", LOCOMOTION,
                    {"action": "face", "x": inc.xy[0], "y": inc.xy[1]})
    return Wait(f"Let the turn finish, then profile {pipe} again.", 5.0)


def _wrap_up(h: History, pipe: str, tau: float, since: int) -> Decision:
    if not any(s.index > since for s in h.calls(ALERT, to="operators")):
        return Call(f"Two profiles in a row of {pipe} are under {tau:g} degC over the reference: normal again.", ALERT,
                    {"to": "operators", "text": f"{pipe} is back to normal (under {tau:g} degC over its reference)."})
    return Finish(f"{pipe} is back to normal.", "resolved")
