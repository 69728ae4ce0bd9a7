"""The four knowledge tools: the facility map, thermal baselines, personnel and access rules (L3)."""

from __future__ import annotations

import itertools
import math
from typing import Annotated, Any

import cv2
import numpy as np

from robot_agent.decision.context import XY, ToolContext
from robot_agent.decision.thermal_watch import CRITICAL_RISE_C
from robot_agent.decision.tools import Range, ToolError, by_id, distance, rounded, tool, xy_list
from robot_agent.decision.tools_perception import pipe_by_id, tau_warning
from robot_agent.memory.baselines import camera_yaw
from robot_agent.perception.access import within_hours
from shared.facility import Equipment, Facility, Zone

ELECTRICAL_KINDS = ("switchgear", "transformer", "server_rack", "electrical_panel", "ups", "battery_bank")
"""Equipment kinds that are electrical installations themselves: a fire there is an electrical fire."""
STANDOFF_BEARINGS = 16
STANDOFF_CHOICES = 8
OUTSIDE_REACH_M = 40.0
RING_STEP_M = 2.0
OUTSIDE_MARGIN_M = 1.0
"""A way out of a zone lies at least this far outside it: a walk ends within half a metre of its goal."""


def project(points: tuple[tuple[float, float], ...], xy: XY) -> tuple[float, float]:
    """(distance, arc length) of the point of a polyline nearest `xy`, metres."""
    best = (math.inf, 0.0)
    s0 = 0.0
    for a, b in itertools.pairwise(points):
        a_, d = np.asarray(a), np.subtract(b, a)
        length = float(np.hypot(*d))
        t = float(np.clip(np.dot(np.subtract(xy, a_), d) / max(length ** 2, 1e-12), 0.0, 1.0))
        gap = float(np.hypot(*(a_ + t * d - np.asarray(xy))))
        if gap < best[0]:
            best = (gap, s0 + t * length)
        s0 += length
    return best


def footprint_distance(e: Equipment, xy: XY) -> float:
    """Horizontal distance from a point to the equipment's outline, 0 inside it."""
    contour = e.footprint().astype(np.float32).reshape(-1, 1, 2)
    return max(0.0, -cv2.pointPolygonTest(contour, (float(xy[0]), float(xy[1])), True))


def outside_by(zone: Zone, xy: XY) -> float:
    """How far a point lies outside a zone's polygon, metres (negative inside)."""
    contour = np.asarray(zone.polygon, dtype=np.float32).reshape(-1, 1, 2)
    return -cv2.pointPolygonTest(contour, (float(xy[0]), float(xy[1])), True)


def standoff_points(ctx: ToolContext, center: XY, radius: float, outside: Zone | None = None) -> list[dict[str, Any]]:
    """Floor points `radius` from `center`, reachable ones first, by walking distance from the robot.

    With a zone to stay out of, the points lie on rings from `radius` out to OUTSIDE_REACH_M
    and at least OUTSIDE_MARGIN_M outside that zone: the nearest ways out of a discharge zone.
    """
    xmin, ymin, xmax, ymax = ctx.facility.bounds
    radii = [radius] if outside is None else np.arange(radius, max(radius, OUTSIDE_REACH_M) + 1e-9, RING_STEP_M)
    ring = [(center[0] + r * math.cos(a), center[1] + r * math.sin(a))
            for r in radii for a in np.linspace(0.0, 2 * math.pi, STANDOFF_BEARINGS, endpoint=False)]
    ring = [(x, y) for x, y in ring if xmin + 0.5 < x < xmax - 0.5 and ymin + 0.5 < y < ymax - 0.5
            and (outside is None or outside_by(outside, (x, y)) >= OUTSIDE_MARGIN_M)]
    routes = ctx.mobility.route_lengths(ring)
    ranked = sorted(zip(routes, ring), key=lambda r: (r[0] is None, r[0] or 0.0))
    return [{"xy": xy_list(xy), "route_m": None if route is None else rounded(route, 1)}
            for route, xy in ranked[:STANDOFF_CHOICES]]


def electrical(facility: Facility, e: Equipment) -> bool:
    z = next((z for z in facility.zones if z.id == e.zone), None)
    return e.kind in ELECTRICAL_KINDS or (z is not None and z.kind == "electrical")


