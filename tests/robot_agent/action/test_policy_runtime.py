"""The agent's policy runtime: loads an exported policy and returns PD targets."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from robot_agent.action.policy_runtime import PolicyRuntime
from shared import locomotion_policy as lp
from shared.g1 import G1_DEFAULT_JOINT_POS, G1_JOINT_RANGES, G1_NUM_JOINTS


def _policy(path: Path, bias: float = 0.0) -> Path:
    rng = np.random.default_rng(0)
    w = [rng.normal(0, 0.05, (16, lp.OBS_DIM)).astype(np.float32), rng.normal(0, 0.05, (12, 16)).astype(np.float32)]
    b = [np.zeros(16, np.float32), np.full(12, bias, np.float32)]
    lp.MlpPolicy(w, b, np.zeros(lp.OBS_DIM, np.float32), np.ones(lp.OBS_DIM, np.float32)).save(path)
    return path


def test_runtime_builds_the_contract_observation_and_targets(tmp_path: Path) -> None:
    rt = PolicyRuntime(_policy(tmp_path / "p.npz"))
    obs = rt.observation((0.5, 0, 0), G1_DEFAULT_JOINT_POS, np.zeros(29), (1, 0, 0, 0), np.zeros(3))
    assert obs.shape == (lp.OBS_DIM,)
    for _ in range(3):
        t = rt.step((0.5, 0, 0), G1_DEFAULT_JOINT_POS, np.zeros(29), (1, 0, 0, 0), np.zeros(3))
    assert t.q.shape == t.kp.shape == t.kd.shape == (G1_NUM_JOINTS,)
    np.testing.assert_allclose(t.kp, lp.KP)
    np.testing.assert_allclose(t.q[12:], np.asarray(G1_DEFAULT_JOINT_POS)[12:])  # arms and waist hold
    assert np.isclose(rt.time, 3 * lp.CONTROL_DT)
    np.testing.assert_allclose(rt.last_action, t.action)


def test_targets_stay_within_joint_limits(tmp_path: Path) -> None:
    rt = PolicyRuntime(_policy(tmp_path / "p.npz", bias=50.0))
    t = rt.step((1, 0, 0), G1_DEFAULT_JOINT_POS, np.zeros(29), (1, 0, 0, 0), np.zeros(3))
    low, high = np.array(G1_JOINT_RANGES).T
    assert np.all(np.isfinite(t.q)) and np.all((low <= t.q) & (t.q <= high))
    assert np.all(np.abs(t.action) <= lp.ACTION_CLIP)


def test_a_mismatched_policy_is_refused(tmp_path: Path) -> None:
    bad = tmp_path / "bad.npz"
    w = [np.zeros((12, 10), np.float32)]
    lp.MlpPolicy(w, [np.zeros(12, np.float32)], np.zeros(10, np.float32), np.ones(10, np.float32)).save(bad)
    with pytest.raises(ValueError):
        PolicyRuntime(bad)
    with pytest.raises(ValueError):
        PolicyRuntime(_policy(tmp_path / "p.npz")).step((0, 0, 0), np.zeros(12), np.zeros(12), (1, 0, 0, 0), np.zeros(3))
