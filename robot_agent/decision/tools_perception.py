"""The eight perception tools: what the robot sees now, from the layers that already ran.

The agent runs perception on every frame (L1) and folds it into tracks and stages (L2); these
tools read the results from `ctx.percepts` rather than running the networks again, and the
thermal ones profile the latest thermal frame against the view's baseline (L3).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np

from robot_agent.decision.context import XY, Percepts, ToolContext
from robot_agent.decision.tools import Range, ToolError, by_id, distance, rounded, tool, xy_list
from robot_agent.memory.baselines import Baseline, MissingBaseline
from robot_agent.memory.personnel import Match
from robot_agent.perception.pipeline import Sighting
from robot_agent.perception.thermal import (
    TAU_WARNING_C, FloatImage, PipeProfile, ThermalFrameError, anomaly, decode_frame, hotter_pipes, pipe_profile,
    profile_against,
)
from robot_agent.understanding.fire_stage import SMOKE_DENSITIES, FireStageConfig
from robot_agent.understanding.tracks import Track
from shared.facility import Pipe
from shared.messages import ThermalFrame

SAME_OBJECT_M = 3.0
"""A frame's sighting within this of a track is taken for the track's object."""
DEPTH_RANGE_M = 6.0
"""The head camera's depth range (RealSense D455): beyond it a detection has no position."""
PROFILE_SAMPLES = 16


def find_track(ctx: ToolContext, track_id: str, kind: str | None = None) -> Track:
    """The confirmed track with this id (of this kind); ToolError naming the ones there are."""
    tracks = [t for t in ctx.percepts.tracks if kind is None or t.kind == kind]
    for t in tracks:
        if t.track_id == track_id:
            return t
    raise ToolError(f"no confirmed {kind or ''} track {track_id!r} now (tracks: "
                    f"{[t.track_id for t in tracks] or 'none'}); it may be out of sight or gone")


def nearest_sighting(p: Percepts, kind: str, xy: XY) -> Sighting | None:
    """The latest frame's placed sighting of `kind` nearest `xy`, within SAME_OBJECT_M."""
    near = [s for s in p.sightings if s.kind == kind and s.world is not None and distance(s.world, xy) <= SAME_OBJECT_M]
    return min(near, key=lambda s: distance(s.world, xy), default=None)


def in_view(p: Percepts, xy: XY) -> bool:
    """The point lies inside the head camera's horizontal field of view and range."""
    d = distance(p.pose, xy)
    bearing = math.atan2(xy[1] - p.pose[1], xy[0] - p.pose[0]) - p.pose[2]
    off = abs((bearing + math.pi) % (2 * math.pi) - math.pi)
    return d <= p.camera_range_m and (d < 0.5 or off <= p.camera_hfov / 2)


def bearing_deg(p: Percepts, xy: XY) -> float:
    """The facility-frame bearing of `xy` from the robot, whole degrees."""
    return rounded(math.degrees(math.atan2(xy[1] - p.pose[1], xy[0] - p.pose[0])), 0)


def seen_at(p: Percepts, kind: str, xy: XY) -> bool:
    """A fire (or smoke) at `xy`: tracked or placed within SAME_OBJECT_M of it, or, while the
    point is in view beyond depth range, detected in the frame where depth cannot place it."""
    if any(t.kind == kind and distance(t.position, xy) <= SAME_OBJECT_M for t in p.tracks):
        return True
    if nearest_sighting(p, kind, xy) is not None:
        return True
    far = in_view(p, xy) and distance(p.pose, xy) > DEPTH_RANGE_M - SAME_OBJECT_M
    return far and any(s.kind == kind and s.world is None for s in p.sightings)


def _track_row(p: Percepts, t: Track) -> dict[str, Any]:
    row: dict[str, Any] = {"track_id": t.track_id, "position": xy_list(t.position)}
    if t.kind == "person":
        row.update(velocity=xy_list(t.velocity), speed_mps=rounded(math.hypot(*t.velocity)))
    else:
        row["severity"] = rounded(float(t.attributes.get("severity", 0.0)), 4)
    return {**row, "distance_m": rounded(distance(p.pose, t.position), 1), "age_s": rounded(p.now - t.last_seen, 1)}


