"""The project's own fire / smoke / person detector: a small segmentation net run with onnxruntime.

The net (trained by `train_detector`) maps an RGB frame to per-pixel probabilities, one
channel per class in `shared.datasets.CLASSES` order, plus a fourth channel: the smoke's
density on a 0..1 scale (light 0, medium 0.5, dense 1), meaningful on smoke pixels. A
detection is a connected component of a thresholded class map, so its area is its mask's
pixel count, which is what the severity of `detection.severity` wants. Segmenting rather than
regressing boxes keeps the net tiny (~100k parameters, a few ms on one core).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from robot_agent.perception.detection import Detection
from robot_agent.perception.onnx_model import load_session

DEFAULT_WEIGHTS = Path(__file__).parent / "weights" / "fire_smoke.onnx"
CLASSES = ("fire", "smoke", "person")
"""Output channels in order; the same as `shared.datasets.CLASSES`."""
DENSITY_CHANNEL = len(CLASSES)
DENSITIES = ("light", "medium", "dense")
DENSITY_LEVELS = {"light": 0.0, "medium": 0.5, "dense": 1.0}
"""The density channel's training target per label; `smoke_density` cuts halfway between."""


@dataclass(frozen=True)
class DetectorConfig:
    """Post-processing knobs.

    thresholds: per-class probability above which a pixel belongs to the class.
    min_area_px: drop components smaller than this, per class (the renderer labels nothing
        under 20 px: too few to tell a far person from speckle).
    close_px: per class, a morphological closing of this kernel size (0 = none) joins the
        fragments of one object (wispy smoke) before the components are taken.
    min_confidence: per class, drop components whose peak probability is below this (a
        component that never gets confident is mostly a false smoke alarm).
    top_strip_px: per class, drop components that touch the frame's top row and are at most
        this many pixels tall (0 = keep all): the dark ceiling / black background above the
        walls reads as thin smoke strips along the top edge.

    Defaults were picked for the width-24 net on seeds 900-909 (400 frames) with `fleet.scoring`
    and kept for its 23 Dec fine-tune (on seeds 900-929 within 0.002 smoke F1 of the best of
    `bench.tune_postprocess`'s settings); see weights/README.md. (The width-16 net needed `top_strip_px` 8 for smoke;
    the wider one does not draw those strips, and dropping them lost real plumes at the top.)
    """

    thresholds: Mapping[str, float] = field(default_factory=lambda: {"fire": 0.5, "smoke": 0.6, "person": 0.5})
    min_area_px: Mapping[str, int] = field(default_factory=lambda: {"fire": 20, "smoke": 30, "person": 30})
    close_px: Mapping[str, int] = field(default_factory=lambda: {"fire": 3, "smoke": 3, "person": 0})
    min_confidence: Mapping[str, float] = field(default_factory=lambda: {"fire": 0.0, "smoke": 0.9, "person": 0.0})
    top_strip_px: Mapping[str, int] = field(default_factory=lambda: {"fire": 0, "smoke": 0, "person": 0})

    def __post_init__(self) -> None:
        for name, table in (("thresholds", self.thresholds), ("min_area_px", self.min_area_px),
                            ("close_px", self.close_px), ("min_confidence", self.min_confidence),
                            ("top_strip_px", self.top_strip_px)):
            if set(table) != set(CLASSES):
                raise ValueError(f"{name} must give exactly {CLASSES}, got {sorted(table)}")
        for kind, t in self.thresholds.items():
            if not 0.0 < t < 1.0:
                raise ValueError(f"threshold for {kind} is {t}, must lie strictly between 0 and 1")
        for kind, c in self.min_confidence.items():
            if not 0.0 <= c < 1.0:
                raise ValueError(f"min_confidence for {kind} is {c}, must lie in [0, 1)")
        for kind, n in (*self.min_area_px.items(), *self.close_px.items(), *self.top_strip_px.items()):
            if n < 0:
                raise ValueError(f"{kind}: pixel counts must be >= 0, got {n}")


