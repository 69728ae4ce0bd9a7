"""The agent's `policy` locomotion: LowState in, the policy, LowCmd out; with a real simulator, falls."""

from __future__ import annotations

import math
import queue
import time
from pathlib import Path

import numpy as np
import pytest

import simulate_fleet
from fleet.locomotion import LOCOMOTION_BACKENDS as SIM_BACKENDS
from robot_agent.action.locomotion import LOCOMOTION_BACKENDS, make_locomotion
from robot_agent.action.policy_locomotion import (
    DEFAULT_POLICY,
    PolicyLocomotion,
    load_policy,
)
from robot_agent.agent import parse_args
from shared import locomotion_policy as lp
from shared.codec import encode
from shared.g1 import G1_DEFAULT_JOINT_POS, G1_JOINT_RANGES, G1_NUM_JOINTS
from shared.keys import Keys
from shared.messages import Alert, LowCmd, LowState, RobotState, SimStatus
from shared.transport import (
    DropCounter,
    TransportConfig,
    open_session,
    put,
    typed_handler,
)
from tests.support.procs import process, router

TIMEOUT = 60.0
"""Generous wall-clock bound on any single wait; never asserted as a duration."""
UPRIGHT = (1.0, 0.0, 0.0, 0.0)
ON_ITS_SIDE = (math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0)  # rolled 90 degrees


def test_the_launcher_sim_and_agent_know_the_same_backends() -> None:
    assert simulate_fleet.LOCOMOTION == SIM_BACKENDS == LOCOMOTION_BACKENDS == ("kinematic", "policy")


def test_the_launcher_passes_the_backend_to_the_simulator_and_every_agent(tmp_path: Path) -> None:
    args = simulate_fleet.parse_args(["--locomotion", "policy", "--robots", "2", "--no-cameras"])
    launched = simulate_fleet.children(args, "tcp/127.0.0.1:7447", tmp_path, None)
    for child in launched[1:]:  # the agents and the simulator; the control center has no legs
        i = child.argv.index("--locomotion")
        assert child.argv[i + 1] == "policy", child.name
    assert [c.name for c in launched[1:]] == ["g1_0", "g1_1", "fleet.sim"]


def test_the_default_policy_is_the_committed_file() -> None:
    assert DEFAULT_POLICY.is_file() and DEFAULT_POLICY.parent.name == "policies"
    assert load_policy(DEFAULT_POLICY).policy.weights[0].shape[1] == lp.OBS_DIM


def test_an_unusable_policy_file_is_refused_clearly(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(ValueError, match="no such file"):
        load_policy(tmp_path / "missing.npz")
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"not a zip file")
    with pytest.raises(ValueError, match="layout"):
        load_policy(garbage)
    old = tmp_path / "old.npz"
    with np.load(DEFAULT_POLICY) as z:
        np.savez(old, **{**{k: z[k] for k in z.files}, "layout_version": np.int64(lp.LAYOUT_VERSION + 1)})
    with pytest.raises(ValueError, match="layout"):
        load_policy(old)
    for argv, message in ((["--locomotion", "policy", "--policy", str(old)], "layout"),
                          (["--locomotion", "policy", "--policy", str(tmp_path / "missing.npz")], "no such file"),
                          (["--policy", str(DEFAULT_POLICY)], "needs --locomotion policy")):
        with pytest.raises(SystemExit):
            parse_args(["--id", "g1_0", *argv])
        assert message in capsys.readouterr().err
    config, _ = parse_args(["--id", "g1_0", "--locomotion", "policy"])
    assert config.locomotion == "policy" and config.policy is None  # the committed one


def _low_state(stamp: float, quat: tuple[float, float, float, float], robot: str = "g1_0") -> LowState:
    return LowState(robot_id=robot, stamp=stamp, q=tuple(G1_DEFAULT_JOINT_POS), qd=(0.0,) * G1_NUM_JOINTS,
                    imu_quat=quat, imu_gyro=(0.0, 0.0, 0.0))


def test_each_low_state_gets_its_low_cmd_and_a_fall_damps_the_legs() -> None:
    keys = Keys("policy_unit")
    drops = DropCounter()
    with open_session(TransportConfig()) as session:
        cmds: queue.Queue[LowCmd] = queue.Queue()
        sub = session.declare_subscriber(keys.cmd_low("*"), typed_handler(LowCmd, lambda _k, m: cmds.put(m), drops))
        loco = make_locomotion("policy", session, keys, "g1_0")
        assert isinstance(loco, PolicyLocomotion)
        try:
            loco.command(2.5, 0.0, 0.0, 0.0)  # beyond the patrol speed: clamped
            assert loco.last.vx == 1.0
            answers = []
            for k, quat in enumerate((UPRIGHT, UPRIGHT, ON_ITS_SIDE, ON_ITS_SIDE, UPRIGHT)):
                put(session, keys.sensor("g1_0", "lowstate"), _low_state(0.02 * k, quat))
                answers.append(cmds.get(timeout=TIMEOUT))
                assert loco.fallen(0.78) == (quat is ON_ITS_SIDE)
            # Another robot's state, or one on another robot's key, is not ours to answer.
            put(session, keys.sensor("g1_1", "lowstate"), _low_state(0.2, UPRIGHT, robot="g1_1"))
            put(session, keys.sensor("g1_0", "lowstate"), _low_state(0.22, UPRIGHT, robot="g1_1"))
            with pytest.raises(queue.Empty):
                cmds.get(timeout=1.0)
        finally:
            loco.close()
            sub.undeclare()
    assert [c.stamp for c in answers] == pytest.approx([0.0, 0.02, 0.04, 0.06, 0.08])
    low, high = np.asarray(G1_JOINT_RANGES).T
    for c in answers:
        assert np.all((low <= c.q) & (c.q <= high))
    walking, damping = [answers[i] for i in (0, 1, 4)], answers[2:4]
    assert all(c.kp == pytest.approx(lp.KP) and c.kd == pytest.approx(lp.KD) for c in walking)
    assert all(c.kp == (0.0,) * G1_NUM_JOINTS and c.kd == pytest.approx(lp.KD) for c in damping)
    assert not np.allclose(answers[0].q, G1_DEFAULT_JOINT_POS)  # the policy acts on its command
    assert loco.falls == 1 and loco.fallen(0.3)  # a low pelvis is a fall even upright
    assert loco.timer.count == 3 and loco.drops.count == 1 and drops.count == 0


