"""Thermal camera and hazard rendering: flames in colour and hot in thermal, rates, the process."""

from __future__ import annotations

import math
import queue

import mujoco
import numpy as np
import pytest

from fleet.hazards.manager import Hazards
from fleet.sensors import CameraConfig, RgbdCamera
from fleet.sim import SimConfig, Simulator
from fleet.thermal import ThermalCamera, decode_centikelvin, lepton_intrinsics
from fleet.world import build_world
from shared.codec import decode, encode
from shared.facility import parse_facility
from shared.g1 import G1_DEFAULT_JOINT_POS, G1_STANDING_HEIGHT
from shared.keys import Keys
from shared.messages import ClockTick, ThermalFrame, TickDone, Twist2D, VelocityCommand
from shared.transport import DropCounter, TransportConfig, open_session, typed_handler
from tests.fleet.test_hazards import ROOM
from tests.fleet.test_sensors import NO_OFFSCREEN_GL
from tests.support.procs import endpoint, free_port, process, wait_port

TIMEOUT = 60.0


@pytest.fixture(scope="module")
def fire_scene():
    if NO_OFFSCREEN_GL:
        pytest.skip("mujoco was imported before MUJOCO_GL=egl was set")
    facility = parse_facility(ROOM)
    world = build_world(facility, ["g1_0"])
    data = mujoco.MjData(world.model)
    robot = world.index.robots[0]
    data.qpos[robot.free_qpos: robot.free_qpos + 7] = (2.0, 4.0, G1_STANDING_HEIGHT, 1, 0, 0, 0)  # facing +x
    data.qpos[robot.joint_qpos] = G1_DEFAULT_JOINT_POS
    hz = Hazards(world)
    hz.ignite((5.5, 4.0), fire_id="f", incipient_s=1.0)
    hz.update(data, 0.5)
    mujoco.mj_kinematics(world.model, data)
    rgb = RgbdCamera(world.model, world.index.robots, CameraConfig())
    thermal = ThermalCamera(world.model, rng=np.random.default_rng(0))
    incipient = (rgb.render(data, robot.camera_id)[0],
                 decode_centikelvin(thermal.capture(data, robot, 0.5, hz.geom_temperatures(data),
                                                    hz.emissivity, hz.ambient, hz.puffs)))
    hz.update(data, 20.0)  # growth: visible flame, light smoke
    mujoco.mj_kinematics(world.model, data)
    growth = (rgb.render(data, robot.camera_id)[0],
              thermal.capture(data, robot, 20.0, hz.geom_temperatures(data), hz.emissivity, hz.ambient,
                              hz.puffs))
    yield world, data, hz, incipient, growth
    rgb.close()
    thermal.close()


def _flame_pixels(rgb: np.ndarray) -> int:
    r, g, b = (rgb[..., i].astype(int) for i in range(3))
    return int(np.count_nonzero((r > 200) & (g < 200) & (b < 90) & (r - b > 150)))


def test_flames_show_in_colour_and_are_hot_in_thermal(fire_scene) -> None:
    _, _, hz, (rgb0, therm0), (rgb1, frame) = fire_scene
    assert hz.fires["f"].stage == 2
    assert _flame_pixels(rgb0) == 0  # incipient: heat only
    assert _flame_pixels(rgb1) > 50
    temp = decode_centikelvin(frame)
    assert temp.shape == (120, 160)
    assert np.count_nonzero(temp > 100.0) > 30
    # Background near ambient, nothing hot before the flame shows up (only a warm floor-level
    # smoulder that the camera may not see at all).
    assert np.median(temp) == pytest.approx(22.0, abs=2.0)
    assert therm0.max() < 100.0


def test_thermal_frame_intrinsics_pose_and_wire_round_trip(fire_scene) -> None:
    _, _, _, _, (_, frame) = fire_scene
    k = frame.intrinsics
    assert (k.width, k.height) == (160, 120)
    assert math.degrees(2 * math.atan(k.width / 2 / k.fx)) == pytest.approx(57.0)
    assert k == lepton_intrinsics()
    back = decode(encode(frame))
    assert isinstance(back, ThermalFrame) and back.centikelvin == frame.centikelvin
    assert frame.camera_position[2] > 1.0


