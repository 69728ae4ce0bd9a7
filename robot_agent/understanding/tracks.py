"""Facility-frame tracks of people and hazards, and their fusion across robots (L2 "fusion, tracks").

Detections flicker (a missed frame, a false positive) and people walk, so alerts and the
control center's map work from tracks rather than single detections:

* one filterpy Kalman filter per track on the floor plane: constant velocity [x, vx, y, vy] with
  white acceleration noise for people, constant position [x, y] with a slow random walk for
  fires and smoke (they do not walk, but their localized centre wanders as they grow);
* each scan, observations are gated by the squared Mahalanobis distance of their innovation
  (chi-square, 2 degrees of freedom) and assigned per kind by the Hungarian method
  (scipy's linear_sum_assignment) on that distance;
* a track is confirmed after M hits in its first N scans, else dropped; a confirmed track is
  dropped after `max_misses` scans in a row without a hit or `max_age_s` without one;
* a track's id ("{source}-{kind}-{n}") never changes; its attributes are the latest
  observation's (e.g. identity and similarity for a person, severity for a fire).

`fuse` joins the track lists several robots report into one list, a pure function the control
center can call: tracks from different lists that gate against each other (their covariances
summed) are one object, their positions combined by inverse-covariance weighting. It treats the
robots' estimates as independent, which holds for different robots' sensors.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np
import numpy.typing as npt
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter
from scipy.optimize import linear_sum_assignment

from robot_agent.perception.detection import DETECTION_KINDS
from shared.messages import check_id

GATE_99 = 9.21
"""Chi-square, 2 degrees of freedom, 99 %: an observation this far (squared) is another object."""
_UNASSIGNABLE = 1e9

Attributes = Mapping[str, float | str]


def _finite_xy(value: Sequence[float], what: str) -> tuple[float, float]:
    xy = tuple(float(v) for v in value)
    if len(xy) != 2 or not all(math.isfinite(v) for v in xy):
        raise ValueError(f"{what} must be two finite numbers, got {value!r}")
    return xy[0], xy[1]


@dataclass(frozen=True)
class Observation:
    """One localized detection in one scan: kind, facility (x, y) metres, its standard deviation."""

    kind: str
    position: tuple[float, float]
    std: float = 0.3
    attributes: Attributes = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.kind not in DETECTION_KINDS:
            raise ValueError(f"observation kind {self.kind!r} not in {DETECTION_KINDS}")
        object.__setattr__(self, "position", _finite_xy(self.position, "observation position"))
        if not (math.isfinite(self.std) and self.std > 0):
            raise ValueError(f"observation std {self.std} must be positive")
        object.__setattr__(self, "attributes", MappingProxyType(dict(self.attributes)))


@dataclass(frozen=True)
class Track:
    """A snapshot of one track, as a robot reports it and as `fuse` returns it.

    t: time of the estimate; covariance: of the position, row-major 2x2; velocity is (0, 0) for
    fires and smoke; sources: the robots whose observations it holds.
    """

    track_id: str
    kind: str
    t: float
    position: tuple[float, float]
    velocity: tuple[float, float]
    covariance: tuple[float, float, float, float]
    confirmed: bool
    hits: int
    first_seen: float
    last_seen: float
    sources: tuple[str, ...]
    attributes: Attributes = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.kind not in DETECTION_KINDS:
            raise ValueError(f"track kind {self.kind!r} not in {DETECTION_KINDS}")
        object.__setattr__(self, "position", _finite_xy(self.position, "track position"))
        object.__setattr__(self, "velocity", _finite_xy(self.velocity, "track velocity"))
        cov = np.asarray(self.covariance, dtype=np.float64)
        if cov.shape != (4,) or not np.isfinite(cov).all() or not np.allclose(cov[1], cov[2]) \
                or np.linalg.eigvalsh(cov.reshape(2, 2)).min() <= 0:
            raise ValueError(f"track covariance {self.covariance!r} is not a positive-definite 2x2")
        if not self.sources:
            raise ValueError(f"track {self.track_id} has no source")
        object.__setattr__(self, "attributes", MappingProxyType(dict(self.attributes)))

    @property
    def cov(self) -> npt.NDArray[np.float64]:
        return np.asarray(self.covariance, dtype=np.float64).reshape(2, 2)


@dataclass(frozen=True)
class TrackerConfig:
    """gate: squared Mahalanobis distance; confirm_hits of the first confirm_scans scans confirm;
    person_accel_var: (m/s^2)^2; hazard_drift_var: m^2/s of a fire's or smoke's centre;
    person_speed_std0: m/s, a new person's velocity uncertainty."""

    gate: float = GATE_99
    confirm_hits: int = 3
    confirm_scans: int = 5
    max_misses: int = 6
    max_age_s: float = 10.0
    person_accel_var: float = 0.5
    hazard_drift_var: float = 1e-3
    person_speed_std0: float = 1.5

    def __post_init__(self) -> None:
        if not 1 <= self.confirm_hits <= self.confirm_scans or self.max_misses < 1:
            raise ValueError("TrackerConfig needs 1 <= confirm_hits <= confirm_scans and max_misses >= 1")
        for name in ("gate", "max_age_s", "person_accel_var", "hazard_drift_var", "person_speed_std0"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"TrackerConfig.{name} must be a positive number, got {value}")


