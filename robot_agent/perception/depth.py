"""Depth images to obstacle points in the facility frame (L1)."""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

from shared.messages import RgbdFrame


class DepthDecodeError(ValueError):
    """A depth image that does not decode to the size its intrinsics give."""


def decode_depth_mm(frame: RgbdFrame) -> npt.NDArray[np.uint16]:
    """The frame's depth image, (H, W) uint16 millimetres, 0 where there is no return."""
    buf = np.frombuffer(frame.depth_png, dtype=np.uint8)
    depth = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED) if buf.size else None
    k = frame.intrinsics
    if depth is None or depth.dtype != np.uint16 or depth.shape != (k.height, k.width):
        raise DepthDecodeError(f"depth image of {frame.robot_id} is not a {k.width}x{k.height} 16-bit PNG")
    return depth


def obstacle_points(
    frame: RgbdFrame,
    *,
    stride: int = 2,
    max_range: float = 4.0,
    min_height: float = 0.15,
    max_height: float = 1.6,
) -> npt.NDArray[np.float64]:
    """World (x, y) of depth returns that stand between the floor and the robot's height.

    Args:
        frame: an RGB-D frame; its camera pose places the points in the facility frame.
        stride: use every stride-th pixel in each direction (the grid is coarser anyway).
        max_range: ignore returns farther than this, metres (depth noise grows with range).
        min_height: points lower than this are floor, metres.
        max_height: points higher than this pass over the robot (pipes, beams), metres.

    Returns:
        (N, 2) world xy of obstacle points.
    """
    depth = decode_depth_mm(frame)[::stride, ::stride].astype(np.float64) / 1000.0
    k = frame.intrinsics
    v, u = np.mgrid[0:k.height:stride, 0:k.width:stride]
    valid = (depth > 0.05) & (depth < max_range)
    z = depth[valid]
    # Back-project through the pinhole model, OpenCV camera frame (x right, y down, z forward).
    cam = np.stack([(u[valid] - k.cx) / k.fx * z, (v[valid] - k.cy) / k.fy * z, z], axis=1)
    rotation = np.asarray(frame.camera_rotation).reshape(3, 3)
    world = cam @ rotation.T + np.asarray(frame.camera_position)
    keep = (world[:, 2] > min_height) & (world[:, 2] < max_height)
    return world[keep, :2]
