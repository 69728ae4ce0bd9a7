"""`python -m bench.tune_postprocess`: sweep the detector's smoke post-processing.

The net's per-pixel probabilities are computed once per validation frame; each setting of the
smoke threshold, closing, minimum area, minimum peak confidence and top-strip drop then only
re-runs `FireSmokeDetector.detections` and scores it with `fleet.scoring` (instance matching as
in `fleet.evaluate detection`). Prints the current defaults' score and the best settings by
smoke F1. Tune on validation seeds, never on the held-out ones the benchmark reports.

It lives in bench/ because it joins the agent's detector and the simulator's scorer, two wings
that never import each other (tests/test_wing_boundaries.py). Run it from the repository root.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from fleet.scoring import score_detection
from robot_agent.perception.fire_smoke import DEFAULT_WEIGHTS, DetectorConfig, FireSmokeDetector
from shared.datasets import Dataset

GRID = {"threshold": (0.3, 0.4, 0.5, 0.6), "min_confidence": (0.5, 0.7, 0.8, 0.9), "close_px": (3, 5, 7),
        "top_strip_px": (0, 8), "min_area_px": (20, 30)}
"""The smoke settings swept (their product: 384)."""


def smoke_setting(base: DetectorConfig, threshold: float, min_confidence: float, close_px: int,
                  top_strip_px: int, min_area_px: int) -> DetectorConfig:
    """`base` with these smoke settings (fire and person as they are)."""
    def put(table, value):
        return {**table, "smoke": value}
    return replace(base, thresholds=put(base.thresholds, threshold),
                   min_confidence=put(base.min_confidence, min_confidence), close_px=put(base.close_px, close_px),
                   top_strip_px=put(base.top_strip_px, top_strip_px), min_area_px=put(base.min_area_px, min_area_px))


def score(detector: FireSmokeDetector, config: DetectorConfig, labels: list[dict],
          probs: Sequence[np.ndarray]) -> dict[str, dict[str, float]]:
    """Fire and smoke precision, recall, F1 and false positives of `config` on the frames' probabilities."""
    detector.config = config
    preds = [{"detections": [{"kind": d.kind, "box": list(d.box), "confidence": d.confidence}
                             for d in detector.detections(p) if d.kind in ("fire", "smoke")]} for p in probs]
    counts = score_detection(labels, preds)
    return {k: {"precision": round(c.precision, 3), "recall": round(c.recall, 3), "f1": round(c.f1, 4), "fp": c.fp}
            for k, c in counts.items() if k in ("fire", "smoke")}


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.tune_postprocess",
                                description=__doc__.splitlines()[0])
    p.add_argument("--data", required=True, type=Path, nargs="+",
                   help="validation detection data sets (fleet.dataset), scored together")
    p.add_argument("--detector", type=Path, default=DEFAULT_WEIGHTS, help="the ONNX net (default: the committed one)")
    p.add_argument("--top", type=int, default=10, metavar="N", help="best settings to print")
    a = p.parse_args(argv)
    if not a.detector.is_file():
        p.error(f"--detector {a.detector} is not a file")
    try:
        sets = [Dataset(d, "detection") for d in a.data]
    except (OSError, ValueError) as exc:
        p.error(f"--data: {exc}")
    detector = FireSmokeDetector(a.detector)
    labels = [label for ds in sets for label in ds.labels]
    images = [rgb for ds in sets for rgb in ds.arrays["rgb"]]
    probs = [detector.probabilities(rgb) for rgb in tqdm(images, desc="probabilities", unit="frame")]
    base = DetectorConfig()
    print(json.dumps({"defaults": score(detector, base, labels, probs)}), flush=True)
    rows = []
    for values in tqdm(list(itertools.product(*GRID.values())), desc="settings", unit="setting"):
        s = score(detector, smoke_setting(base, *values), labels, probs)
        rows.append((s["smoke"]["f1"], dict(zip(GRID, values)), s))
    rows.sort(key=lambda r: -r[0])
    for _, setting, s in rows[:a.top]:
        print(json.dumps({"smoke_setting": setting, **s}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