@tool("knowledge")
def knowledge_facility_map(ctx: ToolContext, x: float, y: float,
                           radius_m: Annotated[float, Range(0.5, 30.0)] = 5.0,
                           standoff_m: Annotated[float, Range(0.0, 40.0)] = 0.0,
                           outside_zone: str = "") -> dict[str, Any]:
    """What the facility map holds around a point: its zone, the equipment there with its power circuits, the zone's suppression systems, pipes and valves, and optionally safe standoff points.

    Args:
        x: facility x of the point, metres.
        y: facility y of the point, metres.
        radius_m: how far from the point equipment, pipes and valves count.
        standoff_m: when above 0, also list floor points this far from the point, reachable ones first by walking distance.
        outside_zone: with standoff_m: only points outside this zone (a discharge zone to leave), at standoff_m or farther.

    Returns:
        zone {id, kind} or null, equipment [{id, kind, xy (its centre), top_m (its top's height), distance_m (to its outline), circuit, electrical}] nearest first, circuits (feeding that equipment), electrical (an electrical installation is there), suppression [{system_id, agent}] covering the zone, pipes [{pipe_id, medium, distance_m}], valves [{valve_id, pipe_id, distance_m, setpoint}], robot_distance_m and robot_zone (where the robot stands), and standoff_points [{xy, route_m (null: no route)}].
    """
    f = ctx.facility
    here = f.zone_at(x, y)
    near = sorted(((footprint_distance(e, (x, y)), e) for e in f.equipment), key=lambda d: d[0])
    near = [(d, e) for d, e in near if d <= radius_m]
    pipes = [(project(pipe.points, (x, y))[0], pipe) for pipe in f.pipes]
    valves = [(distance(v.position, (x, y)), v, pipe) for pipe in f.pipes for v in pipe.valves]
    out: dict[str, Any] = {
        "zone": {"id": here.id, "kind": here.kind} if here else None,
        "equipment": [{"id": e.id, "kind": e.kind, "xy": xy_list(e.center), "top_m": rounded(e.elevation + e.size[2], 2),
                       "distance_m": rounded(d, 1), "circuit": e.circuit, "electrical": electrical(f, e)}
                      for d, e in near],
        "circuits": sorted({e.circuit for _, e in near if e.circuit}),
        "electrical": (here is not None and here.kind == "electrical") or any(electrical(f, e) for _, e in near),
        "suppression": [{"system_id": s.id, "agent": s.agent} for s in f.suppression if here and s.zone == here.id],
        "pipes": [{"pipe_id": p.id, "medium": p.medium, "distance_m": rounded(d, 1)}
                  for d, p in sorted(pipes, key=lambda d: d[0]) if d <= radius_m],
        "valves": [{"valve_id": v.id, "pipe_id": p.id, "distance_m": rounded(d, 1), "setpoint": v.setpoint}
                   for d, v, p in sorted(valves, key=lambda d: d[0]) if d <= radius_m],
        "robot_distance_m": rounded(distance(ctx.percepts.pose, (x, y)), 1),
        "robot_zone": getattr(f.zone_at(*ctx.percepts.xy), "id", None),
    }
    if standoff_m > 0:
        outside = by_id(f.zones, outside_zone, "zone") if outside_zone else None
        out["standoff_points"] = standoff_points(ctx, (x, y), standoff_m, outside)
    return out


@tool("knowledge")
def knowledge_thermal_baselines(ctx: ToolContext, pipe_id: str, checkpoint_id: str = "") -> dict[str, Any]:
    """What normal looks like for a pipe: its nominal temperature, the critical limit, its valves with their setpoints in flow order, and the thermal baselines stored for a checkpoint's views.

    Args:
        pipe_id: the pipe.
        checkpoint_id: the checkpoint whose stored baseline views to list; "" for the one the robot stands at.

    Returns:
        pipe_id, medium, nominal_c, tau_warning_c, critical_delta_c, limit_c (nominal plus the critical rise), valves [{valve_id, setpoint, s_m}] (arc length along the pipe; lower s is upstream), checkpoint, baseline_views (yaw buckets stored), view_has_baseline (for the latest thermal frame).
    """
    pipe = pipe_by_id(ctx, pipe_id)
    watch = ctx.thermal_watch
    rise = watch.critical_rise_c if watch is not None else CRITICAL_RISE_C
    cp = checkpoint_id or ctx.percepts.checkpoint
    views = [] if watch is None or cp is None else [b for c, b in watch.baselines.views() if c == cp]
    frame = ctx.percepts.thermal
    current = watch is not None and frame is not None and cp is not None and ctx.percepts.checkpoint == cp and \
        watch.baselines.has(cp, camera_yaw(frame.camera_rotation))
    return {"pipe_id": pipe.id, "medium": pipe.medium, "nominal_c": pipe.nominal_temp, "tau_warning_c": tau_warning(ctx),
            "critical_delta_c": rise, "limit_c": pipe.nominal_temp + rise,
            "valves": [{"valve_id": v.id, "setpoint": v.setpoint, "s_m": rounded(project(pipe.points, v.position)[1])}
                       for v in sorted(pipe.valves, key=lambda v: project(pipe.points, v.position)[1])],
            "checkpoint": cp, "baseline_views": views, "view_has_baseline": current}


@tool("knowledge")
def knowledge_personnel_db(ctx: ToolContext, person_id: str) -> dict[str, Any]:
    """Look up an enrolled person in the personnel database.

    Args:
        person_id: the personnel id re-identification matched (e.g. "emp_007").

    Returns:
        person_id, name, role, authorized (a revoked badge or a visitor is enrolled but not authorised), enrolled_at, embeddings (enrolment photos).
    """
    if ctx.personnel is None:
        raise ToolError("no personnel database on this robot: nobody is enrolled")
    try:
        person = ctx.personnel.get(person_id)
    except KeyError:
        raise ToolError(f"{person_id!r} is not enrolled") from None
    return {"person_id": person.person_id, "name": person.name, "role": person.role, "authorized": person.authorized,
            "enrolled_at": rounded(person.enrolled_at, 0), "embeddings": person.embeddings}


@tool("knowledge")
def knowledge_access_rules(ctx: ToolContext, zone_id: str) -> dict[str, Any]:
    """A zone's access rule: which roles may be there and during which local hours, and whether now is within them.

    Args:
        zone_id: the facility zone.

    Returns:
        zone_id, kind, restricted (the zone has an access rule), roles, hours [start, end) (local, wrapping midnight when start > end), hour_now, within_hours_now.
    """
    z = by_id(ctx.facility.zones, zone_id, "zone")
    hour = ctx.percepts.hour
    rule = z.access
    return {"zone_id": z.id, "kind": z.kind, "restricted": rule is not None,
            "roles": list(rule.roles) if rule else [], "hours": list(rule.hours) if rule else [0.0, 24.0],
            "hour_now": rounded(hour), "within_hours_now": rule is None or within_hours(hour, rule.hours)}


KNOWLEDGE_TOOLS = (knowledge_facility_map, knowledge_thermal_baselines, knowledge_personnel_db,
                   knowledge_access_rules)
