"""YoloOnnxDetector on hand-built ONNX graphs with the Ultralytics YOLOv8 output layout.

The graph's boxes are constants in input pixels; its class scores are constants times the
input's brightest value, so what the detector feeds the model (image, grey bars, 0..1 scale)
shows in the confidences.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper

from robot_agent.perception.yolo_onnx import (
    DFIRE_CLASSES,
    YoloModelError,
    YoloOnnxDetector,
    letterbox,
)

S = 320
SMOKE, FIRE = 0, 1


def _candidates(rows: list[tuple[float, float, float, float, int, float]], nc: int = 2) -> np.ndarray:
    """(1, 4 + nc, A) from (cx, cy, w, h, class, score) rows, the other scores 0."""
    out = np.zeros((1, 4 + nc, len(rows)), dtype=np.float32)
    for a, (cx, cy, w, h, cls, score) in enumerate(rows):
        out[0, :4, a] = (cx, cy, w, h)
        out[0, 4 + cls, a] = score
    return out


def _save_model(tmp_path: Path, candidates: np.ndarray, input_shape: tuple = (1, 3, S, S),
                names: str | None = None) -> Path:
    """An ONNX graph: output = boxes + scores * max(image)."""
    boxes, scores = candidates.copy(), candidates.copy()
    boxes[:, 4:], scores[:, :4] = 0.0, 0.0
    graph = helper.make_graph(
        [helper.make_node("ReduceMax", ["images"], ["peak"], keepdims=0),
         helper.make_node("Mul", ["scores", "peak"], ["scaled"]),
         helper.make_node("Add", ["boxes", "scaled"], ["output0"])],
        "yolo_stub",
        [helper.make_tensor_value_info("images", TensorProto.FLOAT, list(input_shape))],
        [helper.make_tensor_value_info("output0", TensorProto.FLOAT, list(candidates.shape))],
        initializer=[numpy_helper.from_array(boxes, "boxes"), numpy_helper.from_array(scores, "scores")],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    if names is not None:
        helper.set_model_props(model, {"names": names})
    onnx.checker.check_model(model)
    path = tmp_path / "model.onnx"
    onnx.save(model, path)
    return path


def _white(width: int = 640, height: int = 480) -> np.ndarray:
    return np.full((height, width, 3), 255, dtype=np.uint8)


def test_letterbox_keeps_aspect_and_pads_grey() -> None:
    padded, box = letterbox(_white(640, 480), S)
    assert padded.shape == (S, S, 3)
    assert (box.scale, box.left, box.top) == (0.5, 0, 40)
    assert (padded[:40] == 114).all() and (padded[-40:] == 114).all() and (padded[40:280] == 255).all()


def test_boxes_map_back_through_the_letterbox_with_their_classes(tmp_path: Path) -> None:
    # 640x480 -> scale 0.5, 40 px bars top and bottom: input (cx, cy) = image (2 cx, 2 (cy - 40)).
    path = _save_model(tmp_path, _candidates([(160, 100, 40, 20, FIRE, 0.9), (60, 200, 20, 40, SMOKE, 0.6)]))
    dets = YoloOnnxDetector(path, list(DFIRE_CLASSES)).detect(_white())
    assert [d.kind for d in dets] == ["fire", "smoke"]
    assert dets[0].box == (280, 100, 359, 139) and dets[0].area_px == 80 * 40
    assert dets[1].box == (100, 280, 139, 359)
    assert dets[0].confidence == pytest.approx(0.9) and dets[1].confidence == pytest.approx(0.6)


def test_class_map_by_kind_and_from_metadata(tmp_path: Path) -> None:
    rows = [(160, 100, 40, 20, FIRE, 0.9), (60, 200, 20, 40, SMOKE, 0.6)]
    by_kind = YoloOnnxDetector(_save_model(tmp_path, _candidates(rows)), {"fire": FIRE}).detect(_white())
    assert [d.kind for d in by_kind] == ["fire"]  # smoke not mapped, so not reported
    meta = _save_model(tmp_path, _candidates(rows), names="{0: 'smoke', 1: 'fire'}")
    assert [d.kind for d in YoloOnnxDetector(meta).detect(_white())] == ["fire", "smoke"]


def test_nms_suppresses_duplicates_of_one_class_only(tmp_path: Path) -> None:
    rows = [(160, 100, 40, 20, FIRE, 0.9), (162, 101, 40, 20, FIRE, 0.8), (161, 100, 40, 20, SMOKE, 0.7),
            (250, 250, 30, 30, FIRE, 0.5)]
    dets = YoloOnnxDetector(_save_model(tmp_path, _candidates(rows)), list(DFIRE_CLASSES)).detect(_white())
    assert [(d.kind, round(d.confidence, 2)) for d in dets] == [("fire", 0.9), ("smoke", 0.7), ("fire", 0.5)]
    loose = YoloOnnxDetector(_save_model(tmp_path, _candidates(rows)), list(DFIRE_CLASSES), iou=0.99)
    assert len(loose.detect(_white())) == 4


def test_confidence_threshold_and_the_image_drive_the_scores(tmp_path: Path) -> None:
    path = _save_model(tmp_path, _candidates([(160, 100, 40, 20, FIRE, 0.9), (60, 200, 20, 40, SMOKE, 0.2)]))
    assert [d.kind for d in YoloOnnxDetector(path, list(DFIRE_CLASSES)).detect(_white())] == ["fire"]
    assert len(YoloOnnxDetector(path, list(DFIRE_CLASSES), conf=0.1).detect(_white())) == 2
    # A square image fills the input with no grey bars, so its brightest value scales the scores.
    detector = YoloOnnxDetector(path, list(DFIRE_CLASSES))
    assert len(detector.detect(_white(S, S))) == 1
    assert detector.detect(np.full((S, S, 3), 51, dtype=np.uint8)) == []  # max 0.2: fire scores 0.18
    assert detector.detect(np.zeros((S, S, 3), np.uint8)) == []
    # The grey bars (114 / 255) reach the network: a dark wide image still scores 0.9 * 0.447.
    (det,) = detector.detect(np.zeros((480, 640, 3), np.uint8))
    assert det.confidence == pytest.approx(0.9 * 114 / 255, abs=1e-6)


def test_boxes_are_clipped_to_the_image(tmp_path: Path) -> None:
    path = _save_model(tmp_path, _candidates([(5, 45, 40, 20, FIRE, 0.9)]))  # past the left and top edges
    (det,) = YoloOnnxDetector(path, list(DFIRE_CLASSES)).detect(_white())
    assert det.box == (0, 0, 49, 29) and det.area_px == 50 * 30


@pytest.mark.parametrize("input_shape, output_shape", [
    ((1, 3, 320, 256), (1, 6, 3)),  # non-square input
    ((1, 1, 320, 320), (1, 6, 3)),  # grey input
    ((1, 3, 320, 320), (1, 4, 3)),  # no class scores
])
def test_wrong_layout_is_rejected_at_load(tmp_path: Path, input_shape: tuple, output_shape: tuple) -> None:
    boxes = np.zeros(output_shape, dtype=np.float32)
    with pytest.raises(YoloModelError, match="shape"):
        YoloOnnxDetector(_save_model(tmp_path, boxes, input_shape), list(DFIRE_CLASSES))


def test_bad_class_maps_and_inputs_are_rejected(tmp_path: Path) -> None:
    path = _save_model(tmp_path, _candidates([(160, 100, 40, 20, FIRE, 0.9)]))
    with pytest.raises(YoloModelError, match="3 class names"):
        YoloOnnxDetector(path, ["smoke", "fire", "person"])
    with pytest.raises(YoloModelError, match="outside"):
        YoloOnnxDetector(path, {"fire": 2})
    with pytest.raises(ValueError, match="not in"):
        YoloOnnxDetector(path, {"flame": 1})
    with pytest.raises(ValueError, match="no class names"):
        YoloOnnxDetector(path)
    with pytest.raises(FileNotFoundError):
        YoloOnnxDetector(tmp_path / "missing.onnx", list(DFIRE_CLASSES))
    (tmp_path / "junk.onnx").write_bytes(b"not a model")
    with pytest.raises(YoloModelError, match="loadable"):
        YoloOnnxDetector(tmp_path / "junk.onnx", list(DFIRE_CLASSES))
    with pytest.raises(ValueError, match="RGB"):
        YoloOnnxDetector(path, list(DFIRE_CLASSES)).detect(np.zeros((480, 640), np.uint8))