# ---------------------------------------------------------------- with a real simulator


def _run(tmp_path: Path, seed: int, duration: float = 6.0) -> dict:
    """Router, simulator and one agent, `--locomotion policy --sync`, g1_0 pushed over at 1 s."""
    keys = Keys()
    drops = DropCounter()
    got: dict[str, queue.Queue] = {name: queue.Queue() for name in ("state", "cmd", "robot", "alert", "status")}
    run_dir = tmp_path / f"run{len(list(tmp_path.iterdir()))}"
    run_dir.mkdir()
    with router() as endpoint, open_session(TransportConfig(mode="client", connect=(endpoint,))) as s:
        subs = [s.declare_subscriber(key, typed_handler(cls, lambda _k, m, q=got[name]: q.put(m), drops))
                for name, key, cls in (("state", keys.sensor("g1_0", "lowstate"), LowState),
                                       ("cmd", keys.cmd_low("g1_0"), LowCmd), ("robot", keys.state("g1_0"), RobotState),
                                       ("alert", keys.alert("*"), Alert), ("status", keys.sim_status, SimStatus))]
        common = ("--mode", "client", "--connect", endpoint, "--sync", "--locomotion", "policy", "--seed", str(seed))
        with process("-m", "robot_agent", "--id", "g1_0", *common, "--no-perception",
                     "--state-dir", str(run_dir / "g1_0")) as agent, \
             process("-m", "fleet.sim", *common, "--robots", "1", "--sync-participants", "1", "--no-cameras",
                     "--duration", str(duration), "--push", "g1_0", "1.0", "400", "0",
                     "--bms-audit", str(run_dir / "audit.jsonl")) as sim:
            assert sim.wait(timeout=4 * TIMEOUT) == 0, sim.stdout.read()
            log = sim.stdout.read()
            assert agent.poll() is None, agent.stdout.read()
        deadline = time.monotonic() + TIMEOUT  # the last answers may still be on their way to us
        while got["cmd"].qsize() < got["state"].qsize() and time.monotonic() < deadline:
            time.sleep(0.05)
        for sub in subs:
            sub.undeclare()
    out = {name: [] for name in got}
    for name, q in got.items():
        while not q.empty():
            out[name].append(q.get_nowait())
    out["log"] = log
    assert drops.count == 0
    return out


@pytest.mark.slow
def test_a_policy_robot_walks_falls_is_alerted_and_stood_up_and_the_seed_repeats(tmp_path: Path) -> None:
    first, second = _run(tmp_path, seed=4), _run(tmp_path, seed=4)
    states, cmds = first["state"], first["cmd"]
    # 50 Hz, every control step answered with its own stamp.
    assert [round(m.stamp, 6) for m in states] == [round(0.02 * k, 6) for k in range(300)]
    assert [m.stamp for m in cmds] == [m.stamp for m in states]
    # The joints move under the policy's targets: where a leg target moves, its joint follows
    # within two control steps (0.1 s before the push to 0.9 s). Measured correlation 0.28 with
    # the walking cpu_seed2 policy (0.56 with the earlier one, which only stood: a walking
    # robot's stance leg is held by the ground); targets the simulator ignored would give ~0.
    legs = np.asarray(lp.ACTION_JOINT_INDICES)
    q = np.array([m.q for m in states])[5:48, legs]
    target = np.array([m.q for m in cmds])[5:48, legs]
    assert np.ptp(q, axis=0).max() > 0.05 and np.ptp(target, axis=0).max() > 0.05
    sent, followed = np.diff(target[:-2], axis=0), q[3:] - q[1:-2]
    assert np.corrcoef(sent.ravel(), followed.ravel())[0, 1] > 0.15
    # Pushed over: fallen on the wire, alerted once, stood up by the simulator, counted.
    final = first["status"][-1]
    assert final.finished and final.robots[0].falls == 1 and final.robots[0].resets == 1 and not final.robots[0].fallen
    modes = [m.mode for m in first["robot"]]
    assert "fallen" in modes and modes[-1] != "fallen"
    falls = {a.alert_id: a for a in first["alert"] if a.hazard == "robot_fall"}
    assert len(falls) == 1 and next(iter(falls.values())).robot_id == "g1_0"
    damped = [c for c in cmds if c.kp == (0.0,) * G1_NUM_JOINTS]
    assert damped and all(1.0 < c.stamp < 5.0 for c in damped)
    assert "fell at" in first["log"] and "stood up by the simulator" in first["log"]
    # The same seed: the same physics, commands, states and counters, bit for bit.
    for name in ("state", "cmd", "robot"):
        assert [encode(m) for m in second[name]] == [encode(m) for m in first[name]], name
    def counters(run: dict) -> list:  # a status's real-time factor is wall-clock: left out
        return [(m.tick, m.stamp, m.robots, m.finished) for m in run["status"]]

    assert counters(second) == counters(first)
