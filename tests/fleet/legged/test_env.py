"""Env shapes, determinism, randomization ranges, curriculum."""

from __future__ import annotations

import numpy as np
import pytest

from fleet.legged import randomization
from fleet.legged.curriculum import CommandConfig, CommandCurriculum
from fleet.legged.env import PRIVILEGED_DIM, EnvConfig, G1LeggedEnv, build_model
from fleet.legged.randomization import PushConfig, RandomizationConfig
from shared import locomotion_policy as lp
from shared.g1 import G1_DEFAULT_JOINT_POS


def _rollout(seed: int, steps: int = 5) -> tuple[np.ndarray, np.ndarray]:
    env = G1LeggedEnv(EnvConfig(num_envs=2), seed=seed)
    obs = env.reset()
    rng = np.random.default_rng(1)
    rew = []
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(rng.normal(0, 0.3, (2, lp.NUM_ACTIONS)))
        rew.append(r)
    return obs, np.array(rew)


def test_reset_and_step_shapes() -> None:
    env = G1LeggedEnv(EnvConfig(num_envs=3), seed=0)
    obs = env.reset()
    assert obs.shape == (3, lp.OBS_DIM) and env.privileged().shape == (3, PRIVILEGED_DIM)
    obs, rew, term, trunc, info = env.step(np.zeros((3, lp.NUM_ACTIONS)))
    assert obs.shape == (3, lp.OBS_DIM) and rew.shape == term.shape == trunc.shape == (3,)
    assert set(info["reward_terms"]) == set(env.cfg.reward_scales)
    assert all(v.shape == (3,) and np.all(np.isfinite(v)) for v in info["reward_terms"].values())
    assert not term.any()  # standing in the default pose does not fall in one step


def test_deterministic_from_seed() -> None:
    a, b, c = _rollout(7), _rollout(7), _rollout(8)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0])


def test_episode_ends_and_resets() -> None:
    env = G1LeggedEnv(EnvConfig(num_envs=2, episode_length_s=0.06), seed=0)
    env.reset()
    for _ in range(2):
        env.step(np.zeros((2, 12)))
    _, _, term, trunc, info = env.step(np.zeros((2, 12)))
    assert trunc.all() and not term.any() and "episode" in info
    assert (env.episode_step == 0).all()


def test_randomization_ranges_respected() -> None:
    cfg = RandomizationConfig()
    rng = np.random.default_rng(0)
    samples = [randomization.sample(cfg, rng, 29) for _ in range(300)]
    f = np.array([s.friction for s in samples])
    m = np.array([s.base_mass_scale for s in samples])
    k = np.concatenate([s.motor_strength for s in samples])
    assert 0.5 <= f.min() and f.max() <= 1.25 and f.max() - f.min() > 0.6
    assert 0.85 <= m.min() and m.max() <= 1.15
    assert 0.9 <= k.min() and k.max() <= 1.1
    pushes = np.array([np.linalg.norm(randomization.sample_push(PushConfig(), rng)) for _ in range(200)])
    assert 50.0 <= pushes.min() and pushes.max() <= 150.0
    off = randomization.sample(RandomizationConfig(enabled=False), rng, 29)
    assert off.friction == 1.0 and off.base_mass_scale == 1.0 and np.all(off.motor_strength == 1.0)


def test_env_applies_randomization_to_its_models() -> None:
    env = G1LeggedEnv(EnvConfig(num_envs=4), seed=3)
    env.reset()
    nominal = env._nominal
    for m, mu in zip(env.models, env.friction):
        assert 0.5 <= mu <= 1.25 and np.allclose(m.geom_friction[:, 0], mu)
        ratio = m.body_mass[env._base_bodies] / nominal["body_mass"][env._base_bodies]
        assert np.allclose(ratio, ratio[0]) and 0.85 <= ratio[0] <= 1.15
        strength = m.actuator_gainprm[:, 0] / nominal["actuator_gainprm"][:, 0]
        assert np.all((0.9 <= strength) & (strength <= 1.1))
        np.testing.assert_allclose(m.actuator_biasprm[:, 1] / nominal["actuator_biasprm"][:, 1], strength)


def test_pushes_act_on_the_pelvis() -> None:
    env = G1LeggedEnv(EnvConfig(num_envs=1, pushes=PushConfig(force=(100.0, 100.0), interval=(0.02, 0.02),
                                                               with_curriculum=False)), seed=0)
    env.reset()
    env.step(np.zeros((1, 12)))
    env.step(np.zeros((1, 12)))
    assert np.isclose(np.linalg.norm(env.datas[0].xfrc_applied[env._pelvis, :2]), 100.0)


def test_pushes_grow_with_the_command_curriculum() -> None:
    forces = []
    for level in (0.3, 0.65, 1.0):  # the first level, half way, the full ranges
        env = G1LeggedEnv(EnvConfig(num_envs=1, pushes=PushConfig(force=(100.0, 100.0), interval=(0.02, 0.02))),
                          seed=0)
        env.curriculum.level = level
        env.reset()
        env.step(np.zeros((1, 12)))
        env.step(np.zeros((1, 12)))
        forces.append(float(np.linalg.norm(env.datas[0].xfrc_applied[env._pelvis, :2])))
    np.testing.assert_allclose(forces, [0.0, 50.0, 100.0])


def test_curriculum_grows_and_shrinks_within_bounds() -> None:
    cur = CommandCurriculum(CommandConfig(start_level=0.3, step=0.2, standing_fraction=0.0))
    cmds = cur.sample(np.random.default_rng(0), 500)
    assert np.all(np.abs(cmds[:, 0]) <= 0.3) and np.all(np.abs(cmds[:, 2]) <= 0.3 + 1e-9)
    for _ in range(10):
        cur.update(0.9)
    assert cur.level == 1.0
    cur.update(0.1)
    assert np.isclose(cur.level, 0.8)
    cur.update(0.9, fall_rate=0.5)  # tracks well, but falls too often to grow
    assert np.isclose(cur.level, 0.8)
    zero = CommandCurriculum(CommandConfig(standing_fraction=1.0)).sample(np.random.default_rng(0), 5)
    assert np.all(zero == 0)


def test_the_rigid_upper_body_welds_waist_and_arms_in_the_default_pose() -> None:
    pd, rigid = build_model("pd"), build_model("rigid")
    assert (pd.nu, pd.nv) == (29, 35) and (rigid.nu, rigid.nv) == (12, 18)
    assert sum(rigid.body_mass) == sum(pd.body_mass)  # bodies kept, only their joints gone
    env = G1LeggedEnv(EnvConfig(num_envs=2, upper_body="rigid"), seed=0)
    env.reset()
    for _ in range(5):
        env.step(np.full((2, lp.NUM_ACTIONS), 0.3))
    upper = [i for i in range(len(G1_DEFAULT_JOINT_POS)) if i not in lp.ACTION_JOINT_INDICES]
    np.testing.assert_array_equal(env.state["q"][:, upper], np.tile(np.asarray(G1_DEFAULT_JOINT_POS)[upper], (2, 1)))
    assert np.all(env.state["qd"][:, upper] == 0.0)
    leg = list(lp.ACTION_JOINT_INDICES)
    assert np.abs(env.state["q"][:, leg] - np.asarray(G1_DEFAULT_JOINT_POS)[leg]).max() > 0.05  # the legs moved


def test_an_unknown_upper_body_is_refused() -> None:
    with pytest.raises(ValueError, match="upper_body"):
        EnvConfig(upper_body="floppy")
