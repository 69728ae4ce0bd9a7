"""Pipe temperatures: each pipe's nominal field along its length, and stuck-valve hot spots.

The paper's case (SafeGuard ASF, Scenario 2): a thermal-oil control valve stuck at 15 %
against a 65 % setpoint makes a hot spot of 125.8 degC on a 65 degC line, peaking at the
valve; a remote BMS reset relaxes it over about five minutes.

Model: a fault adds dT(s, t) = A(t) exp(-(s - s_valve)^2 / (2 sigma^2)) along the pipe's arc
length s. A(t) rises as A_max (1 - exp(-(t - t_fault) / rise_tau_s)), with A_max =
PAPER_RISE * (setpoint - stuck) / (0.65 - 0.15), so the paper's valve peaks at 65 + 60.8 =
125.8 degC; after `reset_valve` at t_r it relaxes as A(t_r) exp(-(t - t_r) / relax_tau_s)
(60 s: 99 % gone after five minutes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from shared.facility import Facility, Pipe, Valve

PAPER_BASELINE = 65.0
PAPER_PEAK = 125.8
PAPER_RISE = PAPER_PEAK - PAPER_BASELINE
PAPER_STUCK, PAPER_SETPOINT = 0.15, 0.65
HOT_SPOT_SIGMA = 0.8
"""Metres along the pipe: the hot spot's half-width at 60 % of its peak."""


@dataclass
class ValveFault:
    valve_id: str
    pipe_id: str
    start: float
    stuck_at: float
    amplitude: float
    """Kelvin the hot spot tends to."""
    rise_tau_s: float = 60.0
    relax_tau_s: float = 60.0
    reset_at: float | None = None

    def rise(self, t: float) -> float:
        """Peak rise (K) at the valve at time t."""
        if t < self.start:
            return 0.0
        def grown(u: float) -> float:
            return self.amplitude * (1 - math.exp(-(u - self.start) / self.rise_tau_s))
        if self.reset_at is None or t < self.reset_at:
            return grown(t)
        return grown(max(self.reset_at, self.start)) * math.exp(-(t - self.reset_at) / self.relax_tau_s)