class _Filter:
    """One track's Kalman filter and bookkeeping."""

    def __init__(self, track_id: str, t: float, obs: Observation, cfg: TrackerConfig) -> None:
        moving = obs.kind == "person"
        kf = KalmanFilter(dim_x=4 if moving else 2, dim_z=2)
        x, y = obs.position
        if moving:  # state [x, vx, y, vy]
            kf.x = np.array([[x], [0.0], [y], [0.0]])
            kf.P = np.diag([obs.std ** 2, cfg.person_speed_std0 ** 2] * 2)
            kf.H = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
        else:  # state [x, y]
            kf.x = np.array([[x], [y]])
            kf.P = np.eye(2) * obs.std ** 2
            kf.H = np.eye(2)
        self.kf, self.moving, self.cfg = kf, moving, cfg
        self.track_id, self.kind = track_id, obs.kind
        self.t = self.first_seen = self.last_seen = float(t)
        self.scans: deque[bool] = deque([True], maxlen=cfg.confirm_scans)
        self.hits, self.misses = 1, 0
        self.confirmed = cfg.confirm_hits == 1
        self.attributes: dict[str, float | str] = dict(obs.attributes)

    def predict_to(self, t: float) -> None:
        dt = t - self.t
        if dt <= 0:
            return
        if self.moving:
            self.kf.F = np.array([[1.0, dt, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, dt], [0.0, 0.0, 0.0, 1.0]])
            self.kf.Q = Q_discrete_white_noise(dim=2, dt=dt, var=self.cfg.person_accel_var, block_size=2)
        else:
            self.kf.F = np.eye(2)
            self.kf.Q = np.eye(2) * self.cfg.hazard_drift_var * dt
        self.kf.predict()
        self.t = t

    def distance2(self, obs: Observation) -> float:
        """Squared Mahalanobis distance of the observation's innovation."""
        innovation = np.asarray(obs.position).reshape(2, 1) - self.kf.H @ self.kf.x
        s = self.kf.H @ self.kf.P @ self.kf.H.T + np.eye(2) * obs.std ** 2
        return float((innovation.T @ np.linalg.solve(s, innovation)).item())

    def hit(self, obs: Observation) -> None:
        self.kf.update(np.asarray(obs.position).reshape(2, 1), R=np.eye(2) * obs.std ** 2)
        self.scans.append(True)
        self.hits, self.misses, self.last_seen = self.hits + 1, 0, self.t
        self.confirmed = self.confirmed or sum(self.scans) >= self.cfg.confirm_hits
        self.attributes.update(obs.attributes)

    def miss(self) -> None:
        self.scans.append(False)
        self.misses += 1

    def dead(self) -> bool:
        if not self.confirmed:  # M of the first N, or never
            return len(self.scans) == self.cfg.confirm_scans
        return self.misses >= self.cfg.max_misses or self.t - self.last_seen > self.cfg.max_age_s

    def snapshot(self, source: str) -> Track:
        h, p = self.kf.H, self.kf.P
        xy = (h @ self.kf.x).ravel()
        v = (self.kf.x[1, 0], self.kf.x[3, 0]) if self.moving else (0.0, 0.0)
        return Track(self.track_id, self.kind, self.t, (xy[0], xy[1]), v, tuple((h @ p @ h.T).ravel()),
                     self.confirmed, self.hits, self.first_seen, self.last_seen, (source,), self.attributes)


def _assign(cost: npt.NDArray[np.float64], gate: float) -> list[tuple[int, int]]:
    """Minimum-cost (row, column) pairs, only those within the gate."""
    if cost.size == 0:
        return []
    gated = np.where(cost <= gate, cost, _UNASSIGNABLE)
    rows, cols = linear_sum_assignment(gated)
    return [(int(r), int(c)) for r, c in zip(rows, cols) if gated[r, c] <= gate]