def test_ground_truth_boxes_fire_smoke_and_people() -> None:
    if NO_OFFSCREEN_GL:
        pytest.skip("no offscreen GL")
    sim = Simulator(SimConfig(facility="default", robots=1, scenario="patrol", cameras=False), _facility())
    try:
        robot = sim.world.index.robots[0]
        x, y, _ = robot.spawn
        sim.hazards.ignite((x + 4.0 * math.cos(robot.spawn[2]), y + 4.0 * math.sin(robot.spawn[2])),
                           fire_id="gt_fire", incipient_s=1.0)
        sim.hazards.add_person(sim.scenario.roster[2], [(x + 3.0 * math.cos(robot.spawn[2] + 0.3),
                                                         y + 3.0 * math.sin(robot.spawn[2] + 0.3))])
        for _ in range(300):  # 15 s
            sim.advance()
        gt = sim.ground_truth("g1_0", camera="thermal")
        kinds = {(i.kind, i.hazard_id) for i in gt.instances}
        assert ("fire", "gt_fire") in kinds and ("smoke", "gt_fire") in kinds
        assert ("person", "emp_003") in kinds
        person = next(i for i in gt.instances if i.kind == "person")
        assert person.attributes["role"] == "maintenance_technician" and person.attributes["authorized"]
        u0, v0, u1, v1 = person.box
        assert person.mask[v0:v1 + 1, u0:u1 + 1].sum() == person.pixels > 0
        fire = next(i for i in gt.instances if i.kind == "fire")
        assert gt.temperature[fire.mask].min() > 500.0
        assert gt.temperature.shape == (120, 160) and sim.ground_truth("g1_0").temperature.shape == (120, 160)
    finally:
        sim.close()


def _facility():
    from shared.facility import load_facility
    return load_facility("default")


def test_thermal_rate_rounds_to_ticks_and_frames_are_listed() -> None:
    assert SimConfig(thermal_rate=9.0).thermal_every == 2
    assert SimConfig(thermal_rate=5.0).thermal_every == 4
    assert not SimConfig(cameras=False).thermal_on and not SimConfig(thermal=False).thermal_on
    if NO_OFFSCREEN_GL:
        pytest.skip("no offscreen GL")
    sim = Simulator(SimConfig(robots=1, scenario="thermal", camera_rate=5.0), _facility())
    try:
        kinds = []
        for _ in range(4):
            kinds.append(sorted({k for _, k, _ in sim.sense()}))
            sim.advance()
    finally:
        sim.close()
    assert kinds == [["lidar", "odom", "rgbd", "thermal"], ["odom"], ["lidar", "odom", "thermal"], ["odom"]]


@pytest.mark.slow
def test_sync_fire_scenario_process_publishes_thermal_frames() -> None:
    keys = Keys()
    port = free_port()
    drops = DropCounter()
    args = ("-m", "fleet.sim", "--sync", "--scenario", "fire", "--robots", "1", "--duration", "3",
            "--sync-participants", "1", "--seed", "2", "--mode", "peer", "--listen", endpoint(port))
    with process(*args) as sim:
        wait_port(port, timeout=TIMEOUT)
        with open_session(TransportConfig(mode="peer", connect=(endpoint(port),))) as s:
            ticks: queue.Queue = queue.Queue()
            frames: queue.Queue = queue.Queue()
            subs = [s.declare_subscriber(keys.clock, typed_handler(ClockTick, lambda _k, m: ticks.put(m), drops)),
                    s.declare_subscriber(keys.sensor("g1_0", "thermal"),
                                         typed_handler(ThermalFrame, lambda _k, m: frames.put(m), drops))]
            token = s.liveliness().declare_token(keys.sync_participant("g1_0"))
            seen = []
            while not seen or seen[-1].tick < 59:
                tick = ticks.get(timeout=TIMEOUT)
                seen.append(tick)
                s.put(keys.cmd_vel("g1_0"), encode(VelocityCommand(robot_id="g1_0", stamp=tick.stamp,
                                                                   twist=Twist2D())))
                s.put(keys.tick_done("g1_0"), encode(TickDone(participant="g1_0", tick=tick.tick)))
            assert sim.wait(timeout=TIMEOUT) == 0, sim.stdout.read()
            got = []
            while not frames.empty():
                got.append(frames.get_nowait())
            for sub in subs:
                sub.undeclare()
            token.undeclare()
    assert [t.tick for t in seen] == list(range(60))
    assert [("thermal" in t.sensors) for t in seen] == [t.tick % 2 == 0 for t in seen]
    assert [f.stamp for f in got] == pytest.approx([0.1 * i for i in range(30)])
    temp = decode_centikelvin(got[-1])
    assert temp.shape == (120, 160) and np.isfinite(temp).all() and 10.0 < np.median(temp) < 60.0
    assert drops.count == 0
