"""The planner's fire protocol (the paper's Scenario 1 response), for fire and smoke incidents.

Assess: look, localise, read the map at the fire, rule out (or in) chemicals, estimate the
stage. Then act on what was found:

- chemicals near: the hazmat protocol: emergency services at once, a wider standoff, and only
  agents safe on chemicals (foam, CO2);
- electrical equipment near: isolate its power before anything else;
- stage 1-2: update the control center, isolate the power of the equipment at the fire,
  prepare suppression (check a system covering the zone is online), retreat to a safe distance;
- stage 3-4, a fire still growing after its power was cut, or any fire among chemicals (it
  can flash over, and from the hazmat standoff depth no longer tracks its stage): emergency
  services, retreat, then discharge;
- the primary action unavailable: another system covering the zone; with none, isolate the
  power anyway and call emergency services; a blocked standoff: another standoff point;
- then watch every 10 s until two looks in a row find no fire where it was.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from robot_agent.decision.context import XY, Incident
from robot_agent.decision.reasoners.base import WAIT, Call, Decision, Finish, Wait
from robot_agent.decision.reasoners.history import History
from robot_agent.decision.reasoners.moves import LOCOMOTION, fmt, standoff

SITE_RADIUS_M = 5.0
ISOLATE_RADIUS_M = 3.0
"""Circuits of equipment this near the fire are cut; farther ones keep the plant running."""
RECHECK_S = 10.0
OUT_LOOKS = 2
"""Looks in a row, RECHECK_S apart, that find no fire at its place before it counts as out."""
STILL_GROWING_S = 20.0
"""A stage-2 fire still growing this long after its power was cut is treated as stage 3."""
DEFAULT_STANDOFF_M = 5.0
SUPPRESS = "actuation_fire_suppression"
ISOLATE = "actuation_power_isolation"
ALERT = "actuation_alert"
LOOK = "perception_fire_smoke"
SEVERITY = "reasoning_fire_severity"


def fire_xy(h: History, inc: Incident) -> XY:
    """Where the fire is: its latest depth fix, else where it was alerted."""
    fix = h.data("perception_depth_localize")
    return (float(fix["position"][0]), float(fix["position"][1])) if fix else inc.xy


def nearest_track(rows: list[Mapping[str, Any]], xy: XY, within: float = 3.0) -> Mapping[str, Any] | None:
    near = [r for r in rows if ((r["position"][0] - xy[0]) ** 2 + (r["position"][1] - xy[1]) ** 2) ** 0.5 <= within]
    return min(near, key=lambda r: (r["position"][0] - xy[0]) ** 2 + (r["position"][1] - xy[1]) ** 2, default=None)


def is_out(h: History, smoke_counts: bool) -> bool:
    """The last OUT_LOOKS looks saw the fire's place and nothing burning there."""
    looks = [s for s in h.calls(LOOK) if s.ok and "point" in s.data][-OUT_LOOKS:]
    return len(looks) == OUT_LOOKS and all(
        s.data["point"]["in_view"] and not s.data["point"]["fire_there"]
        and not (smoke_counts and s.data["point"]["smoke_there"]) for s in looks)


def choose_system(h: History, site: Mapping[str, Any], agents: list[str] | None) -> str | None:
    """The first suppression system covering the zone that is not known to be unusable."""
    for system in site.get("suppression", []):
        sid = system["system_id"]
        if agents is not None and system["agent"] not in agents:
            continue
        status = h.data(SUPPRESS, system_id=sid, action="status")
        refused = any(not s.ok for s in h.calls(SUPPRESS, system_id=sid))
        if not refused and (status is None or status["online"] or status["discharged"]):
            return sid
    return None


def still_growing(h: History, now: float) -> bool:
    """Stage 2 and growing although every circuit at the fire was cut STILL_GROWING_S ago."""
    cuts = [s.stamp for s in h.calls(ISOLATE, action="isolate") if s.ok]
    sev = h.data(SEVERITY, fresh=True)
    return bool(cuts) and sev is not None and sev["growing"] and now - max(cuts) >= STILL_GROWING_S