class MultiTracker:
    """One robot's tracks of people, fires and smoke, fed one scan (frame) of observations at a time."""

    def __init__(self, source: str, config: TrackerConfig | None = None) -> None:
        check_id(source, "tracker source")
        self.source = source
        self.config = config or TrackerConfig()
        self._filters: list[_Filter] = []
        self._next = 0
        self._t = -math.inf

    def update(self, t: float, observations: Sequence[Observation]) -> list[Track]:
        """Fold in one scan at time t (not older than the last); the confirmed tracks after it.

        A track of any kind without an observation in this scan counts a miss, so pass every
        frame the robot looked at, empty or not.
        """
        if not math.isfinite(t) or t < self._t:
            raise ValueError(f"scan time {t} is not finite or older than the last ({self._t})")
        if not all(isinstance(o, Observation) for o in observations):
            raise TypeError("observations must be Observation instances")
        self._t = float(t)
        for f in self._filters:
            f.predict_to(self._t)
        for kind in DETECTION_KINDS:
            self._associate(self._t, [f for f in self._filters if f.kind == kind],
                            [o for o in observations if o.kind == kind])
        self._filters = [f for f in self._filters if not f.dead()]
        return self.tracks()

    def _associate(self, t: float, filters: list[_Filter], observations: list[Observation]) -> None:
        cost = np.array([[f.distance2(o) for o in observations] for f in filters]).reshape(len(filters),
                                                                                           len(observations))
        pairs = _assign(cost, self.config.gate)
        for r, c in pairs:
            filters[r].hit(observations[c])
        matched_f, matched_o = {r for r, _ in pairs}, {c for _, c in pairs}
        for r, f in enumerate(filters):
            if r not in matched_f:
                f.miss()
        for c, obs in enumerate(observations):
            if c not in matched_o:
                self._filters.append(_Filter(f"{self.source}-{obs.kind}-{self._next}", t, obs, self.config))
                self._next += 1

    def tracks(self, include_tentative: bool = False) -> list[Track]:
        """Snapshots of the tracks, oldest first."""
        return [f.snapshot(self.source) for f in self._filters if f.confirmed or include_tentative]


def _combine(members: list[Track]) -> Track:
    """Inverse-covariance weighted position at the newest member's time; the oldest member's id."""
    t = max(m.t for m in members)
    info = sum(np.linalg.inv(m.cov) for m in members)
    cov = np.linalg.inv(info)
    ahead = [np.asarray(m.position) + np.asarray(m.velocity) * (t - m.t) for m in members]
    position = cov @ sum(np.linalg.inv(m.cov) @ p for m, p in zip(members, ahead))
    oldest = min(members, key=lambda m: (m.first_seen, m.track_id))
    newest = max(members, key=lambda m: (m.last_seen, m.track_id))
    velocity = np.mean([m.velocity for m in members], axis=0)
    sources = tuple(sorted({s for m in members for s in m.sources}))
    return Track(oldest.track_id, oldest.kind, t, (position[0], position[1]), (velocity[0], velocity[1]),
                 tuple(((cov + cov.T) / 2).ravel()), any(m.confirmed for m in members), sum(m.hits for m in members),
                 oldest.first_seen, newest.last_seen, sources, newest.attributes)


def fuse(reports: Sequence[Sequence[Track]], gate: float = GATE_99) -> list[Track]:
    """One track per object from several robots' track lists (one list a robot).

    Lists are taken in order; each track joins the object of its kind it gates best against
    (Hungarian, squared Mahalanobis distance with both covariances), else starts one. Tracks of
    one list are distinct objects and never join each other. The fused track keeps its oldest
    member's id, so an object's id is stable while that member is reported.
    """
    if not (math.isfinite(gate) and gate > 0):
        raise ValueError(f"gate {gate} must be a positive number")
    groups: list[list[Track]] = []
    for report in reports:
        if not all(isinstance(tr, Track) for tr in report):
            raise TypeError("reports must be sequences of Track")
        if len({tr.track_id for tr in report}) != len(report):
            raise ValueError("a report holds the same track id twice")
        for kind in DETECTION_KINDS:
            tracks = [tr for tr in report if tr.kind == kind]
            objects = [g for g in groups if g[0].kind == kind]
            fused = [_combine(g) for g in objects]
            cost = np.array([[_distance2(f, tr) for tr in tracks] for f in fused]).reshape(len(fused), len(tracks))
            pairs = _assign(cost, gate)
            for r, c in pairs:
                objects[r].append(tracks[c])
            matched = {c for _, c in pairs}
            groups.extend([tr] for c, tr in enumerate(tracks) if c not in matched)
    return [_combine(g) for g in groups]


def _distance2(a: Track, b: Track) -> float:
    """Squared Mahalanobis distance between two tracks' positions (b carried to a's time)."""
    diff = np.asarray(b.position) + np.asarray(b.velocity) * (a.t - b.t) - np.asarray(a.position)
    return float(diff @ np.linalg.solve(a.cov + b.cov, diff))
