"""Camera frames for tests: a plain-coloured RGB-D frame, encoded for the wire."""

from __future__ import annotations

import cv2
import numpy as np

from shared.codec import encode
from shared.messages import CameraIntrinsics, RgbdFrame


def plain_rgbd(robot_id: str, bgr: tuple[int, int, int], stamp: float = 1.0, jpeg: bytes | None = None,
               size: tuple[int, int] = (640, 480)) -> bytes:
    """An encoded RgbdFrame whose colour image is one BGR colour (or `jpeg` as given) and
    whose depth is empty."""
    w, h = size
    image = np.full((h, w, 3), bgr, np.uint8)
    return encode(RgbdFrame(
        robot_id=robot_id, stamp=stamp,
        intrinsics=CameraIntrinsics(width=w, height=h, fx=400.0, fy=400.0, cx=w / 2, cy=h / 2),
        camera_position=(0.0, 0.0, 1.2), camera_rotation=(1, 0, 0, 0, 1, 0, 0, 0, 1),
        rgb_jpeg=jpeg if jpeg is not None else cv2.imencode(".jpg", image)[1].tobytes(), depth_png=b""))
