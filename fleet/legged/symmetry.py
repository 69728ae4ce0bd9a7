"""The G1's left-right mirror symmetry, for rsl-rl's symmetry extension.

Mirroring about the sagittal (x-z) plane maps a state the robot can be in to another it can be
in, with the mirrored action as good there as the action was here. Every PPO mini-batch gets
its mirrored copy (`use_data_augmentation`), so the policy learns turning right from turning
left, and cannot keep a bias to one side: a policy trained without it turned left at 0.4 rad/s
when asked to walk straight (fleet/legged/policies/README.md).

Mirrored: polar vectors (linear velocity, gravity, forces) negate y; axial vectors (angular
velocity) negate x and z; the command (vx, vy, wz) negates vy and wz; legs swap left and right,
with roll and yaw angles negated (pitch and knee keep their sign; the default pose is
symmetric); the gait clock (the left leg's phase) moves half a period, so sin and cos negate;
the feet's contact flags swap.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict

from shared import locomotion_policy as lp

_LEG_SIGN = (1.0, -1.0, -1.0, 1.0, 1.0, -1.0)
"""Per joint of one leg (hip pitch, roll, yaw, knee, ankle pitch, roll): + keeps, - negates."""
_LEG_PERM = tuple(range(6, 12)) + tuple(range(6))
"""Left leg's slots take the right leg's values, and the other way round."""


def _leg_map() -> tuple[list[int], list[float]]:
    names = lp.ACTION_JOINT_NAMES
    assert all(n.startswith("left_") for n in names[:6]) and all(n.startswith("right_") for n in names[6:])
    assert [n[5:] for n in names[:6]] == [n[6:] for n in names[6:]], names
    return list(_LEG_PERM), list(_LEG_SIGN * 2)


def _term_maps() -> tuple[list[int], list[float]]:
    """Index permutation and signs of the policy observation (lp.OBS_TERMS)."""
    legs, leg_signs = _leg_map()
    per_term = {
        "command": ([0, 1, 2], [1.0, -1.0, -1.0]),
        "base_ang_vel": ([0, 1, 2], [-1.0, 1.0, -1.0]),
        "projected_gravity": ([0, 1, 2], [1.0, -1.0, 1.0]),
        "leg_joint_pos": (legs, leg_signs),
        "leg_joint_vel": (legs, leg_signs),
        "last_action": (legs, leg_signs),
        "prev_action": (legs, leg_signs),
        "gait_clock": ([0, 1], [-1.0, -1.0]),
    }
    perm: list[int] = []
    signs: list[float] = []
    start = 0
    for term in lp.OBS_TERMS:
        idx, sgn = per_term[term.name]  # a new term must say how it mirrors
        assert len(idx) == term.size, term
        perm += [start + i for i in idx]
        signs += sgn
        start += term.size
    return perm, signs


OBS_PERM, OBS_SIGN = _term_maps()
ACTION_PERM, ACTION_SIGN = _leg_map()
PRIVILEGED_PERM = [0, 1, 2, 3, 4, 5, 6, 8, 7]
"""G1LeggedEnv.privileged(): linear velocity (3), base height, push force (2), friction, contacts (L, R)."""
PRIVILEGED_SIGN = [1.0, -1.0, 1.0, 1.0, 1.0, -1.0, 1.0, 1.0, 1.0]


def mirror_obs(obs: np.ndarray | torch.Tensor) -> np.ndarray | torch.Tensor:
    """The mirrored policy observation (..., OBS_DIM)."""
    return obs[..., OBS_PERM] * _like(obs, OBS_SIGN)


def mirror_actions(actions: np.ndarray | torch.Tensor) -> np.ndarray | torch.Tensor:
    """The mirrored raw actions (..., NUM_ACTIONS)."""
    return actions[..., ACTION_PERM] * _like(actions, ACTION_SIGN)


def mirror_privileged(priv: np.ndarray | torch.Tensor) -> np.ndarray | torch.Tensor:
    """The mirrored critic-only observation (..., 9)."""
    return priv[..., PRIVILEGED_PERM] * _like(priv, PRIVILEGED_SIGN)


def augment(env: object, obs: TensorDict | None, actions: torch.Tensor | None
            ) -> tuple[TensorDict | None, torch.Tensor | None]:
    """rsl-rl's `data_augmentation_func`: each batch followed by its mirror image."""
    del env  # the layout is the contract's, not the env instance's
    out_obs = None
    if obs is not None:
        mirrored = TensorDict({"policy": mirror_obs(obs["policy"]), "privileged": mirror_privileged(obs["privileged"])},
                              batch_size=obs.batch_size, device=obs.device)
        out_obs = torch.cat([obs, mirrored], dim=0)
    out_actions = None if actions is None else torch.cat([actions, mirror_actions(actions)], dim=0)
    return out_obs, out_actions


def _like(x: np.ndarray | torch.Tensor, signs: list[float]) -> np.ndarray | torch.Tensor:
    if isinstance(x, torch.Tensor):
        return torch.as_tensor(signs, dtype=x.dtype, device=x.device)
    return np.asarray(signs, dtype=x.dtype)
