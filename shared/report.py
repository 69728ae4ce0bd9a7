"""The run report: what `simulate_fleet.py --report` writes, recorded from the wire alone.

`RunRecorder` listens to a site like any third party would and summarises the run: robots and
their patrols, alerts with their receipts, the goals the control center issued, and one record per incident with the robots'
responses (their ReAct trace steps, the time they spent walking, what they said), the people
they notified, their intruder sightings and the operators' acknowledgements; the plant's BMS
changes are listed beside them. In sync mode every field is a function of the seed, so two
runs give the same report, except the reasoners' own timings (`elapsed_ms` of each trace
step), which the agents measure on their clock and send on the wire; other wall-clock figures
are printed, never reported. The schema is documented in docs/PROTOCOL.md.
"""

from __future__ import annotations

import math
import threading
from collections import Counter
from collections.abc import Hashable
from dataclasses import dataclass
from typing import Any

import zenoh

from shared.codec import WireError, decode
from shared.keys import Keys
from shared.messages import (
    Alert,
    AlertAck,
    AlertReceipt,
    BmsState,
    CheckpointVisit,
    ClockTick,
    GoalTask,
    IncidentUpdate,
    IntruderSighting,
    Notification,
    RobotState,
    SimStatus,
    Speech,
    TraceStep,
)

REPORT_SCHEMA = "safeguard.report/3"
MOVING_SPEED = 0.05
"""m/s: a robot whose commanded speed (RobotState.twist) exceeds this is walking."""
TRACK_EVERY_S = 1.0
"""Seconds between the pose samples kept per robot while its walking state stays the same."""

DECODED: dict[str, tuple[type, ...]] = {
    "robot.checkpoint": (CheckpointVisit,), "robot.state": (RobotState,), "robot.trace": (TraceStep,),
    "robot.speech": (Speech,), "robot.intruder": (IntruderSighting,), "robot.goal": (GoalTask,),
    "sim.status": (SimStatus,),
    "sim.clock": (ClockTick,), "alert": (Alert, AlertReceipt, AlertAck), "incident": (IncidentUpdate,),
    "notify": (Notification,), "bms": (BmsState,),
}
"""The topics the recorder decodes, and the message types each may carry."""


def message_kind(keys: Keys, key: str) -> str:
    """The report's name for the topic a key belongs to, e.g. 'robot.state', 'sim.clock'."""
    rest = key[len(keys.prefix) + 1:].split("/")
    if rest[0] == "robot" and len(rest) >= 3:
        return "robot." + ".".join(rest[2:])
    if rest[0] == "sim" and len(rest) >= 2:
        return "sim." + rest[1]
    return rest[0]


@dataclass(frozen=True)
class _Pose:
    stamp: float
    x: float
    y: float
    moving: bool


def _bms_values(state: BmsState) -> dict[tuple[str, str, str], Any]:
    """Every actuator field of a BMS snapshot, keyed (kind, id, field)."""
    out: dict[tuple[str, str, str], Any] = {}
    for v in state.valves:
        out |= {("valve", v.valve_id, "setpoint"): round(v.setpoint, 3),
                ("valve", v.valve_id, "opening"): round(v.opening, 3),
                ("valve", v.valve_id, "responding"): v.responding}
    for s in state.suppression:
        out |= {("suppression", s.system_id, "online"): s.online,
                ("suppression", s.system_id, "discharged"): s.discharged}
    for c in state.circuits:
        out[("circuit", c.circuit_id, "energized")] = c.energized
    return out


