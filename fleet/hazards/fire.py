"""Fires: the paper's four stages on a t-squared heat-release curve, suppression and isolation.

Stages (SafeGuard ASF, "Hazard Detection Methods"): 1 incipient (heat only, no visible flame
or smoke), 2 growth (visible flame, light smoke), 3 fully developed (dense smoke), 4 decay
(medium then light smoke); 0 once out (or before ignition).

Heat release rate Q (kW):
  - incipient, for `incipient_s` seconds: Q rises linearly to `incipient_kw` (smouldering);
  - growth: Q = incipient_kw + alpha * (t - t_incipient)^2 (NFPA 72 t-squared fire; alpha
    0.0469 kW/s^2 is "fast", 0.1876 "ultra-fast"), until Q reaches `peak_kw`;
  - fully developed: Q = peak_kw for `burn_s` seconds (the fuel);
  - decay: Q falls exponentially with `decay_tau_s`; suppression in the fire's zone forces the
    decay with the shorter `suppressed_tau_s`, isolating an electrical fire's circuit stops
    its growth at once and lets it decay with `isolated_tau_s`. Out below 1 kW.

The flame is Heskestad's: diameter D from Q over a heat release rate per unit area of
500 kW/m^2, height L = 0.235 Q^(2/5) - 1.02 D (metres, kW). Surfaces near the fire heat by
the radiant fraction of Q over a sphere, chi_r Q / (4 pi r^2), against an effective heat
transfer coefficient: a steady rise dT = q'' / h, capped at `MAX_SURFACE_RISE`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

NOT_BURNING, INCIPIENT, GROWTH, FULLY_DEVELOPED, DECAY = 0, 1, 2, 3, 4
STAGE_NAMES = {NOT_BURNING: "none", INCIPIENT: "incipient", GROWTH: "growth",
               FULLY_DEVELOPED: "fully_developed", DECAY: "decay"}
SMOKE_DENSITY = {NOT_BURNING: "none", INCIPIENT: "none", GROWTH: "light",
                 FULLY_DEVELOPED: "dense", DECAY: "medium"}
"""Smoke by stage, the paper's light / medium / dense (decay thins to light below 30 % of peak)."""

HRR_PER_AREA = 500.0
"""kW/m^2 of burning surface (ordinary combustibles)."""
RADIANT_FRACTION = 0.3
H_EFFECTIVE = 0.05
"""kW/(m^2 K): convective plus linearised radiative loss of a heated surface."""
MAX_SURFACE_RISE = 450.0
"""Kelvin; a heated surface next to a flame, not the flame itself."""
OUT_KW = 1.0