def arc_length(points: tuple[tuple[float, float], ...], xy: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Arc length along a polyline of the nearest point to each (N, 2) xy."""
    q = np.atleast_2d(np.asarray(xy, dtype=float))
    pts = np.asarray(points, dtype=float)
    a, b = pts[:-1], pts[1:]
    d = b - a
    seg_len = np.linalg.norm(d, axis=1)
    start = np.concatenate([[0.0], np.cumsum(seg_len)[:-1]])
    t = np.clip(np.einsum("nkj,kj->nk", q[:, None, :] - a[None], d) / np.maximum(seg_len ** 2, 1e-12), 0, 1)
    proj = a[None] + t[..., None] * d[None]
    dist = np.linalg.norm(q[:, None, :] - proj, axis=2)
    k = np.argmin(dist, axis=1)
    return start[k] + t[np.arange(len(q)), k] * seg_len[k]


class PipeThermal:
    """Temperatures along every pipe of a facility, with stuck-valve faults."""

    def __init__(self, facility: Facility) -> None:
        self.pipes: dict[str, Pipe] = {p.id: p for p in facility.pipes}
        self.valves: dict[str, tuple[Pipe, Valve, float]] = {}
        for p in facility.pipes:
            for v in p.valves:
                self.valves[v.id] = (p, v, float(arc_length(p.points, v.position)[0]))
        self.faults: dict[str, ValveFault] = {}
        self.setpoints: dict[str, float] = {vid: v.setpoint for vid, (_, v, _) in self.valves.items()}
        """Commanded opening per valve: the facility's setpoint until the BMS sets another."""

    def stick_valve(self, valve_id: str, t: float, stuck_at: float = PAPER_STUCK,
                    rise_tau_s: float = 60.0) -> ValveFault:
        """The valve sticks at `stuck_at` (0..1 open) from time t; KeyError for an unknown valve."""
        pipe, valve, _ = self.valves[valve_id]
        if not 0.0 <= stuck_at <= 1.0:
            raise ValueError(f"stuck_at {stuck_at} outside 0..1")
        amp = PAPER_RISE * max(valve.setpoint - stuck_at, 0.0) / (PAPER_SETPOINT - PAPER_STUCK)
        fault = ValveFault(valve_id, pipe.id, t, stuck_at, amp, rise_tau_s=rise_tau_s)
        self.faults[valve_id] = fault
        return fault

    def reset_valve(self, valve_id: str, t: float) -> bool:
        """A remote reset at time t: the valve returns to its setpoint and the hot spot relaxes.

        Returns False when the valve had no active fault (KeyError for an unknown valve).
        """
        if valve_id not in self.valves:
            raise KeyError(valve_id)
        fault = self.faults.get(valve_id)
        if fault is None or fault.reset_at is not None or t < fault.start:
            return False
        fault.reset_at = t
        return True

    def set_setpoint(self, valve_id: str, setpoint: float) -> None:
        """Command a new opening (0..1); a stuck valve takes it only once reset.

        The hot spot of a stuck valve keeps its size: it measures the flow the process needs,
        the facility's setpoint, not what was commanded since.
        """
        if valve_id not in self.valves:
            raise KeyError(valve_id)
        if not 0.0 <= setpoint <= 1.0:
            raise ValueError(f"setpoint {setpoint} outside 0..1")
        self.setpoints[valve_id] = setpoint

    def stuck(self, valve_id: str, t: float) -> bool:
        """Whether the valve is stuck at time t (faulted and not yet reset)."""
        f = self.faults.get(valve_id)
        return f is not None and f.start <= t and (f.reset_at is None or t < f.reset_at)

    def valve_opening(self, valve_id: str, t: float) -> float:
        """Opening fraction the valve actually holds at time t."""
        if self.stuck(valve_id, t):
            return self.faults[valve_id].stuck_at
        return self.setpoints[valve_id]

    def profile(self, pipe_id: str, s: npt.ArrayLike, t: float) -> npt.NDArray[np.float64]:
        """Temperatures (degC) at arc lengths s (m) along the pipe at time t."""
        pipe = self.pipes[pipe_id]
        s = np.asarray(s, dtype=float)
        temp = np.full(s.shape, pipe.nominal_temp, dtype=float)
        for f in self.faults.values():
            if f.pipe_id != pipe_id:
                continue
            rise = f.rise(t)
            if rise > 1e-6:
                s_v = self.valves[f.valve_id][2]
                temp += rise * np.exp(-0.5 * ((s - s_v) / HOT_SPOT_SIGMA) ** 2)
        return temp

    def temperature_at(self, pipe_id: str, xy: npt.ArrayLike, t: float) -> npt.NDArray[np.float64]:
        """Temperatures (degC) of the pipe at the points of it nearest to (N, 2) xy."""
        return self.profile(pipe_id, arc_length(self.pipes[pipe_id].points, xy), t)

    def valve_temperature(self, valve_id: str, t: float) -> float:
        pipe, _, s = self.valves[valve_id]
        return float(self.profile(pipe.id, [s], t)[0])


def pipe_segments(pipe: Pipe, max_len: float = 8.0, valve_half: float = 0.3,
                  near: int = 4) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """Cut a pipe's polyline into straight pieces: one centred on each valve (2 * valve_half
    long) and `near` more of that length on either side, so that a hot spot at a valve shows
    at its true peak and falls off along the pipe; elsewhere pieces up to `max_len` (each
    piece is a geom, and geoms cost software-rendering time)."""
    pts = np.asarray(pipe.points, dtype=float)
    seg_len = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    total = float(seg_len.sum())
    cuts = {0.0, total}
    for v in pipe.valves:
        s = float(arc_length(pipe.points, v.position)[0])
        for k in range(near + 1):
            off = valve_half * (1 + 2 * k)
            cuts |= {min(max(s - off, 0.0), total), min(max(s + off, 0.0), total)}
    cuts |= set(np.concatenate([[0.0], np.cumsum(seg_len)]).tolist())  # keep the corners
    ordered = sorted(cuts)
    fine = []
    for a, b in zip(ordered, ordered[1:]):
        n = max(1, math.ceil((b - a) / max_len - 1e-9))
        fine += [a + (b - a) * k / n for k in range(n)]
    fine.append(total)
    fine = [s for k, s in enumerate(fine) if k == 0 or s - fine[k - 1] > 1e-6]

    def at(s: float) -> tuple[float, float]:
        acc = 0.0
        for k, L in enumerate(seg_len):
            if s <= acc + L + 1e-9 or k == len(seg_len) - 1:
                u = 0.0 if L == 0 else min(max((s - acc) / L, 0.0), 1.0)
                p = pts[k] + u * (pts[k + 1] - pts[k])
                return (float(p[0]), float(p[1]))
            acc += L
        return (float(pts[-1][0]), float(pts[-1][1]))

    return [(at(a), at(b)) for a, b in zip(fine, fine[1:])]
