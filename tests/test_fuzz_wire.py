"""Hostile input: hypothesis-generated garbage thrown at every key the fleet subscribes to.

The end-to-end test starts the whole fleet in real time, throws a bounded storm of bad
payloads (random bytes, truncated messages, wrong types, NaN/inf, negative stamps, bad ids,
unknown types, wrong schema versions, messages meant for another key, multi-megabyte payloads
and msgpack bombs) from a zenoh client of its own, and then checks that no process died, that
the robots still report and patrol, that the bad messages were logged as dropped, and that
SIGTERM still stops everything cleanly. The unit tests pin the codec's side of the contract:
`decode` raises `WireError` and nothing else, and its error text stays short.
"""

from __future__ import annotations

import json
import math
import os
import random
import re
import signal
import subprocess
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import msgpack
import pytest
import zenoh
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from control_center.alerts import ack_key, resolve_key
from control_center.registry import FleetRegistry
from shared.codec import SCHEMA_VERSION, WireError, decode, encode
from shared.keys import Keys
from shared.messages import (
    Alert,
    AlertAck,
    AlertReceipt,
    BmsReply,
    BmsRequest,
    BmsState,
    CameraIntrinsics,
    CheckpointVisit,
    ClockTick,
    GoalTask,
    IntruderSighting,
    LidarScan,
    Notification,
    Odometry,
    PatrolTask,
    Pose2D,
    RgbdFrame,
    RobotPath,
    RobotPose,
    RobotState,
    ThermalFrame,
    TickDone,
    TraceStep,
    Twist2D,
    VelocityCommand,
)
from shared.transport import TransportConfig, open_session
from tests.support.procs import REPO, endpoint, free_port

ROBOTS = ("g1_0", "g1_1")
STORM_S = 15.0
"""Bound on the storm's length; the count bound is MAX_MESSAGES."""
MAX_MESSAGES = 2500
MAX_BIG = 16
"""Multi-megabyte payloads thrown at most (each one crosses the router to every subscriber)."""
KEYS = Keys("default")


# ------------------------------------------------------------------ sample messages

