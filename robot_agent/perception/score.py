"""The robot's perception run over a labelled data set, for `fleet.evaluate` to score.

    python -m robot_agent.perception.score detection --data DIR --enrol DIR --out PRED.jsonl
    python -m robot_agent.perception.score thermal --data DIR --out PRED.jsonl

detection: each sample becomes the RgbdFrame a robot would receive (JPEG colour, 16-bit PNG
depth, the camera pose) and goes through `Perception.rgbd` with the personnel database
enrolled from `--enrol` (the roster's photos); thermal: each view's current image against its
baseline (`thermal.anomaly`). Latency is timed per sample on one core (the wire's encoding
is not counted). The labels are never read here: only the images, the camera and the time.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from tqdm import tqdm

from robot_agent.memory.personnel import PersonnelDatabase, enroll_dataset
from robot_agent.perception.fire_smoke import DEFAULT_WEIGHTS as DETECTOR_WEIGHTS, FireSmokeDetector
from robot_agent.perception.pipeline import MATCH_THRESHOLD, Perception
from robot_agent.perception.reid import DEFAULT_WEIGHTS as REID_WEIGHTS, ReidEncoder
from robot_agent.perception.thermal import TAU_WARNING_C, anomaly
from shared.datasets import Dataset, DatasetError, write_jsonl
from shared.messages import CameraIntrinsics, RgbdFrame

JPEG_QUALITY = 80
"""As the simulator's head camera encodes."""


def encode_rgb_jpeg(rgb: np.ndarray, quality: int = JPEG_QUALITY) -> bytes:
    """An (H, W, 3) uint8 RGB image as the camera's JPEG; DatasetError if it does not encode."""
    ok, jpeg = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise DatasetError("a sample's colour image does not encode")
    return jpeg.tobytes()


def rgbd_frame(label: dict[str, Any], rgb: np.ndarray, depth: np.ndarray) -> RgbdFrame:
    """The wire message a robot would have received for this sample."""
    jpeg = encode_rgb_jpeg(rgb)
    ok_depth, png = cv2.imencode(".png", depth)
    if not ok_depth:
        raise DatasetError("a sample's depth image does not encode")
    k = label["intrinsics"]
    return RgbdFrame(robot_id=str(label.get("robot_id", "g1_0")), stamp=float(label.get("t", 0.0)),
                     intrinsics=CameraIntrinsics(**{f: k[f] for f in ("fx", "fy", "cx", "cy", "width", "height")}),
                     camera_position=tuple(label["camera_position"]), camera_rotation=tuple(label["camera_rotation"]),
                     rgb_jpeg=jpeg, depth_png=png.tobytes())


def score_detection(data: Path, enrol: Path, out: Path, detector_weights: Path, reid_weights: Path,
                    threshold: float) -> None:
    ds = Dataset(data, "detection")
    encoder = ReidEncoder(reid_weights)
    with tempfile.TemporaryDirectory() as tmp, PersonnelDatabase(Path(tmp) / "personnel.db", encoder) as db:
        enroll_dataset(db, Dataset(enrol, "reid"))
        perception = Perception(FireSmokeDetector(detector_weights), encoder, db, threshold)
        rows = []
        for i, label in enumerate(tqdm(ds.labels, desc="perception", unit="frame")):
            frame = rgbd_frame(label, ds.arrays["rgb"][i], ds.arrays["depth"][i])
            start = time.perf_counter()
            sightings = perception.rgbd(frame)
            latency = (time.perf_counter() - start) * 1000.0
            rows.append({"detections": [_sighting(s) for s in sightings], "latency_ms": round(latency, 3)})
    write_jsonl(out, rows)


def _sighting(s: Any) -> dict[str, Any]:
    d = s.detection
    row: dict[str, Any] = {"kind": d.kind, "box": list(d.box), "confidence": round(d.confidence, 4),
                           "severity": round(s.severity, 5), "world": s.world and [round(v, 3) for v in s.world]}
    if d.kind == "smoke":
        row["density"] = s.density
    if s.match is not None:
        row.update(identity=s.match.person_id, similarity=round(s.match.similarity, 4), intruder=s.unknown_person,
                   intruder_score=round(float(np.clip(1.0 - s.match.similarity, 0.0, 1.0)), 4))
    return row


def score_thermal(data: Path, out: Path, tau: float) -> None:
    ds = Dataset(data, "thermal")
    rows = []
    for base, cur in tqdm(zip(ds.arrays["baseline"], ds.arrays["current"]), total=len(ds), desc="thermal", unit="view"):
        start = time.perf_counter()
        a = anomaly(cur, base, tau)
        latency = (time.perf_counter() - start) * 1000.0
        rows.append({"max_delta_c": round(a.max_delta, 3), "warning": a.warning,
                     "box": list(a.bbox) if a.bbox else None, "latency_ms": round(latency, 3)})
    write_jsonl(out, rows)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m robot_agent.perception.score", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="kind", required=True)
    d = sub.add_parser("detection")
    d.add_argument("--enrol", type=Path, required=True, help="reid data set of the people to enrol")
    d.add_argument("--detector", type=Path, default=DETECTOR_WEIGHTS)
    d.add_argument("--reid", type=Path, default=REID_WEIGHTS)
    d.add_argument("--threshold", type=float, default=MATCH_THRESHOLD, help="re-id cosine threshold")
    t = sub.add_parser("thermal")
    t.add_argument("--tau", type=float, default=TAU_WARNING_C, help="warning threshold, degC")
    for q in (d, t):
        q.add_argument("--data", type=Path, required=True)
        q.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    try:
        if args.kind == "detection":
            score_detection(args.data, args.enrol, args.out, args.detector, args.reid, args.threshold)
        else:
            score_thermal(args.data, args.out, args.tau)
    except (DatasetError, FileNotFoundError, ValueError) as exc:
        print(f"score: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
