"""The `policy` locomotion backend in-process: real MuJoCo physics of the plant with full-dynamics G1s."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from fleet.dynamics import HOLD, DynamicsConfig, DynamicsLocomotion, MotorCommand
from fleet.locomotion import LOCOMOTION_BACKENDS, make_locomotion
from fleet.sim import parse_args
from fleet.world import build_world
from shared import locomotion_policy as lp
from shared.facility import load_facility
from shared.g1 import (
    G1_DEFAULT_JOINT_POS,
    G1_JOINT_NAMES,
    G1_JOINT_TORQUE_LIMITS,
    G1_STANDING_HEIGHT,
)

POLICY = "fleet/legged/policies/cpu_seed2.npz"
TICK = 0.05


@pytest.fixture(scope="module")
def facility():
    return load_facility("default")


def _backend(facility, robots=("g1_0",), config: DynamicsConfig | None = None) -> DynamicsLocomotion:
    world = build_world(facility, list(robots))
    return DynamicsLocomotion(world, mujoco.MjData(world.model), config)


def _run_policy(loco: DynamicsLocomotion, command: tuple[float, float, float], seconds: float) -> None:
    """Close the loop in-process through the shared contract (what the agent does over the wire)."""
    policy = lp.MlpPolicy.load(POLICY)
    history = {r: [np.zeros(lp.NUM_ACTIONS), np.zeros(lp.NUM_ACTIONS), 0.0] for r in loco.robot_ids}

    def control(_t: float) -> None:
        for rid in loco.robot_ids:
            last, prev, clock = history[rid]
            q, qd, quat, gyro = loco.low_state(rid)
            obs = lp.build_observation(np.asarray(command), gyro, lp.projected_gravity(quat), q, qd, last, prev,
                                       lp.gait_phase(clock))
            action = np.clip(policy(obs).astype(np.float64), -lp.ACTION_CLIP, lp.ACTION_CLIP)
            history[rid] = [action, last, clock + lp.CONTROL_DT]
            loco.apply(rid, MotorCommand(lp.action_to_targets(action), np.asarray(lp.KP), np.asarray(lp.KD)))

    loco.controller = control
    for _ in range(round(seconds / TICK)):
        loco.step(TICK)


def test_the_backend_is_registered(facility) -> None:
    assert LOCOMOTION_BACKENDS == ("kinematic", "policy")
    world = build_world(facility, ["g1_0"])
    assert isinstance(make_locomotion("policy", world, mujoco.MjData(world.model)), DynamicsLocomotion)
    assert world.model.opt.timestep == lp.PHYSICS_DT


def test_robots_start_standing_at_their_spawn(facility) -> None:
    loco = _backend(facility, ("g1_0", "g1_1"))
    for rid, spawn in zip(loco.robot_ids, (r.spawn for r in build_world(facility, ["g1_0", "g1_1"]).index.robots)):
        s = loco.state(rid)
        assert (s.x, s.y) == pytest.approx(spawn[:2])
        assert s.yaw == pytest.approx(spawn[2])
        assert s.z == pytest.approx(G1_STANDING_HEIGHT + 0.005)
        q, qd, quat, gyro = loco.low_state(rid)
        assert q == pytest.approx(G1_DEFAULT_JOINT_POS) and not qd.any() and not gyro.any()
        assert np.linalg.norm(quat) == pytest.approx(1.0)


def test_control_steps_run_at_50_hz_aligned_with_the_ticks(facility) -> None:
    loco = _backend(facility)
    calls: list[float] = []
    loco.controller = calls.append
    for _ in range(4):  # 0.2 s in 20 Hz ticks: control at 0, 0.02, ... 0.18 (3, 2, 3, 2 per tick)
        loco.step(TICK)
    assert calls == pytest.approx([0.02 * k for k in range(10)])
    assert loco.time == pytest.approx(0.2)
    with pytest.raises(ValueError, match="multiple"):
        loco.step(0.0123)


def test_pd_drivers_track_targets_within_the_torque_limits(facility) -> None:
    loco = _backend(facility)
    elbow, knee = G1_JOINT_NAMES.index("left_elbow_joint"), G1_JOINT_NAMES.index("left_knee_joint")
    q = np.asarray(G1_DEFAULT_JOINT_POS, dtype=np.float64).copy()
    kp, kd = np.asarray(lp.KP).copy(), np.asarray(lp.KD).copy()
    q[elbow], kp[elbow], kd[elbow] = 1.2, 100.0, 2.0
    q[knee], kp[knee] = 2.5, 1000.0  # far from the knee: the drive saturates
    loco.controller = lambda _t: loco.apply("g1_0", MotorCommand(q, kp, kd))
    loco.step(TICK)
    force = loco._data.actuator_force[loco._act[0]]
    assert abs(force[knee]) == pytest.approx(G1_JOINT_TORQUE_LIMITS[knee])
    assert np.all(np.abs(force) <= np.asarray(G1_JOINT_TORQUE_LIMITS) + 1e-9)
    for _ in range(9):  # 0.5 s
        loco.step(TICK)
    assert loco.low_state("g1_0")[0][elbow] == pytest.approx(1.2, abs=0.05)


def _hold(loco: DynamicsLocomotion) -> None:
    """Off the gantry, commanded to hold the default pose at every control step."""
    loco.controller = lambda _t: [loco.apply(rid, HOLD) for rid in loco.robot_ids]


def test_a_robot_hangs_on_its_gantry_until_its_first_command(facility) -> None:
    loco = _backend(facility)
    loco.push("g1_0", 0.5, (500.0, 0.0))
    for _ in range(round(2.0 / TICK)):
        loco.step(TICK)
    assert loco.falls("g1_0") == 0 and loco.state("g1_0").z > 0.78
    assert loco.distance("g1_0") < 0.05


def test_the_policy_keeps_a_robot_up_where_holding_the_pose_does_not(facility) -> None:
    held, walking = _backend(facility), _backend(facility)
    _hold(held)
    for _ in range(round(2.0 / TICK)):
        held.step(TICK)
    _run_policy(walking, (0.3, 0.0, 0.0), 2.0)
    assert held.falls("g1_0") == 1 and held.fallen("g1_0")  # the default pose alone tips over
    assert walking.falls("g1_0") == 0 and walking.state("g1_0").z > 0.7
    assert walking.distance("g1_0") > 0.0


def test_a_fallen_robot_is_counted_and_stood_up_after_the_delay(facility) -> None:
    loco = _backend(facility, config=DynamicsConfig(reset_delay=1.0))
    _hold(loco)
    loco.push("g1_0", 0.1, (500.0, 0.0))
    fell_at = None
    for _ in range(round(4.0 / TICK)):
        loco.step(TICK)
        if fell_at is None and loco.fallen("g1_0"):
            fell_at, where = loco.time, loco.state("g1_0")
        if loco.resets("g1_0"):
            break
    assert fell_at is not None and loco.falls("g1_0") == 1 and loco.resets("g1_0") == 1
    assert not loco.fallen("g1_0")
    assert loco.time - fell_at == pytest.approx(1.0, abs=TICK + 1e-9)
    s = loco.state("g1_0")
    assert s.z > 0.75 and math.dist((s.x, s.y), (where.x, where.y)) < 0.5  # up where it lay
    q, _, quat, _ = loco.low_state("g1_0")
    assert lp.projected_gravity(quat)[2] < -0.99  # level
    assert np.abs(q - np.asarray(G1_DEFAULT_JOINT_POS)).max() < 0.1


def test_commands_that_stop_leave_the_default_pose_held(facility) -> None:
    loco = _backend(facility, config=DynamicsConfig(command_timeout=0.1))
    bent = np.asarray(G1_DEFAULT_JOINT_POS, dtype=np.float64).copy()
    bent[G1_JOINT_NAMES.index("left_elbow_joint")] = 1.0
    loco.apply("g1_0", MotorCommand(bent, np.asarray(lp.KP), np.asarray(lp.KD)))
    loco.step(TICK)
    assert loco._data.ctrl[loco._act[0]] == pytest.approx(bent)
    for _ in range(3):  # past the watchdog
        loco.step(TICK)
    assert loco._data.ctrl[loco._act[0]] == pytest.approx(HOLD.q)


def test_the_same_commands_give_the_same_motion(facility) -> None:
    runs = []
    for _ in range(2):
        loco = _backend(facility, ("g1_0", "g1_1"))
        loco.push("g1_1", 0.5, (0.0, 80.0))
        _run_policy(loco, (0.4, 0.0, 0.2), 1.5)
        runs.append(loco._data.qpos.copy())
    assert np.array_equal(runs[0], runs[1])


def test_sim_flags_for_the_policy_backend() -> None:
    config, _ = parse_args(["--locomotion", "policy", "--robots", "2", "--push", "g1_1", "2.5", "100", "-50"])
    assert config.pushes == (("g1_1", 2.5, 100.0, -50.0),)
    for bad in (["--push", "g1_0", "1", "100", "0"],  # kinematic robots do not fall
                ["--locomotion", "policy", "--push", "g1_7", "1", "100", "0"],
                ["--locomotion", "policy", "--push", "g1_0", "-1", "100", "0"],
                ["--locomotion", "policy", "--push", "g1_0", "1", "nan", "0"],
                ["--locomotion", "policy", "--push", "g1_0", "1", "5000", "0"],
                ["--locomotion", "policy", "--control-rate", "30"]):  # 6.67 physics steps a tick
        with pytest.raises(SystemExit):
            parse_args(bad)
