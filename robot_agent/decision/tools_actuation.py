"""The six actuation tools: the legs, the plant's BMS (suppression, valves, power), alerts and
the loudspeaker. A BMS refusal ("suppression sup_a offline", "valve v1 not responding") comes
back as the tool's error, for the reasoner to find another way."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from robot_agent.decision.context import XY, ToolContext
from robot_agent.decision.tools import MaxLen, Range, ToolError, by_id, rounded, tool, xy_list
from robot_agent.decision.tools_knowledge import outside_by
from robot_agent.decision.tools_perception import find_track
from shared.facility import Facility, Zone
from shared.g1 import G1_PATROL_SPEED
from shared.messages import NOTIFY_CHANNELS, BmsReply, BmsState

ALERT_TARGETS = ("control_center", "perimeter", *NOTIFY_CHANNELS)
MAX_SAY = 512
PERIMETER_REACH_M = 10.0
"""A person outside every zone is fenced in the nearest zone this close to them."""


def _request(ctx: ToolContext, action: str, target: str, value: float = 0.0) -> BmsReply:
    reply = ctx.bms.request(action, target, value)
    if not reply.ok:
        raise ToolError(f"the BMS refused {action} {target}: {reply.error or 'no reason given'}")
    return reply


def _state(ctx: ToolContext) -> BmsState:
    """The BMS's latest published state, else asked for."""
    state = ctx.bms.state()
    return state if state is not None else _request(ctx, "status", "").state


@tool("actuation")
def actuation_locomotion(ctx: ToolContext, action: Literal["go_to", "face", "hold", "status"],
                         x: float | None = None, y: float | None = None,
                         face_x: float | None = None, face_y: float | None = None) -> dict[str, Any]:
    """Drive the robot's legs: walk to a floor point (D* Lite route, MPPI steps) and then face a point, turn on the spot, stand still, or report progress.

    Args:
        action: go_to (x, y, optionally face_x, face_y), face (x, y), hold, or status.
        x: facility x of the goal (inside the facility) or of the point to face (anywhere: a bearing), metres.
        y: facility y of the goal (inside the facility) or of the point to face (anywhere: a bearing), metres.
        face_x: for go_to: facility x of the point to face on arrival.
        face_y: for go_to: facility y of the point to face on arrival.

    Returns:
        for go_to: goal, route_m, eta_s; for face and hold: done; for status: robot [x, y, yaw], goal, remaining_m, arrived, blocked (no route to the goal now).
    """
    if action in ("go_to", "face") and (x is None or y is None):
        raise ToolError(f"{action} needs x and y")
    if action == "go_to":
        xmin, ymin, xmax, ymax = ctx.facility.bounds
        if not (xmin <= x <= xmax and ymin <= y <= ymax):  # a point to face may lie beyond a wall: it is a bearing
            raise ToolError(f"({x:.1f}, {y:.1f}) lies outside the facility")
        if (face_x is None) != (face_y is None):
            raise ToolError("give both face_x and face_y, or neither")
        face = None if face_x is None or face_y is None else (face_x, face_y)
        route = ctx.mobility.go_to((x, y), face)
        if route is None:
            raise ToolError(f"no route to ({x:.1f}, {y:.1f}) now: the way is blocked or the point is not free floor; "
                            "choose another point")
        return {"goal": xy_list((x, y)), "route_m": rounded(route, 1), "eta_s": rounded(route / G1_PATROL_SPEED, 0)}
    if action == "face":
        ctx.mobility.face((x, y))
        return {"done": True}
    if action == "hold":
        ctx.mobility.hold()
        return {"done": True}
    s = ctx.mobility.status()
    return {"robot": xy_list(ctx.percepts.pose), "goal": None if s.goal is None else xy_list(s.goal),
            "remaining_m": rounded(s.remaining_m, 1), "arrived": s.arrived, "blocked": s.blocked}


@tool("actuation")
def actuation_fire_suppression(ctx: ToolContext, system_id: str,
                               action: Literal["status", "discharge"] = "status") -> dict[str, Any]:
    """A fire suppression system through the BMS: check it is ready (status) or discharge it over its zone.

    Args:
        system_id: the suppression system (knowledge_facility_map lists those covering a zone).
        action: status, or discharge.

    Returns:
        system_id, zone, agent, online, discharged, robots_in_zone (other robots inside the zone now, by their latest states: a discharge floods them too).
    """
    system = by_id(ctx.facility.suppression, system_id, "suppression system")
    state = _request(ctx, "suppress", system_id).state if action == "discharge" else _state(ctx)
    s = next((s for s in state.suppression if s.system_id == system_id), None)
    if s is None:
        raise ToolError(f"the BMS does not report suppression system {system_id}")
    zone = next((z for z in ctx.facility.zones if z.id == system.zone), None)
    inside = sorted(r for r, xy in ctx.percepts.fleet.items() if zone is not None and zone.contains(*xy))
    return {"system_id": system_id, "zone": system.zone, "agent": system.agent, "online": s.online,
            "discharged": s.discharged, "robots_in_zone": inside}


