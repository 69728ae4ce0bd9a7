"""`python -m fleet.sim` as a real process on a real Zenoh network, driven by a test participant."""

from __future__ import annotations

import queue
import signal
import subprocess
import threading

import cv2
import numpy as np
import pytest

from fleet.sim import EXIT_NO_PARTICIPANTS, SimConfig, Simulator, parse_args, run
from shared.codec import encode
from shared.facility import load_facility
from shared.keys import Keys
from shared.messages import ClockTick, LidarScan, Odometry, RgbdFrame, SimStatus, TickDone, Twist2D, VelocityCommand
from shared.transport import DropCounter, TransportConfig, open_session, typed_handler
from tests.support.procs import endpoint, free_port, process, wait_port

pytestmark = pytest.mark.slow
TIMEOUT = 60.0
"""Generous wall-clock bound on any single wait; never asserted as a duration."""


def _subscribe(session, key: str, cls: type, drops: DropCounter) -> tuple[queue.Queue, object]:
    q: queue.Queue = queue.Queue()
    return q, session.declare_subscriber(key, typed_handler(cls, lambda _k, m: q.put(m), drops))


def _drain(q: queue.Queue) -> list:
    out = []
    while not q.empty():
        out.append(q.get_nowait())
    return out


def test_sync_run_ticks_senses_moves_and_finishes() -> None:
    keys = Keys()
    port = free_port()
    drops = DropCounter()
    args = ("-m", "fleet.sim", "--sync", "--robots", "1", "--sync-participants", "1", "--duration", "2",
            "--seed", "7", "--mode", "peer", "--listen", endpoint(port))
    with process(*args) as sim:
        wait_port(port, timeout=TIMEOUT)
        with open_session(TransportConfig(mode="peer", connect=(endpoint(port),))) as s:
            ticks, sub_t = _subscribe(s, keys.clock, ClockTick, drops)
            odoms, sub_o = _subscribe(s, keys.sensor("g1_0", "odom"), Odometry, drops)
            frames, sub_f = _subscribe(s, keys.sensor("g1_0", "rgbd"), RgbdFrame, drops)
            scans, sub_l = _subscribe(s, keys.sensor("g1_0", "lidar"), LidarScan, drops)
            statuses, sub_s = _subscribe(s, keys.sim_status, SimStatus, drops)
            # Take part only once subscribed, so tick 0 cannot be missed.
            token = s.liveliness().declare_token(keys.sync_participant("g1_0"))
            s.put(keys.cmd_vel("g1_0"), b"\xc1 not msgpack")  # counted and dropped by the sim
            seen: list[ClockTick] = []
            while not seen or seen[-1].tick < 39:
                tick = ticks.get(timeout=TIMEOUT)
                seen.append(tick)
                if tick.tick >= 10:  # walk forward from one second on
                    s.put(keys.cmd_vel("g1_0"), encode(VelocityCommand(
                        robot_id="g1_0", stamp=tick.stamp, twist=Twist2D(vx=0.6))))
                s.put(keys.tick_done("g1_0"), encode(TickDone(participant="g1_0", tick=tick.tick)))
            final = statuses.get(timeout=TIMEOUT)
            while not final.finished:
                final = statuses.get(timeout=TIMEOUT)
            assert sim.wait(timeout=TIMEOUT) == 0, sim.stdout.read()
            odom, rgbd, lidar = _drain(odoms), _drain(frames), _drain(scans)
            for sub in (sub_t, sub_o, sub_f, sub_s, sub_l):
                sub.undeclare()
            token.undeclare()
        log = sim.stdout.read()

    assert [t.tick for t in seen] == list(range(40))
    assert all(t.sync and t.stamp == pytest.approx(0.05 * t.tick) for t in seen)
    assert [o.stamp for o in odom] == pytest.approx([0.05 * i for i in range(40)])
    # Standing still for a second, then walking east-ish: the base moves, the twist is body frame.
    start, end = odom[0].pose, odom[-1].pose
    assert odom[10].pose == start and odom[12].twist.vx > 0
    assert np.hypot(end.x - start.x, end.y - start.y) > 0.3
    assert [f.stamp for f in rgbd] == pytest.approx([0.2 * i for i in range(10)])
    depth = cv2.imdecode(np.frombuffer(rgbd[0].depth_png, np.uint8), cv2.IMREAD_UNCHANGED)
    rgb = cv2.imdecode(np.frombuffer(rgbd[0].rgb_jpeg, np.uint8), cv2.IMREAD_COLOR)
    assert depth.shape == (120, 160) and depth.dtype == np.uint16 and rgb.shape == (120, 160, 3)
    assert [s.stamp for s in lidar] == pytest.approx([0.1 * i for i in range(20)])
    ranges = np.frombuffer(lidar[-1].ranges_mm, "<u2") / 1000.0
    assert len(ranges) == 720 and lidar[-1].origin[:2] == pytest.approx((end.x, end.y), abs=0.1)
    hits = ranges[ranges > 0]
    assert 0.3 < hits.min() and np.median(hits) < 20.0  # the plant round the robot, not itself
    assert final.finished and final.tick == 40 and final.stamp == pytest.approx(2.0)
    (stats,) = final.robots
    assert stats.robot_id == "g1_0" and stats.distance > 0.3 and stats.collisions == 0
    assert (stats.pose.x, stats.pose.y) == pytest.approx((end.x, end.y), abs=0.1)
    assert drops.count == 0
    assert "bad messages dropped: 1" in log


