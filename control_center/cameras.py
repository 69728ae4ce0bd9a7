"""Robot camera thumbnails on demand.

The control center does not take in the fleet's video: 20 robots' RGB-D frames are most of
the site's traffic. An operator picks one robot in the web map; only then does the center
subscribe to that robot's `sensor/rgbd`, and it decodes at most `max_rate` frames a second
(others are skipped before decoding) into a small RGB thumbnail. Picking none, or another
robot, undeclares the subscription.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import cv2
import numpy as np
import zenoh

from shared.codec import WireError, decode
from shared.keys import Keys
from shared.messages import RgbdFrame, check_id
from shared.transport import DropCounter

THUMB_WIDTH = 320
"""Pixels: thumbnails are scaled down to this width."""
MAX_RATE = 2.0
"""Thumbnails decoded per second, at most."""


@dataclass(frozen=True)
class Thumbnail:
    """The latest frame of the watched robot, scaled down.

    Attributes:
        robot_id: the robot.
        stamp: fleet time of capture.
        rgb: (H, W, 3) uint8, RGB.
    """

    robot_id: str
    stamp: float
    rgb: np.ndarray


class CameraFeed:
    """One robot's camera, watched on demand.

    Args:
        session: the control center's session.
        keys: the site's keys.
        width: thumbnail width, pixels.
        max_rate: thumbnails decoded per second, at most.
    """

    def __init__(self, session: zenoh.Session, keys: Keys, *, width: int = THUMB_WIDTH,
                 max_rate: float = MAX_RATE) -> None:
        self.session, self.keys, self.width, self.period = session, keys, width, 1.0 / max_rate
        self.drops = DropCounter()
        self._lock = threading.Lock()
        self._robot: str | None = None
        self._subscriber: zenoh.Subscriber | None = None
        self._decoded_at = -float("inf")
        self.latest: Thumbnail | None = None
        """The watched robot's latest thumbnail, None until its first frame arrives."""

    @property
    def robot(self) -> str | None:
        """The robot watched, None when none."""
        return self._robot

    def watch(self, robot_id: str | None) -> None:
        """Watch `robot_id`'s camera (None: none); thread-safe. Raises ValueError for a bad id."""
        if robot_id is not None:
            check_id(robot_id, "robot_id")
        with self._lock:
            if robot_id == self._robot:
                return
            old, self._subscriber = self._subscriber, None
            self._robot, self.latest, self._decoded_at = robot_id, None, -float("inf")
            if robot_id is not None:
                self._subscriber = self.session.declare_subscriber(
                    self.keys.sensor(robot_id, "rgbd"), lambda sample: self._on_frame(robot_id, sample))
        if old is not None:
            # Outside the lock: a frame callback in flight takes the lock to store its thumbnail.
            old.undeclare()

    def _on_frame(self, robot_id: str, sample: zenoh.Sample) -> None:
        now = time.monotonic()
        if now - self._decoded_at < self.period:
            return  # skipped before decoding: the feed costs max_rate decodes a second
        self._decoded_at = now
        key = str(sample.key_expr)
        try:
            frame = decode(sample.payload.to_bytes(), RgbdFrame)
            if frame.robot_id != robot_id:
                raise WireError(f"robot_id {frame.robot_id!r} does not match the key")
            rgb = cv2.imdecode(np.frombuffer(frame.rgb_jpeg, np.uint8), cv2.IMREAD_COLOR)
            if rgb is None:
                raise WireError("rgb_jpeg is not a JPEG image")
        except WireError as exc:
            self.drops.drop(key, exc)
            return
        h, w = rgb.shape[:2]
        if w > self.width:
            rgb = cv2.resize(rgb, (self.width, max(1, round(h * self.width / w))), interpolation=cv2.INTER_AREA)
        with self._lock:
            if self._robot == robot_id:  # not a frame in flight from a robot no longer watched
                self.latest = Thumbnail(robot_id, frame.stamp, cv2.cvtColor(rgb, cv2.COLOR_BGR2RGB))

    def close(self) -> None:
        """Stop watching."""
        self.watch(None)
