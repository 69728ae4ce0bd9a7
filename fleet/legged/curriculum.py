"""Command curriculum: velocity command ranges grow as tracking gets good."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CommandConfig:
    """Full command ranges and how the curriculum moves through them."""

    vx: tuple[float, float] = (-0.5, 1.0)
    vy: tuple[float, float] = (-0.5, 0.5)
    wz: tuple[float, float] = (-1.0, 1.0)
    standing_fraction: float = 0.1
    """Share of commands that are exactly zero."""
    resample_time: float = 10.0
    """s between command resamples within an episode."""
    start_level: float = 0.3
    """Fraction of the full ranges at the start."""
    step: float = 0.1
    promote_at: float = 0.7
    """Grow when mean linear-velocity tracking (0..1) over finished episodes exceeds this."""
    demote_at: float = 0.3
    max_fall_rate: float = 0.3
    """Grow only while at most this share of the finished episodes ended in a fall."""


class CommandCurriculum:
    """Samples commands inside `level` x the full ranges; `update` moves the level."""

    def __init__(self, cfg: CommandConfig | None = None) -> None:
        self.cfg = cfg or CommandConfig()
        self.level = self.cfg.start_level

    def ranges(self) -> np.ndarray:
        """(3, 2) current low/high of vx, vy, wz."""
        return np.array([self.cfg.vx, self.cfg.vy, self.cfg.wz]) * self.level

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        r = self.ranges()
        cmd = rng.uniform(r[:, 0], r[:, 1], size=(n, 3))
        cmd[rng.random(n) < self.cfg.standing_fraction] = 0.0
        return cmd

    @property
    def progress(self) -> float:
        """0 at the start level, 1 at the full ranges."""
        return (self.level - self.cfg.start_level) / max(1.0 - self.cfg.start_level, 1e-9)

    def update(self, tracking: float, fall_rate: float = 0.0) -> float:
        """Move the level given the mean tracking score in [0, 1] and the share of episodes that
        fell; returns the new level."""
        if tracking > self.cfg.promote_at and fall_rate <= self.cfg.max_fall_rate:
            self.level = min(1.0, self.level + self.cfg.step)
        elif tracking < self.cfg.demote_at:
            self.level = max(self.cfg.start_level, self.level - self.cfg.step)
        return self.level
