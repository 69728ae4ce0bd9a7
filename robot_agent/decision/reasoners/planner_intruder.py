"""The planner's intruder protocol (the paper's Scenario 3 response).

Detect, re-identify, apply the zone and hours rule (a person it allows ends the response as
a false alarm), approach to a few metres (another way round when the direct one is blocked),
challenge them verbally, ask the control center for a perimeter, alert security, then keep
tracking: every few seconds look again, update the perimeter with the intruder's position and
follow. Out of the camera's view, the perimeter and security are asked for at once and the
robot turns to where the head lidar, which sees all round, sees a person-sized thing near where
they went; if it sees none, the robot walks on to where the person was heading and looks all
round from there. Security takes over after HANDOVER_S; a person lost for LOST_S ends it too.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from robot_agent.decision.context import XY, Incident
from robot_agent.decision.reasoners.base import Call, Decision, Finish, Step, Wait
from robot_agent.decision.reasoners.history import History
from robot_agent.decision.reasoners.moves import LOCOMOTION, approach, fmt

APPROACH_M = 3.0
RECHECK_S = 3.0
"""Seconds between looks while tracking: a person walking 1 m/s is 3 m on, mostly still in view
(shorter runs the step budget out before the 120 s handover)."""
LOST_S = 30.0
SEARCH_AHEAD_S = 3.0
"""Out of sight, the search walks to where the person would be after this long at their last
velocity (an intruder walks about inside the zone, so no further)."""
HANDOVER_S = 120.0
"""Tracking time after security was alerted before the response hands over to them."""
CHALLENGE_AFTER_S = 45.0
"""A person the robot cannot get near is challenged from where it is after this long."""
SAME_PERSON_M = 4.0
FACE_WITHIN = math.radians(25.0)
"""Turn to a tracked person once they are this far off the camera's axis."""
SWEEP = math.radians(60.0)
"""Out of sight where they were heading, each look after the first turns this much further
(the camera sees 73 degrees across), all round: in trials an intruder walked past a tracking
robot's shoulder and paced behind it while it faced their old heading for 17 s."""
DETECT = "perception_person_detect"
ALERT = "actuation_alert"
THREAT = "reasoning_intruder_threat"
CHALLENGE = ("This is a restricted area and you are not authorised to be here. "
             "Stay where you are and identify yourself; security has been called.")


def sightings(h: History, inc: Incident) -> tuple[list[tuple[float, Mapping[str, Any]]], XY | None]:
    """(stamp, person row) of the intruder in every look the camera saw them, following them
    across track ids; and where the lidar sees them in the latest look if the camera did not.

    Between the camera's sightings the lidar's person-sized thing nearest their last position
    carries the trail on (the lidar sees all round, the camera 73 degrees), so that the camera's
    next track of them, wherever they walked meanwhile, is known for theirs."""
    out: list[tuple[float, Mapping[str, Any]]] = []
    tid, last, lidar = inc.track_id, inc.xy, None
    for step in h.calls(DETECT):
        if not step.ok:
            continue
        rows = step.data["people"]
        row = next((r for r in rows if r["track_id"] == tid), None) or _nearest(rows, last)
        if row is not None:
            tid, last, lidar = row["track_id"], (row["position"][0], row["position"][1]), None
            out.append((step.stamp, row))
            continue
        lidar = _nearest(step.data["lidar"], last)
        lidar = None if lidar is None else (lidar["position"][0], lidar["position"][1])
        last = lidar or last
    return out, lidar


def _nearest(rows: list[Mapping[str, Any]], xy: XY) -> Mapping[str, Any] | None:
    """The row whose position is nearest `xy`, within SAME_PERSON_M; None if none is."""
    def gap(r: Mapping[str, Any]) -> float:
        return math.dist(r["position"][:2], xy)
    near = [r for r in rows if gap(r) <= SAME_PERSON_M]
    return min(near, key=gap, default=None)


