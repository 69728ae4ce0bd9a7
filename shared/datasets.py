"""Labelled data sets on disk: what the simulator renders and the robot's learners read.

The simulator (`python -m fleet.dataset`) renders and labels; the robot agent's trainers and
scorers (`robot_agent.perception.*`) read. Neither imports the other: this file format is
their contract, as the wire is between processes.

A data set is a directory:

    manifest.json   {"format": FORMAT, "kind": KIND, "command": "...", "seeds": [...],
                     "samples": N, "shards": ["shard_0000.npz", ...], ...extra}
    shard_0000.npz  arrays, first axis = sample, concatenated over shards in order
    labels.jsonl    one JSON object per sample, in the same order

Kinds and their arrays (labels are JSON objects; pixel boxes are [u0, v0, u1, v1] inclusive):

detection   rgb (N, H, W, 3) uint8, depth (N, H, W) uint16 mm (0 = no return),
            masks (N, H, W) uint8 bit flags MASK_BITS (a pixel may be smoke over fire).
            label: {"seed", "scenario", "t", "robot_id", "intrinsics": {fx, fy, cx, cy,
            width, height}, "camera_position": [x, y, z], "camera_rotation": [9 floats,
            row-major, camera (OpenCV) to facility], "hour": float,
            "instances": [{"kind": "fire"|"smoke"|"person", "id", "box", "pixels",
            "world": [x, y, z], ...attributes: "stage", "hrr_kw", "smoke" (density) for
            fire and smoke; "identity", "role", "authorized", "zone" for people}]}
reid        crops (N, CROP_H, CROP_W, 3) uint8 RGB person crops.
            label: {"identity", "role" (null for an intruder), "authorized", "seed", "view"}
thermal     baseline (N, H, W) float32 degC, current (N, H, W) float32 degC: the same view
            before and now. label: {"seed", "checkpoint", "t", "intrinsics", "camera_position",
            "camera_rotation", "anomaly": bool (a true hot spot above tau in view),
            "true_delta_c": float, "valve_id": str|null, "box": box|null, "world": [x, y, z]|null}

Predictions (`predictions.jsonl`, one object per sample, same order) are what a scorer writes
for `fleet.evaluate` to match against the labels:

detection   {"detections": [{"kind", "box", "confidence", "severity"?, "density"?, "world"?,
            "similarity"?, "identity"?, "intruder"?}], "latency_ms": float}
thermal     {"max_delta_c": float, "warning": bool, "box": box|null, "latency_ms": float}
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

FORMAT = "safeguard-dataset/1"
KINDS = ("detection", "reid", "thermal")
CLASSES = ("fire", "smoke", "person")
"""Detector classes, in output-channel order."""
MASK_BITS = {"fire": 1, "smoke": 2, "person": 4}
CROP_H, CROP_W = 128, 64
"""Person crops for re-identification, pixels (a person is about twice as tall as wide)."""
CROP_MARGIN = 0.08
"""A person crop is the box grown by this fraction on each side (see `person_crop`)."""
ARRAYS = {"detection": ("rgb", "depth", "masks"), "reid": ("crops",), "thermal": ("baseline", "current")}


class DatasetError(ValueError):
    """A data set directory that is missing, of another format, or inconsistent."""


class DatasetWriter:
    """Appends samples in shards; `close()` writes the manifest last, so a data set with a
    manifest is complete. Use as a context manager."""

    def __init__(self, root: str | os.PathLike, kind: str, command: str, seeds: Iterable[int],
                 shard_size: int = 256, **extra: Any) -> None:
        if kind not in KINDS:
            raise DatasetError(f"unknown data set kind {kind!r}; one of {', '.join(KINDS)}")
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        if (self.root / "manifest.json").exists():
            raise DatasetError(f"{self.root} already holds a data set")
        self.kind, self.command, self.seeds, self.extra = kind, command, list(seeds), extra
        self.shard_size = shard_size
        self._buffer: dict[str, list[npt.NDArray[Any]]] = {name: [] for name in ARRAYS[kind]}
        self._shards: list[str] = []
        self._labels = open(self.root / "labels.jsonl", "w", encoding="utf-8")
        self.samples = 0

    def add(self, label: Mapping[str, Any], **arrays: npt.NDArray[Any]) -> None:
        if set(arrays) != set(ARRAYS[self.kind]):
            raise DatasetError(f"a {self.kind} sample has arrays {ARRAYS[self.kind]}, got {sorted(arrays)}")
        for name, a in arrays.items():
            self._buffer[name].append(np.asarray(a))
        self._labels.write(json.dumps(label, separators=(",", ":")) + "\n")
        self.samples += 1
        if len(self._buffer[ARRAYS[self.kind][0]]) >= self.shard_size:
            self._flush()

    def _flush(self) -> None:
        if not self._buffer[ARRAYS[self.kind][0]]:
            return
        name = f"shard_{len(self._shards):04d}.npz"
        np.savez_compressed(self.root / name, **{k: np.stack(v) for k, v in self._buffer.items()})
        self._shards.append(name)
        self._buffer = {k: [] for k in self._buffer}

    def close(self) -> None:
        self._flush()
        self._labels.close()
        manifest = {"format": FORMAT, "kind": self.kind, "command": self.command, "seeds": self.seeds,
                    "samples": self.samples, "shards": self._shards, **self.extra}
        tmp = self.root / "manifest.json.tmp"
        tmp.write_text(json.dumps(manifest, indent=1), encoding="utf-8")
        os.replace(tmp, self.root / "manifest.json")

    def __enter__(self) -> DatasetWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Dataset:
    """A data set read back: `manifest`, `labels` (list of dicts) and `arrays` (name -> array)."""

    def __init__(self, root: str | os.PathLike, kind: str | None = None) -> None:
        self.root = Path(root)
        path = self.root / "manifest.json"
        try:
            self.manifest = json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise DatasetError(f"{self.root} is not a data set (no manifest.json; unfinished?)") from None
        except json.JSONDecodeError as exc:
            raise DatasetError(f"{path}: {exc}") from None
        if self.manifest.get("format") != FORMAT:
            raise DatasetError(f"{path}: format {self.manifest.get('format')!r}, expected {FORMAT!r}")
        if kind is not None and self.manifest.get("kind") != kind:
            raise DatasetError(f"{self.root} is a {self.manifest.get('kind')!r} data set, expected {kind!r}")
        self.kind: str = self.manifest["kind"]
        self.labels = read_jsonl(self.root / "labels.jsonl")
        parts: dict[str, list[npt.NDArray[Any]]] = {name: [] for name in ARRAYS[self.kind]}
        for shard in self.manifest["shards"]:
            with np.load(self.root / shard) as z:
                for name in parts:
                    parts[name].append(z[name])
        self.arrays = {k: (np.concatenate(v) if v else np.zeros((0,))) for k, v in parts.items()}
        n = {len(a) for a in self.arrays.values()} | {len(self.labels), self.manifest["samples"]}
        if len(n) != 1:
            raise DatasetError(f"{self.root}: arrays, labels and manifest disagree on the sample count {sorted(n)}")

    def __len__(self) -> int:
        return len(self.labels)


def read_jsonl(path: str | os.PathLike) -> list[dict[str, Any]]:
    """Every line of a JSON-lines file as a dict (DatasetError naming file:line if one is bad)."""
    out = []
    with open(path, encoding="utf-8") as f:
        for n, line in enumerate(f, 1):
            try:
                obj = json.loads(line)
            except json.JSONDecodeError as exc:
                raise DatasetError(f"{path}:{n}: {exc}") from None
            if not isinstance(obj, dict):
                raise DatasetError(f"{path}:{n}: expected a JSON object")
            out.append(obj)
    return out


def write_jsonl(path: str | os.PathLike, rows: Iterable[Mapping[str, Any]]) -> None:
    with open(path, "w", encoding="utf-8") as f:
        for row in rows:
            f.write(json.dumps(row, separators=(",", ":")) + "\n")


def unpack_masks(masks: npt.NDArray[np.uint8]) -> Iterator[tuple[str, npt.NDArray[np.bool_]]]:
    """(class name, bool mask) for each detector class from bit-flag masks."""
    for name in CLASSES:
        yield name, (masks & MASK_BITS[name]) != 0


Box = tuple[int, int, int, int]


def box_area(b: Box) -> int:
    return (b[2] - b[0] + 1) * (b[3] - b[1] + 1)


def box_iou(a: Box, b: Box) -> float:
    """Intersection over union of two inclusive pixel boxes."""
    iw = min(a[2], b[2]) - max(a[0], b[0]) + 1
    ih = min(a[3], b[3]) - max(a[1], b[1]) + 1
    if iw <= 0 or ih <= 0:
        return 0.0
    inter = iw * ih
    return inter / float(box_area(a) + box_area(b) - inter)


def person_crop(rgb: npt.NDArray[np.uint8], box: Box, margin: float = CROP_MARGIN) -> npt.NDArray[np.uint8]:
    """The person in an inclusive pixel box of an (H, W, 3) frame as a CROP_H x CROP_W crop.

    The box is grown by `margin` on each side and padded to the crop's 1:2 aspect about its
    centre (black outside the frame), then resized. Re-id training crops, enrolment photos and
    the robot's live crops are all cut here, so a network sees people framed one way.
    """
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"frame shape {rgb.shape}, expected (H, W, 3)")
    u0, v0, u1, v1 = (int(x) for x in box)
    if u1 < u0 or v1 < v0:
        raise ValueError(f"empty box {box}")
    h = max(v1 - v0 + 1, (u1 - u0 + 1) * CROP_H / CROP_W) * (1 + 2 * margin)
    w = h * CROP_W / CROP_H
    cu, cv = (u0 + u1 + 1) / 2, (v0 + v1 + 1) / 2
    a, b = round(cu - w / 2), round(cv - h / 2)
    wi, hi = max(1, round(w)), max(1, round(h))
    pad = max(0, -a, -b, a + wi - rgb.shape[1], b + hi - rgb.shape[0])
    img = cv2.copyMakeBorder(rgb, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=0) if pad else rgb
    patch = img[b + pad: b + pad + hi, a + pad: a + pad + wi]
    interp = cv2.INTER_AREA if hi > CROP_H else cv2.INTER_LINEAR
    return cv2.resize(patch, (CROP_W, CROP_H), interpolation=interp)
