"""A camera pose on the wire is a rotation: anything else is refused at decoding, not deep in localization."""

from __future__ import annotations

import dataclasses
import math

import pytest

from shared.codec import WireError, decode, encode
from shared.messages import CameraIntrinsics, RgbdFrame, ThermalFrame

K = CameraIntrinsics(width=4, height=3, fx=2.0, fy=2.0, cx=2.0, cy=1.5)
YAWED = (math.cos(0.3), -math.sin(0.3), 0.0, math.sin(0.3), math.cos(0.3), 0.0, 0.0, 0.0, 1.0)
NOT_ROTATIONS = {
    "scaled": tuple(2.0 * v for v in YAWED),
    "sheared": (1.0, 0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
    "reflection": (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0),
    "zeros": (0.0,) * 9,
}


def _frames() -> list[RgbdFrame | ThermalFrame]:
    return [RgbdFrame(robot_id="g1_0", stamp=1.0, intrinsics=K, camera_position=(0.0, 0.0, 1.2),
                      camera_rotation=YAWED, rgb_jpeg=b"", depth_png=b""),
            ThermalFrame(robot_id="g1_0", stamp=1.0, intrinsics=K, camera_position=(0.0, 0.0, 1.2),
                         camera_rotation=YAWED, centikelvin=b"\x10\x75" * 12)]


@pytest.mark.parametrize("frame", _frames(), ids=lambda f: type(f).__name__)
def test_a_rotated_camera_decodes(frame: RgbdFrame | ThermalFrame) -> None:
    assert decode(encode(frame), type(frame)) == frame


@pytest.mark.parametrize("name", sorted(NOT_ROTATIONS))
@pytest.mark.parametrize("frame", _frames(), ids=lambda f: type(f).__name__)
def test_a_camera_pose_that_is_no_rotation_is_a_wire_error(frame: RgbdFrame | ThermalFrame, name: str) -> None:
    with pytest.raises(ValueError, match="camera_rotation"):
        dataclasses.replace(frame, camera_rotation=NOT_ROTATIONS[name])
    bad = dataclasses.replace(frame)
    object.__setattr__(bad, "camera_rotation", NOT_ROTATIONS[name])  # as a hostile sender would build it
    with pytest.raises(WireError, match="camera_rotation"):
        decode(encode(bad), type(frame))