def respond(h: History, inc: Incident, now: float) -> Decision:
    here = fire_xy(h, inc)
    look = h.data(LOOK, fresh=True)
    if look is None:
        again = "again " if h.tried(LOOK) else ""
        return Call(f"Look {again}at the {inc.hazard} at {fmt(here)}.", LOOK, {"x": here[0], "y": here[1]})
    kind_tracks = look["fire_tracks"] or (look["smoke_tracks"] if inc.hazard == "smoke" else [])
    track = nearest_track(kind_tracks, here)
    if track is not None and not h.tried("perception_depth_localize"):
        return Call("Place it on the map from the depth of its pixels.", "perception_depth_localize",
                    {"track_id": track["track_id"]})
    site = h.data("knowledge_facility_map", standoff_m=0.0)
    if site is None and not h.tried("knowledge_facility_map", standoff_m=0.0):
        return Call(f"What burns at {fmt(here)}: zone, equipment, power circuits, suppression?",
                    "knowledge_facility_map", {"x": here[0], "y": here[1], "radius_m": SITE_RADIUS_M, "standoff_m": 0.0})
    site = site or {}
    spill = h.data("reasoning_spill_hazard")
    if spill is None and not h.tried("reasoning_spill_hazard"):
        return Call("Could chemicals be involved?", "reasoning_spill_hazard", {"x": here[0], "y": here[1]})
    spill = spill or {"hazmat": False, "standoff_m": DEFAULT_STANDOFF_M, "agents_allowed": None, "sources": []}
    fire_track = nearest_track(look["fire_tracks"], here)
    if fire_track is not None and not h.tried(SEVERITY, fresh=True):
        return Call("How far has it developed (four-stage model)?", SEVERITY, {"track_id": fire_track["track_id"]})
    sev = h.data(SEVERITY)
    stage = int(sev["stage"]) if sev else max(inc.stage, 1)
    where = _where(site, here)

    if spill["hazmat"] and not h.tried(ALERT, to="emergency_services"):
        sources = ", ".join(s["id"] for s in spill["sources"]) or spill["zone"]
        return Call(f"Fire near chemicals ({spill['reason']}): hazmat protocol, call emergency services now.", ALERT,
                    {"to": "emergency_services", "text": f"HAZMAT fire {where}, chemicals: {sources}. Stage {stage}. "
                                                         "Use foam or CO2, no water."})
    feeding = [e["circuit"] for e in site.get("equipment", []) if e["circuit"] and e["distance_m"] <= ISOLATE_RADIUS_M]
    pending = [c for c in dict.fromkeys(feeding) if not h.tried(ISOLATE, circuit_id=c, action="isolate")]
    if site.get("electrical") and pending:
        return Call(f"Fire near electrical equipment {where}: isolate power first (no water on live equipment).",
                    ISOLATE, {"circuit_id": pending[0], "action": "isolate"})
    if is_out(h, smoke_counts=inc.hazard == "smoke"):
        return _wrap_up(h, inc, where)
    if _news(h, stage):
        return Call(f"Stage {stage} {inc.hazard} {where}: update the control center.", ALERT,
                    {"to": "control_center", "stage": stage, "text": f"Stage {stage} {inc.hazard} {where}; "
                                                                     f"{'suppressing' if stage >= 3 else 'isolating power, preparing suppression'}."})
    severe = stage >= 3 or spill["hazmat"] or still_growing(h, now)
    if pending and not severe:
        return Call(f"Stage {stage}: request power isolation of {pending[0]}, which feeds equipment at the fire.",
                    ISOLATE, {"circuit_id": pending[0], "action": "isolate"})
    system = choose_system(h, site, spill["agents_allowed"])
    if system is not None and not h.tried(SUPPRESS, system_id=system, action="status"):
        return Call(f"Prepare suppression: is {system} online?", SUPPRESS, {"system_id": system, "action": "status"})
    discharged = any(s.ok for s in h.calls(SUPPRESS, action="discharge"))
    if system is None and not discharged:
        if pending:
            return Call(f"No usable suppression system {where}: isolating {pending[0]} stops an electrical fire's "
                        "growth.", ISOLATE, {"circuit_id": pending[0], "action": "isolate"})
        if not h.tried(ALERT, to="emergency_services"):
            return Call(f"No usable suppression system {where}: call emergency services to put it out.", ALERT,
                        {"to": "emergency_services", "text": f"Stage {stage} fire {where}; no suppression system "
                                                             "available. Fire brigade needed."})
    if severe and not h.tried(ALERT, to="emergency_services"):
        return Call(f"Stage {stage}: call emergency services.", ALERT,
                    {"to": "emergency_services", "text": f"Stage {stage} fire {where}; suppression under way."})
    if not discharged:
        move = standoff(h, here, float(spill["standoff_m"]), "Retreat to a safe distance before any discharge")
        if not isinstance(move, str):
            return move
        if severe and system is not None:
            return Call(f"Stage {stage} and I stand clear ({move}): discharge {system}.", SUPPRESS,
                        {"system_id": system, "action": "discharge"})
    if pending:
        return Call(f"Suppression is on; now isolate {pending[0]} too.", ISOLATE,
                    {"circuit_id": pending[0], "action": "isolate"})
    faced = [s for s in h.steps if s.tool == LOCOMOTION and s.arguments.get("action") == "face"]
    if not look.get("point", {}).get("in_view", True) and not (faced and faced[-1].index > _second_last_wait(h)):
        return Call("The fire's place is out of my camera's view: turn to it.", LOCOMOTION,
                    {"action": "face", "x": here[0], "y": here[1]})
    return Wait(f"Stage {stage}; watch it: look again in {RECHECK_S:g} s.", RECHECK_S)


def _second_last_wait(h: History) -> int:
    """Index of the wait before the last one (-1 if none): a turn since then did not bring the fire into view."""
    waits = [s.index for s in h.steps if s.tool == WAIT]
    return waits[-2] if len(waits) >= 2 else -1


def _news(h: History, stage: int) -> bool:
    """The control center has not heard of this stage yet: the first assessment, or a rise (decay is no news)."""
    told = [int(s.arguments.get("stage") or 0) for s in h.calls(ALERT, to="control_center")]
    return not told or (stage not in (0, 4) and stage > max(told))


def _where(site: Mapping[str, Any], here: XY) -> str:
    kit = site.get("equipment") or []
    zone = site.get("zone") or {}
    at = f"at {kit[0]['id']}" if kit else f"at {fmt(here)}"
    return f"{at} in {zone['id']}" if zone else at


def _wrap_up(h: History, inc: Incident, where: str) -> Decision:
    there = ("fire_there", "smoke_there") if inc.hazard == "smoke" else ("fire_there",)
    seen = any(s.ok and any(s.data.get("point", {}).get(k) for k in there) for s in h.calls(LOOK))
    if not seen:
        return Finish(f"No fire at or near {where} in two looks {RECHECK_S:g} s apart: a false alarm.", "false_alarm")
    if not h.tried(ALERT, to="operators"):
        return Call(f"Two looks in a row find no {inc.hazard} {where}: tell the operators it is out.", ALERT,
                    {"to": "operators", "text": f"{inc.hazard.capitalize()} {where} is out; please inspect."})
    return Finish(f"The {inc.hazard} {where} is out and the operators know.", "resolved")