@tool("perception")
def perception_fire_smoke(ctx: ToolContext, x: float | None = None, y: float | None = None) -> dict[str, Any]:
    """Fire and smoke in the latest camera frame (the detector's S = area ratio x confidence) and the confirmed fire and smoke tracks.

    Args:
        x: optional point to check, facility x in metres (give y too): is it in the camera's view, and is a fire tracked near it.
        y: optional point to check, facility y in metres.

    Returns:
        robot [x, y, yaw], frame_age_s, frame {fires, max_fire_severity, smoke, max_smoke_severity}, fire_tracks and smoke_tracks [{track_id, position, severity, distance_m, age_s}], and for a point: point {in_view, distance_m, fire_there, smoke_there} (tracked within 3 m of it, or in the frame beyond depth range while it is in view).
    """
    p = ctx.percepts
    if (x is None) != (y is None):
        raise ToolError("give both x and y, or neither")
    frame = {kind: [s.severity for s in p.sightings if s.kind == kind] for kind in ("fire", "smoke")}
    out: dict[str, Any] = {
        "robot": xy_list(p.pose),
        "frame_age_s": rounded(p.now - p.frame_stamp, 1) if math.isfinite(p.frame_stamp) else None,
        "frame": {"fires": len(frame["fire"]), "max_fire_severity": rounded(max(frame["fire"], default=0.0), 4),
                  "smoke": len(frame["smoke"]), "max_smoke_severity": rounded(max(frame["smoke"], default=0.0), 4)},
        "fire_tracks": [_track_row(p, t) for t in p.tracks if t.kind == "fire"],
        "smoke_tracks": [_track_row(p, t) for t in p.tracks if t.kind == "smoke"],
    }
    if x is not None and y is not None:
        out["point"] = {"in_view": in_view(p, (x, y)), "distance_m": rounded(distance(p.pose, (x, y)), 1),
                        "fire_there": seen_at(p, "fire", (x, y)), "smoke_there": seen_at(p, "smoke", (x, y))}
    return out


@tool("perception")
def perception_smoke_density(ctx: ToolContext, x: float, y: float,
                             radius_m: Annotated[float, Range(0.5, 20.0)] = 3.0) -> dict[str, Any]:
    """Smoke around a point: the paper's light / medium / dense, from the detector's masks and from S_smoke of the smoke tracks.

    Args:
        x: facility x of the point, metres.
        y: facility y of the point, metres.
        radius_m: how far from the point smoke counts.

    Returns:
        s_smoke (largest S of a smoke track near), density (none/light/medium/dense by S), detector_density (densest class the detector's mask gave in the frame, "" if none), tracks (smoke tracks near).
    """
    p = ctx.percepts
    tracks = [t for t in p.tracks if t.kind == "smoke" and distance(t.position, (x, y)) <= radius_m]
    frame = [s for s in p.sightings if s.kind == "smoke" and (s.world is None or distance(s.world, (x, y)) <= radius_m)]
    s_smoke = max([float(t.attributes.get("severity", 0.0)) for t in tracks] + [s.severity for s in frame], default=0.0)
    cfg = FireStageConfig()
    density = SMOKE_DENSITIES[sum(s_smoke >= th for th in (cfg.smoke_visible, cfg.smoke_medium, cfg.smoke_dense))]
    classes = [s.density for s in frame if s.density in SMOKE_DENSITIES]
    return {"s_smoke": rounded(s_smoke, 4), "density": density,
            "detector_density": max(classes, key=SMOKE_DENSITIES.index, default=""),
            "tracks": [_track_row(p, t) for t in tracks]}


@tool("perception")
def perception_depth_localize(ctx: ToolContext, track_id: str) -> dict[str, Any]:
    """Where a tracked fire, smoke plume or person is, in 3D, from the depth of its pixels in the latest frame (else from its track).

    Args:
        track_id: the track to place, as perception_fire_smoke or perception_person_detect name it.

    Returns:
        track_id, kind, position [x, y, z] (metres, facility frame), source ("depth" of this frame or "track"), std_m (the track's position uncertainty), distance_m and bearing_deg from the robot, robot [x, y, yaw].
    """
    p = ctx.percepts
    t = find_track(ctx, track_id)
    seen = nearest_sighting(p, t.kind, t.position)
    position = seen.world if seen is not None else (*t.position, float(t.attributes.get("z", 0.0)))
    return {"track_id": t.track_id, "kind": t.kind, "position": xy_list(position),
            "source": "depth" if seen is not None else "track",
            "std_m": rounded(math.sqrt(max(np.linalg.eigvalsh(t.cov).max(), 0.0))),
            "distance_m": rounded(distance(p.pose, position), 1), "bearing_deg": bearing_deg(p, position),
            "robot": xy_list(p.pose)}


