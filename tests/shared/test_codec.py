"""The codec round-trips every message and rejects everything else with WireError alone."""

from __future__ import annotations

import dataclasses
import typing

import msgpack
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shared import codec, messages  # noqa: F401 - importing messages registers them
from shared.codec import MAX_MESSAGE_BYTES, WireError, decode, encode, message_types
from shared.g1 import G1_JOINT_NAMES, G1_JOINT_RANGES


def _strategy(hint: typing.Any, bounds: codec.Bounds | None) -> st.SearchStrategy:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    max_len = bounds.max_len if bounds and bounds.max_len is not None else 8
    if origin in (list, tuple) and not (origin is tuple and args[-1] is not Ellipsis and len(args) != 2
                                        or origin is tuple and args[1] is not Ellipsis):
        return st.lists(_strategy(args[0], None), max_size=min(max_len, 8))
    if origin is tuple:
        return st.tuples(*(_strategy(a, None) for a in args))
    if dataclasses.is_dataclass(hint):
        return _message_strategy(hint)
    lo = bounds.lo if bounds and bounds.lo is not None else -1e3
    hi = bounds.hi if bounds and bounds.hi is not None else 1e3
    if hint is float:
        return st.floats(min_value=lo, max_value=hi, allow_nan=False)
    if hint is int:
        return st.integers(min_value=int(max(lo, -1e6)), max_value=int(min(hi, 1e6)))
    if hint is bool:
        return st.booleans()
    if hint is bytes:
        return st.binary(max_size=64)
    if hint is str:
        return st.from_regex(messages.ID_PATTERN, fullmatch=True).filter(lambda s: len(s) <= max_len)
    raise TypeError(hint)


ENUMERATED = {"mode": messages.ROBOT_MODES, "hazard": messages.HAZARDS,
              "status": messages.INCIDENT_STATUSES, "action": messages.BMS_ACTIONS,
              "channel": messages.NOTIFY_CHANNELS, "kind": messages.GOAL_KINDS}
"""Fields whose strings come from a fixed set."""


def _message_strategy(cls: type) -> st.SearchStrategy:
    hints = typing.get_type_hints(cls)
    fields = {}
    for f in dataclasses.fields(cls):
        if f.name in ENUMERATED:
            fields[f.name] = st.sampled_from(ENUMERATED[f.name])
            continue
        if f.name == "camera_rotation":
            fields[f.name] = _unit_quaternions().map(_rotation_matrix)
            continue
        fields[f.name] = _strategy(hints[f.name], f.metadata.get("bounds"))
    if cls is messages.ThermalFrame:  # the pixel buffer's size follows the intrinsics
        small = st.builds(messages.CameraIntrinsics, width=st.integers(1, 64), height=st.integers(1, 64),
                          fx=st.just(100.0), fy=st.just(100.0), cx=st.just(32.0), cy=st.just(24.0))
        return small.flatmap(lambda k: st.builds(cls, **{
            **fields, "intrinsics": st.just(k), "centikelvin": st.just(b"\x10\x6b" * (k.width * k.height))}))
    if cls in (messages.LowState, messages.LowCmd):
        return _low_level_strategy(cls)
    if cls is messages.LidarScan:  # whole uint16 beams
        fields["ranges_mm"] = st.binary(max_size=64).map(lambda b: b[: len(b) // 2 * 2])
    return st.builds(cls, **fields)


def _unit_quaternions() -> st.SearchStrategy:
    return st.tuples(*(st.floats(-1.0, 1.0) for _ in range(4))).filter(
        lambda v: sum(c * c for c in v) > 0.01).map(lambda v: tuple(c / sum(x * x for x in v) ** 0.5 for c in v))


def _rotation_matrix(q: tuple[float, ...]) -> tuple[float, ...]:
    """Row-major 3x3 rotation of unit quaternion (w, x, y, z): what a camera pose carries."""
    w, x, y, z = q
    return (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y))


def _joints(lo: float, hi: float) -> st.SearchStrategy:
    return st.tuples(*(st.floats(lo, hi) for _ in G1_JOINT_NAMES))


def _low_level_strategy(cls: type) -> st.SearchStrategy:
    """29 joint values in range, a unit quaternion: what the motor bus carries."""
    robot = st.from_regex(messages.ID_PATTERN, fullmatch=True)
    stamp = st.floats(0.0, 1e6)
    if cls is messages.LowCmd:
        targets = st.tuples(*(st.floats(lo, hi) for lo, hi in G1_JOINT_RANGES))
        return st.builds(cls, robot_id=robot, stamp=stamp, q=targets, kp=_joints(0.0, messages.LOW_MAX_KP),
                         kd=_joints(0.0, messages.LOW_MAX_KD))
    quat = _unit_quaternions()
    gyro = st.tuples(*(st.floats(-messages.LOW_MAX_QD, messages.LOW_MAX_QD) for _ in range(3)))
    return st.builds(cls, robot_id=robot, stamp=stamp, q=_joints(-messages.LOW_MAX_Q, messages.LOW_MAX_Q),
                     qd=_joints(-messages.LOW_MAX_QD, messages.LOW_MAX_QD), imu_quat=quat, imu_gyro=gyro)


ALL = sorted(message_types().items())


@pytest.mark.parametrize(("name", "cls"), ALL, ids=[n for n, _ in ALL])
@settings(max_examples=20, deadline=None)
@given(data=st.data())
def test_every_message_round_trips(name: str, cls: type, data: st.DataObject) -> None:
    msg = data.draw(_message_strategy(cls))
    assert decode(encode(msg), cls) == msg
    assert decode(encode(msg)) == msg


@pytest.mark.parametrize(("name", "cls"), ALL, ids=[n for n, _ in ALL])
@settings(max_examples=15, deadline=None)
@given(data=st.data())
def test_truncated_payloads_raise_wire_error(name: str, cls: type, data: st.DataObject) -> None:
    payload = encode(data.draw(_message_strategy(cls)))
    cut = data.draw(st.integers(min_value=0, max_value=len(payload) - 1))
    with pytest.raises(WireError):
        decode(payload[:cut], cls)


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=512))
def test_random_bytes_raise_wire_error_only(payload: bytes) -> None:
    try:
        decode(payload)
    except WireError:
        return
    pytest.fail("random bytes decoded as a message")  # practically impossible: needs the envelope


