"""The five reasoning tools: severity, thermal hazard and root cause, spill hazard, time to
critical, intruder threat. Each puts the understanding layer's estimates (L2) beside the
facility's knowledge and says what they call for."""

from __future__ import annotations

import math
from typing import Annotated, Any

from robot_agent.decision.context import ToolContext
from robot_agent.decision.thermal_watch import CRITICAL_RISE_C
from robot_agent.decision.tools import Range, ToolError, rounded, tool, xy_list
from robot_agent.decision.tools_knowledge import footprint_distance, project
from robot_agent.decision.tools_perception import find_track, identity, tau_warning
from robot_agent.perception.access import check_access
from robot_agent.perception.root_cause import root_cause
from robot_agent.understanding.fire_stage import FireStageConfig

CHEMICAL_KINDS = ("chemical_tank", "manifold", "drum_store")
FIRE_STANDOFF_M = 5.0
"""Where a robot waits out a discharge and still sees the fire in depth (the D455 reaches 6 m)."""
HAZMAT_STANDOFF_M = 10.0
"""Twice the usual standoff for a fire that may involve chemicals, and still within the camera's
range (12 m) to watch it."""
HAZMAT_AGENTS = ("foam", "co2")
"""Agents safe on a chemical fire; water spreads burning liquids and reacts with some."""
_EARLY = "stage 1-2: alert the control center, request power isolation, prepare suppression"
_LATE = "stage 3-4: immediate suppression and emergency services; retreat to a safe distance before discharge"
STAGE_RESPONSE = {0: "no flame or smoke: keep watching", 1: _EARLY, 2: _EARLY, 3: _LATE, 4: _LATE}


@tool("reasoning")
def reasoning_fire_severity(ctx: ToolContext, track_id: str) -> dict[str, Any]:
    """A tracked fire's stage in the four-stage model (incipient, growth, fully developed, decay) from its fire area ratio, smoke density, spread rate and duration, and the graduated response it calls for.

    Args:
        track_id: a fire track, as perception_fire_smoke names it.

    Returns:
        track_id, stage (1-4, 0 none), stage_name, s_fire, s_smoke, smoke_density, spread_rate_per_s (dS_fire/dt, null while too short to tell), growing, duration_s, flame_s, reason, response.
    """
    stage = ctx.percepts.fire_stages.get(track_id)
    if stage is None:
        find_track(ctx, track_id, "fire")
        raise ToolError(f"fire track {track_id} has no stage estimate yet (too few frames)")
    rise = FireStageConfig().rise_rel
    growing = stage.rate is not None and stage.rate > rise * max(stage.s_fire, 1e-6)
    return {"track_id": track_id, "stage": stage.number, "stage_name": stage.stage, "s_fire": rounded(stage.s_fire, 4),
            "s_smoke": rounded(stage.s_smoke, 4), "smoke_density": stage.smoke_density,
            "spread_rate_per_s": None if stage.rate is None else rounded(stage.rate, 5), "growing": growing,
            "duration_s": rounded(stage.duration_s, 1), "flame_s": rounded(stage.flame_s, 1), "reason": stage.reason,
            "response": STAGE_RESPONSE[stage.number]}


@tool("reasoning")
def reasoning_thermal_hazard(ctx: ToolContext, pipe_id: str, x: float, y: float, delta_c: float) -> dict[str, Any]:
    """Root cause and level of a pipe hot spot: the valve or pump the profile's peak sits at (a peak at a control valve means a stuck or throttled valve) and how far it is from the critical rise.

    Args:
        pipe_id: the pipe profiled.
        x: facility x of the profile's peak, metres.
        y: facility y of the profile's peak, metres.
        delta_c: the peak's dT over its reference, degC.

    Returns:
        pipe_id, root_cause {id, kind, distance_m} or null, condition, level (normal, warning, critical), recommended (valve_reset, maintenance or monitor), valve_setpoint (for a valve).
    """
    rise = ctx.thermal_watch.critical_rise_c if ctx.thermal_watch is not None else CRITICAL_RISE_C
    level = "critical" if delta_c >= rise else "warning" if delta_c > tau_warning(ctx) else "normal"
    cause = root_cause(ctx.facility, (x, y), pipe_id)
    out: dict[str, Any] = {"pipe_id": pipe_id, "root_cause": None, "level": level, "valve_setpoint": None}
    if cause is None:
        out.update(condition="no valve or pump within 1 m of the peak: a blockage or damaged insulation",
                   recommended="maintenance" if level != "normal" else "monitor")
        return out
    out["root_cause"] = {"id": cause.equipment_id, "kind": cause.kind, "distance_m": rounded(cause.distance)}
    if cause.kind == "valve":
        out["valve_setpoint"] = next(v.setpoint for p in ctx.facility.pipes for v in p.valves if v.id == cause.equipment_id)
        out.update(condition=f"valve {cause.equipment_id} stuck or throttled",
                   recommended="valve_reset" if level != "normal" else "monitor")
    else:
        out.update(condition=f"{cause.kind} {cause.equipment_id} running hot",
                   recommended="maintenance" if level != "normal" else "monitor")
    return out


