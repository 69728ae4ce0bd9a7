"""Thermal baselines (the paper's L3 memory): a reference image per checkpoint and view.

Stored on disk under a root folder: one `<checkpoint>__yaw<bucket>.npz` per view (the mean
degC image of the frames captured there, float32, plus the camera pose) and `index.json`
naming them with their metadata. Every write goes to a temporary file in the same folder,
is flushed to disk and renamed over the old one (`os.replace`), so a crash leaves either the
old or the new file, never half of one; the index is written after the image it names.

A view is the camera's heading, bucketed: the optical axis' yaw in the facility frame
(atan2 of the camera z axis' y and x), in `yaw_buckets` equal sectors centred on 0.
"""

from __future__ import annotations

import json
import math
import os
import re
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Iterable

import numpy as np
import numpy.typing as npt

from robot_agent.perception.thermal import (
    PipeProfile, decode_frame, hotter_pipes, pipe_profile, same_view, validate_image,
)
from shared.facility import Pipe
from shared.messages import ThermalFrame

INDEX = "index.json"
FORMAT = 1
_SAFE = re.compile(r"^[A-Za-z0-9_.-]+$")


class MissingBaseline(KeyError):
    """No baseline stored for a checkpoint and view."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else "missing baseline"


def camera_yaw(rotation: Iterable[float]) -> float:
    """Yaw (rad, facility frame) of an OpenCV-convention camera's optical axis."""
    r = np.asarray(tuple(rotation), dtype=float).reshape(3, 3)
    return math.atan2(r[1, 2], r[0, 2])


def yaw_bucket(yaw: float, buckets: int = 8) -> int:
    sector = 2 * math.pi / buckets
    return int(round((yaw % (2 * math.pi)) / sector)) % buckets


@dataclass(frozen=True)
class Baseline:
    checkpoint_id: str
    bucket: int
    temp_c: npt.NDArray[np.float32]
    frames: int
    stamp: float
    camera_position: tuple[float, float, float]
    camera_rotation: tuple[float, ...]

    def pipe_profile(self, frame: ThermalFrame, pipe: Pipe) -> PipeProfile:
        """The pipe's profile in this baseline's image, seen through `frame`'s camera from the
        baseline's pose (to compare with the frame's own by arc length, `profile_against`)."""
        seen_then = replace(frame, stamp=self.stamp, camera_position=self.camera_position,
                            camera_rotation=self.camera_rotation)
        return pipe_profile(seen_then, pipe, temp_c=self.temp_c)

    def confusable(self, frame: ThermalFrame, pipe: Pipe, plant_pipes: Sequence[Pipe]) -> list[Pipe]:
        """The pipes a sample of `pipe` in `frame` may read instead (`pipe_profile`'s `masked_by`):
        none from this baseline's own pose, where a pixel mixes what it mixed then; else the
        hotter ones (`hotter_pipes`)."""
        if same_view(frame.camera_position, frame.camera_rotation, self.camera_position, self.camera_rotation):
            return []
        return hotter_pipes(pipe, plant_pipes)


def _atomic_write(path: Path, write) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


