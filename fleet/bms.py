"""The plant's building-management system (BMS): valves, fire suppression and power circuits.

`Actuators` is the BMS's view of the plant's actuators and their faults; it acts on the
simulated hazards. `Bms.handle(payload)` answers one request: it decodes it, authenticates
the sender (`shared.signing`), answers a repeated request id with its first reply, acts and
appends the outcome to the audit log. `BmsNode` puts it on the wire: a queryable on
`bms/request` and `BmsState` on `bms/state`. docs/PROTOCOL.md ("The building-management
system") is the contract.

Requests are answered at once, from Zenoh's threads, under the simulator's plant lock, and act
at the fleet time of the current tick: under --sync an agent may wait for the reply inside its
tick, and the action shapes the plant from the next tick on, whatever the wall-clock timing.
"""

from __future__ import annotations

import json
import logging
import math
import os
import time
from collections.abc import Callable, Mapping
from contextlib import AbstractContextManager
from pathlib import Path
from typing import Any, TextIO

import msgpack
import zenoh

from fleet.hazards.manager import Hazards
from fleet.scenarios import ActuatorFaults
from shared.codec import MAX_MESSAGE_BYTES, WireError, decode, encode
from shared.keys import Keys
from shared.messages import (
    ID_PATTERN,
    BmsReply,
    BmsRequest,
    BmsState,
    CircuitState,
    SuppressionState,
    ValveState,
)
from shared.signing import canonical, verify
from shared.transport import declare_publisher

log = logging.getLogger("fleet.bms")

DEFAULT_MAX_SKEW_S = 30.0
INVALID_ID = "invalid"
"""request_id of the reply to a payload whose own id is unreadable."""
MAX_ERROR = 256
"""BmsReply.error's limit."""


def default_audit_path() -> Path:
    """~/.cache/safeguard/fleet/bms_audit.jsonl."""
    return Path.home() / ".cache" / "safeguard" / "fleet" / "bms_audit.jsonl"


class Actuators:
    """Valves, suppression systems and circuits as the BMS commands them.

    Args:
        hazards: the simulated plant they act on.
        faults: actuators failed from the start (more with `set_fault`).
    """

    def __init__(self, hazards: Hazards, faults: ActuatorFaults | None = None) -> None:
        self.hazards = hazards
        facility = hazards.facility
        self._valves = [v.id for p in facility.pipes for v in p.valves]
        self._systems = {s.id: s.zone for s in facility.suppression}
        self._circuits = [c.id for c in facility.circuits]
        self._zones = {z.id for z in facility.zones}
        self.offline: set[str] = set()
        self.unresponsive: set[str] = set()
        self.discharged: set[str] = set()
        faults = faults or ActuatorFaults()
        for actuator in (*faults.suppression_offline, *faults.valves_unresponsive):
            self.set_fault(actuator)

    def set_fault(self, actuator_id: str) -> None:
        """Fail a suppression system (offline) or a valve (not responding); ValueError otherwise."""
        if actuator_id in self._systems:
            self.offline.add(actuator_id)
        elif actuator_id in self._valves:
            self.unresponsive.add(actuator_id)
        else:
            raise ValueError(f"{actuator_id!r} is neither a suppression system nor a valve of "
                             f"{self.hazards.facility.name}")

    def act(self, action: str, target: str, value: float) -> str:
        """Carry out one action now; "" when done, else why not, for the requester to read."""
        if action == "status":
            return ""
        if action in ("valve_setpoint", "valve_reset"):
            return self._valve(action, target, value)
        if action == "suppress":
            return self._suppress(target)
        return self._circuit(action, target)

    def _valve(self, action: str, valve_id: str, value: float) -> str:
        if valve_id not in self._valves:
            return f"unknown valve {valve_id!r}"
        if valve_id in self.unresponsive:
            return f"valve {valve_id} not responding"
        pipes = self.hazards.pipes
        if action == "valve_setpoint":
            pipes.set_setpoint(valve_id, value)
        else:
            pipes.reset_valve(valve_id, self.hazards.t)  # a healthy valve: nothing to reset
        return ""

    def _suppress(self, system_id: str) -> str:
        if system_id not in self._systems:
            if system_id in self._zones:
                covering = sorted(s for s, z in self._systems.items() if z == system_id)
                return (f"{system_id} is a zone, not a suppression system; it is covered by "
                        f"{', '.join(covering)}" if covering else f"zone {system_id} has no suppression system")
            return f"unknown suppression system {system_id!r}"
        if system_id in self.offline:
            return f"suppression system {system_id} offline"
        hit = self.hazards.suppress(self._systems[system_id])
        self.discharged.add(system_id)
        log.info("%s discharged over %s at t=%.2f: fires %s", system_id, self._systems[system_id],
                 self.hazards.t, ", ".join(hit) or "none")
        return ""

    def _circuit(self, action: str, circuit_id: str) -> str:
        if circuit_id not in self._circuits:
            return f"unknown circuit {circuit_id!r}"
        if action == "isolate_power":
            self.hazards.isolate(circuit_id)
            return ""
        burning = self.hazards.fires_fed_by(circuit_id)
        if burning:
            return f"circuit {circuit_id} feeds a fire still burning ({', '.join(burning)}): power stays off"
        self.hazards.restore(circuit_id)
        return ""

    def state(self, stamp: float) -> BmsState:
        """Every actuator's state now, stamped `stamp`."""
        pipes, t = self.hazards.pipes, self.hazards.t
        return BmsState(
            stamp=stamp,
            valves=[ValveState(valve_id=v, setpoint=pipes.setpoints[v], opening=pipes.valve_opening(v, t),
                               responding=v not in self.unresponsive) for v in self._valves],
            suppression=[SuppressionState(system_id=s, zone=z, online=s not in self.offline,
                                          discharged=s in self.discharged) for s, z in self._systems.items()],
            circuits=[CircuitState(circuit_id=c, energized=c not in self.hazards.isolated)
                      for c in self._circuits])


