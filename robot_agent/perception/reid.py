"""Person re-identification: a person crop -> a 512-D appearance embedding (the paper's Re-ID).

The network (trained by `robot_agent.perception.train_reid`, exported to ONNX) runs on
onnxruntime on one thread, so it shares the robot's CPU predictably. Embeddings are
L2-normalised, so the cosine similarity the personnel database matches on (threshold 0.7)
is a dot product.
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from robot_agent.perception.onnx_model import load_session
from shared.datasets import CROP_H, CROP_W

EMBEDDING_DIM = 512
DEFAULT_WEIGHTS = Path(__file__).parent / "weights" / "reid.onnx"
INPUT_NAME = "crops"
"""The ONNX graph's input: (N, 3, CROP_H, CROP_W) float32 RGB in 0..1 (it normalises itself)."""


class ReidEncoder:
    """Embeds RGB person crops with an ONNX re-identification network."""

    def __init__(self, weights: str | os.PathLike = DEFAULT_WEIGHTS) -> None:
        self._session = load_session(weights, "re-id weights",
                                     " (train them with python -m robot_agent.perception.train_reid)")
        self._output = self._session.get_outputs()[0].name
        dim = self._session.get_outputs()[0].shape[-1]
        if dim != EMBEDDING_DIM:
            raise ValueError(f"{weights}: embeds {dim}-D, expected {EMBEDDING_DIM}-D")

    def embed(self, crops: npt.ArrayLike | list[npt.NDArray[np.uint8]]) -> npt.NDArray[np.float32]:
        """(N, 512) unit-norm embeddings of N uint8 RGB crops, each (H, W, 3) of any size
        (a list of differently sized crops, or one (N, H, W, 3) array)."""
        batch = prepare(crops)
        if len(batch) == 0:
            return np.zeros((0, EMBEDDING_DIM), np.float32)
        out = self._session.run([self._output], {INPUT_NAME: batch})[0].astype(np.float32)
        return normalise(out)


def prepare(crops: npt.ArrayLike | list[npt.NDArray[np.uint8]]) -> npt.NDArray[np.float32]:
    """Validate uint8 RGB crops and resize them to the network's (N, 3, CROP_H, CROP_W) 0..1 input."""
    if isinstance(crops, np.ndarray):
        if crops.ndim == 3:
            raise ValueError(f"crops shape {crops.shape}: expected a batch (N, H, W, 3) "
                             "(wrap a single image in a list)")
        items = list(crops) if crops.ndim == 4 else [crops]
    else:
        items = [np.asarray(c) for c in crops]
    out = np.empty((len(items), CROP_H, CROP_W, 3), np.uint8)
    for i, c in enumerate(items):
        if c.dtype != np.uint8:
            raise ValueError(f"crop {i}: dtype {c.dtype}, expected uint8 RGB")
        if c.ndim != 3 or c.shape[2] != 3 or c.shape[0] < 2 or c.shape[1] < 2:
            raise ValueError(f"crop {i}: shape {c.shape}, expected (H, W, 3) with H, W >= 2")
        out[i] = c if c.shape[:2] == (CROP_H, CROP_W) else cv2.resize(c, (CROP_W, CROP_H),
                                                                       interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(out.transpose(0, 3, 1, 2), dtype=np.float32) / 255.0


def normalise(v: npt.NDArray[np.floating]) -> npt.NDArray[np.float32]:
    """Rows scaled to unit L2 norm (a zero row stays zero)."""
    v = np.asarray(v, np.float32)
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, 1e-12)


def cosine(a: npt.ArrayLike, b: npt.ArrayLike) -> npt.NDArray[np.float32] | float:
    """Cosine similarity of two vectors (a float) or of every row of a with every row of b (a matrix)."""
    a, b = np.asarray(a, np.float32), np.asarray(b, np.float32)
    sim = normalise(np.atleast_2d(a)) @ normalise(np.atleast_2d(b)).T
    return float(sim[0, 0]) if a.ndim == 1 and b.ndim == 1 else sim
