"""A detection's position in the facility frame from the aligned depth image (the paper's L1
"3D Localization"): [X Y Z] = Z K^-1 [u v 1], then the frame's camera pose.

(u, v) is the box centre. Z is a robust depth inside the box: a box also holds what lies behind
its object (the wall behind a flame, the floor around a person's legs), and depth edges mix both,
so only the box's central region counts and Z is a low percentile of its valid returns (0 is no
return and is ignored): the nearest surface that covers enough of the centre.

No valid return in the region is an ordinary outcome (the object is beyond the sensor's range,
or a flame returned nothing) and gives None; a box that does not lie in the image is the
caller's error and raises ValueError.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from robot_agent.perception.depth import decode_depth_mm
from shared.messages import CameraIntrinsics, RgbdFrame


def back_project(frame: RgbdFrame, u: float, v: float, z: float) -> tuple[float, float, float]:
    """Facility-frame point of pixel (u, v) at depth z metres: camera pose x Z K^-1 [u v 1]."""
    rotation = np.asarray(frame.camera_rotation, dtype=np.float64).reshape(3, 3)
    position = np.asarray(frame.camera_position, dtype=np.float64)
    k = frame.intrinsics
    camera = np.array([(u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z])
    world = rotation @ camera + position
    return float(world[0]), float(world[1]), float(world[2])


def pixel_rays(intrinsics: CameraIntrinsics, rotation: npt.ArrayLike, us: npt.ArrayLike,
               vs: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """(N, 3) facility-frame directions of pixels (us, vs) of a pinhole camera (OpenCV axes;
    `rotation` row-major 3x3, camera to facility); unit depth along the optical axis."""
    k = intrinsics
    us, vs = np.asarray(us, dtype=np.float64), np.asarray(vs, dtype=np.float64)
    camera = np.stack([(us - k.cx) / k.fx, (vs - k.cy) / k.fy, np.ones_like(us)], axis=1)
    return camera @ np.asarray(rotation, dtype=np.float64).reshape(3, 3).T


def project(intrinsics: CameraIntrinsics, rotation: npt.ArrayLike, position: npt.ArrayLike,
            points: npt.ArrayLike) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Where (N, 3) facility-frame points appear in a pinhole camera at `position` with `rotation`
    (as `pixel_rays`): their pixels (N, 2) (u, v) and their depths (N,) along the optical axis.
    A pixel means something only where its depth is positive; it may fall outside the image."""
    camera = ((np.atleast_2d(np.asarray(points, dtype=np.float64)) - np.asarray(position, dtype=np.float64))
              @ np.asarray(rotation, dtype=np.float64).reshape(3, 3))  # rows: R^T (p - c)
    k, z = intrinsics, camera[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.stack([k.fx * camera[:, 0] / z + k.cx, k.fy * camera[:, 1] / z + k.cy], axis=1), z


FLOOR_RANGE_M = 15.0
"""Farthest floor point `floor_point` gives: at 15 m a pixel of the 160 x 120 head camera spans
about a metre of floor, as coarse as a person's position is still worth tracking."""


def floor_point(frame: RgbdFrame, u: float, v: float, max_range_m: float = FLOOR_RANGE_M
                ) -> tuple[float, float, float] | None:
    """Where the ray through pixel (u, v) meets the floor (z = 0), None if it looks level or up or
    meets it beyond `max_range_m` of the camera. Places what stands on the floor beyond the depth
    camera's range from the image row of its feet."""
    position = np.asarray(frame.camera_position, dtype=np.float64)
    ray = pixel_rays(frame.intrinsics, frame.camera_rotation, [u], [v])[0]
    if ray[2] >= -1e-6 or not np.isfinite(ray).all() or position[2] <= 0.0:
        return None
    point = position + ray * (-position[2] / ray[2])
    if math.hypot(point[0] - position[0], point[1] - position[1]) > max_range_m:
        return None
    return float(point[0]), float(point[1]), 0.0


def box_depth(depth_mm: npt.NDArray[np.uint16], box: tuple[int, int, int, int], *,
              central_fraction: float = 0.5, percentile: float = 25.0, min_returns: int = 3) -> float | None:
    """Robust depth (metres) of a box's central region, None with fewer than `min_returns` returns.

    Args:
        depth_mm: (H, W) millimetres, 0 where no return.
        box: (u0, v0, u1, v1) inclusive pixel bounds; clipped to the image, which it must overlap.
        central_fraction: width and height of the region used, as a fraction of the box's.
        percentile: of the region's valid returns; low favours the object over its background.
        min_returns: fewer valid returns than this are noise, not a surface.
    """
    if not 0.0 < central_fraction <= 1.0 or not 0.0 <= percentile <= 100.0 or min_returns < 1:
        raise ValueError(f"central_fraction {central_fraction} must be in (0, 1], percentile {percentile} "
                         f"in 0..100, min_returns {min_returns} at least 1")
    height, width = depth_mm.shape
    u0, v0, u1, v1 = (int(b) for b in box)
    if u1 < u0 or v1 < v0:
        raise ValueError(f"empty box {box}")
    if u1 < 0 or v1 < 0 or u0 >= width or v0 >= height:
        raise ValueError(f"box {box} does not overlap the {width}x{height} image")
    u0, v0, u1, v1 = max(u0, 0), max(v0, 0), min(u1, width - 1), min(v1, height - 1)
    margin_u = (u1 - u0 + 1) * (1.0 - central_fraction) / 2.0
    margin_v = (v1 - v0 + 1) * (1.0 - central_fraction) / 2.0
    region = depth_mm[v0 + math.floor(margin_v): v1 + 1 - math.floor(margin_v),
                      u0 + math.floor(margin_u): u1 + 1 - math.floor(margin_u)]
    returns = region[region > 0]
    if returns.size < min_returns:
        return None
    return float(np.percentile(returns, percentile)) / 1000.0


def localize(frame: RgbdFrame, box: tuple[int, int, int, int], depth_mm: npt.NDArray[np.uint16] | None = None, *,
             central_fraction: float = 0.5, percentile: float = 25.0,
             min_returns: int = 3) -> tuple[float, float, float] | None:
    """Facility-frame (x, y, z) of the object in `box`, None when the box has no valid depth.

    Args:
        frame: the RGB-D frame the box was detected in (intrinsics, camera pose, depth).
        box: (u0, v0, u1, v1) inclusive pixel bounds, as `Detection.box`.
        depth_mm: the frame's decoded depth, to decode once for many boxes; None decodes it.
        central_fraction, percentile, min_returns: as `box_depth`.
    """
    depth = decode_depth_mm(frame) if depth_mm is None else depth_mm
    k = frame.intrinsics
    if depth.shape != (k.height, k.width):
        raise ValueError(f"depth image {depth.shape} does not match the intrinsics' {k.height}x{k.width}")
    z = box_depth(depth, box, central_fraction=central_fraction, percentile=percentile, min_returns=min_returns)
    if z is None:
        return None
    u0, v0, u1, v1 = box
    return back_project(frame, (u0 + u1) / 2.0, (v0 + v1) / 2.0, z)


def mask_points(frame: RgbdFrame, mask: npt.NDArray[np.bool_], depth_mm: npt.NDArray[np.uint16]
                ) -> npt.NDArray[np.float64]:
    """(N, 3) facility-frame points of the mask's pixels that have a depth return."""
    if mask.shape != depth_mm.shape:
        raise ValueError(f"mask {mask.shape} and depth {depth_mm.shape} differ in size")
    vs, us = np.nonzero(mask & (depth_mm > 0))
    z = depth_mm[vs, us].astype(np.float64) / 1000.0
    k = frame.intrinsics
    camera = np.stack([(us - k.cx) / k.fx * z, (vs - k.cy) / k.fy * z, z], axis=1)
    rotation = np.asarray(frame.camera_rotation, dtype=np.float64).reshape(3, 3)
    return camera @ rotation.T + np.asarray(frame.camera_position, dtype=np.float64)


def localize_mask(frame: RgbdFrame, mask: npt.NDArray[np.bool_], depth_mm: npt.NDArray[np.uint16], *,
                  min_returns: int = 3) -> tuple[float, float, float] | None:
    """Facility-frame centre of the object a pixel mask covers, None without depth returns on it.

    The camera sees the object's front: the mask's centroid at the median depth of its returns,
    pushed back along the optical axis by half the object's width (a flame, a plume or a person
    is about as deep as it is wide), so a fire is placed at its seat, not on its near side.
    """
    if mask.shape != depth_mm.shape:
        raise ValueError(f"mask {mask.shape} and depth {depth_mm.shape} differ in size")
    vs, us = np.nonzero(mask & (depth_mm > 0))
    if len(vs) < min_returns:
        return None
    z = float(np.median(depth_mm[vs, us])) / 1000.0
    cols = np.nonzero(mask.any(axis=0))[0]
    half_width = (cols[-1] - cols[0] + 1) * z / frame.intrinsics.fx / 2.0
    return back_project(frame, float(us.mean()), float(vs.mean()), z + half_width)