def test_sigterm_stops_a_real_time_run_cleanly() -> None:
    keys = Keys()
    port = free_port()
    with process("-m", "fleet.sim", "--robots", "2", "--no-cameras",
                 "--mode", "peer", "--listen", endpoint(port)) as sim:
        wait_port(port, timeout=TIMEOUT)
        with open_session(TransportConfig(mode="peer", connect=(endpoint(port),))) as s:
            ticks, sub = _subscribe(s, keys.clock, ClockTick, DropCounter())
            first = ticks.get(timeout=TIMEOUT)
            assert not first.sync and first.stamp > 1e9  # Unix time
            sim.send_signal(signal.SIGTERM)
            try:
                code = sim.wait(timeout=TIMEOUT)
            except subprocess.TimeoutExpired:
                pytest.fail("fleet.sim ignored SIGTERM")
            sub.undeclare()
    assert code == 0


def test_watchdog_zeroes_commands_older_than_half_a_second() -> None:
    sim = Simulator(SimConfig(robots=2, cameras=False), load_facility("default"))
    sim.on_command(VelocityCommand(robot_id="g1_0", stamp=0.0, twist=Twist2D(vx=1.0)))
    sim.on_command(VelocityCommand(robot_id="nobody", stamp=0.0, twist=Twist2D(vx=1.0)))  # ignored
    # A command stamped in the future (a skewed clock) ages from its arrival instead.
    sim.on_command(VelocityCommand(robot_id="g1_1", stamp=100.0, twist=Twist2D(vx=1.0)))
    speeds = []
    for _ in range(40):
        sim.advance()
        speeds.append((sim.locomotion.state("g1_0").vx, sim.locomotion.state("g1_1").vx))
    sim.close()
    # Accelerating at 1 m/s^2 for the 0.5 s the commands live (ticks 0..10), then braking.
    assert max(v for v, _ in speeds) == pytest.approx(0.55)
    assert speeds[-1] == (0.0, 0.0)
    assert speeds[10][0] == speeds[10][1] == pytest.approx(0.55)


def test_sync_gives_up_when_participants_do_not_join(capsys) -> None:
    config = SimConfig(robots=1, cameras=False, sync=True, sync_join_timeout=0.3)
    assert run(config, TransportConfig(), threading.Event()) == EXIT_NO_PARTICIPANTS
    assert "only 0 of 2 sync participants" in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["--robots", "0"], "--robots must be"),
    (["--robot-prefix", "bad/"], "robot id"),
    (["--control-rate", "-1"], "--control-rate"),
    (["--camera-rate", "50"], "--camera-rate"),
    (["--duration", "-2"], "--duration"),
    (["--sync-participants", "2"], "needs --sync"),
    (["--camera-width", "4"], "--camera-width"),
    (["--lidar-rate", "0"], "--lidar-rate"),
    (["--facility", "no_such_plant"], "no facility named"),
    (["--g1-model", "/nonexistent.xml"], "no such file"),
    (["--locomotion", "hovercraft"], "invalid choice"),
    (["--connect", "nohost"], "must look like"),
])
def test_bad_flags_exit_with_a_usage_error(argv: list[str], message: str, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        parse_args(argv)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_defaults() -> None:
    config, transport = parse_args([])
    assert (config.robots, config.robot_ids, config.dt, config.camera_every, config.participants) == (
        3, ["g1_0", "g1_1", "g1_2"], 0.05, 4, 4)
    assert (config.lidar, config.lidar_every, config.lidar_config.beams) == (True, 2, 720)
    assert (config.camera.width, config.camera.height, config.total_ticks) == (160, 120, None)
    assert transport.mode == "peer" and not transport.multicast_scouting