class AuditLog:
    """Append-only JSONL record of every request; each line is on disk before the reply goes out.

    The file (and its folder) is created with the first request, so a run nobody asks the BMS
    anything leaves none behind.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._file: TextIO | None = None

    def record(self, entry: Mapping[str, Any]) -> None:
        """Append one entry and fsync it; the logger gets it too."""
        line = json.dumps(entry, sort_keys=True)
        (log.info if entry["ok"] else log.warning)("BMS request %s", line)
        try:
            if self._file is None:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                self._file = open(self.path, "a", encoding="utf-8")  # noqa: SIM115 - held until close
            self._file.write(line + "\n")
            self._file.flush()
            os.fsync(self._file.fileno())
        except OSError as exc:  # the action stands; the logger above still has the entry
            log.error("audit log %s not written: %s", self.path, exc)

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


class Bms:
    """Authenticates, deduplicates, carries out and audits BMS requests.

    Args:
        actuators: what requests act on.
        clock: the BMS clock, fleet time of the current tick.
        lock: held while a request is handled (the simulator's plant lock).
        keys: sender id -> key; None when no key file was given: only `status` is answered.
        audit: where every request is recorded.
        max_skew_s: how far a request's stamp may lie from the clock, either way.
    """

    def __init__(self, actuators: Actuators, clock: Callable[[], float], lock: AbstractContextManager[Any],
                 keys: Mapping[str, bytes] | None, audit: AuditLog,
                 max_skew_s: float = DEFAULT_MAX_SKEW_S) -> None:
        if not (math.isfinite(max_skew_s) and max_skew_s > 0):
            raise ValueError(f"max_skew_s must be positive, got {max_skew_s}")
        self.actuators, self.clock, self.lock = actuators, clock, lock
        self.keys = dict(keys) if keys is not None else None
        self.audit, self.max_skew_s = audit, max_skew_s
        self._answered: dict[tuple[str, str], tuple[bytes, float, BmsReply]] = {}
        """(sender, request_id) -> (canonical encoding, stamp, first reply) of authenticated requests."""

    def state(self) -> BmsState:
        """Every actuator's state now."""
        with self.lock:
            return self.actuators.state(self.clock())

    def close(self) -> None:
        """Close the audit log."""
        self.audit.close()

    def handle(self, payload: bytes) -> BmsReply:
        """The reply to one request payload; never raises for anything the payload holds."""
        with self.lock:
            now = self.clock()
            try:
                request = decode(payload, BmsRequest)
            except WireError as exc:
                reply = self._reply(_readable_id(payload), now, f"malformed request: {exc}")
                self.audit.record(_entry(now, None, reply, authenticated=False, repeat=False))
                return reply
            authenticated = self.keys is not None and request.sender in self.keys and verify(
                request, self.keys[request.sender])
            reply, repeat = self._answer(request, now, authenticated)
            self.audit.record(_entry(now, request, reply, authenticated=authenticated, repeat=repeat))
            return reply

    def _answer(self, request: BmsRequest, now: float, authenticated: bool) -> tuple[BmsReply, bool]:
        """(reply, whether it repeats an earlier one) for a well-formed request."""
        if request.action == "status":
            return self._reply(request.request_id, now), False
        if self.keys is None:
            return self._reply(request.request_id, now, "actuation disabled: the BMS has no key file"), False
        self._forget(now)
        if request.sender not in self.keys:
            return self._reply(request.request_id, now, f"unknown sender {request.sender}"), False
        if not authenticated:
            return self._reply(request.request_id, now, f"bad signature for sender {request.sender}"), False
        skew = request.stamp - now
        if abs(skew) > self.max_skew_s:
            return self._reply(request.request_id, now,
                               f"stale request: stamp {request.stamp:.3f} is {skew:+.1f} s from the BMS "
                               f"clock {now:.3f} (at most {self.max_skew_s:g} s)"), False
        key = (request.sender, request.request_id)
        content = canonical(request)  # authenticated, so the signature follows from it
        if key in self._answered:
            first_content, _, first = self._answered[key]
            if first_content == content:
                return first, True
            return self._reply(request.request_id, now,
                               f"request_id {request.request_id} already used for another request"), False
        reply = self._reply(request.request_id, now,
                            self.actuators.act(request.action, request.target, request.value))
        self._answered[key] = (content, request.stamp, reply)
        return reply, False

    def _forget(self, now: float) -> None:
        """Drop remembered requests stamped outside the window: a repeat of one is stale."""
        old = [k for k, (_, stamp, _) in self._answered.items() if now - stamp > self.max_skew_s]
        for k in old:
            del self._answered[k]

    def _reply(self, request_id: str, now: float, error: str = "") -> BmsReply:
        if len(error) > MAX_ERROR:
            error = error[:MAX_ERROR - 3] + "..."
        return BmsReply(request_id=request_id, ok=not error, error=error, stamp=now,
                        state=self.actuators.state(now))


def _readable_id(payload: bytes) -> str:
    """The request_id a malformed payload carries, if it is a valid id; else INVALID_ID."""
    if len(payload) > MAX_MESSAGE_BYTES:
        return INVALID_ID
    try:
        rid = msgpack.unpackb(payload, raw=False)["d"]["request_id"]
    except Exception:  # msgpack raises many unrelated types on garbage, as does indexing it
        return INVALID_ID
    return rid if isinstance(rid, str) and ID_PATTERN.match(rid) else INVALID_ID


def _entry(now: float, request: BmsRequest | None, reply: BmsReply, *, authenticated: bool,
           repeat: bool) -> dict[str, Any]:
    """One audit log line (PROTOCOL.md, "The audit log")."""
    return {
        "wall_time": time.time(), "fleet_time": now, "request_id": reply.request_id,
        "sender": request.sender if request else "", "action": request.action if request else "",
        "target": request.target if request else "", "value": request.value if request else 0.0,
        "stamp": request.stamp if request else 0.0, "authenticated": authenticated, "repeat": repeat,
        "ok": reply.ok, "error": reply.error,
    }


class BmsNode:
    """The BMS on the wire: the request queryable and the state publisher."""

    def __init__(self, bms: Bms, session: zenoh.Session, keys: Keys) -> None:
        self.bms = bms
        self._key = keys.bms_request
        self._queryable = session.declare_queryable(keys.bms_request, self._on_query)
        self._state = declare_publisher(session, keys.bms_state)

    def _on_query(self, query: zenoh.Query) -> None:
        payload = query.payload.to_bytes() if query.payload is not None else b""
        reply = self.bms.handle(payload)
        try:
            query.reply(self._key, encode(reply))
        except zenoh.ZError as exc:  # the requester gave up; the action and its audit entry stand
            log.warning("reply to %s not sent: %s", reply.request_id, exc)

    def publish_state(self) -> None:
        """Publish every actuator's state now on bms/state."""
        self._state.put(encode(self.bms.state()))

    def close(self) -> None:
        """Undeclare the queryable and the publisher, and close the BMS's audit log."""
        self._queryable.undeclare()
        self._state.undeclare()
        self.bms.close()
