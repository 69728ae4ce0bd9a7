"""Domain randomization and pushes (paper: friction 0.5-1.25, base mass +-15 %, motor +-10 %)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RandomizationConfig:
    """Ranges sampled per environment at every reset."""

    enabled: bool = True
    friction: tuple[float, float] = (0.5, 1.25)
    """Sliding friction coefficient of every geom (floor and robot)."""
    base_mass_scale: tuple[float, float] = (0.85, 1.15)
    """Multiplier of the pelvis and torso masses and inertias (the floating base)."""
    motor_strength: tuple[float, float] = (0.9, 1.1)
    """Per-joint multiplier of the PD torque (kp and kd together)."""


@dataclass(frozen=True)
class PushConfig:
    """Horizontal forces at the pelvis, in a random direction."""

    enabled: bool = True
    force: tuple[float, float] = (50.0, 150.0)
    """N, magnitude range."""
    duration: float = 0.2
    """s a push lasts."""
    interval: tuple[float, float] = (3.0, 6.0)
    """s between push starts."""
    with_curriculum: bool = True
    """Scale the force by the command curriculum's progress (none at its first level, the full
    range at its last): a policy that cannot stand yet learns nothing from being knocked over."""


@dataclass(frozen=True)
class Sample:
    """One environment's randomized physical parameters."""

    friction: float
    base_mass_scale: float
    motor_strength: np.ndarray
    """(29,)"""


def sample(cfg: RandomizationConfig, rng: np.random.Generator, num_joints: int) -> Sample:
    if not cfg.enabled:
        return Sample(1.0, 1.0, np.ones(num_joints))
    return Sample(
        friction=float(rng.uniform(*cfg.friction)),
        base_mass_scale=float(rng.uniform(*cfg.base_mass_scale)),
        motor_strength=rng.uniform(*cfg.motor_strength, size=num_joints),
    )


def sample_push(cfg: PushConfig, rng: np.random.Generator) -> np.ndarray:
    """A horizontal force (2,) N, uniform direction, magnitude in cfg.force."""
    angle = rng.uniform(0.0, 2.0 * np.pi)
    return rng.uniform(*cfg.force) * np.array([np.cos(angle), np.sin(angle)])