@tool("perception")
def perception_person_detect(ctx: ToolContext) -> dict[str, Any]:
    """People the robot tracks: position, velocity, the zone they are in, how far they are; and the person-sized things the head lidar sees all round.

    Returns:
        robot [x, y, yaw], frame_people (people in the latest frame), people [{track_id, position, velocity, speed_mps, zone, distance_m, age_s}], lidar [{position, distance_m, bearing_deg}] (not identified: beside and behind the robot too).
    """
    p = ctx.percepts
    people = []
    for t in p.tracks:
        if t.kind == "person":
            zone = ctx.facility.zone_at(*t.position)
            people.append({**_track_row(p, t), "zone": zone.id if zone else None})
    lidar = [{"position": xy_list(xy), "distance_m": rounded(distance(p.pose, xy), 1),
              "bearing_deg": bearing_deg(p, xy)}
             for xy in p.lidar_people]
    return {"robot": xy_list(p.pose), "frame_people": sum(s.kind == "person" for s in p.sightings), "people": people,
            "lidar": lidar}


@tool("perception")
def perception_person_reid(ctx: ToolContext, track_id: str) -> dict[str, Any]:
    """Who a tracked person is: the re-identification embeddings' match against the personnel database (cosine >= 0.7), voted over the frames that saw them near and whole.

    Args:
        track_id: a person track, as perception_person_detect names it.

    Returns:
        track_id, identified (false while no frame was near enough), known (matched an enrolled person), person_id, role, authorized, votes, similarity.
    """
    t = find_track(ctx, track_id, "person")
    match, votes = identity(ctx.percepts, t)
    if match is None:
        return {"track_id": track_id, "identified": False, "known": False, "person_id": None, "role": None,
                "authorized": False, "votes": 0, "similarity": 0.0,
                "note": "not near enough or not whole in view to identify; approach within about 6 m"}
    return {"track_id": track_id, "identified": True, "known": match.person_id is not None,
            "person_id": match.person_id, "role": match.role, "authorized": match.authorized, "votes": votes,
            "similarity": rounded(match.similarity)}


def identity(p: Percepts, t: Track) -> tuple[Match | None, int]:
    """(who, votes) of a person track: the vote of the frames that identified them, else the
    latest frame's match (one vote); (None, 0) while no frame was near enough."""
    who = p.identities.get(t.track_id)
    if who is not None:
        return Match(who.person_id, who.similarity, who.role, who.authorized), who.votes
    seen = nearest_sighting(p, "person", t.position)
    return (seen.match, 1) if seen is not None and seen.match is not None else (None, 0)


# ---------------------------------------------------------------- thermal


def pipe_by_id(ctx: ToolContext, pipe_id: str) -> Pipe:
    return by_id(ctx.facility.pipes, pipe_id, "pipe")


@dataclass(frozen=True)
class ThermalView:
    """The latest thermal frame decoded, the stored baseline of its view (None without one),
    and the plant's pipes (a pixel beside a hotter one may read that pipe)."""

    frame: ThermalFrame
    image: FloatImage
    baseline: Baseline | None
    pipes: Sequence[Pipe]

    def pipe_delta(self, pipe: Pipe) -> tuple[PipeProfile, str]:
        """(profile, reference) of dT along the visible part of a pipe; ToolError when it is out of view.

        Against the view's baseline where one is stored (read at the same arc length, so the
        robot need not stand where it stood then), else against the pipe's nominal temperature;
        from other than the baseline's pose, samples beside a hotter pipe are not read.
        """
        base = self.baseline
        if base is not None:
            now = pipe_profile(self.frame, pipe, temp_c=self.image, masked_by=base.confusable(self.frame, pipe, self.pipes))
            delta = profile_against(now, base.pipe_profile(self.frame, pipe))
            if delta.visible:
                return delta, "baseline"
        nominal = pipe_profile(self.frame, pipe, temp_c=self.image, baseline_c=np.full_like(self.image, pipe.nominal_temp),
                               masked_by=hotter_pipes(pipe, self.pipes))
        if not nominal.visible:
            raise ToolError(f"pipe {pipe.id} is not in the thermal camera's view (or only beside a hotter pipe)")
        return nominal, "nominal"


def thermal_view(ctx: ToolContext) -> ThermalView:
    """The latest thermal frame and its view's baseline; ToolError without a usable frame."""
    p, watch = ctx.percepts, ctx.thermal_watch
    if p.thermal is None:
        raise ToolError("no thermal frame yet")
    try:
        image = decode_frame(p.thermal)
    except ThermalFrameError as exc:
        raise ToolError(f"the latest thermal frame is unusable: {exc}") from None
    baseline = None
    if watch is not None and p.checkpoint is not None:
        try:
            baseline = watch.baselines.for_frame(p.checkpoint, p.thermal)
        except MissingBaseline:
            pass  # profiled against the pipe's nominal temperature instead
    return ThermalView(p.thermal, image, baseline, ctx.facility.pipes)


def _peak(profile: PipeProfile) -> dict[str, Any]:
    i = profile.peak_index
    return {"s_m": rounded(profile.peak_s), "position": xy_list(profile.peak_position),
            "temp_c": rounded(profile.temperature[i], 1), "delta_c": rounded(profile.peak_value, 1)}