@dataclass
class Fire:
    """One fire. Times are simulation seconds; call `step(t)` with non-decreasing t.

    Attributes:
        fire_id: unique id.
        position: (x, y, z) of the flame's base, metres.
        zone: the facility zone it burns in (suppression works per zone), or None.
        circuit: the power circuit feeding it (an electrical fire), or None.
        ignite_at: ignition time.
        equipment: the equipment that burns, or None for a fire on the floor.
    """

    fire_id: str
    position: tuple[float, float, float]
    ignite_at: float
    zone: str | None = None
    circuit: str | None = None
    equipment: str | None = None
    alpha: float = 0.1876
    incipient_s: float = 20.0
    incipient_kw: float = 15.0
    peak_kw: float = 800.0
    burn_s: float = 120.0
    decay_tau_s: float = 40.0
    suppressed_tau_s: float = 8.0
    isolated_tau_s: float = 60.0
    hrr: float = 0.0
    stage: int = NOT_BURNING
    suppressed_at: float | None = None
    isolated_at: float | None = None
    out: bool = False
    _t: float = -math.inf
    _peak_at: float | None = None
    _decay_from: tuple[float, float, float] | None = field(default=None, repr=False)
    """(time, Q, tau) the current exponential decay started from."""

    @property
    def ignited(self) -> bool:
        return self._t >= self.ignite_at

    @property
    def burning(self) -> bool:
        return self.ignited and not self.out

    @property
    def visible(self) -> bool:
        """Flames show from the growth stage on."""
        return self.burning and self.stage >= GROWTH

    def suppress(self, t: float) -> None:
        """Suppression discharged over the fire at time t: decay with the short time constant."""
        if self.suppressed_at is None:
            self.suppressed_at = t
            if self.burning:
                self._start_decay(t, self.suppressed_tau_s)

    def isolate(self, t: float) -> None:
        """Its power circuit is isolated at time t: an electrical fire stops growing."""
        if self.isolated_at is None and self.circuit is not None:
            self.isolated_at = t
            if self.burning and self._decay_from is None:
                self._start_decay(t, self.isolated_tau_s)

    def _start_decay(self, t: float, tau: float) -> None:
        if self._decay_from is None or tau < self._decay_from[2]:
            q = self.hrr if self._decay_from is None else self._decayed(t)
            self._decay_from = (t, q, tau)

    def _decayed(self, t: float) -> float:
        t0, q0, tau = self._decay_from  # type: ignore[misc]
        return q0 * math.exp(-(t - t0) / tau)

    def _undisturbed(self, t: float) -> float:
        dt = t - self.ignite_at
        if dt < self.incipient_s:
            return self.incipient_kw * dt / self.incipient_s
        q = self.incipient_kw + self.alpha * (dt - self.incipient_s) ** 2
        return min(q, self.peak_kw)

    def step(self, t: float) -> None:
        """Advance to time t (never backwards)."""
        if t < self._t:
            raise ValueError(f"fire {self.fire_id}: time went back from {self._t} to {t}")
        self._t = t
        if not self.ignited or self.out:
            self.hrr, self.stage = 0.0, NOT_BURNING
            return
        if self.suppressed_at is not None and self._decay_from is None:
            self._start_decay(max(self.suppressed_at, self.ignite_at), self.suppressed_tau_s)
        if self.isolated_at is not None and self._decay_from is None and self.circuit is not None:
            self._start_decay(max(self.isolated_at, self.ignite_at), self.isolated_tau_s)
        if self._decay_from is None:
            q = self._undisturbed(t)
            if q >= self.peak_kw and self._peak_at is None:
                self._peak_at = t
            if self._peak_at is not None and t >= self._peak_at + self.burn_s:
                self.hrr = q
                self._start_decay(self._peak_at + self.burn_s, self.decay_tau_s)
        if self._decay_from is not None:
            q = self._decayed(t)
            if q < OUT_KW:
                self.out, self.hrr, self.stage = True, 0.0, NOT_BURNING
                return
            self.hrr, self.stage = q, DECAY
            return
        self.hrr = q
        if t - self.ignite_at < self.incipient_s:
            self.stage = INCIPIENT
        elif q < self.peak_kw:
            self.stage = GROWTH
        else:
            self.stage = FULLY_DEVELOPED

    @property
    def smoke_density(self) -> str:
        if self.stage == DECAY and self.hrr < 0.3 * self.peak_kw:
            return "light"
        return SMOKE_DENSITY[self.stage]

    @property
    def diameter(self) -> float:
        """Metres across the burning area."""
        return math.sqrt(4 * max(self.hrr, 0.0) / HRR_PER_AREA / math.pi)

    @property
    def flame_height(self) -> float:
        """Heskestad's mean flame height, metres (0 when no flame shows)."""
        if not self.visible:
            return 0.0
        return max(0.235 * self.hrr ** 0.4 - 1.02 * self.diameter, 0.3)

    def surface_rise(self, points: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Steady temperature rise (K) of surfaces at (N, 3) points from this fire's radiation."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        if not self.burning or self.hrr <= 0:
            return np.zeros(len(pts))
        centre = np.array(self.position) + [0.0, 0.0, 0.5 * self.flame_height]
        r = np.maximum(np.linalg.norm(pts - centre, axis=1), max(self.diameter / 2, 0.25))
        flux = RADIANT_FRACTION * self.hrr / (4 * math.pi * r ** 2)
        return np.minimum(flux / H_EFFECTIVE, MAX_SURFACE_RISE)