def respond(h: History, inc: Incident, now: float) -> Decision:
    look = h.last(DETECT, fresh=True)
    if look is None:
        return Call("Where is the person now?", DETECT, {})
    seen, lidar = sightings(h, inc)
    person = seen[-1][1] if seen and seen[-1][0] == look.stamp else None
    if person is None:
        return _lost(h, inc, seen, lidar, now, tuple(look.data["robot"][:2]))
    step = _identify(h, person)
    if step is not None:
        return step
    threat = h.last(THREAT, track_id=person["track_id"])
    if threat.ok and not threat.data["intruder"]:
        return _cleared(h, threat.data)
    where = (person["position"][0], person["position"][1])
    move = approach(h, where, tuple(look.data["robot"][:2]), APPROACH_M, "Approach for a verbal challenge")
    return _confront(h, inc, now, person, threat, move) or _follow(h, now, person, look.data["robot"], move)


def _identify(h: History, person: Mapping[str, Any]) -> Decision | None:
    """Re-identify (again each look until a frame was near enough), look them up, read the zone's rule, judge."""
    tid, zone = person["track_id"], person["zone"]
    reid = h.data("perception_person_reid", track_id=tid)
    again = reid is not None and not reid["identified"] and not h.tried("perception_person_reid", fresh=True,
                                                                        track_id=tid)
    if again or (reid is None and not h.tried("perception_person_reid", track_id=tid)):
        return Call(f"Who is {tid}? Match them against the personnel database.", "perception_person_reid",
                    {"track_id": tid})
    if reid and reid["known"] and not h.tried("knowledge_personnel_db", person_id=reid["person_id"]):
        return Call(f"{reid['person_id']} matched: look them up.", "knowledge_personnel_db",
                    {"person_id": reid["person_id"]})
    if zone and not h.tried("knowledge_access_rules", zone_id=zone):
        return Call(f"Who may be in {zone}, and when?", "knowledge_access_rules", {"zone_id": zone})
    threat = h.last(THREAT, track_id=tid)
    if threat is None or (reid and reid["identified"] and threat.ok and not threat.data["identified"]):
        return Call("Apply the zone and hours rule.", THREAT, {"track_id": tid})
    return None


def _confront(h: History, inc: Incident, now: float, person: Mapping[str, Any], threat: Step,
              move: Decision | str) -> Decision | None:
    """Approach and challenge them, then ask for the perimeter and call security, once each."""
    near = isinstance(move, str)
    if not h.tried("actuation_speaker"):
        if near or now - inc.opened_at >= CHALLENGE_AFTER_S:
            return Call(f"Challenge them ({move if near else 'I cannot get nearer'}).", "actuation_speaker",
                        {"text": CHALLENGE})
        return move
    if not h.tried(ALERT, to="perimeter"):
        return _perimeter(person["track_id"], "Ask the control center for a perimeter around them: other robots "
                                              "close the exits.")
    if not h.tried(ALERT, to="security"):
        where = fmt(person["position"])
        reason = threat.data.get("reason", "") if threat.ok else ""
        return Call("Alert human security: they decide what happens next.", ALERT,
                    {"to": "security", "text": f"Intruder in {person['zone'] or 'the plant'} at {where}, challenged "
                                               f"by the robot; {reason}".strip()})
    return None


def _follow(h: History, now: float, person: Mapping[str, Any], robot: list[float], move: Decision | str) -> Decision:
    """Keep tracking: the perimeter updated each look, the walk after them, the camera on them."""
    if now - h.last(ALERT, to="security").stamp >= HANDOVER_S:
        return Finish(f"Tracked them for {HANDOVER_S:g} s since security was alerted: security has it.", "handed_over")
    where = (person["position"][0], person["position"][1])
    if not h.tried(ALERT, fresh=True, to="perimeter"):
        return _perimeter(person["track_id"], f"Keep the perimeter on them: they are at {fmt(where)}.")
    if not isinstance(move, str):
        return move
    off = math.atan2(where[1] - robot[1], where[0] - robot[0]) - robot[2]
    if abs((off + math.pi) % (2 * math.pi) - math.pi) > FACE_WITHIN and not h.tried(LOCOMOTION, fresh=True,
                                                                                     action="face"):
        return Call(f"Turn to keep them in view at {fmt(where)}.", LOCOMOTION,
                    {"action": "face", "x": where[0], "y": where[1]})
    return Wait(f"Keep tracking them; look again in {RECHECK_S:g} s.", RECHECK_S)


