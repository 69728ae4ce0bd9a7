"""Thermal anomaly detection (the paper's L1 "Thermal", Scenario 2: abnormal pipe temperature).

* `decode_frame`: a `shared.messages.ThermalFrame` (little-endian uint16 centikelvin, the
  Lepton's TLinear output) to a float32 (H, W) degC image, validated: wrong sizes, a
  non-finite camera pose, and absurd temperatures raise ThermalFrameError (the rotation is
  a rotation by construction: `ThermalFrame` refuses any other).
* `anomaly`: baseline comparison, dT(x, y) = T_current - T_baseline, the warning mask
  dT > tau_warning (15 degC by default), its largest blob's bounding box.
* `pipe_profile`: temperatures sampled along a pipe's 3D polyline (at the pipe's height),
  projected into the image with the frame's camera pose (OpenCV convention, camera to
  facility) and intrinsics; only samples in front of the camera and inside the image count,
  and, seen from other than the baseline's pose, those clear of hotter pipes (`hotter_pipes`).
  The profile's peak (of dT when a baseline is given) gives a position on the pipe, which
  `robot_agent.perception.root_cause` matches to the facility's valves and pumps.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from robot_agent.perception.localize import project
from shared.facility import Pipe
from shared.messages import ThermalFrame

ZERO_C_CK = 27315
"""Centikelvin of 0 degC (TLinear)."""
NEIGHBOUR_PX = 3.0
"""A pipe's sample this near a hotter pipe's projection may read that pipe (pipes a pixel wide
far off, and the optics' blur). From the baseline's own pose such a pixel reads the same mix as
in the baseline; from another (baselines are kept per 45 degrees of heading) it need not: in
trials the thermal-oil line seen along the rack from 38 m, 2 px from the steam main, read
142 degC and was alerted as 80 degC over its baseline."""
SAME_VIEW_M = 0.05
SAME_VIEW_RAD = math.radians(0.5)
MIN_PLAUSIBLE_C = -60.0
"""Colder than this no factory surface reads: a dead or mis-scaled frame (0 ck is -273 degC)."""
MAX_PLAUSIBLE_C = 400.0
"""TLinear high resolution saturates at 382.2 degC (flames read that), so nothing hotter."""
TAU_WARNING_C = 15.0

FloatImage = npt.NDArray[np.float32]


class ThermalFrameError(ValueError):
    """A thermal frame or image that cannot be used (wrong size, non-finite, absurd values)."""


def validate_image(temp_c: npt.ArrayLike, shape: tuple[int, int] | None = None,
                   what: str = "thermal image") -> FloatImage:
    """A finite, plausible 2D degC image as float32; ThermalFrameError otherwise."""
    t = np.asarray(temp_c)
    if t.ndim != 2 or t.size == 0:
        raise ThermalFrameError(f"{what} must be a non-empty 2D array, got shape {t.shape}")
    if shape is not None and t.shape != tuple(shape):
        raise ThermalFrameError(f"{what} is {t.shape[1]}x{t.shape[0]}, expected {shape[1]}x{shape[0]}")
    t = t.astype(np.float32, copy=False)
    bad = ~np.isfinite(t)
    if bad.any():
        raise ThermalFrameError(f"{what} holds {int(bad.sum())} non-finite temperatures")
    lo, hi = float(t.min()), float(t.max())
    if lo < MIN_PLAUSIBLE_C or hi > MAX_PLAUSIBLE_C:
        raise ThermalFrameError(f"{what} spans {lo:.1f}..{hi:.1f} degC, outside the plausible "
                                f"{MIN_PLAUSIBLE_C:g}..{MAX_PLAUSIBLE_C:g} degC")
    return t


def decode_frame(frame: ThermalFrame, expected_size: tuple[int, int] | None = None) -> FloatImage:
    """The validated (H, W) float32 degC image of a ThermalFrame.

    Args:
        expected_size: (width, height) the camera should deliver, e.g. (160, 120); None skips.

    Raises:
        ThermalFrameError: wrong size, a byte count that does not match the intrinsics, a bad
            camera pose, or temperatures outside MIN/MAX_PLAUSIBLE_C.
    """
    k = frame.intrinsics
    w, h = int(k.width), int(k.height)
    if w <= 0 or h <= 0:
        raise ThermalFrameError(f"frame of {frame.robot_id}: size {w}x{h}")
    if expected_size is not None and (w, h) != tuple(expected_size):
        raise ThermalFrameError(f"frame of {frame.robot_id} is {w}x{h}, expected "
                                f"{expected_size[0]}x{expected_size[1]}")
    if len(frame.centikelvin) != 2 * w * h:
        raise ThermalFrameError(f"frame of {frame.robot_id} holds {len(frame.centikelvin)} bytes, "
                                f"expected {2 * w * h} for {w}x{h}")
    pose = np.array(tuple(frame.camera_position) + tuple(frame.camera_rotation), dtype=float)
    if pose.shape != (12,) or not np.all(np.isfinite(pose)):
        raise ThermalFrameError(f"frame of {frame.robot_id}: non-finite or malformed camera pose")
    if not all(math.isfinite(v) and v > 0 for v in (k.fx, k.fy)):
        raise ThermalFrameError(f"frame of {frame.robot_id}: focal lengths {k.fx}, {k.fy}")
    ck = np.frombuffer(frame.centikelvin, dtype="<u2").reshape(h, w)
    temp = (ck.astype(np.float32) - ZERO_C_CK) / np.float32(100.0)
    return validate_image(temp, what=f"frame of {frame.robot_id}")


@dataclass(frozen=True)
class ThermalAnomaly:
    """Baseline comparison of one image.

    Attributes:
        delta: (H, W) float32 dT = current - baseline, degC.
        max_delta: the largest dT, degC.
        max_pixel: (u, v) column and row of it.
        mask: (H, W) bool, dT > tau_warning.
        bbox: (u0, v0, u1, v1) inclusive box of the largest warning blob, None without one.
        blob_pixels: pixels of that blob.
        tau_warning: the threshold used.
    """

    delta: FloatImage
    max_delta: float
    max_pixel: tuple[int, int]
    mask: npt.NDArray[np.bool_]
    bbox: tuple[int, int, int, int] | None
    blob_pixels: int
    tau_warning: float

    @property
    def warning(self) -> bool:
        return self.bbox is not None


def anomaly(frame_c: npt.ArrayLike, baseline_c: npt.ArrayLike, tau_warning: float = TAU_WARNING_C,
            min_pixels: int = 2) -> ThermalAnomaly:
    """dT map against the stored baseline of the same checkpoint and view.

    Blobs of fewer than `min_pixels` warning pixels (noise, a pixel of misregistration) are
    left out of the mask and the box.
    """
    cur = validate_image(frame_c, what="current image")
    base = validate_image(baseline_c, shape=cur.shape, what="baseline image")
    if not (math.isfinite(tau_warning) and tau_warning > 0):
        raise ValueError(f"tau_warning {tau_warning} must be > 0")
    delta = cur - base
    idx = int(np.argmax(delta))
    v, u = divmod(idx, delta.shape[1])
    raw = (delta > tau_warning).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(raw, connectivity=8)
    keep = [i for i in range(1, n) if stats[i, cv2.CC_STAT_AREA] >= min_pixels]
    mask = np.isin(labels, keep) if keep else np.zeros(delta.shape, dtype=bool)
    bbox, pixels = None, 0
    if keep:
        best = max(keep, key=lambda i: stats[i, cv2.CC_STAT_AREA])
        x, y, w, h, pixels = (int(s) for s in stats[best])
        bbox = (x, y, x + w - 1, y + h - 1)
    return ThermalAnomaly(delta, float(delta[v, u]), (u, v), mask, bbox, pixels, float(tau_warning))


@dataclass(frozen=True)
class PipeProfile:
    """Temperatures along the visible part of a pipe.

    Attributes:
        pipe_id: the pipe.
        s: (N,) arc length along the pipe's polyline of each visible sample, metres.
        points: (N, 3) facility-frame positions of the samples.
        uv: (N, 2) their pixel coordinates (column, row).
        temperature: (N,) degC read at each sample.
        delta: (N,) dT against the baseline, or None when none was given.
        peak_index: index of the peak (of delta when given, else of temperature), -1 when
            nothing of the pipe is visible.
    """

    pipe_id: str
    s: npt.NDArray[np.float64]
    points: npt.NDArray[np.float64]
    uv: npt.NDArray[np.float64]
    temperature: npt.NDArray[np.float32]
    delta: npt.NDArray[np.float32] | None
    peak_index: int

    @property
    def visible(self) -> bool:
        return self.peak_index >= 0

    @property
    def values(self) -> npt.NDArray[np.float32]:
        return self.delta if self.delta is not None else self.temperature

    @property
    def peak_value(self) -> float:
        return float(self.values[self.peak_index]) if self.visible else math.nan

    @property
    def peak_s(self) -> float:
        return float(self.s[self.peak_index]) if self.visible else math.nan

    @property
    def peak_position(self) -> tuple[float, float, float] | None:
        """Facility-frame position of the peak on the pipe, None when the pipe is out of view."""
        if not self.visible:
            return None
        p = self.points[self.peak_index]
        return (float(p[0]), float(p[1]), float(p[2]))


def pipe_profile(frame: ThermalFrame, pipe: Pipe, temp_c: npt.ArrayLike | None = None,
                 baseline_c: npt.ArrayLike | None = None, step: float = 0.05,
                 min_depth: float = 0.3, smooth: int = 5, masked_by: Sequence[Pipe] = ()) -> PipeProfile:
    """Sample the image along the pipe's axis, projected with the frame's pose and intrinsics.

    Args:
        frame: gives the camera pose and intrinsics (and the image unless `temp_c` is given).
        temp_c: the decoded image, to save decoding twice.
        baseline_c: the view's baseline; the profile then holds dT and peaks on it.
        step: sample spacing along the pipe, metres.
        min_depth: samples nearer than this along the optical axis are dropped.
        smooth: the peak is taken on a moving average of this many samples (odd), so one
            noisy pixel does not move it; the values returned are not smoothed.
        masked_by: pipes a pixel of this one may read instead (`hotter_pipes`): samples
            within NEIGHBOUR_PX of where one of them projects are dropped.
    """
    img = decode_frame(frame) if temp_c is None else validate_image(temp_c)
    k = frame.intrinsics
    if img.shape != (k.height, k.width):
        raise ThermalFrameError(f"image {img.shape} does not match the frame's {k.width}x{k.height}")
    base = None if baseline_c is None else validate_image(baseline_c, shape=img.shape, what="baseline image")
    s, world = pipe.axis_samples(step)
    uv, z = project(k, frame.camera_rotation, frame.camera_position, world)
    u, v = uv[:, 0], uv[:, 1]
    ok = (z > min_depth) & (u >= 0) & (u < k.width) & (v >= 0) & (v < k.height)
    if masked_by and ok.any():
        ok[ok] = _clear_of(masked_by, frame, uv[ok], step, min_depth)
    s, world, u, v = s[ok], world[ok], u[ok], v[ok]
    cols = np.clip(u.astype(int), 0, k.width - 1)
    rows = np.clip(v.astype(int), 0, k.height - 1)
    temp = img[rows, cols]
    delta = None if base is None else (temp - base[rows, cols])
    peak = _peak(s, delta if delta is not None else temp, smooth)
    return PipeProfile(pipe.id, s, world, np.stack([u, v], axis=1), temp, delta, peak)


def hotter_pipes(pipe: Pipe, plant_pipes: Sequence[Pipe]) -> list[Pipe]:
    """The plant's pipes that run hotter than `pipe`: a pixel of `pipe` beside one of them may
    read it, and so read hot."""
    return [q for q in plant_pipes if q.nominal_temp > pipe.nominal_temp]


def same_view(a_position: Sequence[float], a_rotation: Sequence[float], b_position: Sequence[float],
              b_rotation: Sequence[float]) -> bool:
    """Whether two camera poses see the plant the same way, pixel for pixel (SAME_VIEW_M, SAME_VIEW_RAD)."""
    ra, rb = np.reshape(a_rotation, (3, 3)), np.reshape(b_rotation, (3, 3))
    turn = math.acos(float(np.clip((np.trace(ra.T @ rb) - 1.0) / 2.0, -1.0, 1.0)))
    return math.dist(a_position, b_position) <= SAME_VIEW_M and turn <= SAME_VIEW_RAD


def _clear_of(pipes: Sequence[Pipe], frame: ThermalFrame, uv: npt.NDArray[np.float64], step: float,
              min_depth: float) -> npt.NDArray[np.bool_]:
    """Which pixels `uv` lie farther than NEIGHBOUR_PX from where every one of `pipes` projects."""
    clear = np.ones(len(uv), dtype=bool)
    for other in pipes:
        _, world = other.axis_samples(step)
        ouv, oz = project(frame.intrinsics, frame.camera_rotation, frame.camera_position, world)
        ouv = ouv[oz > min_depth]
        if len(ouv):
            clear &= cKDTree(ouv).query(uv, distance_upper_bound=NEIGHBOUR_PX)[0] > NEIGHBOUR_PX
    return clear


def _peak(s: npt.NDArray[np.float64], vals: npt.NDArray[np.float32], smooth: int) -> int:
    """Index of a profile's peak, -1 for an empty profile.

    The peak is taken on a moving average of `smooth` samples, so one noisy pixel does not
    move it; a valve body reads one temperature across its width, so the centre of the
    contiguous half-maximum run around the maximum is taken, not its first sample.
    """
    if not len(vals):
        return -1
    w = max(1, int(smooth) | 1)
    sm = np.convolve(vals, np.ones(w) / w, mode="same") if len(vals) >= w else vals
    peak = int(np.argmax(sm))
    floor = float(np.median(sm))
    half = floor + 0.5 * (float(sm[peak]) - floor)
    lo = hi = peak
    while lo > 0 and sm[lo - 1] >= half and s[peak] - s[lo - 1] < 3.0:
        lo -= 1
    while hi < len(sm) - 1 and sm[hi + 1] >= half and s[hi + 1] - s[peak] < 3.0:
        hi += 1
    centre = 0.5 * (s[lo] + s[hi])
    return lo + int(np.argmin(np.abs(s[lo:hi + 1] - centre)))


def profile_against(current: PipeProfile, baseline: PipeProfile, max_gap_m: float = 0.15,
                    smooth: int = 5, min_reference_c: float = -math.inf) -> PipeProfile:
    """dT along the pipe by arc length: `current` minus `baseline` read at the same s.

    Unlike a pixel difference this does not need the robot back at the baseline's exact
    pose: both profiles are placed on the pipe by their own camera poses, so a view a few
    centimetres or degrees off compares the same stretch of pipe. Samples farther than
    `max_gap_m` from any baseline sample are dropped (that stretch was not in the baseline's
    view). Baseline samples colder than `min_reference_c` are no reference either: they
    read something other than the pipe (a neighbour a few pixels off, the wall behind it).
    The peak is found as `pipe_profile` finds it.
    """
    if current.pipe_id != baseline.pipe_id:
        raise ValueError(f"profiles of different pipes: {current.pipe_id} and {baseline.pipe_id}")
    plausible = baseline.temperature >= min_reference_c
    if not (current.visible and baseline.visible and plausible.any()):
        return PipeProfile(current.pipe_id, current.s[:0], current.points[:0], current.uv[:0],
                           current.temperature[:0], current.temperature[:0], -1)
    order = np.argsort(baseline.s[plausible])
    bs, bt = baseline.s[plausible][order], baseline.temperature[plausible][order]
    near = np.abs(current.s[:, None] - bs[None, :]).min(axis=1) <= max_gap_m
    s = current.s[near]
    delta = (current.temperature[near] - np.interp(s, bs, bt)).astype(np.float32)
    peak = _peak(s, delta, smooth)
    return PipeProfile(current.pipe_id, s, current.points[near], current.uv[near], current.temperature[near],
                       delta, peak)
