"""The G1's mirror symmetry: an involution, and true of the physics (a mirrored command and
mirrored actions give the mirrored observations), and rsl-rl's augmentation doubles a batch."""

from __future__ import annotations

import numpy as np
import pytest

from fleet.legged.curriculum import CommandConfig
from fleet.legged.env import EnvConfig, G1LeggedEnv
from fleet.legged.randomization import PushConfig, RandomizationConfig
from fleet.legged.symmetry import mirror_actions, mirror_obs, mirror_privileged
from shared import locomotion_policy as lp


def test_mirroring_twice_changes_nothing_and_once_swaps_the_legs() -> None:
    rng = np.random.default_rng(0)
    obs, act, priv = rng.normal(size=(5, lp.OBS_DIM)), rng.normal(size=(5, 12)), rng.normal(size=(5, 9))
    assert np.array_equal(mirror_obs(mirror_obs(obs)), obs)
    assert np.array_equal(mirror_actions(mirror_actions(act)), act)
    assert np.array_equal(mirror_privileged(mirror_privileged(priv)), priv)
    a = np.arange(12.0)
    # Left hip roll (1) takes minus the right's (7); left knee (3) takes the right's (9) as is.
    assert mirror_actions(a)[1] == -7.0 and mirror_actions(a)[3] == 9.0 and mirror_actions(a)[7] == -1.0
    cmd = mirror_obs(np.concatenate([[0.5, 0.2, 0.3], np.zeros(lp.OBS_DIM - 3)]))[:3]
    assert list(cmd) == [0.5, -0.2, -0.3]


@pytest.mark.parametrize("upper_body", ["rigid", "pd"])
def test_the_mirrored_command_and_actions_give_the_mirrored_robot(upper_body: str) -> None:
    def env() -> G1LeggedEnv:
        return G1LeggedEnv(EnvConfig(num_envs=1, randomization=RandomizationConfig(enabled=False),
                                     pushes=PushConfig(enabled=False), commands=CommandConfig(resample_time=1e9),
                                     init_joint_noise=0.0, upper_body=upper_body), seed=0)

    here, there = env(), env()
    try:
        command = np.array([0.4, 0.2, 0.5])
        here.set_commands(command)
        there.set_commands(command * [1.0, -1.0, -1.0])
        obs_here = here.reset()
        there.reset()
        # The mirror image's left leg is this robot's right one: its clock is half a period on.
        there.episode_step[:] = round(lp.GAIT_PERIOD / 2 / lp.CONTROL_DT)
        obs_there = there.observation()
        np.testing.assert_allclose(obs_there, mirror_obs(obs_here), atol=1e-6)
        rng = np.random.default_rng(1)
        for _ in range(25):  # half a second of random leg motion
            a = rng.normal(scale=0.5, size=(1, 12))
            obs_here, *_ = here.step(a)
            obs_there, *_ = there.step(mirror_actions(a))
        # The G1 model is mirror-symmetric up to rounding in its inertias.
        np.testing.assert_allclose(obs_there, mirror_obs(obs_here), atol=5e-3)  # measured 3e-4
        np.testing.assert_allclose(there.privileged(), mirror_privileged(here.privileged()), atol=5e-3)
        assert np.abs(obs_here[0, 3:6]).max() > 0.01  # it moved: the check is not of a robot at rest
    finally:
        here.close()
        there.close()


def test_the_augmentation_appends_the_mirrored_batch() -> None:
    torch = pytest.importorskip("torch")
    from tensordict import TensorDict

    from fleet.legged.symmetry import augment

    rng = np.random.default_rng(2)
    obs = TensorDict({"policy": torch.as_tensor(rng.normal(size=(4, lp.OBS_DIM)), dtype=torch.float32),
                      "privileged": torch.as_tensor(rng.normal(size=(4, 9)), dtype=torch.float32)}, batch_size=[4])
    actions = torch.as_tensor(rng.normal(size=(4, 12)), dtype=torch.float32)
    both_obs, both_actions = augment(None, obs, actions)
    assert both_obs.batch_size[0] == 8 and both_actions.shape == (8, 12)
    assert torch.equal(both_obs["policy"][:4], obs["policy"])
    assert torch.equal(both_obs["policy"][4:], mirror_obs(obs["policy"]))
    assert torch.equal(both_actions[4:], mirror_actions(actions))
    assert augment(None, None, actions)[0] is None and augment(None, obs, None)[1] is None
