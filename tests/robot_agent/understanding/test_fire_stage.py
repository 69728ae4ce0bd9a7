"""FireStageEstimator on synthetic severity curves of the four stages."""

from __future__ import annotations

import math
from itertools import pairwise

import numpy as np
import pytest

from robot_agent.understanding.fire_stage import FireStageConfig, FireStageEstimator

RNG_SEED = 3


def _run(curve, duration: float = 40.0, noise: float = 0.0, heat: bool = False, smoke=lambda t: 0.0):
    """Stages of an estimator fed curve(t) at 2 Hz for `duration` seconds, noisy where there is a flame
    (no detection is an exact 0)."""
    rng = np.random.default_rng(RNG_SEED)
    est = FireStageEstimator()
    out = []
    for t in np.arange(0.0, duration, 0.5):
        s = curve(t)
        s = min(max(s + rng.normal(0.0, noise), 0.0), 1.0) if s > 0 else 0.0
        out.append(est.observe(float(t), s, smoke(t), heat))
    return out


def test_a_rising_flame_is_growth_with_its_rate() -> None:
    stages = _run(lambda t: 0.005 * math.exp(0.05 * t), duration=30.0, noise=2e-4)
    last = stages[-1]
    assert last.stage == "growth" and last.number == 2
    assert 0.03 < last.rate / last.s_fire < 0.07  # a line through an exponential: about its 5 %/s
    assert all(s.stage == "growth" for s in stages)


def test_a_high_flat_flame_is_fully_developed() -> None:
    last = _run(lambda t: 0.12, duration=20.0, noise=0.003)[-1]
    assert last.stage == "fully_developed" and last.reason == "large flame"
    assert abs(last.rate) < 1e-3


def test_a_small_flame_steady_long_enough_is_fully_developed() -> None:
    stages = _run(lambda t: 0.01, duration=40.0, noise=2e-4)
    by_time = {s.t: s.stage for s in stages}
    assert by_time[20.0] == "growth" and by_time[35.0] == "fully_developed"


def test_dense_smoke_makes_a_small_flame_fully_developed() -> None:
    last = _run(lambda t: 0.01, duration=12.0, smoke=lambda t: 0.3)[-1]
    assert (last.stage, last.smoke_density, last.reason) == ("fully_developed", "dense", "dense smoke")


def test_a_falling_flame_is_decay() -> None:
    stages = _run(lambda t: 0.1 if t < 20 else 0.1 * math.exp(-(t - 20) / 15), duration=40.0, noise=1e-3)
    assert stages[38].stage == "fully_developed"  # t = 19
    assert stages[-1].stage == "decay" and stages[-1].number == 4 and stages[-1].rate < 0
    assert stages[-1].peak_fire == pytest.approx(0.1, abs=0.005)


def test_smoke_only_or_heat_only_is_incipient() -> None:
    smoke = _run(lambda t: 0.0, duration=5.0, smoke=lambda t: 0.02)[-1]
    assert (smoke.stage, smoke.number, smoke.smoke_density, smoke.reason) == ("incipient", 1, "light", "smoke only")
    heat = _run(lambda t: 0.0, duration=5.0, heat=True)[-1]
    assert (heat.stage, heat.reason, heat.duration_s) == ("incipient", "heat, no visible flame", 4.5)
    nothing = _run(lambda t: 0.0, duration=5.0)[-1]
    assert (nothing.stage, nothing.number, nothing.duration_s) == ("none", 0, 0.0)


def test_after_the_flame_goes_smoke_means_decay_and_nothing_means_out() -> None:
    est = FireStageEstimator()
    for t in np.arange(0.0, 12.0, 0.5):
        est.observe(float(t), 0.08, 0.1)
    for t in np.arange(12.0, 30.0, 0.5):
        last = est.observe(float(t), 0.0, 0.05)
    assert last.stage == "decay" and last.reason.startswith("flame gone")
    for t in np.arange(30.0, 45.0, 0.5):
        last = est.observe(float(t), 0.0, 0.0)
    assert last.stage == "none" and last.reason == "out"


def test_a_t_squared_fire_goes_through_the_stages_in_order() -> None:
    """Heat first, then a t-squared flame to a plateau, then exponential decay, as fleet/hazards stage fires."""
    def fire(t: float) -> float:
        if t < 10:
            return 0.0
        if t < 40:
            return min(1e-4 * (t - 10) ** 2, 0.08)
        return 0.08 if t < 70 else 0.08 * math.exp(-(t - 70) / 10)

    stages = [s.stage for s in _run(fire, duration=100.0, noise=5e-4, heat=True)]
    order = [stages[0]] + [b for a, b in pairwise(stages) if a != b]
    assert order == ["incipient", "growth", "fully_developed", "decay"]


def test_bad_observations_and_config_are_rejected() -> None:
    est = FireStageEstimator()
    est.observe(1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="older"):
        est.observe(0.5, 0.0, 0.0)
    with pytest.raises(ValueError, match="outside"):
        est.observe(2.0, 1.5, 0.0)
    with pytest.raises(ValueError, match="non-finite"):
        est.observe(2.0, math.nan, 0.0)
    with pytest.raises(ValueError, match="decay_fraction"):
        FireStageConfig(decay_fraction=1.0)
    with pytest.raises(ValueError, match="smoke_visible <= smoke_medium"):
        FireStageConfig(smoke_medium=0.5)
    with pytest.raises(ValueError, match="window_s"):
        FireStageConfig(window_s=0.0)