class BaselineStore:
    """Baselines under `root`, looked up by checkpoint id and view yaw bucket."""

    def __init__(self, root: str | os.PathLike, yaw_buckets: int = 8) -> None:
        if not 1 <= yaw_buckets <= 360:
            raise ValueError(f"yaw_buckets {yaw_buckets} outside 1..360")
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self.yaw_buckets = yaw_buckets
        self._index = self._load_index()

    # ------------------------------------------------------------ index
    def _load_index(self) -> dict[str, dict]:
        p = self.root / INDEX
        if not p.exists():
            return {}
        doc = json.loads(p.read_text())
        if doc.get("format") != FORMAT:
            raise ValueError(f"{p}: baseline index format {doc.get('format')!r}, expected {FORMAT}")
        if doc.get("yaw_buckets") != self.yaw_buckets:
            raise ValueError(f"{p}: stored with {doc.get('yaw_buckets')} yaw buckets, opened with {self.yaw_buckets}")
        return dict(doc["views"])

    def _save_index(self) -> None:
        doc = {"format": FORMAT, "yaw_buckets": self.yaw_buckets, "views": self._index}
        data = json.dumps(doc, indent=1, sort_keys=True).encode()
        _atomic_write(self.root / INDEX, lambda f: f.write(data))

    @staticmethod
    def _key(checkpoint_id: str, bucket: int) -> str:
        return f"{checkpoint_id}__yaw{bucket}"

    def views(self) -> list[tuple[str, int]]:
        """(checkpoint id, yaw bucket) of every stored baseline."""
        return sorted((v["checkpoint_id"], v["bucket"]) for v in self._index.values())

    def bucket(self, yaw: float) -> int:
        return yaw_bucket(yaw, self.yaw_buckets)

    # ------------------------------------------------------------ write
    def put(self, checkpoint_id: str, yaw: float, temp_c: npt.ArrayLike, stamp: float = 0.0,
            camera_position: tuple[float, float, float] = (0.0, 0.0, 0.0),
            camera_rotation: tuple[float, ...] = (1, 0, 0, 0, 1, 0, 0, 0, 1), frames: int = 1) -> Baseline:
        """Store (replace) the baseline image of a checkpoint's view."""
        if not _SAFE.match(checkpoint_id):
            raise ValueError(f"checkpoint id {checkpoint_id!r} is not a safe file name")
        img = validate_image(temp_c, what=f"baseline of {checkpoint_id}")
        b = self.bucket(yaw)
        key = self._key(checkpoint_id, b)
        fname = f"{key}.npz"
        pos = np.asarray(camera_position, dtype=float)
        rot = np.asarray(camera_rotation, dtype=float)

        def write(f) -> None:
            np.savez_compressed(f, temp_c=img, camera_position=pos, camera_rotation=rot)
        _atomic_write(self.root / fname, write)
        self._index[key] = {"checkpoint_id": checkpoint_id, "bucket": b, "file": fname, "frames": int(frames),
                            "stamp": float(stamp), "shape": list(img.shape), "yaw": float(yaw)}
        self._save_index()
        return Baseline(checkpoint_id, b, img, int(frames), float(stamp),
                        tuple(float(v) for v in pos), tuple(float(v) for v in rot))

    def capture(self, checkpoint_id: str, frames: ThermalFrame | Iterable[ThermalFrame]) -> Baseline:
        """Store the mean of one or more frames taken at a checkpoint (one view) as its baseline."""
        frames = [frames] if isinstance(frames, ThermalFrame) else list(frames)
        if not frames:
            raise ValueError("no frames to capture a baseline from")
        imgs = [decode_frame(f) for f in frames]
        if len({i.shape for i in imgs}) != 1:
            raise ValueError("baseline frames differ in size")
        last = frames[-1]
        return self.put(checkpoint_id, camera_yaw(last.camera_rotation), np.mean(imgs, axis=0),
                        stamp=last.stamp, camera_position=tuple(last.camera_position),
                        camera_rotation=tuple(last.camera_rotation), frames=len(frames))

    def capture_patrol(self, shots: Iterable[tuple[str, ThermalFrame]]) -> list[Baseline]:
        """A baseline patrol: (checkpoint id, frame) pairs; frames of one view are averaged."""
        groups: dict[tuple[str, int], list[ThermalFrame]] = {}
        for cp, frame in shots:
            groups.setdefault((cp, self.bucket(camera_yaw(frame.camera_rotation))), []).append(frame)
        return [self.capture(cp, fr) for (cp, _), fr in groups.items()]

    # ------------------------------------------------------------ read
    def get(self, checkpoint_id: str, yaw: float) -> Baseline:
        """The baseline of a checkpoint's view; MissingBaseline (a KeyError) when none is stored."""
        b = self.bucket(yaw)
        meta = self._index.get(self._key(checkpoint_id, b))
        if meta is None:
            have = sorted(v["bucket"] for v in self._index.values() if v["checkpoint_id"] == checkpoint_id)
            raise MissingBaseline(
                f"no thermal baseline for checkpoint {checkpoint_id!r} view yaw bucket {b} "
                f"({math.degrees(yaw) % 360:.0f} deg); stored views of it: {have or 'none'}")
        path = self.root / meta["file"]
        if not path.exists():
            raise MissingBaseline(f"thermal baseline file {path} of checkpoint {checkpoint_id!r} is missing")
        with np.load(path) as z:
            img = z["temp_c"].astype(np.float32)
            pos = tuple(float(v) for v in z["camera_position"])
            rot = tuple(float(v) for v in z["camera_rotation"])
        return Baseline(checkpoint_id, b, img, int(meta["frames"]), float(meta["stamp"]), pos, rot)

    def for_frame(self, checkpoint_id: str, frame: ThermalFrame) -> Baseline:
        """The baseline of the view a frame looks along."""
        return self.get(checkpoint_id, camera_yaw(frame.camera_rotation))

    def has(self, checkpoint_id: str, yaw: float) -> bool:
        return self._key(checkpoint_id, self.bucket(yaw)) in self._index
