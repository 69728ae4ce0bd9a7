"""LowState and LowCmd: round trips, and every way they refuse bad input."""

from __future__ import annotations

import dataclasses
import math

import msgpack
import numpy as np
import pytest

from shared import locomotion_policy as lp
from shared.codec import WireError, decode, encode
from shared.g1 import G1_DEFAULT_JOINT_POS, G1_JOINT_NAMES, G1_NUM_JOINTS
from shared.keys import Keys
from shared.messages import LowCmd, LowState

HALF = math.sqrt(0.5)


def _state(**change) -> LowState:
    fields = {"robot_id": "g1_0", "stamp": 1.24, "q": tuple(G1_DEFAULT_JOINT_POS), "qd": (0.5,) * G1_NUM_JOINTS,
              "imu_quat": (HALF, 0.0, 0.0, HALF), "imu_gyro": (0.1, -0.2, 0.3)}
    return LowState(**{**fields, **change})


def _cmd(**change) -> LowCmd:
    fields = {"robot_id": "g1_0", "stamp": 1.24, "kp": lp.KP, "kd": lp.KD,
              "q": tuple(lp.action_to_targets(np.ones(lp.NUM_ACTIONS)).tolist())}
    return LowCmd(**{**fields, **change})


def _tamper(msg: object, **fields) -> bytes:
    """`msg` on the wire with some fields replaced, bypassing the sender's own checks."""
    raw = msgpack.unpackb(encode(msg), raw=False)
    raw["d"].update(fields)
    return msgpack.packb(raw, use_bin_type=True)


def test_both_round_trip() -> None:
    for msg in (_state(), _cmd()):
        assert decode(encode(msg), type(msg)) == msg
        assert decode(encode(msg)) == msg


def test_the_keys() -> None:
    keys = Keys("plant")
    assert keys.sensor("g1_0", "lowstate") == "safeguard/plant/robot/g1_0/sensor/lowstate"
    assert keys.cmd_low("g1_0") == "safeguard/plant/robot/g1_0/cmd/low"
    assert keys.robot_of(keys.cmd_low("g1_3")) == "g1_3"


@pytest.mark.parametrize("fields", [
    {"q": [0.0] * 28}, {"q": [0.0] * 30}, {"qd": []}, {"q": [0.0] * 28 + [11.0]},
    {"qd": [0.0] * 28 + [1e4]}, {"qd": [0.0] * 28 + [float("nan")]},
    {"imu_quat": [1.0, 0.1, 0.0, 0.0]}, {"imu_quat": [0.0, 0.0, 0.0, 0.0]}, {"imu_quat": [1.0, 0.0, 0.0]},
    {"imu_gyro": [0.0, 0.0, 2e3]}, {"imu_gyro": [0.0, float("inf"), 0.0]},
    {"stamp": -1.0}, {"robot_id": "g1/0"}, {"q": ["a"] * 29}, {"extra": 1},
])
def test_a_bad_low_state_is_refused(fields: dict) -> None:
    with pytest.raises(WireError):
        decode(_tamper(_state(), **fields), LowState)


@pytest.mark.parametrize("fields", [
    {"q": [0.0] * 28}, {"kp": [0.0] * 30}, {"kd": [1.0] * 29 + [1.0]},
    {"kp": [-1.0] + [0.0] * 28}, {"kp": [2e3] * 29}, {"kd": [0.0] * 28 + [101.0]},
    {"kd": [float("nan")] * 29},
    {"q": [3.0] + list(G1_DEFAULT_JOINT_POS[1:])},  # hip pitch beyond 2.88 rad
    {"q": list(G1_DEFAULT_JOINT_POS[:3]) + [-0.5] + list(G1_DEFAULT_JOINT_POS[4:])},  # a knee bent backwards
    {"robot_id": ""}, {"stamp": float("nan")},
])
def test_a_bad_low_cmd_is_refused(fields: dict) -> None:
    with pytest.raises(WireError):
        decode(_tamper(_cmd(), **fields), LowCmd)


def test_a_sender_cannot_build_a_bad_one() -> None:
    with pytest.raises(ValueError, match="29"):
        _state(q=(0.0,) * 12)
    with pytest.raises(ValueError, match="left_knee_joint"):
        q = list(G1_DEFAULT_JOINT_POS)
        q[G1_JOINT_NAMES.index("left_knee_joint")] = -1.0
        _cmd(q=tuple(q))
    with pytest.raises(ValueError, match="unit quaternion"):
        _state(imu_quat=(2.0, 0.0, 0.0, 0.0))
    assert dataclasses.replace(_cmd(), kp=(0.0,) * G1_NUM_JOINTS).kp == (0.0,) * G1_NUM_JOINTS  # damping mode
