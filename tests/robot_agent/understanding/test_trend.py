"""Hot-spot trend: a Kalman filter on [T, dT/dt], on synthetic ramps and on simulator frames."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot_agent.perception.root_cause import root_cause
from robot_agent.perception.thermal import decode_frame, pipe_profile
from robot_agent.understanding.trend import HotSpotTracker, ThermalTrend
from tests.fleet.test_sensors import NO_OFFSCREEN_GL


def test_linear_ramp_rate_and_time_to_critical() -> None:
    rng = np.random.default_rng(1)
    tr = ThermalTrend(0.0, 65.0)
    for t in np.arange(1.0, 61.0, 1.0):
        tr.update(t, 65.0 + 0.5 * t + rng.normal(0, 0.3))
    assert tr.rate == pytest.approx(0.5, abs=0.05)
    assert tr.temperature == pytest.approx(95.0, abs=1.0)
    assert tr.projected(10.0) == pytest.approx(tr.temperature + 10 * tr.rate)
    assert tr.time_to_critical(120.0) == pytest.approx((120.0 - tr.temperature) / tr.rate)
    assert tr.time_to_critical(120.0) == pytest.approx(50.0, rel=0.15)
    assert tr.time_to_critical(80.0) == 0.0


def test_steady_or_cooling_never_reaches_critical() -> None:
    steady = ThermalTrend(0.0, 65.0)
    cooling = ThermalTrend(0.0, 120.0)
    for t in range(1, 40):
        steady.update(float(t), 65.0)
        cooling.update(float(t), 120.0 - 0.4 * t)
    assert abs(steady.rate) < 0.01 and steady.time_to_critical(100.0) == math.inf
    assert cooling.rate == pytest.approx(-0.4, abs=0.05) and cooling.time_to_critical(130.0) == math.inf
    with pytest.raises(ValueError, match="older"):
        steady.update(10.0, 65.0)
    with pytest.raises(ValueError, match="non-finite"):
        steady.update(50.0, math.nan)


def test_tracker_keeps_one_filter_per_hot_spot() -> None:
    trk = HotSpotTracker(gate_m=1.0)
    for t in range(10):
        a = trk.update(float(t), (12.0 + 0.05 * (t % 2), 28.0, 3.4), 70.0 + t, label="valve_oil_01")
        b = trk.update(float(t), (30.0, 28.0, 3.4), 65.0)
    assert len(trk.tracks) == 2 and a.track_id != b.track_id
    assert a.trend.rate == pytest.approx(1.0, abs=0.1) and a.label == "valve_oil_01"
    assert abs(b.trend.rate) < 0.05
    trk.update(700.0, (12.0, 28.0, 3.4), 80.0)
    assert trk.prune(700.0, max_age_s=600.0) == [b.track_id]


@pytest.mark.skipif(NO_OFFSCREEN_GL, reason="no offscreen GL")
def test_trend_on_a_stuck_then_reset_valve() -> None:
    from tests.robot_agent.perception.test_thermal import VALVE, ValveScene

    s = ValveScene()
    try:
        base = decode_frame(s.capture())
        s.sim.hazards.stick_valve(VALVE, stuck_at=0.15, at=5.0)
        trk = HotSpotTracker(gate_m=1.0)

        def observe(t: float):
            s.jump(t)
            f = s.capture()
            img = decode_frame(f)
            prof = pipe_profile(f, s.pipe, temp_c=img, baseline_c=base)
            cause = root_cause(s.facility, prof.peak_position, pipe_id=s.pipe.id)
            return trk.update(f.stamp, prof.peak_position, float(prof.temperature[prof.peak_index]),
                              label=cause.equipment_id if cause else None)

        for t in np.arange(20.0, 61.0, 5.0):  # rising: dT/dt ~ 1 -> 0.5 K/s
            spot = observe(float(t))
        rising_rate, ttc = spot.trend.rate, spot.trend.time_to_critical(110.0)
        assert len(trk.tracks) == 1 and spot.label == VALVE
        assert rising_rate > 0.2
        assert 0.0 < ttc < 600.0
        s.jump(90.0)
        assert s.sim.reset_valve(VALVE)
        for t in np.arange(95.0, 151.0, 5.0):  # relaxing after the BMS reset
            spot = observe(float(t))
        print(f"rising dT/dt {rising_rate:.2f} K/s, t_critical(110 C) {ttc:.0f} s; "
              f"after reset {spot.trend.rate:.2f} K/s")
        assert spot.trend.rate < -0.1
        assert spot.trend.time_to_critical(110.0) == math.inf
    finally:
        s.close()
