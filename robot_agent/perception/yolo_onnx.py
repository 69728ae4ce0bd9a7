"""A user's YOLOv8 detector, exported to ONNX by Ultralytics, as a `Detection` backend (L1).

The paper fine-tunes YOLOv8-m on D-Fire; this lets such a model, trained on real imagery,
replace the project's own network without code changes. The Ultralytics export layout:

* input (1, 3, S, S) float32, RGB, 0..1, the image letterboxed to S x S (aspect kept, padded
  with grey 114, centred);
* output (1, 4 + nc, A): for each of A candidate boxes cx, cy, w, h in input pixels, then one
  score per class (no objectness).

Each candidate takes its best class; candidates under `conf` or of a class not mapped to one of
`DETECTION_KINDS` are dropped, the rest go through non-maximum suppression per class and back
through the letterbox to the original image.
"""

from __future__ import annotations

import ast
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt
import onnxruntime as ort

from robot_agent.perception.detection import DETECTION_KINDS, Detection
from robot_agent.perception.onnx_model import load_session

DFIRE_CLASSES = ("smoke", "fire")
"""D-Fire's YOLO label ids: smoke 0, fire 1."""
PAD_VALUE = 114
MAX_DETECTIONS = 300
"""Ultralytics' default cap on boxes kept after NMS."""


class YoloModelError(ValueError):
    """An ONNX file that is not a YOLOv8 detection export this backend can run."""