def tau_warning(ctx: ToolContext) -> float:
    return ctx.thermal_watch.tau_warning if ctx.thermal_watch is not None else TAU_WARNING_C


@tool("perception")
def perception_thermal_scan(ctx: ToolContext) -> dict[str, Any]:
    """Compare the latest thermal image with the stored baseline of this checkpoint's view: Anomaly = {(x, y) : dT(x, y) > tau_warning}, and each visible pipe's hottest stretch.

    Returns:
        checkpoint, reference ("baseline" or "nominal" where this view has no baseline), tau_warning_c, max_delta_c and warning_pixels (image against the baseline), hot_spots [{pipe_id, s_m, position, temp_c, delta_c}] with dT above tau_warning, pipes_in_view.
    """
    view, tau = thermal_view(ctx), tau_warning(ctx)
    base = view.baseline
    out: dict[str, Any] = {"checkpoint": ctx.percepts.checkpoint, "tau_warning_c": tau,
                           "reference": "baseline" if base is not None else "nominal",
                           "max_delta_c": None, "warning_pixels": None}
    if base is not None and base.temp_c.shape == view.image.shape:
        a = anomaly(view.image, base.temp_c, tau)
        out["max_delta_c"], out["warning_pixels"] = rounded(a.max_delta, 1), int(a.mask.sum())
    hot, seen = [], []
    for pipe in ctx.facility.pipes:
        try:
            profile, _ = view.pipe_delta(pipe)
        except ToolError:
            continue  # out of view
        seen.append(pipe.id)
        if profile.peak_value > tau:
            hot.append({"pipe_id": pipe.id, **_peak(profile)})
    out["hot_spots"], out["pipes_in_view"] = hot, seen
    return out


@tool("perception")
def perception_thermal_mapping(ctx: ToolContext, pipe_id: str) -> dict[str, Any]:
    """Temperature profile along a pipe's axis in the latest thermal image, and where it deviates most (often a faulty valve, pump or blockage).

    Args:
        pipe_id: the pipe to profile (facility pipe id).

    Returns:
        pipe_id, medium, nominal_c, reference ("baseline" or "nominal"), visible_m [from, to] (arc length along the pipe), peak {s_m, position, temp_c, delta_c}, profile [[s_m, temp_c, delta_c], ...] (at most 16 samples).
    """
    pipe = pipe_by_id(ctx, pipe_id)
    profile, reference = thermal_view(ctx).pipe_delta(pipe)
    pick = np.unique(np.linspace(0, len(profile.s) - 1, PROFILE_SAMPLES).round().astype(int))
    return {"pipe_id": pipe.id, "medium": pipe.medium, "nominal_c": pipe.nominal_temp, "reference": reference,
            "visible_m": [rounded(profile.s[0]), rounded(profile.s[-1])], "peak": _peak(profile),
            "profile": [[rounded(profile.s[i]), rounded(profile.temperature[i], 1), rounded(profile.values[i], 1)]
                        for i in pick]}


@tool("perception")
def perception_thermal_trend(ctx: ToolContext, pipe_id: str) -> dict[str, Any]:
    """Track a pipe's hot spot over time: each call folds the latest image's peak dT into the hot spot's Kalman filter on [dT, dT/dt].

    Args:
        pipe_id: the pipe whose hot spot to follow.

    Returns:
        pipe_id, hot_spot (its id for reasoning_time_to_critical), delta_c (filtered), measured_delta_c (this image), rate_c_per_min, measurements, span_s, projected_delta_5min_c.
    """
    watch = ctx.thermal_watch
    if watch is None:
        raise ToolError("this robot keeps no hot-spot trends (no thermal watch)")
    view = thermal_view(ctx)
    profile, _ = view.pipe_delta(pipe_by_id(ctx, pipe_id))
    t = view.frame.stamp
    spot = watch.hot_spots.nearest(profile.peak_position)
    if spot is None or spot.last_seen < t:  # one measurement per image
        spot = watch.hot_spots.update(t, profile.peak_position, profile.peak_value)
    trend = spot.trend
    return {"pipe_id": pipe_id, "hot_spot": spot.track_id, "delta_c": rounded(trend.temperature, 1),
            "measured_delta_c": rounded(profile.peak_value, 1), "rate_c_per_min": rounded(trend.rate * 60.0),
            "measurements": trend.updates, "span_s": rounded(t - spot.history[0][0], 1),
            "projected_delta_5min_c": rounded(trend.projected(300.0), 1)}


PERCEPTION_TOOLS = (perception_fire_smoke, perception_smoke_density, perception_depth_localize,
                    perception_person_detect, perception_person_reid, perception_thermal_scan,
                    perception_thermal_mapping, perception_thermal_trend)
