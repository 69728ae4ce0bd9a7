"""The planner's search for the flame behind a smoke alert: walk up the plume and look.

Smoke seen with no flame is placed where depth reads it, and that can be metres off its
source: smoke spreads under the roof, and where a machine stands between the robot and the
plume, depth reads the machine's top, not the smoke (the seed-2 fire trial placed a cnc_07
fire's smoke on cnc_08, 6.8 m off). The flame then burns near the line of sight through that
fix, at a piece of equipment (what burns in a plant). So, as a robot that smells smoke
would, the planner walks to each candidate source in turn, to within SEEK_NEAR_M (inside
the depth camera's range), faces it and looks; a flame seen there is taken for the source by
the fire protocol (`planner_fire`), placed and alerted where it burns. Smoke seen right over a
candidate, MOVED_M or more from the fix, places the plume there instead: that is its source,
its flame hidden from the camera (above its view: a flame on a 2.2 m machine seen from 5 m).
The search ends with either, with the candidates, or SEEK_S after the smoke was alerted.

Candidates are the equipment within SOURCE_RADIUS_M of the fix and PLUME_WIDTH_M of the
sight line through it. When the fix lies on an equipment's top (depth read its surface), the
smoke rose behind it: the candidates beyond that equipment come first; else the nearest to
the fix.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from robot_agent.decision.context import XY, Incident
from robot_agent.decision.reasoners.base import Call, Decision, Wait
from robot_agent.decision.reasoners.history import History
from robot_agent.decision.reasoners.moves import LOCOMOTION, fmt, follow, go_to, goal_of, walk_state, walks

SOURCE_RADIUS_M = 10.0
"""A flame this near an alerted smoke may be its source; the search looks this far from it."""
MOVED_M = 3.0
"""A hazard placed this far from where it was alerted is alerted again where it is."""
SEEK_S = 60.0
"""The search ends this long after the smoke was alerted: the fire protocol cannot wait longer."""
SEEK_NEAR_M = 5.0
"""A candidate is looked at from this far: inside the depth range (6 m), and far enough that the camera (15 deg
down) sees the top of a 2.2 m machine, where an equipment fire burns; the fire's standoff too."""
VANTAGE_TURNS = (0.0, 45.0, -45.0, 90.0, -90.0)
"""Bearings (deg) round the candidate, from the robot's side, tried in turn while a vantage point is out of reach."""
WALK_CHECK_S = 5.0
"""Walking to a vantage point, the camera is read this often: the flame may show on the way."""
SETTLE_S = 2.0
"""After turning to a candidate: the tracker confirms a flame on three of five frames (5 Hz)."""
PLUME_WIDTH_M = 3.0
"""Smoke spreads about this far around its source: a candidate lies this close to the line of sight."""
ON_TOP_M = 0.4
"""A fix this close to an equipment's top height, over its outline, is depth on that top."""
MAP = "knowledge_facility_map"
LOOK = "perception_fire_smoke"
DEPTH = "perception_depth_localize"


@dataclass(frozen=True)
class Candidate:
    """A piece of equipment that may be the smoke's source."""

    id: str
    xy: XY


def candidates(site: Mapping[str, Any], fix: tuple[float, float, float], robot: XY) -> list[Candidate]:
    """The equipment of a map query around the fix that may be burning, likeliest first.

    Args:
        site: knowledge_facility_map's answer at the fix (radius SOURCE_RADIUS_M).
        fix: where depth placed the smoke, (x, y, z).
        robot: where the robot stood when it placed it.
    """
    gap = math.dist(robot, fix[:2])
    if gap < 1e-6:
        return []
    ux, uy = (fix[0] - robot[0]) / gap, (fix[1] - robot[1]) / gap
    rows = []
    for e in site.get("equipment", []):
        dx, dy = e["xy"][0] - robot[0], e["xy"][1] - robot[1]
        along, across = dx * ux + dy * uy, abs(dx * uy - dy * ux)
        if along > 0.0 and across <= PLUME_WIDTH_M:
            rows.append((e, along))
    on = next((along for e, along in rows if e["distance_m"] == 0.0 and abs(e["top_m"] - fix[2]) <= ON_TOP_M), None)
    if on is not None:  # depth read that top: the smoke rose behind it, so look beyond it first
        rows.sort(key=lambda r: (r[1] <= on, math.dist(r[0]["xy"], fix[:2])))
    else:
        rows.sort(key=lambda r: math.dist(r[0]["xy"], fix[:2]))
    return [Candidate(e["id"], (float(e["xy"][0]), float(e["xy"][1]))) for e, _ in rows]


