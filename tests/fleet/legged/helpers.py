"""A random policy in the exported format, for tests that need one without training."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from shared.locomotion_policy import NUM_ACTIONS, OBS_DIM, MlpPolicy


def random_policy(path: Path, seed: int = 0, hidden: tuple[int, ...] = (32, 16)) -> Path:
    rng = np.random.default_rng(seed)
    dims = (OBS_DIM, *hidden, NUM_ACTIONS)
    w = [rng.normal(0, 0.1 / np.sqrt(a), (b, a)).astype(np.float32) for a, b in zip(dims[:-1], dims[1:])]
    b = [np.zeros(d, np.float32) for d in dims[1:]]
    MlpPolicy(w, b, np.zeros(OBS_DIM, np.float32), np.ones(OBS_DIM, np.float32), 1e-2).save(path)
    return path
