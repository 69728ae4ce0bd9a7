"""Depth localization of detection boxes on hand-built RGB-D frames with exact answers."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from robot_agent.perception.localize import box_depth, floor_point, localize
from shared.messages import CameraIntrinsics, RgbdFrame

W, H = 64, 48
K = CameraIntrinsics(width=W, height=H, fx=50.0, fy=50.0, cx=31.5, cy=23.5)
LOOK_EAST = (0.0, 0.0, 1.0,  # camera z (forward) = world +x, camera x (right) = world -y,
             -1.0, 0.0, 0.0,  # camera y (down) = world -z
             0.0, -1.0, 0.0)
BOX = (40, 10, 49, 19)  # centre (44.5, 14.5): 13 px right of and 9 px above the principal point


def _frame(depth_mm: np.ndarray, rotation: tuple[float, ...] = LOOK_EAST) -> RgbdFrame:
    ok, png = cv2.imencode(".png", depth_mm.astype(np.uint16))
    assert ok
    return RgbdFrame(robot_id="g1_a", stamp=1.0, intrinsics=K, camera_position=(1.0, 2.0, 1.5),
                     camera_rotation=rotation, rgb_jpeg=b"", depth_png=png.tobytes())


def test_flat_depth_gives_the_exact_back_projection() -> None:
    x, y, z = localize(_frame(np.full((H, W), 3000)), BOX)
    # camera (13/50 * 3, -9/50 * 3, 3) = (0.78, -0.54, 3): 3 m east, 0.78 m south, 0.54 m up.
    assert (x, y, z) == pytest.approx((4.0, 1.22, 2.04))


def test_the_object_not_its_background_or_a_spur_gives_the_depth() -> None:
    depth = np.full((H, W), 5000)  # the wall behind
    depth[12:18, 42:48] = 2000  # the object fills the box's centre
    depth[14, 44] = 500  # one spurious near return
    depth[13, 43] = 0  # and a hole
    assert box_depth(depth, BOX) == pytest.approx(2.0)
    assert localize(_frame(depth), BOX)[0] == pytest.approx(3.0)
    assert box_depth(depth, BOX, central_fraction=1.0, percentile=50.0) == pytest.approx(5.0)


def test_no_valid_depth_gives_none() -> None:
    assert localize(_frame(np.zeros((H, W))), BOX) is None
    depth = np.zeros((H, W))
    depth[14, 44:46] = 2000  # two returns are below min_returns
    assert localize(_frame(depth), BOX) is None
    assert localize(_frame(depth), BOX, min_returns=2) == pytest.approx((3.0, 1.48, 1.86))


def test_boxes_partly_outside_are_clipped_and_wholly_outside_rejected() -> None:
    depth = np.full((H, W), 3000)
    frame = _frame(depth)
    assert localize(frame, (60, 40, 70, 50), depth)[0] == pytest.approx(4.0)
    for box in [(64, 0, 70, 5), (0, -9, 5, -1), (-10, 0, -1, 5), (0, 48, 5, 50)]:
        with pytest.raises(ValueError, match="overlap"):
            localize(frame, box, depth)
    with pytest.raises(ValueError, match="empty"):
        localize(frame, (5, 5, 4, 6), depth)


def test_bad_inputs_are_rejected() -> None:
    depth = np.full((H, W), 3000)
    with pytest.raises(ValueError, match="does not match"):
        localize(_frame(depth), BOX, np.zeros((10, 10), np.uint16))
    with pytest.raises(ValueError, match="rotation"):
        localize(_frame(depth, rotation=(2.0, 0, 0, 0, 1, 0, 0, 0, 1)), BOX)
    with pytest.raises(ValueError, match="central_fraction"):
        box_depth(depth, BOX, central_fraction=0.0)


def test_a_floor_pixel_is_placed_where_its_ray_meets_the_floor() -> None:
    frame = _frame(np.zeros((H, W)))
    # 25 px below the principal point: the ray drops 0.5 m per metre, so from 1.5 m up it meets
    # the floor 3 m east of the camera.
    assert floor_point(frame, 31.5, 48.5) == pytest.approx((4.0, 2.0, 0.0))
    assert floor_point(frame, 31.5, 23.5) is None  # level: never meets the floor
    assert floor_point(frame, 31.5, 10.0) is None  # looking up
    assert floor_point(frame, 31.5, 24.5) is None  # meets it 75 m away, beyond FLOOR_RANGE_M
