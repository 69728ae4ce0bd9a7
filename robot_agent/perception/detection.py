"""What every image detector backend returns, and the paper's fire severity.

Backends (`fire_smoke.FireSmokeDetector`, the project's own network; `yolo_onnx.YoloOnnxDetector`,
a user's YOLOv8 export) differ inside and agree here.
"""

from __future__ import annotations

from dataclasses import dataclass

DETECTION_KINDS = ("fire", "smoke", "person")


@dataclass(frozen=True)
class Detection:
    """One object in one image.

    kind: "fire", "smoke" or "person"; box: (u0, v0, u1, v1) pixel bounds, inclusive;
    confidence: 0..1; area_px: pixels the object covers (its mask where the backend segments,
    else the box's area), the A_detection of the paper's severity.
    """

    kind: str
    box: tuple[int, int, int, int]
    confidence: float
    area_px: int

    def __post_init__(self) -> None:
        if self.kind not in DETECTION_KINDS:
            raise ValueError(f"detection kind {self.kind!r} not in {DETECTION_KINDS}")
        u0, v0, u1, v1 = self.box
        if u1 < u0 or v1 < v0:
            raise ValueError(f"empty detection box {self.box}")
        if not 0.0 <= self.confidence <= 1.0:
            raise ValueError(f"detection confidence {self.confidence} outside 0..1")


def severity(detection: Detection, width: int, height: int) -> float:
    """S = A_detection / A_frame x confidence (the paper's S_fire; S_smoke likewise)."""
    return detection.area_px / float(width * height) * detection.confidence

