"""The committed fire / smoke / person detector on frames the simulator renders, its input
checks, and a one-epoch training run whose ONNX the detector loads.

The renderer runs as a subprocess (`python -m fleet.dataset`): the robot wing never imports
the simulator, it reads what the simulator writes through `shared.datasets`.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from robot_agent.perception.detection import Detection, severity
from robot_agent.perception.fire_smoke import DetectorConfig, FireSmokeDetector
from shared.datasets import Dataset, box_iou

REPO = Path(__file__).resolve().parents[3]
SEEDS, SAMPLES = "912-913", 12
"""Seeds outside the committed model's training and validation renders."""


def _render(out: Path, seeds: str, samples: int) -> Dataset:
    subprocess.run([sys.executable, "-m", "fleet.dataset", "detection", "--seeds", seeds, "--samples",
                    str(samples), "--out", str(out)], cwd=REPO, check=True, timeout=120,
                   stdout=subprocess.DEVNULL)
    return Dataset(out, "detection")


@pytest.fixture(scope="module")
def rendered(tmp_path_factory: pytest.TempPathFactory) -> Dataset:
    return _render(tmp_path_factory.mktemp("det") / "set", SEEDS, SAMPLES)


@pytest.fixture(scope="module")
def detector() -> FireSmokeDetector:
    return FireSmokeDetector()


def _visible(label: dict, kind: str, min_pixels: int) -> list[dict]:
    return [i for i in label["instances"] if i["kind"] == kind and i["pixels"] >= min_pixels]


def test_finds_a_visible_fire_where_it_is(rendered: Dataset, detector: FireSmokeDetector) -> None:
    frames = [n for n, label in enumerate(rendered.labels) if _visible(label, "fire", 40)]
    assert frames, f"seeds {SEEDS} rendered no visible fire; pick others"
    for n in frames:
        fires = [d for d in detector.detect(rendered.arrays["rgb"][n]) if d.kind == "fire"]
        for truth in _visible(rendered.labels[n], "fire", 40):
            assert any(box_iou(tuple(truth["box"]), d.box) > 0.3 for d in fires), (n, truth["box"], fires)


def test_no_fire_where_none_shows(rendered: Dataset, detector: FireSmokeDetector) -> None:
    masks = rendered.arrays["masks"]
    frames = [n for n in range(len(rendered)) if not (masks[n] & 1).any()]
    assert frames, f"seeds {SEEDS} rendered no frame without fire; pick others"
    for n in frames:
        assert not [d for d in detector.detect(rendered.arrays["rgb"][n]) if d.kind == "fire"], n


def test_severity_is_area_share_times_confidence(rendered: Dataset, detector: FireSmokeDetector) -> None:
    found = [d for rgb in rendered.arrays["rgb"] for d in detector.detect(rgb)]
    assert found
    for d in found:
        assert 0.0 < d.confidence <= 1.0 and d.area_px > 0
        assert severity(d, 160, 120) == pytest.approx(d.area_px / (160 * 120) * d.confidence)
        if d.kind == "smoke":
            assert detector.smoke_density(d) in ("light", "medium", "dense")
    d = Detection("fire", (0, 0, 9, 9), 0.5, 100)
    assert severity(d, 160, 120) == pytest.approx(100 / 19200 * 0.5)


@pytest.mark.parametrize("bad", [
    np.zeros((120, 160), np.uint8),                # no channels
    np.zeros((120, 160, 4), np.uint8),             # RGBA
    np.zeros((60, 80, 3), np.uint8),               # not the model's size
    np.zeros((120, 160, 3), np.float32),           # float image
    np.full((120, 160, 3), np.nan, np.float64),    # NaN float image
    [[0, 0, 0]],                                   # not an array
])
def test_bad_input_raises_a_clear_value_error(detector: FireSmokeDetector, bad: object) -> None:
    with pytest.raises(ValueError, match="expected|match"):
        detector.detect(bad)  # type: ignore[arg-type]


def test_bad_weights_and_config_are_refused(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        FireSmokeDetector(tmp_path / "missing.onnx")
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"not a model")
    with pytest.raises(ValueError, match="not a loadable ONNX"):
        FireSmokeDetector(junk)
    with pytest.raises(ValueError, match="between 0 and 1"):
        DetectorConfig(thresholds={"fire": 1.5, "smoke": 0.5, "person": 0.5})


def test_one_epoch_training_writes_a_loadable_model(rendered: Dataset, tmp_path: Path) -> None:
    from robot_agent.perception import train_detector

    out = tmp_path / "tiny.onnx"
    assert train_detector.main(["--data", str(rendered.root), "--out", str(out), "--epochs", "1",
                                "--seed", "0", "--width", "4", "--holdout", "0.2"]) == 0
    assert out.with_suffix(".json").is_file() and out.with_suffix(".png").is_file()
    detections = FireSmokeDetector(out).detect(rendered.arrays["rgb"][0])
    assert all(isinstance(d, Detection) for d in detections)


