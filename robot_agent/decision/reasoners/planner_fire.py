"""The planner's fire protocol (the paper's Scenario 1 response), for fire and smoke incidents.

Assess: look, localise, read the map at the fire, rule out (or in) chemicals, estimate the
stage. Then act on what was found:

- chemicals near: the hazmat protocol: emergency services at once, a wider standoff, and only
  agents safe on chemicals (foam, CO2);
- electrical equipment near: isolate its power before anything else;
- stage 1-2: update the control center, isolate the power of the equipment at the fire,
  prepare suppression (check a system covering the zone is online), retreat to a safe distance;
- stage 3-4, a fire still growing after its power was cut, flames still there LINGER_S after
  the power was cut (or after the first look, with no power to cut) or smoke still there
  LINGER_S after it, or any fire among
  chemicals (it can flash over, and from the hazmat standoff depth no longer tracks its
  stage): emergency services, leave the discharge zone (the system floods all of it), wait for
  other robots still inside it to leave (they keep out of a zone another robot responds to a
  fire in, robot_agent/decision/fire_zones.py; at most CLEAR_WAIT_S), then discharge, then
  come back within sight; the power is cut first where the agent is water;
- the primary action unavailable: another system covering the zone; with none, isolate the
  power anyway and call emergency services; a blocked standoff: another standoff point;
- then watch every 10 s until two looks in a row find no fire where it was, from the standoff
  distance when the fire was found from farther than WATCH_RANGE_M (by its heat, across the plant).

Smoke is placed metres off (it drifts, and depth reads the wall behind a thin plume): a flame
seen within SOURCE_RADIUS_M of an alerted smoke is taken for its source, placed, and alerted as
the fire where it burns; the response then works on the flame's place. With no flame in sight
the robot first walks up the plume to look for it (`planner_smoke`), for at most SEEK_S.

Smoke with no flame seen is the detector's least sure class, so it is never flooded on sight:
only once it outlasted a power cut by LINGER_S; with nothing to cut it is watched for
SMOKE_WATCH_S and handed to the operators.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import Any

from robot_agent.decision.context import XY, Incident
from robot_agent.decision.reasoners.base import WAIT, Call, Decision, Finish, Step, Wait
from robot_agent.decision.reasoners.history import History
from robot_agent.decision.reasoners.moves import LOCOMOTION, fmt, standoff
from robot_agent.decision.reasoners.planner_smoke import MOVED_M, SOURCE_RADIUS_M, seek_source

SITE_RADIUS_M = 5.0
ISOLATE_RADIUS_M = 3.0
"""Circuits of equipment this near the fire are cut; farther ones keep the plant running."""
RECHECK_S = 10.0
OUT_LOOKS = 2
"""Looks in a row, RECHECK_S apart, that find no fire at its place before it counts as out."""
AT_PLACE_M = 0.1
"""A look at a point this near the fire's place is a look at it (a searched machine's centre is not)."""
STILL_GROWING_S = 20.0
"""A stage-2 fire still growing this long after its power was cut is treated as stage 3."""
LINGER_S = 30.0
"""A fire still seen this long after its power was cut (flames: else after the first look) is
suppressed: cutting the power stops an electrical fire at once, and one that goes on burning
is fed by something else, so it gets the suppression it was prepared for."""
SMOKE_WATCH_S = 90.0
"""Smoke with no flame and no power to cut is handed to the operators after this long (its
zone stays closed to the other robots while the response runs)."""
WATCH_RANGE_M = 10.0
"""A fire farther than this is watched from closer in (the detector's flames fade beyond it)."""
CLEAR_WAIT_S = 60.0
"""Longest wait for other robots to leave the discharge zone; then the fire cannot wait longer."""
CLEAR_POLL_S = 2.0
NO_SPILL = {"hazmat": False, "standoff_m": 5.0, "agents_allowed": None, "sources": []}
"""What to assume when the spill check could not run."""
WATER_AGENTS = ("sprinkler", "water", "water_mist")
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


def is_out(h: History, smoke_counts: bool, here: XY) -> bool:
    """The last OUT_LOOKS looks at the fire's place (not at other places, a source searched for)
    saw it and nothing burning there."""
    looks = [s for s in h.calls(LOOK) if s.ok and "point" in s.data
             and math.dist((float(s.arguments["x"]), float(s.arguments["y"])), here) <= AT_PLACE_M][-OUT_LOOKS:]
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


def lingering(h: History, inc: Incident) -> bool:
    """A look LINGER_S or more after the last cut of its power (flames: or after the first look)
    still saw flames at its place, or a smoke incident's smoke. It stays so once seen: from
    outside the discharge zone the fire may be out of the camera's range."""
    cuts = [s.stamp for s in h.calls(ISOLATE, action="isolate") if s.ok]
    looks = [s for s in h.calls(LOOK) if s.ok and "point" in s.data]
    if not looks:
        return False
    flames_since = max(cuts) if cuts else looks[0].stamp
    return any((s.data["point"]["fire_there"] and s.stamp - flames_since >= LINGER_S)
               or (inc.hazard == "smoke" and s.data["point"]["smoke_there"] and cuts and s.stamp - max(cuts) >= LINGER_S)
               for s in looks)


@dataclass(frozen=True)
class Fire:
    """What the assessment found, for the response rules to act on."""

    h: History
    inc: Incident
    now: float
    here: XY
    look: Mapping[str, Any]
    site: Mapping[str, Any]
    spill: Mapping[str, Any]
    stage: int
    where: str

    @property
    def pending(self) -> list[str]:
        """Circuits feeding equipment at the fire that were not cut yet."""
        feeding = [e["circuit"] for e in self.site.get("equipment", [])
                   if e["circuit"] and e["distance_m"] <= ISOLATE_RADIUS_M]
        return [c for c in dict.fromkeys(feeding) if not self.h.tried(ISOLATE, circuit_id=c, action="isolate")]

    @property
    def found_elsewhere(self) -> dict[str, Any]:
        """Alert arguments that place a smoke response at the flame found to be its source
        (MOVED_M or more from the alerted smoke); empty otherwise."""
        fix = self.h.data("perception_depth_localize")
        if self.inc.hazard != "smoke" or fix is None or fix["kind"] != "fire" or math.dist(self.here, self.inc.xy) <= MOVED_M:
            return {}
        return {"hazard": "fire", "x": self.here[0], "y": self.here[1]}

    @property
    def flames(self) -> bool:
        """A flame was alerted or seen: smoke alone is less sure (the detector's smoke is its weakest class)."""
        return self.inc.hazard == "fire" or any(
            s.ok and (s.data["fire_tracks"] or s.data.get("point", {}).get("fire_there")) for s in self.h.calls(LOOK))

    @property
    def severe(self) -> bool:
        if not self.flames:  # smoke alone is flooded only once it outlasted a power cut
            return lingering(self.h, self.inc)
        return (self.peak_stage >= 3 or self.spill["hazmat"] or still_growing(self.h, self.now)
                or lingering(self.h, self.inc))

    @property
    def peak_stage(self) -> int:
        """The highest stage estimated so far: a fire out of sight (from outside its zone, say)
        reads stage 0 and is no less dangerous for it."""
        return max([self.stage, *(int(s.data["stage"]) for s in self.h.calls(SEVERITY) if s.ok)])

    @property
    def system(self) -> str | None:
        return choose_system(self.h, self.site, self.spill["agents_allowed"])

    @cached_property
    def search(self) -> Decision | None:
        """The next step of the search for the smoke's flame, None when there is none to make.

        Smoke not placed on a flame (none seen, or one seen too far for depth) is traced up the
        plume to its source (`planner_smoke`); not among chemicals, where the hazmat standoff
        keeps the robot away. Cached: both `out` and the `seek` rule ask.
        """
        fix = self.h.data("perception_depth_localize")
        if self.inc.hazard != "smoke" or (fix is not None and fix["kind"] == "fire") or self.discharged \
                or self.spill["hazmat"]:
            return None
        return seek_source(self.h, self.inc, self.now)

    @property
    def discharged(self) -> bool:
        return any(s.ok for s in self.h.calls(SUPPRESS, action="discharge"))

    def isolate(self, why: str) -> Call:
        return Call(why.format(circuit=self.pending[0]), ISOLATE, {"circuit_id": self.pending[0], "action": "isolate"})


def assess(h: History, inc: Incident, now: float) -> Decision | Fire:
    """The next assessment step (look, localise, map, chemicals, stage), or what it found."""
    here = fire_xy(h, inc)
    look = h.data(LOOK, fresh=True)
    if look is None:
        again = "again " if h.tried(LOOK) else ""
        return Call(f"Look {again}at the {inc.hazard} at {fmt(here)}.", LOOK, {"x": here[0], "y": here[1]})
    track = nearest_track(look["fire_tracks"] or (look["smoke_tracks"] if inc.hazard == "smoke" else []), here)
    if track is not None and not h.tried("perception_depth_localize"):
        return Call("Place it on the map from the depth of its pixels.", "perception_depth_localize",
                    {"track_id": track["track_id"]})
    source = _flame_of_smoke(h, inc, look, here)
    if source is not None:
        return Call(f"A flame {source['distance_m']} m from me, near the smoke I alerted: its source? Place it.",
                    "perception_depth_localize", {"track_id": source["track_id"]})
    placed = h.last("perception_depth_localize")
    if _unread("knowledge_facility_map", h, placed, standoff_m=0.0, radius_m=SITE_RADIUS_M):
        return Call(f"What burns at {fmt(here)}: zone, equipment, power circuits, suppression?",
                    "knowledge_facility_map", {"x": here[0], "y": here[1], "radius_m": SITE_RADIUS_M, "standoff_m": 0.0})
    site = h.data("knowledge_facility_map", standoff_m=0.0, radius_m=SITE_RADIUS_M)
    if _unread("reasoning_spill_hazard", h, placed):
        return Call("Could chemicals be involved?", "reasoning_spill_hazard", {"x": here[0], "y": here[1]})
    spill = h.data("reasoning_spill_hazard")
    fire_track = nearest_track(look["fire_tracks"], here)
    if fire_track is not None and not h.tried(SEVERITY, fresh=True):
        return Call("How far has it developed (four-stage model)?", SEVERITY, {"track_id": fire_track["track_id"]})
    sev = h.data(SEVERITY)
    site = site or {}
    return Fire(h, inc, now, here, look, site, spill or NO_SPILL, int(sev["stage"]) if sev else max(inc.stage, 1),
                _where(site, here))


def _flame_of_smoke(h: History, inc: Incident, look: Mapping[str, Any], here: XY) -> Mapping[str, Any] | None:
    """For a smoke response not yet placed on a flame: a fire track within SOURCE_RADIUS_M."""
    fix = h.data("perception_depth_localize")
    if inc.hazard != "smoke" or (fix is not None and fix["kind"] == "fire"):
        return None
    return nearest_track(look["fire_tracks"], here, within=SOURCE_RADIUS_M)


def _unread(tool: str, h: History, placed: Step | None, **args: Any) -> bool:
    """Not asked yet about the place the fire was last put at (a call that failed counts as asked)."""
    last = h.last(tool, **args)
    return last is None or (placed is not None and placed.ok and last.index < placed.index)


def relocate(f: Fire) -> Decision | None:
    """The alerted smoke's flame burns elsewhere: alert the fire where it is."""
    moved = f.found_elsewhere
    if not moved or f.h.tried(ALERT, to="control_center", hazard="fire"):
        return None
    return Call(f"The smoke I alerted comes from a flame {f.where}: alert the fire where it burns.", ALERT,
                {"to": "control_center", **moved, "stage": f.stage,
                 "text": f"Stage {f.stage} fire {f.where}, the source of the smoke alerted before."})


def hazmat_first(f: Fire) -> Decision | None:
    if f.spill["hazmat"] and not f.h.tried(ALERT, to="emergency_services"):
        sources = ", ".join(s["id"] for s in f.spill["sources"]) or f.spill["zone"]
        return Call(f"Fire near chemicals ({f.spill['reason']}): hazmat protocol, call emergency services now.", ALERT,
                    {"to": "emergency_services", "text": f"HAZMAT fire {f.where}, chemicals: {sources}. "
                                                         f"Stage {f.stage}. Use foam or CO2, no water."})
    return None


def electrical_first(f: Fire) -> Decision | None:
    if f.site.get("electrical") and f.pending:
        return f.isolate(f"Fire near electrical equipment {f.where}: isolate {{circuit}} first "
                         "(no water on live equipment).")
    return None


def out(f: Fire) -> Decision | None:
    if f.search is not None:  # looks at the alerted place miss a source burning elsewhere
        return None
    return _wrap_up(f.h, f.inc, f.where) if is_out(f.h, f.inc.hazard == "smoke", f.here) else None


def seek(f: Fire) -> Decision | None:
    """Walk up the plume to look for the smoke's flame (`Fire.search`)."""
    return f.search


def tell_control_center(f: Fire) -> Decision | None:
    if not _news(f.h, f.stage):
        return None
    doing = "suppressing" if f.stage >= 3 else "isolating power, preparing suppression"
    hazard = f.found_elsewhere.get("hazard", f.inc.hazard)
    return Call(f"Stage {f.stage} {hazard} {f.where}: update the control center.", ALERT,
                {"to": "control_center", **f.found_elsewhere, "stage": f.stage,
                 "text": f"Stage {f.stage} {hazard} {f.where}; {doing}."})


def isolate_early(f: Fire) -> Decision | None:
    if f.pending and not f.severe:
        return f.isolate(f"Stage {f.stage}: request power isolation of {{circuit}}, which feeds equipment at the fire.")
    return None


def isolate_before_water(f: Fire) -> Decision | None:
    """Stage 3-4 suppresses first, but not with water on live equipment."""
    status = f.h.data(SUPPRESS, system_id=f.system, action="status") if f.system else None
    agent = next((s["agent"] for s in f.site.get("suppression", []) if s["system_id"] == f.system), "")
    if f.pending and status is not None and status["online"] and agent in WATER_AGENTS:
        return f.isolate(f"Stage {f.stage}, and {f.system} sprays {agent}: isolate {{circuit}} before water meets "
                         "live equipment.")
    return None


def prepare_suppression(f: Fire) -> Decision | None:
    system = f.system
    if system is not None and not f.h.tried(SUPPRESS, system_id=system, action="status"):
        return Call(f"Prepare suppression: is {system} online?", SUPPRESS, {"system_id": system, "action": "status"})
    return None


def without_suppression(f: Fire) -> Decision | None:
    """No usable system: cutting the power starves an electrical fire; the fire brigade puts it out."""
    if f.system is not None or f.discharged:
        return None
    if f.pending:
        return f.isolate(f"No usable suppression system {f.where}: isolating {{circuit}} stops an electrical "
                         "fire's growth.")
    if not f.h.tried(ALERT, to="emergency_services"):
        return Call(f"No usable suppression system {f.where}: call emergency services to put it out.", ALERT,
                    {"to": "emergency_services", "text": f"Stage {f.stage} fire {f.where}; no suppression system "
                                                         "available. Fire brigade needed."})
    return None


def emergency_services(f: Fire) -> Decision | None:
    if f.severe and not f.h.tried(ALERT, to="emergency_services"):
        return Call(f"Stage {f.stage}: call emergency services.", ALERT,
                    {"to": "emergency_services", "text": f"Stage {f.stage} fire {f.where}; suppression under way."})
    return None


def retreat_then_discharge(f: Fire) -> Decision | None:
    """Keep a safe distance while suppression is prepared; to discharge, first leave its zone."""
    if f.discharged:
        return None
    radius, system = float(f.spill["standoff_m"]), f.system
    if not (f.severe and system is not None):
        move = standoff(f.h, f.here, radius, "Keep a safe distance while suppression is prepared")
        return None if isinstance(move, str) else move
    zone = (f.site.get("zone") or {}).get("id", "")
    move = standoff(f.h, f.here, radius, f"Leave {zone or 'the fire'} before {system} discharges over it",
                    outside_zone=zone)
    if not isinstance(move, str):
        return move
    return wait_for_clear_zone(f, system, zone) or Call(
        f"Stage {f.stage} and I stand clear ({move}): discharge {system}.", SUPPRESS,
        {"system_id": system, "action": "discharge"})


def wait_for_clear_zone(f: Fire, system: str, zone: str) -> Decision | None:
    """Before the discharge: other robots still inside the zone get up to CLEAR_WAIT_S to leave it."""
    status = f.h.last(SUPPRESS, fresh=True, system_id=system, action="status")
    if status is None:
        return Call(f"Before {system} discharges: is another robot still inside {zone or 'its zone'}?", SUPPRESS,
                    {"system_id": system, "action": "status"})
    inside = status.data.get("robots_in_zone", []) if status.ok else []
    if not inside:
        return None
    walks = [s.index for s in f.h.calls(LOCOMOTION, action="go_to")]
    since = [s.stamp for s in f.h.calls(SUPPRESS, system_id=system, action="status")
             if s.ok and s.data.get("robots_in_zone") and s.index > (walks[-1] if walks else -1)]
    if f.now - min(since) >= CLEAR_WAIT_S:
        return None
    return Wait(f"{', '.join(inside)} still inside {zone or 'the zone'}: wait for them to leave before {system} "
                "discharges.", CLEAR_POLL_S)


def watch_closely(f: Fire) -> Decision | None:
    """Within sight of the fire: after the discharge, to see it go out; before, when it was found
    from afar (the thermal camera sees a flame across the plant, beyond where the RGB-D camera
    can tell how it develops)."""
    far = float(f.look.get("point", {}).get("distance_m") or 0.0) > WATCH_RANGE_M
    if not (f.discharged or far):
        return None
    why = "Back to where I can watch it go out" if f.discharged else "Close in to where I can watch it"
    move = standoff(f.h, f.here, float(f.spill["standoff_m"]), why, keep_away=False)
    return None if isinstance(move, str) else move


def isolate_late(f: Fire) -> Decision | None:
    return f.isolate("Suppression is on; now isolate {circuit} too.") if f.pending else None


def hand_over_smoke(f: Fire) -> Decision | None:
    """Smoke with no flame and nothing to cut, still there after SMOKE_WATCH_S: the operators check it."""
    if f.flames or f.discharged or f.h.succeeded(ISOLATE, action="isolate") or f.now - f.inc.opened_at < SMOKE_WATCH_S:
        return None
    if not f.h.tried(ALERT, to="operators"):
        return Call(f"Smoke {f.where} for {f.now - f.inc.opened_at:.0f} s, no flame, no power to cut: ask the operators "
                    "to check it.", ALERT, {"to": "operators", "text": f"Smoke {f.where}, no flame seen; please check."})
    return Finish(f"Smoke {f.where}, no flame seen: the operators check it.", "handed_over")


def watch(f: Fire) -> Decision:
    faced = [s for s in f.h.steps if s.tool == LOCOMOTION and s.arguments.get("action") == "face"]
    if not f.look.get("point", {}).get("in_view", True) and not (faced and faced[-1].index > _second_last_wait(f.h)):
        return Call("The fire's place is out of my camera's view: turn to it.", LOCOMOTION,
                    {"action": "face", "x": f.here[0], "y": f.here[1]})
    return Wait(f"Stage {f.stage}; watch it: look again in {RECHECK_S:g} s.", RECHECK_S)


RULES = (relocate, hazmat_first, electrical_first, out, tell_control_center, isolate_early, prepare_suppression, seek,
         isolate_before_water, without_suppression, emergency_services, retreat_then_discharge, isolate_late, watch_closely,
         hand_over_smoke)
"""In order: the first that has something to do decides; else the robot watches."""


def respond(h: History, inc: Incident, now: float) -> Decision:
    fire = assess(h, inc, now)
    if not isinstance(fire, Fire):
        return fire
    for rule in RULES:
        decision = rule(fire)
        if decision is not None:
            return decision
    return watch(fire)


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
