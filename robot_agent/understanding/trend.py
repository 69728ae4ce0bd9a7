"""Thermal trend analysis (the paper's L2 "Trend", Scenario 2 trend monitoring).

Each tracked hot spot has a constant-rate Kalman filter (filterpy) on x = [T, dT/dt]:

    T(t + dt) = T(t) + dT/dt * dt,   dT/dt(t + dt) = dT/dt(t) + w

with w white acceleration noise (`accel_var`, (degC/s^2)^2), measuring T only. The paper's
projection T_projected(t + dt) = T + dT/dt * dt gives the time to a critical temperature,
t_critical = (T_limit - T) / (dT/dt): infinite when the spot is not warming.

`HotSpotTracker` keeps one filter per hot spot, associating a measurement to the nearest
track within `gate_m` metres of its facility-frame position (else starting a new track).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter


class ThermalTrend:
    """Kalman filter on [T, dT/dt] of one hot spot; times in seconds, temperatures in degC."""

    def __init__(self, t: float, temp_c: float, meas_std: float = 0.5, accel_var: float = 1e-3,
                 rate_std0: float = 2.0) -> None:
        if not (math.isfinite(t) and math.isfinite(temp_c)):
            raise ValueError(f"non-finite first measurement ({t}, {temp_c})")
        kf = KalmanFilter(dim_x=2, dim_z=1)
        kf.x = np.array([[float(temp_c)], [0.0]])
        kf.P = np.diag([meas_std ** 2, rate_std0 ** 2])
        kf.H = np.array([[1.0, 0.0]])
        kf.R = np.array([[meas_std ** 2]])
        self.kf = kf
        self.accel_var = float(accel_var)
        self.t = float(t)
        self.updates = 1

    def predict_to(self, t: float) -> None:
        dt = float(t) - self.t
        if dt < 0:
            raise ValueError(f"measurement at {t} is older than the last ({self.t})")
        if dt > 0:
            self.kf.F = np.array([[1.0, dt], [0.0, 1.0]])
            self.kf.Q = Q_discrete_white_noise(dim=2, dt=dt, var=self.accel_var)
            self.kf.predict()
            self.t = float(t)

    def update(self, t: float, temp_c: float) -> None:
        """Fold in the hot spot's temperature measured at time t (not older than the last)."""
        if not math.isfinite(temp_c):
            raise ValueError(f"non-finite temperature {temp_c}")
        self.predict_to(t)
        self.kf.update(np.array([[float(temp_c)]]))
        self.updates += 1

    @property
    def temperature(self) -> float:
        return float(self.kf.x[0, 0])

    @property
    def rate(self) -> float:
        """dT/dt, degC per second."""
        return float(self.kf.x[1, 0])

    @property
    def rate_std(self) -> float:
        return float(math.sqrt(max(self.kf.P[1, 1], 0.0)))

    def projected(self, dt: float) -> float:
        """T(t + dt) = T(t) + dT/dt * dt."""
        return self.temperature + self.rate * dt

    def time_to_critical(self, critical_c: float, min_rate: float = 1e-4) -> float:
        """Seconds until the spot reaches `critical_c` at the current rate.

        0 when it is already there, infinity when it is not warming (rate <= min_rate).
        """
        if self.temperature >= critical_c:
            return 0.0
        if self.rate <= min_rate:
            return math.inf
        return (critical_c - self.temperature) / self.rate


@dataclass
class HotSpotTrack:
    track_id: int
    position: tuple[float, float, float]
    trend: ThermalTrend
    last_seen: float
    label: str | None = None
    """What it was attributed to (e.g. the root-cause valve id), if anything."""
    history: list[tuple[float, float]] = field(default_factory=list)


class HotSpotTracker:
    """One ThermalTrend per hot spot, associated by facility-frame position."""

    def __init__(self, gate_m: float = 1.0, **trend_kwargs: float) -> None:
        self.gate_m = float(gate_m)
        self.trend_kwargs = trend_kwargs
        self.tracks: dict[int, HotSpotTrack] = {}
        self._next = 0

    def nearest(self, position: tuple[float, ...]) -> HotSpotTrack | None:
        p = np.asarray(position[:3], dtype=float)
        best, best_d = None, self.gate_m
        for tr in self.tracks.values():
            d = float(np.linalg.norm(np.asarray(tr.position) - p))
            if d <= best_d:
                best, best_d = tr, d
        return best

    def update(self, t: float, position: tuple[float, ...], temp_c: float,
               label: str | None = None) -> HotSpotTrack:
        """Fold a hot spot's temperature at `position` into its track (a new one if none is near)."""
        pos = tuple(float(v) for v in position[:3])
        tr = self.nearest(pos)
        if tr is None:
            tr = HotSpotTrack(self._next, pos, ThermalTrend(t, temp_c, **self.trend_kwargs), t, label)
            self.tracks[tr.track_id] = tr
            self._next += 1
        else:
            tr.trend.update(t, temp_c)
            tr.position, tr.last_seen = pos, float(t)
            tr.label = label or tr.label
        tr.history.append((float(t), float(temp_c)))
        return tr

    def prune(self, t: float, max_age_s: float = 600.0) -> list[int]:
        """Drop tracks not seen for `max_age_s`; their ids."""
        gone = [i for i, tr in self.tracks.items() if t - tr.last_seen > max_age_s]
        for i in gone:
            del self.tracks[i]
        return gone