class RunRecorder:
    """Subscribes to everything under the site and keeps the facts the report needs."""

    def __init__(self, session: zenoh.Session, keys: Keys) -> None:
        self._keys = keys
        self._lock = threading.Lock()
        self.counts: Counter[str] = Counter()
        self.bad_messages = 0
        self.visits: list[CheckpointVisit] = []
        self.alerts: dict[str, Alert] = {}
        """By alert id: a robot re-sends an alert until it is receipted."""
        self.receipts: dict[str, AlertReceipt] = {}
        """The first receipt of each alert."""
        self.acks: dict[str, AlertAck] = {}
        """The first acknowledgement of each alert."""
        self.goals: dict[str, GoalTask] = {}
        """By task id: the first copy of each goal (the control center re-sends it until taken)."""
        self.incidents: dict[str, IncidentUpdate] = {}
        """The latest update of each incident."""
        self.steps: dict[tuple[str, str, int], TraceStep] = {}
        """By (robot, response, step): the first copy of each trace step."""
        self.notifications: dict[tuple[str, str, str, float], Notification] = {}
        self.speech: list[Speech] = []
        self.sightings: dict[tuple[str, str], tuple[IntruderSighting, IntruderSighting]] = {}
        """By (robot, alert): the first and the latest sighting (their count in sighting_counts)."""
        self.sighting_counts: Counter[tuple[str, str]] = Counter()
        self.tracks: dict[str, list[_Pose]] = {}
        """Per robot: its pose when its walking state changes, and every TRACK_EVERY_S."""
        self.bms_changes: list[tuple[float, tuple[str, str, str], Any]] = []
        self._bms: dict[tuple[str, str, str], Any] | None = None
        self.status: SimStatus | None = None
        self.first_stamp: float | None = None
        self._last_tick = -1
        self.finished = threading.Event()
        self._sub = session.declare_subscriber(f"{keys.prefix}/**", self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        kind = message_kind(self._keys, key)
        with self._lock:
            if self.finished.is_set():
                return  # the run is over: later traffic is shutdown noise
            if kind != "sim.clock":  # ticks are counted once each (`_keep`): the simulator re-sends a slow tick
                self.counts[kind] += 1
        if kind not in DECODED:
            return
        try:
            msg = decode(sample.payload.to_bytes())
        except WireError:
            msg = None
        robot = self._keys.robot_of(key)
        if not isinstance(msg, DECODED[kind]) or (robot and getattr(msg, "robot_id", robot) != robot):
            with self._lock:
                self.bad_messages += 1
            return
        with self._lock:
            self._keep(msg)

    def _keep(self, msg: Any) -> None:
        if isinstance(msg, CheckpointVisit):
            self.visits.append(msg)
        elif isinstance(msg, Alert):
            self.alerts.setdefault(msg.alert_id, msg)
        elif isinstance(msg, AlertReceipt):
            self.receipts.setdefault(msg.alert_id, msg)
        elif isinstance(msg, AlertAck):
            self.acks.setdefault(msg.alert_id, msg)
        elif isinstance(msg, GoalTask):
            self.goals.setdefault(msg.task_id, msg)
        elif isinstance(msg, IncidentUpdate):
            last = self.incidents.get(msg.incident_id)
            if last is None or msg.stamp >= last.stamp:
                self.incidents[msg.incident_id] = msg
        elif isinstance(msg, TraceStep):
            self.steps.setdefault((msg.robot_id, msg.response_id, msg.step), msg)
        elif isinstance(msg, Notification):
            self.notifications.setdefault((msg.robot_id, msg.channel, msg.alert_id, msg.stamp), msg)
        elif isinstance(msg, Speech):
            self.speech.append(msg)
        elif isinstance(msg, IntruderSighting):
            self._keep_sighting(msg)
        elif isinstance(msg, RobotState):
            self._keep_pose(msg)
        elif isinstance(msg, BmsState):
            self._keep_bms(msg)
        elif isinstance(msg, ClockTick):
            if msg.tick > self._last_tick:
                self._last_tick = msg.tick
                self.counts["sim.clock"] += 1
            if self.first_stamp is None:
                self.first_stamp = msg.stamp
        elif isinstance(msg, SimStatus):
            self.status = msg
            if msg.finished:
                self.finished.set()

    def _keep_sighting(self, msg: IntruderSighting) -> None:
        key = (msg.robot_id, msg.alert_id)
        self.sighting_counts[key] += 1
        first, last = self.sightings.get(key, (msg, msg))
        self.sightings[key] = (first, msg if msg.stamp >= last.stamp else last)

    def _keep_pose(self, msg: RobotState) -> None:
        moving = math.hypot(msg.twist.vx, msg.twist.vy) > MOVING_SPEED
        track = self.tracks.setdefault(msg.robot_id, [])
        if track and msg.stamp < track[-1].stamp:
            return
        if not track or moving != track[-1].moving or msg.stamp - track[-1].stamp >= TRACK_EVERY_S:
            track.append(_Pose(msg.stamp, msg.pose.x, msg.pose.y, moving))

    def _keep_bms(self, msg: BmsState) -> None:
        values = _bms_values(msg)
        if self._bms is not None:
            self.bms_changes += [(msg.stamp, k, v) for k, v in values.items() if self._bms.get(k, v) != v]
        self._bms = values

    # ------------------------------------------------------------ the report

    def report(self, run: dict[str, Any]) -> dict[str, Any]:
        """The report as a JSON-ready dict; `run` holds the run's settings (seed, robots ...)."""
        with self._lock:
            t0 = self.first_stamp or 0.0
            status = self.status
            end = status.stamp if status else max((a.stamp for a in self.alerts.values()), default=t0)
            return {
                "schema": REPORT_SCHEMA,
                **run,
                "sim_time": round(status.stamp - t0, 3) if status else 0.0,
                "ticks": status.tick if status else 0,
                "finished": bool(status and status.finished),
                "robots": self._robots(t0),
                "checkpoints": self._checkpoints(t0),
                "collisions": sum(r.collisions for r in (status.robots if status else [])),
                "alerts": self._alerts(t0),
                "goals": self._goals(t0),
                "incidents": _Incidents(self, t0, end).build(),
                "bms": [{"time": round(s - t0, 3), "kind": k[0], "id": k[1], "field": k[2], "value": v}
                        for s, k, v in sorted(self.bms_changes, key=lambda c: (c[0], c[1]))],
                "messages": dict(sorted(self.counts.items())),
                "bad_messages": self.bad_messages,
            }

    def _robots(self, t0: float) -> list[dict[str, Any]]:
        robots = []
        for r in sorted(self.status.robots if self.status else [], key=lambda r: r.robot_id):
            visits = sorted((v for v in self.visits if v.robot_id == r.robot_id), key=lambda v: v.stamp)
            robots.append({
                "id": r.robot_id,
                "checkpoints_visited": [{"checkpoint": v.checkpoint_id, "time": round(v.stamp - t0, 3)}
                                        for v in visits],
                "collisions": r.collisions,
                "falls": r.falls,
                "resets": r.resets,
                "distance_m": round(r.distance, 3),
                "final_pose": {"x": round(r.pose.x, 3), "y": round(r.pose.y, 3), "yaw": round(r.pose.yaw, 3)},
            })
        return robots

    def _checkpoints(self, t0: float) -> dict[str, list[float]]:
        by_checkpoint: dict[str, list[float]] = {}
        for v in sorted(self.visits, key=lambda v: (v.stamp, v.robot_id)):
            by_checkpoint.setdefault(v.checkpoint_id, []).append(round(v.stamp - t0, 3))
        return dict(sorted(by_checkpoint.items()))

    def _alerts(self, t0: float) -> list[dict[str, Any]]:
        out = []
        for a in sorted(self.alerts.values(), key=lambda a: (a.stamp, a.alert_id)):
            receipt = self.receipts.get(a.alert_id)
            out.append({"id": a.alert_id, "robot": a.robot_id, "hazard": a.hazard, "time": round(a.stamp - t0, 3),
                        "severity": round(a.severity, 4), "stage": a.stage,
                        "position": [round(a.position[0], 2), round(a.position[1], 2)], "summary": a.summary,
                        "received": round(receipt.stamp - t0, 3) if receipt else None,
                        "incident": receipt.incident_id if receipt else None})
        return out

    def _goals(self, t0: float) -> list[dict[str, Any]]:
        return [{"robot": g.robot_id, "kind": g.kind, "time": round(g.stamp - t0, 3),
                 "point": [round(g.goal[0], 2), round(g.goal[1], 2)], "face": [round(g.face[0], 2), round(g.face[1], 2)],
                 "incident": g.incident_id or None, "until": round(g.until - t0, 3) if g.until > 0 else None,
                 "task": g.task_id}
                for g in sorted(self.goals.values(), key=lambda g: (g.stamp, g.robot_id, g.task_id))]

    def close(self) -> None:
        self._sub.undeclare()


class _Incidents:
    """Builds the report's incident records from what a RunRecorder kept (its lock held).

    An incident is the control center's (its receipts and IncidentUpdates say which alerts it
    holds); an alert it never filed, or a response, notification or sighting naming an alert
    nobody filed, makes an incident of its own with `id` null.
    """

    def __init__(self, rec: RunRecorder, t0: float, end: float) -> None:
        self.rec, self.t0, self.end = rec, t0, end
        self.of_alert: dict[str, Hashable] = {}
        for inc in rec.incidents.values():
            for aid in inc.alert_ids:
                self.of_alert.setdefault(aid, inc.incident_id)
        for aid, receipt in rec.receipts.items():
            self.of_alert[aid] = receipt.incident_id
        self.groups: dict[Hashable, dict[str, Any]] = {}
        self.windows: list[tuple[str, float, float, dict[str, Any]]] = []
        """(robot, first step, done step or inf, record) of every response, for the speech."""

    def _t(self, stamp: float) -> float:
        return round(stamp - self.t0, 3)

    def _group(self, alert_id: str) -> dict[str, Any]:
        key = self.of_alert.get(alert_id, ("alert", alert_id))
        if key not in self.groups:
            inc = self.rec.incidents.get(key) if isinstance(key, str) else None
            self.groups[key] = {"id": key if isinstance(key, str) else None, "update": inc, "alerts": [],
                                "responses": [], "notifications": [], "sightings": []}
        return self.groups[key]

    def build(self) -> list[dict[str, Any]]:
        rec = self.rec
        for a in sorted(rec.alerts.values(), key=lambda a: (a.stamp, a.alert_id)):
            self._group(a.alert_id)["alerts"].append(a)
        for (robot, rid), steps in sorted(self._responses().items()):
            record = self._response(robot, rid, steps)
            self._group(rid)["responses"].append(record)
            done = [s.stamp for s in steps if s.done]
            self.windows.append((robot, steps[0].stamp, min(done) if done else math.inf, record))
        for n in sorted(rec.notifications.values(), key=lambda n: (n.stamp, n.robot_id, n.channel)):
            self._group(n.alert_id)["notifications"].append(
                {"channel": n.channel, "robot": n.robot_id, "alert": n.alert_id, "time": self._t(n.stamp),
                 "text": n.text})
        for (robot, aid), (first, last) in sorted(rec.sightings.items()):
            self._group(aid)["sightings"].append(
                {"robot": robot, "alert": aid, "zone": last.zone, "count": rec.sighting_counts[(robot, aid)],
                 "first": self._t(first.stamp), "last": self._t(last.stamp),
                 "position": [round(last.position[0], 2), round(last.position[1], 2)]})
        self._attach_speech()
        records = [self._record(g) for g in self.groups.values()]
        return sorted(records, key=lambda r: (math.inf if r["opened"] is None else r["opened"], r["id"] or "",
                                              r["alerts"]))

    def _responses(self) -> dict[tuple[str, str], list[TraceStep]]:
        out: dict[tuple[str, str], list[TraceStep]] = {}
        for (robot, rid, _), step in self.rec.steps.items():
            out.setdefault((robot, rid), []).append(step)
        return {k: sorted(v, key=lambda s: s.step) for k, v in out.items()}

    def _response(self, robot: str, rid: str, steps: list[TraceStep]) -> dict[str, Any]:
        started = steps[0].stamp
        done = [s.stamp for s in steps if s.done]
        ended = min(done) if done else None
        return {"id": rid, "robot": robot, "reasoners": sorted({s.reasoner for s in steps}),
                "started": self._t(started), "ended": None if ended is None else self._t(ended),
                "steps": [{"step": s.step, "time": self._t(s.stamp), "tool": s.tool,
                           "elapsed_ms": round(s.elapsed_ms, 3)} for s in steps],
                "reasoning_ms": round(sum(s.elapsed_ms for s in steps), 3),
                "navigation_s": round(self._walking(robot, started, self.end if ended is None else ended), 3),
                "speech": []}

    def _walking(self, robot: str, start: float, stop: float) -> float:
        """Seconds the robot walked between `start` and `stop` (its kept poses, step-wise)."""
        track = self.rec.tracks.get(robot, [])
        total = 0.0
        for here, nxt in zip(track, [*track[1:], None]):
            if not here.moving:
                continue
            a, b = max(here.stamp, start), min(nxt.stamp if nxt else self.end, stop)
            total += max(0.0, b - a)
        return total

    def _pose_at(self, robot: str, stamp: float) -> list[float] | None:
        track = self.rec.tracks.get(robot, [])
        before = [p for p in track if p.stamp <= stamp] or track[:1]
        return [round(before[-1].x, 2), round(before[-1].y, 2)] if before else None

    def _attach_speech(self) -> None:
        """Each utterance goes to the speaker's latest response open at the time; others are dropped."""
        for s in sorted(self.rec.speech, key=lambda s: (s.stamp, s.robot_id)):
            open_now = [(start, record) for robot, start, stop, record in self.windows
                        if robot == s.robot_id and start <= s.stamp <= stop]
            if open_now:
                max(open_now, key=lambda w: w[0])[1]["speech"].append(
                    {"time": self._t(s.stamp), "text": s.text, "position": self._pose_at(s.robot_id, s.stamp)})

    def _record(self, g: dict[str, Any]) -> dict[str, Any]:
        alerts: list[Alert] = g["alerts"]
        inc: IncidentUpdate | None = g["update"]
        receipts = [self.rec.receipts[a.alert_id].stamp for a in alerts if a.alert_id in self.rec.receipts]
        acks = sorted((self.rec.acks[a.alert_id] for a in alerts if a.alert_id in self.rec.acks),
                      key=lambda k: k.stamp)
        starts = [a.stamp for a in alerts] + [self.t0 + r["started"] for r in g["responses"]]
        first = alerts[0] if alerts else None
        position = inc.position if inc else first.position if first else None
        return {
            "id": g["id"],
            "hazard": inc.hazard if inc else first.hazard if first else None,
            "status": inc.status if inc else None,
            "position": None if position is None else [round(position[0], 2), round(position[1], 2)],
            "severity": round(inc.severity if inc else max((a.severity for a in alerts), default=0.0), 4),
            "alerts": [a.alert_id for a in alerts],
            "robots": sorted({a.robot_id for a in alerts}),
            "opened": self._t(min(starts)) if starts else None,
            "received": self._t(min(receipts)) if receipts else None,
            "acknowledged": ({"time": self._t(acks[0].stamp), "operator": acks[0].operator, "note": acks[0].note}
                             if acks else None),
            "responses": g["responses"],
            "notifications": g["notifications"],
            "sightings": g["sightings"],
        }
