"""Perception latency per stage on one core, and the memory a robot's models take.

Runs the robot's L1 over the frames of a detection data set (the RGB-D messages a robot
would receive, rebuilt by `robot_agent.perception.score.rgbd_frame`) and over the views of a
thermal data set, timing each stage separately, every model on one onnxruntime thread:

    decode      JPEG colour + 16-bit PNG depth
    detector    the fire / smoke / person network (onnxruntime)
    components  thresholded maps to detections, severity and smoke density
    localise    each detection's position from its depth
    re-id       one 512-D embedding per person near enough to identify, and the match
    thermal     a thermal view against its baseline (dT map, warning blob)

and reports median and p90 per frame, the whole RGB-D pipeline (`Perception.rgbd`) against
the paper's 122 ms average (Jetson Orin) as a ratio, and this process's VmHWM before and
after the models load (before the data sets do).

    python bench/bench_perception.py --detection DIR --thermal DIR --enrol DIR [--frames 400] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bench.procfs import proc_status
from robot_agent.memory.personnel import PersonnelDatabase, enroll_dataset
from robot_agent.perception.depth import decode_depth_mm
from robot_agent.perception.fire_smoke import FireSmokeDetector
from robot_agent.perception.pipeline import Perception, decode_rgb, identifiable
from robot_agent.perception.reid import ReidEncoder
from robot_agent.perception.score import rgbd_frame
from robot_agent.perception.thermal import anomaly
from shared.datasets import Dataset, person_crop

PAPER_MS = 122.0
"""The paper's average detection latency (its Table, Jetson Orin)."""


def vm_hwm_mib() -> int:
    return proc_status(os.getpid()).get("VmHWM", 0) // 1024


def _ms(t0: float) -> float:
    return (time.perf_counter() - t0) * 1000.0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--detection", type=Path, required=True)
    p.add_argument("--thermal", type=Path, required=True)
    p.add_argument("--enrol", type=Path, required=True)
    p.add_argument("--frames", type=int, default=400)
    p.add_argument("--json", type=Path, default=None)
    a = p.parse_args()
    rss0 = vm_hwm_mib()
    encoder = ReidEncoder()
    detector = FireSmokeDetector()
    with tempfile.TemporaryDirectory() as tmp, PersonnelDatabase(Path(tmp) / "p.db", encoder) as db:
        enroll_dataset(db, Dataset(a.enrol, "reid"))
        perception = Perception(detector, encoder, db)
        rss_models = vm_hwm_mib()
        det_set, thermal_set = Dataset(a.detection, "detection"), Dataset(a.thermal, "thermal")
        rss_data = vm_hwm_mib()
        n = min(a.frames, len(det_set))
        frames = [rgbd_frame(det_set.labels[i], det_set.arrays["rgb"][i], det_set.arrays["depth"][i]) for i in range(n)]
        stages: dict[str, list[float]] = {k: [] for k in ("decode", "detector", "components", "localise", "re-id",
                                                           "pipeline", "thermal")}
        for frame in frames:  # each stage alone, then the pipeline as the agent calls it
            t = time.perf_counter()
            rgb, depth = decode_rgb(frame), decode_depth_mm(frame)
            stages["decode"].append(_ms(t))
            t = time.perf_counter()
            probs = detector.probabilities(rgb)
            stages["detector"].append(_ms(t))
            t = time.perf_counter()
            dets = detector.detections(probs)
            for d in dets:
                if d.kind == "smoke":
                    detector.smoke_density(d, probs)
            stages["components"].append(_ms(t))
            t = time.perf_counter()
            for d in dets:
                perception._place(frame, d, perception._mask(d, probs, depth.shape), depth)
            stages["localise"].append(_ms(t))
            t = time.perf_counter()
            people = [d for d in dets if d.kind == "person" and identifiable(d.box, rgb.shape[1], rgb.shape[0])]
            if people:
                for e in encoder.embed([person_crop(rgb, d.box) for d in people]):
                    db.match(e)
            stages["re-id"].append(_ms(t))
            t = time.perf_counter()
            perception.rgbd(frame)
            stages["pipeline"].append(_ms(t))
        for base, cur in zip(thermal_set.arrays["baseline"][:n], thermal_set.arrays["current"][:n]):
            t = time.perf_counter()
            anomaly(cur, base)
            stages["thermal"].append(_ms(t))
    rss_end = vm_hwm_mib()
    summary = {k: {"median_ms": round(float(np.median(v)), 3), "p90_ms": round(float(np.percentile(v, 90)), 3)}
               for k, v in stages.items()}
    per_frame = summary["pipeline"]["median_ms"] + summary["thermal"]["median_ms"]
    out = {"machine": f"{platform.machine()} {os.cpu_count()} cores, {platform.processor() or platform.platform()}",
           "date": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()), "frames": n,
           "detection_data": str(a.detection), "stages": summary,
           "rgbd_plus_thermal_ms": round(per_frame, 3),
           "paper_ms": PAPER_MS, "speedup_vs_paper": round(PAPER_MS / per_frame, 1),
           "vm_hwm_mib": {"start": rss0, "models_loaded": rss_models, "data_loaded": rss_data, "end": rss_end}}
    print(f"{'stage':<12}{'median ms':>10}{'p90 ms':>10}")
    for k, v in summary.items():
        print(f"{k:<12}{v['median_ms']:>10.2f}{v['p90_ms']:>10.2f}")
    print(f"RGB-D pipeline + thermal: {per_frame:.2f} ms per frame on one core "
          f"({out['speedup_vs_paper']}x faster than the paper's {PAPER_MS:.0f} ms)")
    print(f"VmHWM MiB: start {rss0}, models loaded and roster enrolled {rss_models}, data sets loaded {rss_data}, "
          f"end {rss_end}")
    if a.json:
        a.json.write_text(json.dumps(out, indent=1), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