def _perimeter(tid: str, thought: str, last_seen: XY | None = None) -> Call:
    """Fence them in: by their live track, or where they were `last_seen` once it is gone."""
    if last_seen is None:
        return Call(thought, ALERT, {"to": "perimeter", "track_id": tid, "text": "intruder position update"})
    return Call(thought, ALERT, {"to": "perimeter", "track_id": tid, "x": last_seen[0], "y": last_seen[1],
                                 "text": "intruder out of sight"})


def _lost(h: History, inc: Incident, seen: list[tuple[float, Mapping[str, Any]]], lidar: XY | None, now: float,
          robot: XY) -> Decision:
    """Out of the camera's view: the perimeter and security first (they need not wait for a
    challenge), then turn to them where the lidar sees them, or else walk to where they were
    heading and look all round there; security takes over after LOST_S."""
    last_t, last = seen[-1] if seen else (inc.opened_at, None)
    last_xy = (last["position"][0], last["position"][1]) if last else inc.xy
    if now - last_t >= LOST_S:
        if not h.tried(ALERT, to="security"):
            return Call(f"Lost them {now - last_t:.0f} s ago near {fmt(last_xy)}: tell security.", ALERT,
                        {"to": "security", "text": f"Intruder last seen at {fmt(last_xy)}; the robot lost them."})
        return Finish(f"Lost the person for {now - last_t:.0f} s; security knows.", "handed_over")
    if last is not None and not h.succeeded(ALERT, to="perimeter"):
        return _perimeter(last["track_id"], f"Out of sight since {fmt(last_xy)}: ask the control center for a "
                                            "perimeter there.", last_xy)
    if not h.tried(ALERT, to="security"):
        return Call("Alert human security: an intruder, out of sight for now.", ALERT,
                    {"to": "security", "text": f"Intruder last seen at {fmt(last_xy)}, out of sight; the robot "
                                               "is searching."})
    if lidar is not None:
        target, why = lidar, "The lidar sees someone where they went: walk up to them"
    else:
        velocity = last["velocity"] if last else (0.0, 0.0)
        dt = min(now - last_t, SEARCH_AHEAD_S)
        target, why = (last_xy[0] + velocity[0] * dt, last_xy[1] + velocity[1] * dt), \
            "Not in sight: search where they were heading"
    move = approach(h, target, robot, APPROACH_M, why)
    if not isinstance(move, str):
        return move
    if not h.tried(LOCOMOTION, fresh=True, action="face"):
        return _look_for(h, target, lidar is not None, robot, last_t)
    return Wait(f"Look for them again in {RECHECK_S:g} s.", RECHECK_S)


def _look_for(h: History, target: XY, by_lidar: bool, robot: XY, last_t: float) -> Call:
    """Turn to the lidar's person-sized thing; with none, to where they were heading, then all round."""
    if by_lidar:
        return Call(f"Not in the camera's view, but the lidar sees someone at {fmt(target)}, "
                    f"{math.dist(target, robot):.1f} m away, where they went: turn to them.", LOCOMOTION,
                    {"action": "face", "x": target[0], "y": target[1]})
    turns = sum(1 for s in h.calls(LOCOMOTION, action="face") if s.stamp > last_t)
    if turns == 0:
        return Call(f"Not in sight: turn to where they were heading, {fmt(target)}.", LOCOMOTION,
                    {"action": "face", "x": target[0], "y": target[1]})
    yaw = math.atan2(target[1] - robot[1], target[0] - robot[0]) + turns * SWEEP
    aim = (robot[0] + math.cos(yaw), robot[1] + math.sin(yaw))
    return Call(f"Not there either: look all round, {math.degrees(turns * SWEEP) % 360:.0f} deg on from "
                "their heading.", LOCOMOTION, {"action": "face", "x": aim[0], "y": aim[1]})


def _cleared(h: History, threat: Mapping[str, Any]) -> Decision:
    if not h.tried(ALERT, to="operators"):
        return Call(f"The rule allows them ({threat['reason']}): tell the operators the alert was a false alarm.",
                    ALERT, {"to": "operators", "text": f"Person in {threat['zone']} is allowed: {threat['reason']}."})
    return Finish(f"Not an intruder: {threat['reason']}.", "false_alarm")
