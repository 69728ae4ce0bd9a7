"""Pipe inspection at checkpoints: the paper's Scenario 2 as a rule-based decision (L4).

At each checkpoint the robot looks with its thermal camera. The first look at a view stores
it as that view's baseline (the baseline patrol, L3). Later looks profile every pipe in view
along its axis and compare with the baseline's profile of the same stretch by arc length
(`thermal.profile_against`), so the robot need not stand where it stood then; baseline
samples over 30 degC under the pipe's nominal temperature read something else (a pipe beside
it, the wall) and are no reference; from other than the baseline's own pose, samples beside a
hotter pipe in the image are not read either (they may read that pipe). A peak
dT > tau_warning (15 degC) is a hot spot: its trend (dT/dt, time to T_limit) is tracked per
position, the nearest valve or pump is named as the root cause, and one alert goes out per
hot spot (again only if it cooled below the threshold and came back).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from robot_agent.decision.hazard_watch import HazardAlert
from robot_agent.memory.baselines import BaselineStore, camera_yaw
from robot_agent.perception.root_cause import root_cause
from robot_agent.perception.thermal import TAU_WARNING_C, decode_frame, pipe_profile, profile_against
from robot_agent.understanding.trend import HotSpotTracker
from shared.facility import Facility
from shared.messages import ThermalFrame

REFERENCE_BELOW_NOMINAL_C = 30.0
"""A baseline sample this far under its pipe's nominal temperature did not see the pipe."""
CRITICAL_RISE_C = 60.0
"""T_limit = the pipe's nominal temperature plus this (the paper's case peaks 60.8 degC over 65 degC)."""


@dataclass
class ThermalWatch:
    facility: Facility
    baselines: BaselineStore
    tau_warning: float = TAU_WARNING_C
    critical_rise_c: float = CRITICAL_RISE_C
    hot_spots: HotSpotTracker = field(default_factory=HotSpotTracker)
    _alerted: dict[int, str] = field(default_factory=dict)
    """Hot-spot track id -> the pipe it was alerted on."""

    def inspect(self, checkpoint_id: str, frame: ThermalFrame, now: float) -> list[HazardAlert]:
        """Look at the pipes from a checkpoint; ThermalFrameError for a frame that cannot be used."""
        img = decode_frame(frame)
        if not self.baselines.has(checkpoint_id, camera_yaw(frame.camera_rotation)):
            self.baselines.capture(checkpoint_id, frame)
            return []
        base = self.baselines.for_frame(checkpoint_id, frame)
        alerts = []
        for pipe in self.facility.pipes:
            now_profile = pipe_profile(frame, pipe, temp_c=img,
                                       masked_by=base.confusable(frame, pipe, self.facility.pipes))
            if not now_profile.visible:
                continue
            delta = profile_against(now_profile, base.pipe_profile(frame, pipe),
                                    min_reference_c=pipe.nominal_temp - REFERENCE_BELOW_NOMINAL_C)
            if not delta.visible:
                continue
            peak = delta.peak_position
            if delta.peak_value <= self.tau_warning:
                self._cooled(pipe.id, delta.points)
                continue
            cause = root_cause(self.facility, peak, pipe.id)
            temp = float(now_profile.temperature.max())
            spot = self.hot_spots.update(now, peak, float(delta.peak_value), cause.equipment_id if cause else None)
            if spot.track_id in self._alerted:
                continue
            self._alerted[spot.track_id] = pipe.id
            to_critical = spot.trend.time_to_critical(self.critical_rise_c)
            summary = (f"{pipe.id}: dT {delta.peak_value:.1f} degC over baseline (peak {temp:.1f} degC)"
                       + (f" at {cause.kind} {cause.equipment_id}" if cause else "")
                       + (f", critical in {to_critical / 60:.0f} min" if math.isfinite(to_critical) else ""))
            severity = min(1.0, float(delta.peak_value) / self.critical_rise_c)
            alerts.append(HazardAlert("thermal", peak, severity, 0, summary, f"hotspot-{spot.track_id}"))
        return alerts

    def _cooled(self, pipe_id: str, points: npt.NDArray[np.float64]) -> None:
        """Alerted hot spots of this pipe in view and below the threshold: a new rise is news again."""
        for track_id, on_pipe in list(self._alerted.items()):
            spot = self.hot_spots.tracks.get(track_id)
            if on_pipe == pipe_id and spot is not None and \
                    np.linalg.norm(points - np.asarray(spot.position), axis=1).min() <= self.hot_spots.gate_m:
                del self._alerted[track_id]