@tool("actuation")
def actuation_remote_valve(ctx: ToolContext, valve_id: str, action: Literal["status", "reset", "setpoint"] = "status",
                           value: Annotated[float, Range(0.0, 1.0)] = 0.0) -> dict[str, Any]:
    """A pipe valve through the BMS: read it, reset it (back to its setpoint after a stick), or command a new setpoint.

    Args:
        valve_id: the valve.
        action: status, reset, or setpoint.
        value: for setpoint: the opening to hold, 0 (closed) to 1 (open).

    Returns:
        valve_id, setpoint, opening (measured; below the setpoint while stuck), responding.
    """
    by_id([v for p in ctx.facility.pipes for v in p.valves], valve_id, "valve")
    if action == "status":
        state = _state(ctx)
    else:
        state = _request(ctx, "valve_reset" if action == "reset" else "valve_setpoint", valve_id, value).state
    v = next((v for v in state.valves if v.valve_id == valve_id), None)
    if v is None:
        raise ToolError(f"the BMS does not report valve {valve_id}")
    return {"valve_id": valve_id, "setpoint": rounded(v.setpoint), "opening": rounded(v.opening),
            "responding": v.responding}


@tool("actuation")
def actuation_power_isolation(ctx: ToolContext, circuit_id: str,
                              action: Literal["isolate", "restore", "status"] = "isolate") -> dict[str, Any]:
    """A power circuit through the BMS: isolate it (cut the power to its equipment), restore it, or read it.

    Args:
        circuit_id: the circuit (knowledge_facility_map names the circuits feeding equipment).
        action: isolate, restore, or status.

    Returns:
        circuit_id, energized, equipment (fed by it).
    """
    circuit = by_id(ctx.facility.circuits, circuit_id, "circuit")
    if action == "status":
        state = _state(ctx)
    else:
        state = _request(ctx, "isolate_power" if action == "isolate" else "restore_power", circuit_id).state
    c = next((c for c in state.circuits if c.circuit_id == circuit_id), None)
    if c is None:
        raise ToolError(f"the BMS does not report circuit {circuit_id}")
    return {"circuit_id": circuit_id, "energized": c.energized, "equipment": list(circuit.equipment)}


@tool("actuation")
def actuation_alert(ctx: ToolContext, to: Literal[ALERT_TARGETS], text: Annotated[str, MaxLen(MAX_SAY)],
                    track_id: str = "", stage: Annotated[int, Range(0, 4)] | None = None,
                    hazard: Literal["fire", "smoke"] | None = None, x: float | None = None,
                    y: float | None = None) -> dict[str, Any]:
    """Tell people about this response: an updated alert to the control center, a perimeter request for a tracked intruder (the control center sends other robots), or a call to security, emergency services, operators or maintenance.

    Args:
        to: control_center, perimeter, security, emergency_services, operators or maintenance.
        text: what to tell them, one or two sentences.
        track_id: for perimeter: the intruder's person track.
        stage: for control_center: the fire stage now (1-4); null keeps the one alerted.
        hazard: for control_center, a fire or smoke response only: what it turned out to be (the flame of an alerted smoke); null keeps the one alerted.
        x: for control_center: where the hazard turned out to be, facility x in metres (give y too); null keeps the alerted place. For perimeter: where the intruder was last seen, used when their track is gone (out of sight).
        y: for control_center and perimeter: facility y in metres.

    Returns:
        to, and alert_id, hazard and position (as alerted) for control_center, zone and position for perimeter, channel for the others.
    """
    inc = ctx.incident
    if inc is None:
        raise ToolError("no response is open to alert about")
    if not text.strip():
        raise ToolError("say something: text is empty")
    if to == "control_center":
        if (x is None) != (y is None):
            raise ToolError("give both x and y, or neither")
        if hazard is not None and inc.hazard not in ("fire", "smoke"):
            raise ToolError(f"a {inc.hazard} response cannot alert a {hazard}")
        position = inc.position if x is None or y is None else (x, y, inc.position[2])
        alert_id = ctx.comms.alert(hazard or inc.hazard, position, inc.severity,
                                   inc.stage if stage is None else stage, text)
        return {"to": to, "alert_id": alert_id, "hazard": hazard or inc.hazard, "position": xy_list(position)}
    if to == "perimeter":
        try:
            t = find_track(ctx, track_id, "person")
            where, velocity = t.position, t.velocity
        except ToolError:
            if x is None or y is None:
                raise
            where, velocity = (x, y), (0.0, 0.0)  # out of sight: fence them in where they were last seen
        zone = perimeter_zone(ctx.facility, where)
        if zone is None:
            raise ToolError(f"person {track_id} stands in no zone: a perimeter is set up around a zone")
        ctx.comms.report_intruder(inc.response_id, zone.id, where, velocity)
        return {"to": to, "zone": zone.id, "position": xy_list(where)}
    ctx.comms.notify(to, inc.response_id, text)
    return {"to": to, "channel": to}


def perimeter_zone(facility: Facility, xy: XY) -> Zone | None:
    """The zone to fence a person in: the one they stand in, else the nearest within
    PERIMETER_REACH_M (corridors and doorways between zones belong to none, and a track placed
    on a zone's edge may fall just outside it)."""
    zone = facility.zone_at(*xy)
    if zone is not None:
        return zone
    near = min(((outside_by(z, xy), z) for z in facility.zones), key=lambda d: d[0], default=None)
    return near[1] if near is not None and near[0] <= PERIMETER_REACH_M else None


@tool("actuation")
def actuation_speaker(ctx: ToolContext, text: Annotated[str, MaxLen(MAX_SAY)]) -> dict[str, Any]:
    """Say something through the robot's loudspeaker: a verbal challenge or a warning to people near.

    Args:
        text: the words, one or two sentences.

    Returns:
        said (the text).
    """
    if not text.strip():
        raise ToolError("say something: text is empty")
    ctx.comms.speak(text)
    return {"said": text}


ACTUATION_TOOLS = (actuation_locomotion, actuation_fire_suppression, actuation_remote_valve,
                   actuation_power_isolation, actuation_alert, actuation_speaker)