class FireSmokeDetector:
    """Fire, smoke and person detections in one RGB frame, on one CPU core."""

    def __init__(self, weights: str | os.PathLike = DEFAULT_WEIGHTS, config: DetectorConfig | None = None) -> None:
        path = Path(weights)
        self._session = load_session(path, "detector weights")
        inputs, outputs = self._session.get_inputs(), self._session.get_outputs()
        if len(inputs) != 1 or len(outputs) != 1:
            raise ValueError(f"{path}: expected one input and one output, got {len(inputs)} and {len(outputs)}")
        self._input = inputs[0].name
        shape = inputs[0].shape  # [1, 3, H, W]; H and W may be symbolic
        self.input_size = tuple(d if isinstance(d, int) else None for d in shape[2:])
        self.config = config or DetectorConfig()
        self._last_probs: npt.NDArray[np.float32] | None = None

    def probabilities(self, rgb: npt.NDArray[np.uint8]) -> npt.NDArray[np.float32]:
        """(4, H, W): per-pixel fire, smoke, person probability and smoke density."""
        _validate_rgb(rgb, self.input_size)
        x = np.ascontiguousarray(rgb.transpose(2, 0, 1)[None], dtype=np.float32) * np.float32(1.0 / 255.0)
        (out,) = self._session.run(None, {self._input: x})
        return out[0]

    def detect(self, rgb: npt.NDArray[np.uint8]) -> list[Detection]:
        """Detections in an (H, W, 3) uint8 RGB frame; ValueError for anything else."""
        return self.detections(self.probabilities(rgb))

    def detections(self, probs: npt.NDArray[np.float32]) -> list[Detection]:
        """Connected components of each thresholded class map of `probabilities()`."""
        self._last_probs = probs
        out = []
        for c, kind in enumerate(CLASSES):
            mask = (probs[c] > self.config.thresholds[kind]).astype(np.uint8)
            k = self.config.close_px[kind]
            if k > 1:
                mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, np.ones((k, k), np.uint8))
            n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
            for i in range(1, n):
                x, y, w, h, area = (int(s) for s in stats[i])
                if area < self.config.min_area_px[kind] or (y == 0 and h <= self.config.top_strip_px[kind]):
                    continue
                conf = min(max(float(probs[c, y:y + h, x:x + w][labels[y:y + h, x:x + w] == i].max()), 0.0), 1.0)
                if conf < self.config.min_confidence[kind]:
                    continue
                out.append(Detection(kind, (x, y, x + w - 1, y + h - 1), conf, area))
        return out

    def smoke_density(self, detection: Detection, probs: npt.NDArray[np.float32] | None = None) -> str:
        """"light", "medium" or "dense" for a smoke detection of the last `detect()` (or of `probs`).

        The density head's mean over the smoke pixels in the detection's box, cut halfway
        between the training levels.
        """
        if detection.kind != "smoke":
            raise ValueError(f"smoke_density needs a smoke detection, got {detection.kind!r}")
        probs = self._last_probs if probs is None else probs
        if probs is None:
            raise ValueError("smoke_density: no frame yet; call detect() first or pass probs")
        u0, v0, u1, v1 = detection.box
        if u1 >= probs.shape[2] or v1 >= probs.shape[1]:
            raise ValueError(f"detection box {detection.box} lies outside the {probs.shape[2]}x{probs.shape[1]} frame")
        window = probs[:, v0:v1 + 1, u0:u1 + 1]
        smoke = window[CLASSES.index("smoke")] > self.config.thresholds["smoke"]
        density = window[DENSITY_CHANNEL]
        value = float(density[smoke].mean()) if smoke.any() else float(density.mean())
        return DENSITIES[0] if value < 0.25 else DENSITIES[1] if value < 0.75 else DENSITIES[2]


def _validate_rgb(rgb: object, size: tuple[int | None, ...]) -> None:
    """A clear ValueError for what the net cannot take (the camera wing is another process)."""
    if not isinstance(rgb, np.ndarray):
        raise ValueError(f"expected an RGB image as a numpy array, got {type(rgb).__name__}")  # noqa: TRY004 (callers catch ValueError for any bad frame)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"expected an (H, W, 3) RGB image, got shape {rgb.shape}")
    if rgb.dtype != np.uint8:
        raise ValueError(f"expected a uint8 RGB image, got dtype {rgb.dtype}")
    for have, want, name in zip(rgb.shape[:2], size, ("height", "width")):
        if want is not None and have != want:
            raise ValueError(f"image {name} {have} does not match the model's input {name} {want}")
