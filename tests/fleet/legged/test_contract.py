"""The shared observation/action layout: sizes, scales, gains, clock, PD targets."""

from __future__ import annotations

import numpy as np

from fleet.legged.env import EnvConfig, G1LeggedEnv, build_model
from shared import locomotion_policy as lp
from shared.g1 import G1_DEFAULT_JOINT_POS, G1_JOINT_RANGES, G1_LEG_JOINT_NAMES, G1_NUM_JOINTS


def test_layout_sizes() -> None:
    assert lp.NUM_ACTIONS == 12 and lp.ACTION_JOINT_NAMES == G1_LEG_JOINT_NAMES
    assert lp.OBS_DIM == 59 == sum(t.size for t in lp.OBS_TERMS)
    assert all(len(t.scale) == t.size for t in lp.OBS_TERMS)
    s = lp.obs_slices()
    assert list(s) == [t.name for t in lp.OBS_TERMS] and s["gait_clock"].stop == lp.OBS_DIM
    assert len(lp.KP) == len(lp.KD) == G1_NUM_JOINTS
    assert lp.KP[:6] == (100, 100, 100, 150, 40, 40) and lp.KD[3] == 4.0
    assert lp.CONTROL_DT == 0.02 and lp.DECIMATION == 4 and lp.PHYSICS_DT == 0.005


def test_env_uses_the_contract() -> None:
    env = G1LeggedEnv(EnvConfig(num_envs=2), seed=0)
    assert env.reset().shape == (2, lp.OBS_DIM) and env.num_actions == lp.NUM_ACTIONS
    m = build_model()
    assert m.opt.timestep == lp.PHYSICS_DT
    np.testing.assert_allclose(m.actuator_gainprm[:, 0], lp.KP)
    np.testing.assert_allclose(-m.actuator_biasprm[:, 2], lp.KD)


def test_observation_of_a_standing_robot() -> None:
    obs = lp.build_observation(np.array([0.5, 0.1, -0.2]), np.zeros(3), lp.projected_gravity(np.array([1, 0, 0, 0.])),
                               np.asarray(G1_DEFAULT_JOINT_POS), np.zeros(29), np.zeros(12), np.zeros(12), 0.25)
    s = lp.obs_slices()
    np.testing.assert_allclose(obs[s["command"]], [0.5, 0.2, -0.2], atol=1e-6)
    np.testing.assert_allclose(obs[s["projected_gravity"]], [0, 0, -1], atol=1e-6)
    np.testing.assert_allclose(obs[s["leg_joint_pos"]], 0, atol=1e-6)
    np.testing.assert_allclose(obs[s["gait_clock"]], [1, 0], atol=1e-6)
    # batched: same values per row
    b = lp.build_observation(np.zeros((3, 3)), np.zeros((3, 3)), np.tile([0, 0, -1.], (3, 1)), np.zeros((3, 29)),
                             np.zeros((3, 29)), np.zeros((3, 12)), np.zeros((3, 12)), np.zeros(3))
    assert b.shape == (3, lp.OBS_DIM) and b.dtype == np.float32


def test_projected_gravity_of_a_tilted_body() -> None:
    half = np.pi / 4  # 90 degrees pitch about y: body x points down
    g = lp.projected_gravity(np.array([np.cos(half), 0, np.sin(half), 0]))
    np.testing.assert_allclose(g, [1, 0, 0], atol=1e-9)


def test_targets_are_default_at_zero_and_within_limits() -> None:
    np.testing.assert_allclose(lp.action_to_targets(np.zeros(12)), G1_DEFAULT_JOINT_POS)
    t = lp.action_to_targets(np.full((4, 12), 1e3))
    low, high = np.array(G1_JOINT_RANGES).T
    assert t.shape == (4, 29) and np.all(t >= low) and np.all(t <= high)


def test_gait_clock() -> None:
    assert lp.gait_phase(0.4) == 0.5 and lp.gait_phase(0.8) == 0.0
    np.testing.assert_array_equal(lp.stance_mask(0.1), [True, False])
    np.testing.assert_allclose(lp.swing_height_target(0.0)[0], 0.0)
    ph = lp.STANCE_FRACTION + (1 - lp.STANCE_FRACTION) / 2  # mid swing of the left leg
    np.testing.assert_allclose(lp.swing_height_target(ph)[0], lp.SWING_HEIGHT)
