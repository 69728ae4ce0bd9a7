"""The run report: what `simulate_fleet.py --report` writes, recorded from the wire alone.

`RunRecorder` listens to a site like any third party would and summarises the run. In sync
mode every field is a function of the seed, so two runs give the same report; wall-clock
figures are printed, never reported. The schema is documented in docs/PROTOCOL.md.
"""

from __future__ import annotations

import threading
from collections import Counter
from typing import Any

import zenoh

from shared.codec import WireError, decode
from shared.keys import Keys
from shared.messages import Alert, CheckpointVisit, ClockTick, SimStatus

REPORT_SCHEMA = "safeguard.report/1"


def message_kind(keys: Keys, key: str) -> str:
    """The report's name for the topic a key belongs to, e.g. 'robot.state', 'sim.clock'."""
    rest = key[len(keys.prefix) + 1:].split("/")
    if rest[0] == "robot" and len(rest) >= 3:
        return "robot." + ".".join(rest[2:])
    if rest[0] == "sim" and len(rest) >= 2:
        return "sim." + rest[1]
    return rest[0]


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
        self.status: SimStatus | None = None
        self.first_stamp: float | None = None
        self.finished = threading.Event()
        self._sub = session.declare_subscriber(f"{keys.prefix}/**", self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        kind = message_kind(self._keys, key)
        with self._lock:
            if self.finished.is_set():
                return  # the run is over: later traffic is shutdown noise
            self.counts[kind] += 1
        if kind not in ("robot.checkpoint", "sim.status", "sim.clock", "alert"):
            return
        try:
            msg = decode(sample.payload.to_bytes())
        except WireError:
            with self._lock:
                self.bad_messages += 1
            return
        with self._lock:
            if isinstance(msg, CheckpointVisit):
                self.visits.append(msg)
            elif isinstance(msg, Alert):
                self.alerts.setdefault(msg.alert_id, msg)
            elif isinstance(msg, ClockTick) and self.first_stamp is None:
                self.first_stamp = msg.stamp
            elif isinstance(msg, SimStatus):
                self.status = msg
                if msg.finished:
                    self.finished.set()

    def report(self, run: dict[str, Any]) -> dict[str, Any]:
        """The report as a JSON-ready dict; `run` holds the run's settings (seed, robots ...)."""
        with self._lock:
            t0 = self.first_stamp or 0.0
            status = self.status
            robots = []
            for r in sorted(status.robots if status else [], key=lambda r: r.robot_id):
                visits = sorted((v for v in self.visits if v.robot_id == r.robot_id),
                                key=lambda v: v.stamp)
                robots.append({
                    "id": r.robot_id,
                    "checkpoints_visited": [
                        {"checkpoint": v.checkpoint_id, "time": round(v.stamp - t0, 3)} for v in visits],
                    "collisions": r.collisions,
                    "distance_m": round(r.distance, 3),
                    "final_pose": {"x": round(r.pose.x, 3), "y": round(r.pose.y, 3),
                                   "yaw": round(r.pose.yaw, 3)},
                })
            by_checkpoint: dict[str, list[float]] = {}
            for v in sorted(self.visits, key=lambda v: (v.stamp, v.robot_id)):
                by_checkpoint.setdefault(v.checkpoint_id, []).append(round(v.stamp - t0, 3))
            return {
                "schema": REPORT_SCHEMA,
                **run,
                "sim_time": round(status.stamp - t0, 3) if status else 0.0,
                "ticks": status.tick if status else 0,
                "finished": bool(status and status.finished),
                "robots": robots,
                "checkpoints": dict(sorted(by_checkpoint.items())),
                "collisions": sum(r["collisions"] for r in robots),
                "alerts": [{"id": a.alert_id, "robot": a.robot_id, "hazard": a.hazard, "time": round(a.stamp - t0, 3),
                            "severity": round(a.severity, 4), "stage": a.stage,
                            "position": [round(a.position[0], 2), round(a.position[1], 2)], "summary": a.summary}
                           for a in sorted(self.alerts.values(), key=lambda a: (a.stamp, a.alert_id))],
                "incidents": [],
                "messages": dict(sorted(self.counts.items())),
                "bad_messages": self.bad_messages,
            }

    def close(self) -> None:
        self._sub.undeclare()