@dataclass(frozen=True)
class Letterbox:
    """How an image was fitted into the square network input: scale, then offset (pixels)."""

    scale: float
    left: int
    top: int

    def to_image(self, xyxy: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """Input-pixel boxes (N, 4) x0, y0, x1, y1 back to original-image pixels."""
        offset = np.array([self.left, self.top, self.left, self.top], dtype=np.float64)
        return (xyxy - offset) / self.scale


def letterbox(rgb: npt.NDArray[np.uint8], size: int) -> tuple[npt.NDArray[np.uint8], Letterbox]:
    """Resize keeping the aspect ratio and pad to size x size, as Ultralytics' LetterBox does."""
    h, w = rgb.shape[:2]
    scale = min(size / h, size / w)
    new_w, new_h = round(w * scale), round(h * scale)
    dw, dh = (size - new_w) / 2, (size - new_h) / 2
    top, bottom = round(dh - 0.1), round(dh + 0.1)
    left, right = round(dw - 0.1), round(dw + 0.1)
    resized = cv2.resize(rgb, (new_w, new_h), interpolation=cv2.INTER_LINEAR) if (new_w, new_h) != (w, h) else rgb
    padded = cv2.copyMakeBorder(resized, top, bottom, left, right, cv2.BORDER_CONSTANT,
                                value=(PAD_VALUE, PAD_VALUE, PAD_VALUE))
    return padded, Letterbox(scale, left, top)


def _class_kinds(class_map: Mapping[str, int] | Sequence[str], nc: int) -> dict[int, str]:
    """Model class id -> detection kind, from {kind: id} or the model's class names in id order."""
    if isinstance(class_map, Mapping):
        pairs = list(class_map.items())
        unknown = [k for k, _ in pairs if k not in DETECTION_KINDS]
        if unknown:
            raise ValueError(f"class_map kinds {unknown} not in {DETECTION_KINDS}")
    elif isinstance(class_map, Sequence) and not isinstance(class_map, str):
        if len(class_map) != nc:
            raise YoloModelError(f"{len(class_map)} class names given for a model with {nc} classes")
        pairs = [(name, i) for i, name in enumerate(class_map) if name in DETECTION_KINDS]
    else:
        raise TypeError(f"class_map must be a {{kind: class id}} mapping or a list of names, not {class_map!r}")
    kinds: dict[int, str] = {}
    for kind, idx in pairs:
        if not isinstance(idx, int) or isinstance(idx, bool) or not 0 <= idx < nc:
            raise YoloModelError(f"class id {idx!r} for {kind!r} outside the model's 0..{nc - 1}")
        if idx in kinds:
            raise ValueError(f"class id {idx} mapped to both {kinds[idx]!r} and {kind!r}")
        kinds[idx] = kind
    if not kinds:
        raise ValueError(f"class_map {class_map!r} maps no model class to any of {DETECTION_KINDS}")
    return kinds


def _metadata_names(session: ort.InferenceSession) -> list[str] | None:
    """Class names Ultralytics writes into the export's metadata ("{0: 'smoke', 1: 'fire'}")."""
    raw = session.get_modelmeta().custom_metadata_map.get("names")
    if raw is None:
        return None
    try:
        names = ast.literal_eval(raw)
    except (ValueError, SyntaxError):
        raise YoloModelError(f"unreadable class names in the model's metadata: {raw!r}") from None
    if not isinstance(names, dict) or sorted(names) != list(range(len(names))):
        raise YoloModelError(f"class names in the model's metadata are not {{0: name, ...}}: {raw!r}")
    return [str(names[i]) for i in range(len(names))]


class YoloOnnxDetector:
    """Fire / smoke (/ person) detections from a YOLOv8 ONNX export, on one CPU thread."""

    def __init__(self, path: str | os.PathLike, class_map: Mapping[str, int] | Sequence[str] | None = None,
                 conf: float = 0.25, iou: float = 0.45) -> None:
        """Load and validate the model.

        Args:
            path: the .onnx file.
            class_map: {kind: model class id}, e.g. {"smoke": 0, "fire": 1} for D-Fire, or the
                model's class names in id order (names not in DETECTION_KINDS are ignored);
                None reads the names Ultralytics stores in the export's metadata.
            conf: minimum class score of a kept box.
            iou: boxes of one class overlapping a better one by more than this are suppressed.
        """
        if not 0.0 <= conf <= 1.0 or not 0.0 <= iou <= 1.0:
            raise ValueError(f"conf {conf} and iou {iou} must be within 0..1")
        self.conf, self.iou = float(conf), float(iou)
        file = Path(path)
        self._session = load_session(file, "YOLO model", error=YoloModelError)
        self.input_size, nc = self._validate_layout(file)
        if class_map is None:
            class_map = _metadata_names(self._session)
            if class_map is None:
                raise ValueError(f"{file} stores no class names; pass class_map (D-Fire: {list(DFIRE_CLASSES)})")
        self.class_kinds = _class_kinds(class_map, nc)
        self.num_classes = nc

    def _validate_layout(self, file: Path) -> tuple[int, int]:
        """(S, nc) of a (1, 3, S, S) -> (1, 4 + nc, A) model, else YoloModelError."""
        inputs, outputs = self._session.get_inputs(), self._session.get_outputs()
        if len(inputs) != 1 or len(outputs) != 1:
            raise YoloModelError(f"{file}: expected one input and one output, got {len(inputs)} and {len(outputs)}")
        ishape, oshape = inputs[0].shape, outputs[0].shape
        if inputs[0].type != "tensor(float)" or outputs[0].type != "tensor(float)":
            raise YoloModelError(f"{file}: expected float32 input and output, got {inputs[0].type}, {outputs[0].type}")
        square = len(ishape) == 4 and isinstance(ishape[2], int) and ishape[2] == ishape[3]
        one_image = square and (ishape[0] == 1 or not isinstance(ishape[0], int))  # a symbolic batch runs 1
        if not one_image or ishape[1] != 3:
            raise YoloModelError(f"{file}: input shape {ishape} is not (1, 3, S, S) with a fixed S "
                                 "(export with dynamic=False)")
        if len(oshape) != 3 or not isinstance(oshape[1], int) or oshape[1] < 5:
            raise YoloModelError(f"{file}: output shape {oshape} is not (1, 4 + classes, boxes) "
                                 "(a YOLOv8 detection export, not segmentation, pose or YOLOv5)")
        self._input = inputs[0].name
        return int(ishape[2]), int(oshape[1]) - 4

    def detect(self, rgb: npt.NDArray[np.uint8]) -> list[Detection]:
        """Detections in an (H, W, 3) uint8 RGB image, best first."""
        if not isinstance(rgb, np.ndarray) or rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
            raise ValueError(f"expected an (H, W, 3) uint8 RGB image, got {getattr(rgb, 'shape', type(rgb))}")
        if min(rgb.shape[:2]) < 1:
            raise ValueError(f"empty image {rgb.shape}")
        padded, box = letterbox(rgb, self.input_size)
        blob = np.ascontiguousarray(padded.transpose(2, 0, 1)[None], dtype=np.float32) / 255.0
        (out,) = self._session.run(None, {self._input: blob})
        if out.ndim != 3 or out.shape[0] != 1 or out.shape[1] != 4 + self.num_classes:
            raise YoloModelError(f"model output {out.shape} is not (1, {4 + self.num_classes}, boxes)")
        return self._decode(out[0].T.astype(np.float64), box, rgb.shape[1], rgb.shape[0])

    def _decode(self, rows: npt.NDArray[np.float64], box: Letterbox, width: int, height: int) -> list[Detection]:
        """(A, 4 + nc) candidates to thresholded, suppressed detections in image pixels."""
        scores = rows[:, 4:]
        cls = scores.argmax(axis=1)
        best = scores[np.arange(len(rows)), cls]
        keep = (best >= self.conf) & np.isin(cls, list(self.class_kinds)) & np.isfinite(rows[:, :4]).all(axis=1)
        cx, cy, w, h = rows[keep, :4].T
        xyxy = box.to_image(np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], axis=1))
        xyxy[:, [0, 2]] = xyxy[:, [0, 2]].clip(0, width)
        xyxy[:, [1, 3]] = xyxy[:, [1, 3]].clip(0, height)
        cls, best = cls[keep], best[keep]
        xywh = np.column_stack([xyxy[:, :2], xyxy[:, 2:] - xyxy[:, :2]])
        kept = cv2.dnn.NMSBoxesBatched(xywh.tolist(), best.tolist(), cls.tolist(), self.conf, self.iou)
        order = sorted(np.asarray(kept, dtype=int).reshape(-1), key=lambda i: -best[i])[:MAX_DETECTIONS]
        return [self._detection(xyxy[i], int(cls[i]), float(best[i]), width, height) for i in order]

    def _detection(self, xyxy: npt.NDArray[np.float64], cls: int, score: float, width: int, height: int) -> Detection:
        """Continuous pixel bounds to the inclusive integer box `Detection` holds."""
        u0 = min(math.floor(xyxy[0]), width - 1)
        v0 = min(math.floor(xyxy[1]), height - 1)
        u1 = max(min(math.ceil(xyxy[2]) - 1, width - 1), u0)
        v1 = max(min(math.ceil(xyxy[3]) - 1, height - 1), v0)
        return Detection(self.class_kinds[cls], (u0, v0, u1, v1), min(score, 1.0), (u1 - u0 + 1) * (v1 - v0 + 1))
