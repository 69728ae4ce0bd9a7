"""The simulated battery against hand-worked values, and in the simulator's odometry.

Defaults: 9000 mAh, 1500 mA standing, 4500 mA walking at 1 m/s, 4500 mA charging. So
standing drains 1500 / 3600 / 9000 = 1/21600 of the pack per second, walking adds
3000 / 3600 / 9000 = 1/10800 per metre, and the charger adds 4500 / 3600 / 9000 = 1/7200
per second.
"""

from __future__ import annotations

import pytest

from fleet.battery import Battery, BatteryConfig
from fleet.sim import SimConfig, Simulator, parse_args
from shared.facility import load_facility
from shared.messages import Twist2D, VelocityCommand

DOCK = (10.0, 10.0)
AWAY = (20.0, 10.0)


def test_rates_worked_by_hand():
    c = BatteryConfig()
    assert c.drain_per_second == pytest.approx(1 / 21600)
    assert c.drain_per_metre == pytest.approx(1 / 10800)
    assert c.charge_per_second == pytest.approx(1 / 7200)
    # Two hours at 1 m/s empty a full pack: 7200 s * (1/21600 + 1 m/s * 1/10800) = 1.
    assert 7200 * (c.drain_per_second + c.drain_per_metre) == pytest.approx(1.0)
    fast = BatteryConfig(drain_scale=60.0, charge_scale=2.0)
    assert fast.drain_per_second == pytest.approx(60 / 21600)
    assert fast.drain_per_metre == pytest.approx(60 / 10800)
    assert fast.charge_per_second == pytest.approx(2 / 7200)


def test_drain_per_metre_and_per_second():
    b = Battery(BatteryConfig(), [DOCK])
    b.update(10.0, 10.0, AWAY)  # 10 m in 10 s
    assert b.level == pytest.approx(1 - 10 / 21600 - 10 / 10800)
    assert not b.charging
    b.update(100.0, 10.0, AWAY)  # standing 100 s: the odometer did not move
    assert b.level == pytest.approx(1 - 110 / 21600 - 10 / 10800)
    b.update(1.0, 5.0, AWAY)  # an odometer that went back (a reset) walks nothing
    assert b.level == pytest.approx(1 - 111 / 21600 - 10 / 10800)


def test_charging_within_the_docks_radius_only():
    config = BatteryConfig(initial=0.5)
    on, off = Battery(config, [DOCK]), Battery(config, [DOCK])
    on.update(60.0, 0.0, (10.7, 10.0))  # 0.7 m from the dock, inside its 0.75 m
    off.update(60.0, 0.0, (10.8, 10.0))
    assert on.charging and on.level == pytest.approx(0.5 + 60 / 7200)
    assert not off.charging and off.level == pytest.approx(0.5 - 60 / 21600)
    # Nothing drains on the charger, not even walking on it.
    on.update(1.0, 3.0, DOCK)
    assert on.level == pytest.approx(0.5 + 61 / 7200)


def test_clamped_to_zero_and_one():
    b = Battery(BatteryConfig(initial=0.999), [DOCK])
    b.update(3600.0, 0.0, DOCK)
    assert b.level == 1.0
    b.update(1e6, 0.0, AWAY)
    assert b.level == 0.0 and b.empty


@pytest.mark.parametrize("kwargs, message", [
    ({"capacity_mah": 0.0}, "capacity_mah"),
    ({"idle_ma": -1.0}, "idle_ma"),
    ({"walk_ma": 1000.0}, "at least idle_ma"),
    ({"drain_scale": float("nan")}, "drain_scale"),
    ({"initial": 1.5}, "initial"),
    ({"dock_radius": -0.1}, "dock_radius"),
])
def test_bad_configs_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        BatteryConfig(**kwargs)


@pytest.mark.parametrize("flag", [["--battery-drain-scale", "-1"], ["--battery-initial", "2"]])
def test_bad_battery_flags_are_usage_errors(flag, capsys):
    with pytest.raises(SystemExit):
        parse_args(flag)
    assert "--battery-*" in capsys.readouterr().err


def test_flags_reach_the_config():
    config, _ = parse_args(["--battery-drain-scale", "30", "--battery-charge-scale", "4", "--battery-initial", "0.4"])
    assert config.battery == BatteryConfig(drain_scale=30.0, charge_scale=4.0, initial=0.4)


def _odom_battery(sim: Simulator) -> float:
    (odom,) = [m for _, kind, m in sim.sense() if kind == "odom"]
    return odom.battery


def _walk(sim: Simulator, ticks: int, vx: float) -> None:
    for _ in range(ticks):
        sim.on_command(VelocityCommand(robot_id="g1_0", stamp=sim.stamp, twist=Twist2D(vx=vx)))
        sim.advance()


def test_the_simulator_charges_on_the_dock_drains_off_it_and_stops_a_flat_robot():
    facility = load_facility("default")
    config = SimConfig(robots=1, cameras=False, battery=BatteryConfig(initial=0.5, drain_scale=1000.0))
    sim = Simulator(config, facility)
    try:
        assert _odom_battery(sim) == 0.5
        _walk(sim, 20, 0.0)  # one second standing on dock_1, where robots spawn
        assert _odom_battery(sim) == pytest.approx(0.5 + 1 / 7200)
        start = _odom_battery(sim)
        sim.locomotion.place("g1_0", 3.0, 3.0, 0.0)  # the production floor's south-west corner
        odometer = sim.locomotion.distance("g1_0")
        _walk(sim, 40, 1.0)  # two seconds walking east
        walked = sim.locomotion.distance("g1_0") - odometer
        assert walked > 1.0
        assert _odom_battery(sim) == pytest.approx(start - 1000 * (2 / 21600 + walked / 10800))
        _walk(sim, 20 * 20, 1.0)  # 20 s at 1000 times the drain: flat
        assert _odom_battery(sim) == 0.0
        odometer = sim.locomotion.distance("g1_0")
        _walk(sim, 20, 1.0)
        assert sim.locomotion.distance("g1_0") == odometer  # its commands are ignored
    finally:
        sim.close()
