"""Walking during a response, read from the steps: to a standoff point, or up to a person.

A walk is `actuation_locomotion(go_to)`, then waits until it arrives (or is blocked), then a
`status` check. A walk that was refused, reported blocked, or has not arrived after
`MAX_ARRIVAL_WAITS` waits has failed, and the next candidate point is tried: the planner's
answer to a blocked path.
"""

from __future__ import annotations

import math

from robot_agent.decision.context import XY
from robot_agent.decision.reasoners.base import WAIT, Call, Decision, Step, Wait
from robot_agent.decision.reasoners.history import History

LOCOMOTION = "actuation_locomotion"
ARRIVAL_WAIT_S = 20.0
MAX_ARRIVAL_WAITS = 6


def fmt(xy: XY) -> str:
    return f"({xy[0]:.1f}, {xy[1]:.1f})"


def goal_of(step: Step) -> XY:
    return float(step.arguments["x"]), float(step.arguments["y"])


def walks(h: History) -> list[Step]:
    """The go_to steps that named a goal (a model may have called one without)."""
    return [s for s in h.calls(LOCOMOTION, action="go_to")
            if all(isinstance(s.arguments.get(k), (int, float)) for k in ("x", "y"))]


def walk_state(h: History, go: Step) -> str:
    """"arrived", "failed", "wait" (for the walk) or "check" (its status) after a go_to step."""
    if not go.ok:
        return "failed"
    waits, checked = 0, False
    for s in h.after(go):
        if s.tool == LOCOMOTION and s.arguments.get("action") == "go_to":
            break
        if s.tool == WAIT:
            waits, checked = waits + 1, False
        elif s.tool == LOCOMOTION and s.arguments.get("action") == "status" and s.ok:
            if s.data["arrived"]:
                return "arrived"
            if s.data["blocked"]:
                return "failed"
            checked = True
    if waits >= MAX_ARRIVAL_WAITS and checked:
        return "failed"
    return "check" if waits and not checked else "wait"


def follow(h: History, go: Step, why: str, wait_s: float = ARRIVAL_WAIT_S) -> Decision | None:
    """The next step of a walk under way; None once it arrived or failed."""
    state = walk_state(h, go)
    if state == "wait":
        return Wait(f"{why}: walking to {fmt(goal_of(go))}; wait until there", wait_s, until_arrived=True)
    if state == "check":
        return Call(f"{why}: has the walk to {fmt(goal_of(go))} ended?", LOCOMOTION, {"action": "status"})
    return None


def go_to(goal: XY, face: XY, thought: str) -> Call:
    return Call(thought, LOCOMOTION, {"action": "go_to", "x": round(goal[0], 2), "y": round(goal[1], 2),
                                      "face_x": round(face[0], 2), "face_y": round(face[1], 2)})


def standoff(h: History, center: XY, radius: float, why: str, keep_away: bool = True,
             outside_zone: str = "") -> Decision | str:
    """Walk to a floor point `radius` from `center` (and outside `outside_zone`), facing `center`.

    Returns the next decision, or, once no walk is needed, a phrase saying where the robot
    stands (already far enough, arrived, or no reachable point: it stays where it is). The
    map is asked again once the robot walked somewhere else since it last asked.
    `keep_away` False walks to the ring even from farther away (to close in on someone).
    """
    query = h.last("knowledge_facility_map", standoff_m=radius, outside_zone=outside_zone)
    goes = walks(h)
    points = [tuple(p["xy"]) for p in query.data["standoff_points"] if p["route_m"] is not None] \
        if query is not None and query.ok else []
    if query is None or (goes and goes[-1].index > query.index and goal_of(goes[-1]) not in points):
        away = f" outside {outside_zone}" if outside_zone else ""
        return Call(f"{why}: which floor points {radius:g} m from {fmt(center)}{away} can I walk to?",
                    "knowledge_facility_map", {"x": round(center[0], 2), "y": round(center[1], 2), "radius_m": 1.0,
                                               "standoff_m": radius, "outside_zone": outside_zone})
    if not query.ok:
        return "the map could not offer a standoff point, so I stay here"
    mine = [s for s in goes if s.index > query.index]
    clear = query.data["robot_distance_m"] >= radius - 0.5 and not (outside_zone and
                                                                    query.data["robot_zone"] == outside_zone)
    if keep_away and not mine and clear:
        return f"already {query.data['robot_distance_m']:g} m away" + (f", outside {outside_zone}" if outside_zone else "")
    if mine:
        if walk_state(h, mine[-1]) == "arrived":
            return f"at the standoff point {fmt(goal_of(mine[-1]))}"
        step = follow(h, mine[-1], why)
        if step is not None:
            return step
    tried = {goal_of(s) for s in mine}
    left = [p for p in points if p not in tried]
    if not left:
        return "no standoff point is reachable, so I stay where I am"
    alt = " (the last one is blocked: trying another)" if mine else ""
    return go_to(left[0], center, f"{why}: walk to {fmt(left[0])}, {math.dist(left[0], center):.0f} m away{alt}")


def approach(h: History, target: XY, robot: XY, near_m: float, why: str) -> Decision | str:
    """Walk up to `near_m` of a (moving) target; a phrase once near, or once no way is left.

    The direct point short of the target comes first; when that walk fails, the points of a
    ring around the target (`standoff`) are tried. A target that moved 2 m re-aims the walk.
    """
    gap = math.dist(target, robot)
    if gap <= near_m + 1.5:
        return f"{gap:.1f} m from them"
    goal = (target[0] + (robot[0] - target[0]) * near_m / gap, target[1] + (robot[1] - target[1]) * near_m / gap)
    goes = walks(h)
    ring = h.last("knowledge_facility_map", standoff_m=near_m, outside_zone="")
    if goes and ring is not None and ring.ok and math.dist(goal_of(ring), target) < 2.0 and \
            goal_of(goes[-1]) in [tuple(p["xy"]) for p in ring.data["standoff_points"]]:
        return standoff(h, target, near_m, why, keep_away=False)
    if goes and math.dist(goal_of(goes[-1]), goal) < 2.0:
        step = follow(h, goes[-1], why, wait_s=5.0)
        if step is not None:
            return step
        if walk_state(h, goes[-1]) == "arrived":
            return f"{gap:.1f} m from them"
        if ring is None or math.dist(goal_of(ring), target) >= 2.0:
            return Call(f"{why}: the direct way is blocked; which points around them can I reach?",
                        "knowledge_facility_map", {"x": round(target[0], 2), "y": round(target[1], 2),
                                                   "radius_m": 1.0, "standoff_m": near_m, "outside_zone": ""})
        return standoff(h, target, near_m, why, keep_away=False)
    return go_to(goal, target, f"{why}: walk to {fmt(goal)}, {near_m:g} m short of them at {fmt(target)}")
