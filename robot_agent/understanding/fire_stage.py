"""The paper's four-stage fire model (L2 "Severity Assessment"):
Stage = f(S_fire, S_smoke, dS/dt, t_duration).

Stages: incipient (heat or smoke, no visible flame), growth (a visible flame that is spreading),
fully developed (a large or steady flame, or dense smoke), decay (a flame shrinking from its peak,
or gone after one, with smoke or heat left); "none" before any evidence and after a fire is out.

The paper names the inputs but gives no thresholds, so the defaults below are ours. dS/dt is the
slope of a least-squares line through the last `window_s` seconds of S_fire, and it is judged
relative to S (d ln S / dt): a robot's distance to a fire scales the apparent area, not its
relative growth. A flame that has stayed flat for `plateau_s` counts as fully developed however
small it looks (fuel-limited burning), which is where t_duration enters.

Feed one estimator per fire (e.g. per `tracks.Track`), with S of that fire's detections.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

STAGES = ("none", "incipient", "growth", "fully_developed", "decay")
SMOKE_DENSITIES = ("none", "light", "medium", "dense")


@dataclass(frozen=True)
class FireStageConfig:
    """Thresholds; S values are the paper's severities (area fraction x confidence), rates per second.

    flame_visible, smoke_visible: S_fire, S_smoke at which a flame, smoke counts as seen.
    smoke_medium, smoke_dense: S_smoke from which smoke is medium, dense (the paper's density).
    developed_fire: S_fire of a flame large enough to be fully developed on sight.
    rise_rel, fall_rel: d ln S_fire / dt beyond which the flame is growing, shrinking.
    decay_fraction: a flame below this fraction of its peak S_fire, and not growing, is decaying.
    plateau_s: a flame visible this long and not growing is fully developed.
    window_s, min_points: the slope's window, and the fewest observations it needs; it also
        needs them to span half the window, else the rate is unknown.
    """

    flame_visible: float = 1e-3
    smoke_visible: float = 1e-3
    smoke_medium: float = 0.05
    smoke_dense: float = 0.15
    developed_fire: float = 0.05
    rise_rel: float = 0.01
    fall_rel: float = 0.01
    decay_fraction: float = 0.7
    plateau_s: float = 30.0
    window_s: float = 10.0
    min_points: int = 4

    def __post_init__(self) -> None:
        for name in ("flame_visible", "smoke_visible", "smoke_medium", "smoke_dense", "developed_fire",
                     "rise_rel", "fall_rel", "plateau_s", "window_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"FireStageConfig.{name} must be a positive number, got {value}")
        if not self.smoke_visible <= self.smoke_medium <= self.smoke_dense:
            raise ValueError("FireStageConfig needs smoke_visible <= smoke_medium <= smoke_dense")
        if not 0.0 < self.decay_fraction < 1.0:
            raise ValueError(f"FireStageConfig.decay_fraction must be in (0, 1), got {self.decay_fraction}")
        if self.min_points < 2:
            raise ValueError(f"FireStageConfig.min_points must be at least 2, got {self.min_points}")


@dataclass(frozen=True)
class FireStage:
    """The stage and the evidence it rests on, at time `t`.

    s_fire, s_smoke: smoothed over the window (the line's value at t, the mean).
    rate: dS_fire/dt per second, None while the window is too short.
    duration_s: since the first evidence of any kind; flame_s: since the flame was first seen.
    """

    stage: str
    t: float
    s_fire: float
    s_smoke: float
    rate: float | None
    peak_fire: float
    duration_s: float
    flame_s: float
    smoke_density: str
    heat: bool
    reason: str

    @property
    def number(self) -> int:
        """1..4 as the paper counts stages (its response table), 0 for none."""
        return STAGES.index(self.stage)


class FireStageEstimator:
    """The stage of one fire from its stream of (t, S_fire, S_smoke, heat) observations."""

    def __init__(self, config: FireStageConfig | None = None) -> None:
        self.config = config or FireStageConfig()
        self._window: deque[tuple[float, float, float]] = deque()
        self._first_evidence: float | None = None
        self._first_flame: float | None = None
        self._peak = 0.0

    def observe(self, t: float, s_fire: float, s_smoke: float, heat: bool = False) -> FireStage:
        """Fold in one observation (not older than the last) and return the stage at t.

        s_fire, s_smoke: 0 when nothing of the kind was detected; heat: a thermal anomaly at the fire.
        """
        for name, value in (("t", t), ("s_fire", s_fire), ("s_smoke", s_smoke)):
            if not math.isfinite(value):
                raise ValueError(f"non-finite {name} {value}")
        if not (0.0 <= s_fire <= 1.0 and 0.0 <= s_smoke <= 1.0):
            raise ValueError(f"severities ({s_fire}, {s_smoke}) outside 0..1")
        if self._window and t < self._window[-1][0]:
            raise ValueError(f"observation at {t} is older than the last ({self._window[-1][0]})")
        cfg = self.config
        self._window.append((float(t), float(s_fire), float(s_smoke)))
        while self._window[0][0] < t - cfg.window_s:
            self._window.popleft()
        fire, rate = self._fit(t)
        smoke = float(np.mean([s for _, _, s in self._window]))
        flame = fire >= cfg.flame_visible
        if self._first_evidence is None and (flame or smoke >= cfg.smoke_visible or heat):
            self._first_evidence = float(t)
        if flame and self._first_flame is None:
            self._first_flame = float(t)
        if rate is not None:  # the peak of the smoothed curve: one noisy first frame is no peak
            self._peak = max(self._peak, fire)
        flame_s = t - self._first_flame if flame and self._first_flame is not None else 0.0
        stage, reason = self._classify(fire, smoke, rate, heat, flame_s)
        return FireStage(stage, float(t), fire, smoke, rate, self._peak,
                         0.0 if self._first_evidence is None else t - self._first_evidence,
                         flame_s, self._density(smoke), bool(heat), reason)

    def _fit(self, t: float) -> tuple[float, float | None]:
        """(S_fire at t, dS_fire/dt) from the window's least-squares line; the rate None if too short."""
        times = np.array([o[0] for o in self._window]) - t
        values = np.array([o[1] for o in self._window])
        if len(values) < self.config.min_points or -times[0] < self.config.window_s / 2:
            return float(values[-1]), None
        slope, intercept = np.polyfit(times, values, 1)
        return float(min(max(intercept, 0.0), 1.0)), float(slope)

    def _density(self, smoke: float) -> str:
        cfg = self.config
        thresholds = (cfg.smoke_visible, cfg.smoke_medium, cfg.smoke_dense)
        return SMOKE_DENSITIES[sum(smoke >= th for th in thresholds)]

    def _classify(self, fire: float, smoke: float, rate: float | None, heat: bool,
                  flame_s: float) -> tuple[str, str]:
        cfg = self.config
        smoky = smoke >= cfg.smoke_visible
        if fire < cfg.flame_visible:
            if self._first_flame is not None:
                return ("decay", "flame gone, smoke or heat remains") if smoky or heat else ("none", "out")
            if smoky or heat:
                return "incipient", "smoke only" if smoky and not heat else "heat, no visible flame"
            return "none", "no evidence"
        rel = None if rate is None else rate / fire
        if rel is not None and rel > cfg.rise_rel:
            return "growth", f"flame growing {rel:.1%}/s"
        if rel is not None and (rel < -cfg.fall_rel or fire < cfg.decay_fraction * self._peak):
            return "decay", f"flame {fire / self._peak:.0%} of its peak, changing {rel:.1%}/s"
        if fire >= cfg.developed_fire or smoke >= cfg.smoke_dense:
            return "fully_developed", "large flame" if fire >= cfg.developed_fire else "dense smoke"
        if rel is not None and flame_s >= cfg.plateau_s:
            return "fully_developed", f"flame steady for {flame_s:.0f} s"
        return "growth", "visible flame"