def seek_source(h: History, inc: Incident, now: float) -> Decision | None:
    """The next step of the search for a smoke alert's flame; None once there is nothing to search.

    The caller decides whether a search is wanted (a smoke response, no flame seen yet).
    """
    looks = [s for s in h.calls(LOOK) if s.ok]
    fixes = [s for s in h.calls(DEPTH) if s.ok]
    if now - inc.opened_at >= SEEK_S or not looks or len(fixes) > 1:  # placed again, close up: found
        return None
    fix = fixes[-1] if fixes else None
    # Where the smoke was placed, and seen from: its depth fix, else where it was alerted.
    where, seen_from = (fix.data["position"], fix.data["robot"]) if fix else (inc.position, looks[0].data["robot"])
    query = h.last(MAP, radius_m=SOURCE_RADIUS_M, standoff_m=0.0)
    if query is None or (fix is not None and query.index < fix.index):
        return Call(f"No flame in sight: which equipment within {SOURCE_RADIUS_M:g} m of the smoke at "
                    f"{fmt(where)} could be burning?", MAP,
                    {"x": round(where[0], 2), "y": round(where[1], 2), "radius_m": SOURCE_RADIUS_M, "standoff_m": 0.0})
    if not query.ok:
        return None
    robot = (float(looks[-1].data["robot"][0]), float(looks[-1].data["robot"][1]))
    for c in candidates(query.data, tuple(where), tuple(seen_from[:2])):
        seen = h.data(LOOK, x=c.xy[0], y=c.xy[1])
        if seen is None and not h.tried(LOOK, x=c.xy[0], y=c.xy[1]):
            return _visit(h, c, robot, now)
        plume = _plume_at(seen or {}, c, where)
        if plume is not None:
            return Call(f"Smoke right at {c.id}, {math.dist(plume['position'], where[:2]):.0f} m from where I placed it: "
                        "its flame is hidden from me, but this is its source. Place the smoke here.", DEPTH,
                        {"track_id": plume["track_id"]})
    return None


def _plume_at(look: Mapping[str, Any], c: Candidate, fix: Sequence[float]) -> Mapping[str, Any] | None:
    """A smoke track the look at a candidate saw over it (within PLUME_WIDTH_M), MOVED_M or more from the fix."""
    near = [t for t in look.get("smoke_tracks", []) if math.dist(t["position"], c.xy) <= PLUME_WIDTH_M
            and math.dist(t["position"], fix[:2]) >= MOVED_M]
    return min(near, key=lambda t: math.dist(t["position"], c.xy), default=None)


def _visit(h: History, c: Candidate, robot: XY, now: float) -> Decision:
    """Walk to a vantage point SEEK_NEAR_M from the candidate, face it, let the tracker settle, look."""
    tries = [s for s in walks(h) if (s.arguments.get("face_x"), s.arguments.get("face_y")) == c.xy]
    if tries:
        step = follow(h, tries[-1], f"Look for the smoke's source at {c.id}", wait_s=WALK_CHECK_S)
        if step is not None:
            return step
    if not tries or (walk_state(h, tries[-1]) == "failed" and len(tries) < len(VANTAGE_TURNS)):
        return _vantage(c, robot if not tries else goal_of(tries[0]), len(tries))
    faced = h.last(LOCOMOTION, action="face", x=c.xy[0], y=c.xy[1])
    if faced is None:
        return Call(f"Smoke but no flame: turn to {c.id}, which may be burning.", LOCOMOTION,
                    {"action": "face", "x": c.xy[0], "y": c.xy[1]})
    if now - faced.stamp < SETTLE_S:
        return Wait(f"Facing {c.id}: give the camera a moment.", SETTLE_S)
    return Call(f"Is {c.id} burning? Look at it.", LOOK, {"x": c.xy[0], "y": c.xy[1]})


def _vantage(c: Candidate, toward: XY, attempt: int) -> Call:
    """The attempt-th vantage point: SEEK_NEAR_M from the candidate toward `toward`, turned by VANTAGE_TURNS."""
    base = math.atan2(toward[1] - c.xy[1], toward[0] - c.xy[0]) + math.radians(VANTAGE_TURNS[attempt])
    goal = (c.xy[0] + SEEK_NEAR_M * math.cos(base), c.xy[1] + SEEK_NEAR_M * math.sin(base))
    again = " (the last one is out of reach: another)" if attempt else ""
    return go_to(goal, c.xy, f"Smoke but no flame: walk to {fmt(goal)}, {SEEK_NEAR_M:g} m from {c.id}, "
                             f"to look for its source there{again}")