def _samples(rid: str) -> dict[type, object]:
    """One valid message of every type a subscriber takes, for robot `rid`."""
    pose, twist = Pose2D(x=1.0, y=2.0, yaw=0.5), Twist2D(vx=0.3, vy=0.0, wz=0.1)
    visit = CheckpointVisit(robot_id=rid, checkpoint_id="cp_1", stamp=5.0)
    return {
        RobotState: RobotState(robot_id=rid, stamp=5.0, pose=pose, twist=twist, mode="patrol",
                               task_id="t1", goal_checkpoint="cp_1", visited=[visit]),
        RobotPose: RobotPose(robot_id=rid, stamp=5.0, pose=pose),
        RobotPath: RobotPath(robot_id=rid, stamp=5.0, points=[(1.0, 2.0), (3.0, 4.0)]),
        Odometry: Odometry(robot_id=rid, stamp=5.0, pose=pose, twist=twist),
        RgbdFrame: RgbdFrame(robot_id=rid, stamp=5.0,
                             intrinsics=CameraIntrinsics(width=4, height=3, fx=2.0, fy=2.0, cx=2.0, cy=1.5),
                             camera_position=(0.0, 0.0, 1.2),
                             camera_rotation=(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
                             rgb_jpeg=b"\xff\xd8garbage", depth_png=b"\x89PNGgarbage"),
        VelocityCommand: VelocityCommand(robot_id=rid, stamp=5.0, twist=twist),
        CheckpointVisit: visit,
        **{cls: make(rid) for cls, make in _MINIMAL.items()},
    }


_MINIMAL = {
    PatrolTask: lambda rid: PatrolTask(robot_id=rid, task_id="t1", checkpoints=["cp_1"], stamp=5.0),
    ClockTick: lambda rid: ClockTick(tick=3, stamp=5.0),
    TickDone: lambda rid: TickDone(participant=rid, tick=3),
    Alert: lambda rid: Alert(alert_id=f"{rid}-1", robot_id=rid, stamp=5.0, hazard="fire",
                             severity=0.9, position=(1.0, 1.0, 0.0), summary="x"),
    AlertReceipt: lambda rid: AlertReceipt(alert_id=f"{rid}-1", incident_id="inc-00001", stamp=5.0),
    AlertAck: lambda rid: AlertAck(alert_id=f"{rid}-1", incident_id="inc-00001", stamp=5.0,
                                   operator="op"),
    ThermalFrame: lambda rid: ThermalFrame(robot_id=rid, stamp=5.0, intrinsics=CameraIntrinsics(
        width=4, height=3, fx=2.0, fy=2.0, cx=2.0, cy=1.5), camera_position=(0.0, 0.0, 1.2),
        camera_rotation=(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0), centikelvin=b"\x10\x75" * 12),
    LidarScan: lambda rid: LidarScan(robot_id=rid, stamp=5.0, origin=(1.0, 1.0, 1.35), yaw=0.0, angle_min=-math.pi,
                                     angle_increment=math.pi / 4, range_max=20.0, ranges_mm=b"\x10\x27" * 8),
    GoalTask: lambda rid: GoalTask(robot_id=rid, task_id="goal-1", stamp=5.0, kind="perimeter", goal=(1.0, 2.0),
                                   face=(2.0, 2.0)),
    TraceStep: lambda rid: TraceStep(robot_id=rid, response_id=f"{rid}-1", step=1, stamp=5.0, reasoner="planner",
                                     tool="perception_fire_smoke"),
    IntruderSighting: lambda rid: IntruderSighting(robot_id=rid, alert_id=f"{rid}-1", zone="zone_a", stamp=5.0,
                                                   position=(1.0, 1.0)),
    Notification: lambda rid: Notification(robot_id=rid, channel="security", alert_id=f"{rid}-1", stamp=5.0),
    BmsState: lambda rid: BmsState(stamp=5.0),
    BmsRequest: lambda rid: BmsRequest(request_id=f"{rid}-r1", sender=rid, action="isolate_power",
                                       target="circuit_a", stamp=5.0, signature="00"),
}


def _subscribed_keys() -> list[tuple[str, type]]:
    """(key, the type its subscribers expect) for every key some fleet process subscribes to."""
    out: list[tuple[str, type]] = []
    for rid in (*ROBOTS, "ghost", "g1_9"):
        out += [(KEYS.state(rid), RobotState), (KEYS.pose(rid), RobotPose), (KEYS.path(rid), RobotPath),
                (KEYS.sensor(rid, "odom"), Odometry),
                (KEYS.sensor(rid, "rgbd"), RgbdFrame), (KEYS.sensor(rid, "thermal"), ThermalFrame),
                (KEYS.sensor(rid, "lidar"), LidarScan), (KEYS.cmd_vel(rid), VelocityCommand), (KEYS.task(rid), PatrolTask), (KEYS.goal(rid), GoalTask),
                (KEYS.checkpoint(rid), CheckpointVisit), (KEYS.trace(rid), TraceStep),
                (KEYS.intruder(rid), IntruderSighting)]
    for aid in ("g1_0-1", "g1_1-7", "nobody-3"):
        out += [(KEYS.alert(aid), Alert), (KEYS.alert_receipt(aid), AlertReceipt),
                (KEYS.alert_ack(aid), AlertAck)]
    out += [(KEYS.notify(channel), Notification) for channel in ("security", "operators", "nobody")]
    out += [(KEYS.clock, ClockTick), (KEYS.bms_state, BmsState)]
    out += [(KEYS.tick_done(p), TickDone) for p in (*ROBOTS, "control_center")]
    return out


ODD_KEYS = [  # keys that are not key-expression chunks the fleet ever builds
    f"{KEYS.prefix}/robot/*/state", f"{KEYS.prefix}/robot/*/cmd/vel", f"{KEYS.prefix}/robot/**",
    f"{KEYS.prefix}/robot/g1 0/state", f"{KEYS.prefix}/alert/*", f"{KEYS.prefix}/alert/**",
    f"{KEYS.prefix}/robot/g1_0/task/extra", f"{KEYS.prefix}/sim/tick/*", f"{KEYS.prefix}/**",
]


# ------------------------------------------------------------------ hostile values

BAD_IDS = ["", "g1/0", "g1_*", "g 1", "**", "$x", "g1_0?", "#", "a" * 49, "é", "g1_0\x00"]
HOSTILE_SCALARS = st.one_of(
    st.sampled_from([math.nan, math.inf, -math.inf, -1.0, -1e300, 1e300, True, False, None,
                     2**63, -(2**63), 2**64 - 1, "", b"", [], {}, 1e-320])
    | st.sampled_from(BAD_IDS)
    | st.integers(-(2**63), 2**64 - 1) | st.floats() | st.text(max_size=64) | st.binary(max_size=64)
    | st.lists(st.floats(), max_size=8)
    | st.dictionaries(st.text(max_size=8), st.integers(-(2**63), 2**64 - 1), max_size=4)
)


def _huge_value(kind: str, n: int) -> object:
    return {"str": "x" * n, "bytes": b"\x00" * n, "list": [0.0] * min(n, 200_000),
            "points": [[1.0, 2.0]] * min(n, 100_000), "map": {f"k{i}": i for i in range(min(n, 50_000))}}[kind]


def _nest(depth: int, leaf: object = None) -> object:
    for _ in range(depth):
        leaf = [leaf]
    return leaf


BOMBS = [
    b"\x91" * 200_000,                      # 200k nested one-item arrays, no end
    b"\x81\xa1a" * 50_000,                  # 50k nested one-entry maps, no end
    b"\xdd\xff\xff\xff\xff",                # array32 declaring 4G items
    b"\xdf\xff\xff\xff\xff",                # map32 declaring 4G entries
    b"\xdb\xff\xff\xff\xff" + b"x" * 16,    # str32 declaring 4 GB
    b"\xc6\xff\xff\xff\xff" + b"x" * 16,    # bin32 declaring 4 GB
    b"\xc9\x7f\xff\xff\xff\x01",            # ext32 declaring 2 GB
    b"\x83\xa1v\xdd\x7f\xff\xff\xff",       # envelope whose version declares 2G items
    b"\xc1",                                # the never-used byte
    b"\xd4\xff\x00",                        # timestamp ext with a bad payload
    b"\xd6\xff\xff\xff\xff\xff",            # timestamp32
    b"\xc7\x0c\xff" + b"\xff" * 12,         # timestamp96, out of datetime's range
]


@st.composite
def hostile(draw: st.DrawFn, key: str, cls: type, rid: str) -> tuple[str, bytes | Callable[[], bytes]]:
    """(category, payload) for `key`, whose subscribers expect `cls`; an oversized payload
    comes as a function that builds it."""
    samples = _samples(rid)
    valid = encode(samples[cls])
    category = draw(st.sampled_from(
        ["random_bytes", "truncated", "bad_field", "bad_envelope", "other_key", "key_mismatch",
         "oversized", "bomb", "deep_envelope"]))
    if category == "random_bytes":
        return category, draw(st.binary(max_size=2048))
    if category == "truncated":
        return category, valid[:draw(st.integers(0, len(valid) - 1))]
    body = msgpack.unpackb(valid, raw=False)["d"]
    if category == "bad_field":
        field = draw(st.sampled_from(sorted(body) + ["unknown_field"]))
        if draw(st.booleans()) and isinstance(body.get(field), dict):
            sub = draw(st.sampled_from(sorted(body[field])))
            body[field] = {**body[field], sub: draw(HOSTILE_SCALARS)}
        elif draw(st.integers(0, 9)) == 0:
            body[field] = _huge_value(draw(st.sampled_from(["str", "list", "points", "map"])),
                                      draw(st.integers(4097, 70_000)))
        elif draw(st.booleans()) and field in body:
            del body[field]
        else:
            body[field] = draw(HOSTILE_SCALARS)
        return category, msgpack.packb({"v": SCHEMA_VERSION, "t": cls.__name__, "d": body})
    if category == "bad_envelope":
        env: dict = {"v": SCHEMA_VERSION, "t": cls.__name__, "d": body}
        change = draw(st.sampled_from(["v", "t", "d", "extra", "missing", "not_map", "int_keys"]))
        if change == "v":
            env["v"] = draw(st.one_of(st.just(1.0), st.just(True), st.just("1"), st.none(),
                                      HOSTILE_SCALARS).filter(lambda v: not (type(v) is int and 1 <= v <= SCHEMA_VERSION)))
        elif change == "t":
            env["t"] = draw(st.one_of(st.sampled_from(["", "robotstate", "Nope", "WireError", "__class__",
                                                       "RobotState ", "dict", "Pose2D", "Twist2D"]),
                                      st.text(max_size=32), HOSTILE_SCALARS).filter(lambda t: t != cls.__name__))
        elif change == "d":
            env["d"] = draw(HOSTILE_SCALARS)
        elif change == "extra":
            env[draw(st.text(max_size=8).filter(lambda k: k not in env))] = draw(HOSTILE_SCALARS)
        elif change == "missing":
            del env[draw(st.sampled_from(["v", "t", "d"]))]
        elif change == "not_map":
            return category, msgpack.packb(draw(st.one_of(HOSTILE_SCALARS, st.just(list(env.values())))))
        else:
            return category, msgpack.packb({1: 1, "t": cls.__name__, "d": body}, strict_types=False)
        return category, msgpack.packb(env)
    if category == "other_key":  # a message valid for some other key, e.g. Odometry on cmd/vel
        other = draw(st.sampled_from([c for c in samples if c is not cls]))
        return category, encode(samples[other])
    if category == "key_mismatch":  # right type, but it speaks for another robot or alert
        if cls not in (RobotState, RobotPose, RobotPath, CheckpointVisit, VelocityCommand, Alert):
            return "bad_field", msgpack.packb({"v": SCHEMA_VERSION, "t": cls.__name__, "d": {**body, "stamp": -1.0}})
        other = "g1_1" if rid == "g1_0" else "g1_0"
        msg = _samples(other)[cls]
        if cls is Alert:
            msg = _MINIMAL[Alert]("elsewhere")
        return category, encode(msg)
    if category == "oversized":  # built lazily: the storm throws only MAX_BIG of them
        n = draw(st.integers(1, 6)) * 1024 * 1024 + draw(st.integers(0, 1000))
        how = draw(st.sampled_from(["bytes_field", "raw", "string", "over_limit"]))
        return category, lambda: _oversized(how, n, samples[RgbdFrame])
    if category == "bomb":
        return category, draw(st.sampled_from(BOMBS))
    # deep_envelope: nesting just under msgpack's own stack limit, in every slot
    slot = draw(st.sampled_from(["v", "t", "d", "field"]))
    deep = _nest(draw(st.integers(900, 1020)))
    env = {"v": SCHEMA_VERSION, "t": cls.__name__, "d": body}
    if slot == "field":
        env["d"] = {**body, draw(st.sampled_from(sorted(body))): deep}
    else:
        env[slot] = deep
    return category, msgpack.packb(env)


def _oversized(how: str, n: int, frame: RgbdFrame) -> bytes:
    if how == "bytes_field":  # over the 4 MiB a frame's image may hold
        big = {**msgpack.unpackb(encode(frame), raw=False)["d"], "rgb_jpeg": b"\xff" * (4 * 1024 * 1024 + n // 3)}
        return msgpack.packb({"v": SCHEMA_VERSION, "t": "RgbdFrame", "d": big})
    if how == "raw":
        return random.Random(n).randbytes(n)
    if how == "string":
        return msgpack.packb({"v": SCHEMA_VERSION, "t": "x" * n, "d": {}})
    return b"\x00" * (8 * 1024 * 1024 + 1)  # over the codec's 8 MiB limit


def _payload(payload: bytes | Callable[[], bytes]) -> bytes:
    return payload() if callable(payload) else payload


def _target() -> st.SearchStrategy[tuple[str, type, str]]:
    keyed = [(k, c, _rid_of(k)) for k, c in _subscribed_keys()]
    odd = [(k, RobotState, "g1_0") for k in ODD_KEYS]
    return st.sampled_from(keyed + odd)


def _rid_of(key: str) -> str:
    chunks = key.split("/")
    if "robot" in chunks:
        rid = chunks[chunks.index("robot") + 1]
        return rid if rid in ROBOTS else "g1_0"
    return "g1_0"


# ------------------------------------------------------------------ codec unit tests

@pytest.mark.parametrize("slot", ["v", "t", "d", "field"])
@pytest.mark.parametrize("depth", [990, 1000, 1020])
def test_deep_nesting_in_any_slot_is_a_wire_error(slot: str, depth: int) -> None:
    """Nesting under msgpack's stack limit but over Python's recursion limit used to escape
    decode as RecursionError (from repr() of the bad version or type name)."""
    body = msgpack.unpackb(encode(_samples("g1_0")[RobotState]), raw=False)["d"]
    env = {"v": SCHEMA_VERSION, "t": "RobotState", "d": body}
    if slot == "field":
        env["d"] = {**body, "mode": _nest(depth)}
    else:
        env[slot] = _nest(depth)
    with pytest.raises(WireError) as err:
        decode(msgpack.packb(env), RobotState)
    assert len(str(err.value)) < 500


def test_error_text_of_a_huge_version_or_type_stays_short() -> None:
    for env in ({"v": "v" * 4_000_000, "t": "RobotState", "d": {}},
                {"v": SCHEMA_VERSION, "t": "t" * 4_000_000, "d": {}}):
        with pytest.raises(WireError) as err:
            decode(msgpack.packb(env), RobotState)
        assert len(str(err.value)) < 500


@pytest.mark.parametrize("version", [1.0, True, "1"])
def test_the_schema_version_is_the_integer_one(version: object) -> None:
    """PROTOCOL.md: `v` is the integer 1; 1.0 and True compare equal to 1 but are refused."""
    env = msgpack.unpackb(encode(_samples("g1_0")[RobotState]), raw=False)
    with pytest.raises(WireError, match="schema version"):
        decode(msgpack.packb({**env, "v": version}), RobotState)


@settings(max_examples=300, deadline=None, database=None,
          suppress_health_check=list(HealthCheck))
@given(st.data())
def test_decode_raises_only_wire_errors_on_hostile_payloads(data: st.DataObject) -> None:
    key, cls, rid = data.draw(_target())
    category, payload = data.draw(hostile(key, cls, rid))
    payload = _payload(payload)
    expected_type = cls if key in dict(_subscribed_keys()) else RobotState
    try:
        decode(payload, expected_type)  # anything but WireError fails the test
    except WireError:
        return
    # A right-type message for another robot or alert decodes (the receivers' key checks drop
    # it), and so may a field mutation that happens to stay in range (an optional field left
    # out); every other category must be refused by the codec itself.
    assert category in ("key_mismatch", "bad_field"), (category, payload[:200])


# ------------------------------------------------------------------ end to end


def _tracebacks(text: str) -> list[str]:
    """Each traceback in `text`, from its header to its exception line."""
    out = []
    for block in text.split("Traceback (most recent call last):")[1:]:
        lines = block.splitlines()[1:]
        end = next((i for i, line in enumerate(lines) if line and not line[0].isspace()), len(lines))
        out.append("\n".join(lines[:end + 1]))
    return out


def _escaped_exceptions(text: str) -> list[str]:
    return [tb.splitlines()[-1].strip() if tb else "?" for tb in _tracebacks(text)]


def test_a_valid_state_on_a_key_without_a_robot_chunk_is_dropped() -> None:
    """A valid RobotState put on a wildcard key outside `robot/` must be dropped, not raise."""
    registry = FleetRegistry(KEYS)
    state = _samples("g1_0")[RobotState]
    registry.on_state(f"{KEYS.prefix}/**", state)
    assert registry.drops.count == 1


def _processes_mentioning(marker: str) -> dict[int, str]:
    found = {}
    for pid in filter(str.isdigit, os.listdir("/proc")):
        if int(pid) == os.getpid():
            continue
        try:
            cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if marker in cmdline and state != "Z":
            found[int(pid)] = cmdline
    return found


class _Output:
    """Drains a process's combined output on a thread (a full pipe would stall the fleet)."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.lines: list[str] = []
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._drain, args=(proc,), daemon=True)
        self._thread.start()

    def _drain(self, proc: subprocess.Popen) -> None:
        for line in proc.stdout:
            with self._lock:
                self.lines.append(line)

    def wait_for(self, text: str, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.text():
                return True
            time.sleep(0.1)
        return False

    def text(self) -> str:
        with self._lock:
            return "".join(self.lines)

    def join(self, timeout: float) -> None:
        self._thread.join(timeout)


def _storm(session: zenoh.Session, deadline: float, thrown: Counter, rejected: Counter) -> None:
    """Throw hostile payloads until MAX_MESSAGES or the deadline, whichever comes first."""
    big = [0]

    @settings(max_examples=MAX_MESSAGES, deadline=None, database=None, phases=[Phase.generate],
              suppress_health_check=list(HealthCheck))
    @given(st.data())
    def throw(data: st.DataObject) -> None:
        key, cls, rid = data.draw(_target())
        category, payload = data.draw(hostile(key, cls, rid))
        # Everything is drawn before the bounds are checked, so that hypothesis sees the
        # same draws whenever it replays an example.
        if time.monotonic() > deadline:
            return
        if callable(payload):
            if big[0] >= MAX_BIG:
                return
            big[0] += 1
            payload = payload()
        try:
            session.put(key, payload)
        except zenoh.ZError:
            rejected[key] += 1
            return
        thrown[category] += 1
        time.sleep(0.002 if len(payload) < 65536 else 0.05)  # leave the 2 cores to the fleet

    throw()


QUERIES = 60
"""Hostile queries thrown at each queryable (the BMS, the control center's ack and resolve)."""
JSON_HOSTILE = st.one_of(
    st.binary(max_size=512), st.sampled_from([b"", b"null", b"[]", b"{", b'"x"', b"1e999", b"\xff\xfe"]),
    st.dictionaries(st.sampled_from(["alert_id", "incident_id", "operator", "note", "x"]),
                    HOSTILE_SCALARS | st.sampled_from(BAD_IDS) | st.just(_nest(900)), max_size=4).map(
        lambda d: json.dumps(d, default=repr).encode()),
    st.integers(70_000, 2_000_000).map(lambda n: json.dumps({"alert_id": "x" * n, "operator": "op"}).encode()),
)


def _query_storm(session: zenoh.Session) -> tuple[Counter, Counter]:
    """QUERIES hostile queries at each queryable: each must be answered, and refused (BMS
    actions need a signature; no alert or incident the payloads name exists). Returns the
    answered queries and those that needed more than one send, per queryable."""
    answered: Counter = Counter()
    retried: Counter = Counter()
    for key, name in [(KEYS.bms_request, "bms"), (ack_key(KEYS), "ack"), (resolve_key(KEYS), "resolve")]:
        payloads = hostile(key, BmsRequest, "g1_0").map(lambda p: _payload(p[1])) if name == "bms" else JSON_HOSTILE
        settings(max_examples=QUERIES, deadline=None, database=None, phases=[Phase.generate],
                 suppress_health_check=list(HealthCheck))(given(payloads)(_asker(session, key, name, answered, retried)))()
    return answered, retried


ASK_ATTEMPTS = 3
"""Sends of one query before it counts as unanswered: the BMS client retries too (a queryable
answers a repeat as the first), and a reply can be lost while the storm's backlog drains."""


def _asker(session: zenoh.Session, key: str, name: str, answered: Counter,
           retried: Counter) -> Callable[[bytes], None]:
    def ask(payload: bytes) -> None:
        for attempt in range(ASK_ATTEMPTS):
            replies = [r.ok.payload.to_bytes() for r in session.get(key, payload=payload, timeout=10.0) if r.ok]
            if replies:
                retried[name] += attempt > 0
                break
        assert len(replies) == 1, (name, payload[:200], replies)
        if name == "bms":
            reply = decode(replies[0], BmsReply)
            try:
                status = decode(payload, BmsRequest).action == "status"
            except WireError:
                status = False
            assert reply.ok == status, (payload[:200], reply)
        else:
            assert json.loads(replies[0])["ok"] is False, (name, payload[:200], replies[0][:200])
        answered[name] += 1

    return ask


@pytest.mark.slow
def test_fleet_survives_a_storm_of_hostile_messages(tmp_path: Path) -> None:
    ep = endpoint(free_port())
    proc = subprocess.Popen(
        [sys.executable, "simulate_fleet.py", "--headless", "--robots", str(len(ROBOTS)),
         "--no-cameras", "--listen", ep],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    out = _Output(proc)
    session = None
    try:
        assert out.wait_for("patrol epoch", 60), out.text()
        before = _processes_mentioning(ep)
        names = {"shared.router": 1, "control_center": 1, "robot_agent": len(ROBOTS), "fleet.sim": 1}
        for name, n in names.items():
            assert sum(name in c for c in before.values()) == n, (name, before)

        session = open_session(TransportConfig(mode="client", connect=(ep,)))
        thrown: Counter = Counter()
        rejected: Counter = Counter()
        _storm(session, time.monotonic() + STORM_S, thrown, rejected)
        print(f"thrown per category: {dict(thrown)}; keys zenoh refused: {dict(rejected)}")
        assert sum(thrown.values()) >= 200
        answered, retried = _query_storm(session)
        print(f"hostile queries answered and refused: {dict(answered)}; sent more than once: {dict(retried)}")
        assert answered == {"bms": QUERIES, "ack": QUERIES, "resolve": QUERIES}

        # Nobody died.
        assert proc.poll() is None, out.text()[-5000:]
        after = _processes_mentioning(ep)
        assert set(before) <= set(after), (sorted(set(before) - set(after)), out.text()[-5000:])

        # The fleet still works: fresh states from every robot, and the robots still move.
        states: dict[str, list[RobotState]] = {rid: [] for rid in ROBOTS}
        visits: list[CheckpointVisit] = []
        lock = threading.Lock()
        storm_over = time.time()

        def on_state(sample: zenoh.Sample) -> None:
            try:
                msg = decode(sample.payload.to_bytes())
            except WireError:
                return
            with lock:
                if isinstance(msg, RobotState) and msg.robot_id in states and msg.stamp > storm_over:
                    states[msg.robot_id].append(msg)
                elif isinstance(msg, CheckpointVisit) and msg.stamp > storm_over:
                    visits.append(msg)

        subs = [session.declare_subscriber(KEYS.state("*"), on_state),
                session.declare_subscriber(KEYS.checkpoint("*"), on_state)]
        deadline = time.monotonic() + 25
        moved = False
        while time.monotonic() < deadline:
            time.sleep(0.5)
            with lock:
                fresh = all(len(s) >= 10 for s in states.values())
                moved = bool(visits) or any(
                    math.dist((s[0].pose.x, s[0].pose.y), (s[-1].pose.x, s[-1].pose.y)) > 0.05
                    for s in states.values() if s)
            if fresh and moved:
                break
        for sub in subs:
            sub.undeclare()
        assert all(len(s) >= 10 for s in states.values()), ({r: len(s) for r, s in states.items()},
                                                            out.text()[-5000:])
        assert moved, "no robot moved or visited a checkpoint after the storm"

        # The bad messages were seen and logged as drops, by the simulator, the agents and
        # the control center alike.
        text = out.text()
        assert "dropped bad message" in text
        drops = [line for line in text.splitlines() if "dropped bad message" in line]
        tags = {  # each process's log format (the drop itself is logged by shared.transport)
            "control_center": "shared.transport WARNING: dropped bad message",
            **{rid: f" {rid} WARNING dropped bad message" for rid in ROBOTS},
            "fleet.sim": "shared.transport: dropped bad message",
        }
        for who, tag in tags.items():
            assert any(tag in line for line in drops), (who, drops[:5], drops[-5:])
        for family in ("/sensor/thermal", "/sensor/lidar", "/goal", "/trace", "/intruder", "/notify/", "/bms/state"):
            assert any(f"on {KEYS.prefix}/" in line and family in line for line in drops), family
        print(f"drops logged: {len(drops)}; "
              + ", ".join(f"{who} {sum(tag in line for line in drops)}" for who, tag in tags.items()))
        # No exception may escape a subscriber.
        escaped = Counter(_escaped_exceptions(text))
        print(f"exceptions escaping subscribers: {dict(escaped)}")
        assert not escaped, _tracebacks(text)[:5]
        assert "RecursionError" not in text
    finally:
        if session is not None:
            session.close()
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(30)
        finally:
            proc.kill()
        out.join(5)
    (tmp_path / "fleet.log").write_text(out.text())
    print(f"fleet output: {tmp_path / 'fleet.log'}")
    assert proc.returncode == 0, out.text()[-5000:]
    # Each process reports its count when it stops, and each one counted some.
    totals = re.findall(r"(agent \S+|control center|fleet.sim: stopped at tick).*bad messages dropped: (\d+)", out.text())
    print(f"drop totals reported: {totals}")
    assert sorted(who.split(":")[0] for who, _ in totals) == sorted(
        ["control center", "fleet.sim", *(f"agent {rid}" for rid in ROBOTS)])
    assert all(int(n) > 0 for _, n in totals), totals
    assert _processes_mentioning(ep) == {}