def test_training_refuses_a_missing_data_set(tmp_path: Path) -> None:
    from robot_agent.perception import train_detector

    with pytest.raises(SystemExit):
        train_detector.main(["--data", str(tmp_path / "none"), "--out", str(tmp_path / "m.onnx")])


def test_an_exported_model_loads_back_for_fine_tuning(rendered: Dataset) -> None:
    import torch

    from robot_agent.perception.fire_smoke import DEFAULT_WEIGHTS
    from robot_agent.perception.train_detector import _Probabilities, from_onnx

    net = from_onnx(DEFAULT_WEIGHTS).eval()
    rgb = rendered.arrays["rgb"][0]
    with torch.no_grad():
        ours = _Probabilities(net)(torch.from_numpy(rgb.transpose(2, 0, 1)[None].astype(np.float32) / 255.0))[0].numpy()
    np.testing.assert_allclose(ours, FireSmokeDetector().probabilities(rgb), atol=1e-4)


def test_fine_tuning_on_two_sets_with_hard_negatives(rendered: Dataset, tmp_path: Path) -> None:
    import json

    from robot_agent.perception import train_detector

    first = tmp_path / "first.onnx"
    assert train_detector.main(["--data", str(rendered.root), "--out", str(first), "--epochs", "1",
                                "--seed", "0", "--width", "4", "--holdout", "0.2"]) == 0
    out = tmp_path / "tuned.onnx"
    assert train_detector.main(["--data", str(rendered.root), str(rendered.root), "--out", str(out), "--epochs", "1",
                                "--seed", "0", "--holdout", "0.2", "--init", str(first),
                                "--hard-negatives", "3"]) == 0
    sidecar = json.loads(out.with_suffix(".json").read_text())
    assert sidecar["data_samples"] == 2 * len(rendered) and sidecar["hard_negatives"] == 3
    assert sidecar["width"] == 4  # the --init model's, not the --width default
    assert FireSmokeDetector(out).probabilities(rendered.arrays["rgb"][0]).shape == (4, 120, 160)
    with pytest.raises(SystemExit):
        train_detector.main(["--data", str(rendered.root), "--out", str(out), "--hard-negatives", "3"])


def test_small_smoke_pixels_mark_only_the_small_plumes() -> None:
    from robot_agent.perception.train_detector import small_smoke_pixels

    cls = np.zeros((1, 3, 120, 160), np.uint8)
    cls[0, 1, 10:20, 10:20] = 1    # a 100 px wisp
    cls[0, 1, 50:90, 50:100] = 1   # a 2000 px plume
    cls[0, 0, 12:14, 12:14] = 1    # fire inside the wisp's box is not smoke
    labels = [{"instances": [{"kind": "smoke", "box": [10, 10, 19, 19], "pixels": 100},
                             {"kind": "smoke", "box": [50, 50, 99, 89], "pixels": 2000},
                             {"kind": "fire", "box": [12, 12, 13, 13], "pixels": 4}]}]
    small = small_smoke_pixels(cls, labels, max_px=300)
    assert small.shape == (1, 120, 160) and small.sum() == 100
    assert small[0, 10:20, 10:20].all() and not small[0, 50:90, 50:100].any()


def test_training_with_small_smoke_weights(rendered: Dataset, tmp_path: Path) -> None:
    import json

    from robot_agent.perception import train_detector

    out = tmp_path / "small.onnx"
    assert train_detector.main(["--data", str(rendered.root), "--out", str(out), "--epochs", "1", "--seed", "0",
                                "--width", "4", "--holdout", "0.2", "--small-smoke", "2",
                                "--small-smoke-px", "400"]) == 0
    sidecar = json.loads(out.with_suffix(".json").read_text())
    assert sidecar["small_smoke"] == 2 and sidecar["small_smoke_px"] == 400
    with pytest.raises(SystemExit):
        train_detector.main(["--data", str(rendered.root), "--out", str(out), "--small-smoke", "-1"])


def test_training_on_jpeg_frames_as_the_camera_sends_them(rendered: Dataset, tmp_path: Path) -> None:
    import json

    from robot_agent.perception import train_detector

    rgb = rendered.arrays["rgb"][:2]
    sent = train_detector.jpeg_roundtrip(rgb, 80)
    assert sent.shape == rgb.shape and sent.dtype == np.uint8
    error = np.abs(sent.astype(int) - rgb.astype(int))
    assert 0 < error.mean() < 8 and error.max() > 0  # compressed, not another picture
    np.testing.assert_array_equal(train_detector.jpeg_roundtrip(rgb, 80), sent)
    out = tmp_path / "jpeg.onnx"
    assert train_detector.main(["--data", str(rendered.root), "--out", str(out), "--epochs", "1", "--seed", "0",
                                "--width", "4", "--holdout", "0.2", "--jpeg-quality", "80"]) == 0
    assert json.loads(out.with_suffix(".json").read_text())["jpeg_quality"] == 80
    for bad in ("0", "101"):
        with pytest.raises(SystemExit):
            train_detector.main(["--data", str(rendered.root), "--out", str(out), "--jpeg-quality", bad])