@tool("reasoning")
def reasoning_spill_hazard(ctx: ToolContext, x: float, y: float,
                           radius_m: Annotated[float, Range(0.5, 30.0)] = 8.0) -> dict[str, Any]:
    """Whether a fire at a point may involve chemicals (chemical storage, tanks, manifolds, chemical lines): the hazmat protocol, the safe standoff and the suppression agents that may be used.

    Args:
        x: facility x of the fire, metres.
        y: facility y of the fire, metres.
        radius_m: how far chemical sources count.

    Returns:
        hazmat, zone, sources [{id, kind, distance_m}], standoff_m, agents_allowed (null: any), emergency_services (call them now), reason.
    """
    f = ctx.facility
    here = f.zone_at(x, y)
    sources = [{"id": e.id, "kind": e.kind, "distance_m": rounded(d, 1)}
               for e in f.equipment if e.kind in CHEMICAL_KINDS and (d := footprint_distance(e, (x, y))) <= radius_m]
    sources += [{"id": p.id, "kind": "chemical_pipe", "distance_m": rounded(d, 1)}
                for p in f.pipes if p.medium == "chemical" and (d := project(p.points, (x, y))[0]) <= radius_m]
    in_store = here is not None and here.kind == "chemical_storage"
    hazmat = in_store or bool(sources)
    reason = ("in chemical storage" if in_store else f"{len(sources)} chemical source(s) within {radius_m:g} m"
              if sources else "no chemicals near")
    return {"hazmat": hazmat, "zone": here.id if here else None, "sources": sorted(sources, key=lambda s: s["distance_m"]),
            "standoff_m": HAZMAT_STANDOFF_M if hazmat else FIRE_STANDOFF_M,
            "agents_allowed": list(HAZMAT_AGENTS) if hazmat else None, "emergency_services": hazmat, "reason": reason}


@tool("reasoning")
def reasoning_time_to_critical(ctx: ToolContext, hot_spot: int,
                               limit_delta_c: Annotated[float, Range(1.0, 500.0)] | None = None) -> dict[str, Any]:
    """Time until a hot spot reaches its critical rise, t_critical = (T_limit - T_current) / (dT/dt), from its trend.

    Args:
        hot_spot: the hot spot's id, as perception_thermal_trend gives it.
        limit_delta_c: the critical dT over the reference, degC; null for the watch's (60 degC).

    Returns:
        hot_spot, delta_c, rate_c_per_min, limit_delta_c, seconds (null: not warming), urgency (critical_now, immediate under 5 min, urgent under 30 min, monitor).
    """
    watch = ctx.thermal_watch
    if watch is None:
        raise ToolError("this robot keeps no hot-spot trends (no thermal watch)")
    spot = watch.hot_spots.tracks.get(hot_spot)
    if spot is None:
        raise ToolError(f"no hot spot {hot_spot} (tracked: {sorted(watch.hot_spots.tracks)})")
    limit = watch.critical_rise_c if limit_delta_c is None else limit_delta_c
    seconds = spot.trend.time_to_critical(limit)
    urgency = ("critical_now" if seconds == 0 else "immediate" if seconds < 300
               else "urgent" if seconds < 1800 else "monitor")
    return {"hot_spot": hot_spot, "delta_c": rounded(spot.trend.temperature, 1),
            "rate_c_per_min": rounded(spot.trend.rate * 60.0), "limit_delta_c": limit,
            "seconds": rounded(seconds, 0) if math.isfinite(seconds) else None, "urgency": urgency}


@tool("reasoning")
def reasoning_intruder_threat(ctx: ToolContext, track_id: str) -> dict[str, Any]:
    """Apply the access rule to a tracked person: alert = restricted zone and not (known, authorised, role allowed, within the zone's hours).

    Args:
        track_id: a person track, as perception_person_detect names it.

    Returns:
        track_id, intruder, zone, reason, threat (high: unknown person, medium: known but not allowed, none), identified (false: judged as unknown until a frame is near enough), position.
    """
    p = ctx.percepts
    t = find_track(ctx, track_id, "person")
    match, _ = identity(p, t)
    decision = check_access(ctx.facility, t.position, p.hour, match)
    known = match is not None and match.person_id is not None
    threat = "none" if not decision.alert else "medium" if known else "high"
    return {"track_id": track_id, "intruder": decision.alert, "zone": decision.zone, "reason": decision.reason,
            "threat": threat, "identified": match is not None, "position": xy_list(t.position)}


REASONING_TOOLS = (reasoning_fire_severity, reasoning_thermal_hazard, reasoning_spill_hazard,
                   reasoning_time_to_critical, reasoning_intruder_threat)