_json = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**63), 2**64 - 1) | st.floats() | st.text(max_size=20) | st.binary(max_size=20),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=20,
)


@pytest.mark.parametrize(("name", "cls"), ALL, ids=[n for n, _ in ALL])
@settings(max_examples=20, deadline=None)
@given(body=st.dictionaries(st.text(max_size=12), _json, max_size=6), data=st.data())
def test_wrong_typed_bodies_raise_wire_error(name: str, cls: type, body: dict, data: st.DataObject) -> None:
    # Start from a valid body and overwrite some fields with arbitrary values.
    good = msgpack.unpackb(encode(data.draw(_message_strategy(cls))), raw=False)
    good["d"].update(body)
    payload = msgpack.packb(good, use_bin_type=True)
    try:
        decoded = decode(payload, cls)
    except WireError:
        return
    # Anything accepted must be a well-typed instance that re-encodes identically.
    assert isinstance(decoded, cls)
    assert decode(encode(decoded), cls) == decoded


def test_wrong_types_are_named() -> None:
    body = {"robot_id": "g1_0", "stamp": "soon", "twist": {"vx": 0.0, "vy": 0.0, "wz": 0.0}}
    payload = msgpack.packb({"v": codec.SCHEMA_VERSION, "t": "VelocityCommand", "d": body})
    with pytest.raises(WireError, match=r"VelocityCommand\.stamp: expected a number"):
        decode(payload)


def test_out_of_range_and_bad_ids_are_rejected() -> None:
    base = {"robot_id": "g1_0", "stamp": 1.0, "twist": {"vx": 99.0, "vy": 0.0, "wz": 0.0}}
    payload = msgpack.packb({"v": codec.SCHEMA_VERSION, "t": "VelocityCommand", "d": base})
    with pytest.raises(WireError, match=r"twist\.vx: 99.0 above"):
        decode(payload)
    base["twist"]["vx"] = 0.1
    base["robot_id"] = "g1/../*"
    payload = msgpack.packb({"v": codec.SCHEMA_VERSION, "t": "VelocityCommand", "d": base})
    with pytest.raises(WireError, match="robot_id"):
        decode(payload)


def test_oversized_payload_is_rejected_before_parsing() -> None:
    with pytest.raises(WireError, match="exceeds"):
        decode(b"\x00" * (MAX_MESSAGE_BYTES + 1))


def test_oversized_fields_are_rejected() -> None:
    path = messages.RobotPath(robot_id="g1_0", stamp=0.0)
    raw = msgpack.unpackb(encode(path), raw=False)
    raw["d"]["points"] = [[0.0, 0.0]] * (messages.MAX_PATH_POINTS + 1)
    with pytest.raises(WireError, match="points: length"):
        decode(msgpack.packb(raw), messages.RobotPath)


def test_version_type_and_expected_class_are_checked() -> None:
    tick = encode(messages.ClockTick(tick=1, stamp=0.05))
    with pytest.raises(WireError, match="expected RobotState"):
        decode(tick, messages.RobotState)
    raw = msgpack.unpackb(tick, raw=False)
    with pytest.raises(WireError, match="schema version"):
        decode(msgpack.packb({**raw, "v": 99}))
    with pytest.raises(WireError, match="unknown message type"):
        decode(msgpack.packb({**raw, "t": "Nope"}))
    with pytest.raises(WireError, match="unknown fields"):
        decode(msgpack.packb({**raw, "d": {**raw["d"], "extra": 1}}))


def test_unregistered_objects_do_not_encode() -> None:
    with pytest.raises(WireError):
        encode({"not": "a message"})
