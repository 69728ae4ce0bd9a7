"""What a robot tells the fleet about itself: its state, its pose, its planned path.

Three keys at three rates, so that each listener decodes only what it uses
(docs/PROTOCOL.md): a RobotState every state tick (10 Hz) for the control center; a RobotPose
every POSE_EVERY-th state tick (2 Hz) for the other robots, which need no more than where
each robot stands; and a RobotPath, reduced to the path's corners, when those change (at most
every PATH_EVERY-th state tick) and again every PATH_REFRESH-th, so that a control center
that starts late still draws it. Every rate counts control ticks: a `--sync` run repeats.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt
import zenoh

from shared.codec import encode
from shared.keys import Keys
from shared.messages import MAX_PATH_POINTS, RobotPath, RobotPose, RobotState
from shared.transport import declare_publisher, wait_matched

POSE_EVERY = 5
"""State ticks per RobotPose: 2 Hz at the default 10 states/s (a robot walks under 1 m/s)."""
PATH_EVERY = 5
"""Fewest state ticks between two RobotPaths: 2 Hz, the web map's own path rate."""
PATH_REFRESH = 50
"""State ticks after which an unchanged path is sent again (5 s)."""
PATH_TOLERANCE_M = 0.1
"""A path point is dropped when the path without it strays no more than this: one planning cell."""

XY = tuple[float, float]


def path_corners(path: npt.ArrayLike, tolerance: float = PATH_TOLERANCE_M,
                 limit: int = MAX_PATH_POINTS) -> list[XY]:
    """The corners of a polyline, by Ramer-Douglas-Peucker, rounded to the centimetre.

    A point is kept when it lies more than `tolerance` (m) from the segment joining the
    points kept on either side of it; the ends are always kept. A planner's grid path (one
    point per 0.1 m cell, stair-stepped) keeps its few real turns. More than `limit` corners
    are thinned evenly.

    Args:
        path: shape (n, 2), facility-frame (x, y) in metres.
        tolerance: metres.
        limit: most points returned.
    """
    pts = np.asarray(path, np.float64).reshape(-1, 2)
    keep = np.zeros(len(pts), bool)
    keep[[0, -1] if len(pts) else []] = True
    spans = [(0, len(pts) - 1)]
    while spans:
        i, j = spans.pop()
        if j <= i + 1:
            continue
        a, ab, inner = pts[i], pts[j] - pts[i], pts[i + 1:j]
        # Distance to the segment a-b: project onto it, clamp to its ends.
        t = np.clip((inner - a) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0)
        dist = np.hypot(*(inner - (a + t[:, None] * ab)).T)
        k = int(np.argmax(dist))
        if dist[k] > tolerance:
            keep[i + 1 + k] = True
            spans += [(i, i + 1 + k), (i + 1 + k, j)]
    out = pts[keep]
    if len(out) > limit:
        out = out[np.linspace(0, len(out) - 1, limit).astype(int)]
    return [(round(float(x), 2), round(float(y), 2)) for x, y in out]


class StatePublisher:
    """Publishes one robot's RobotState, RobotPose and RobotPath at their rates.

    Args:
        session: the agent's zenoh session.
        keys: the site's keys.
        robot_id: this robot.
        ticks_per_state: control ticks per RobotState (control rate / state rate).
    """

    def __init__(self, session: zenoh.Session, keys: Keys, robot_id: str, ticks_per_state: int) -> None:
        self.robot_id = robot_id
        self.ticks_per_state = max(1, ticks_per_state)
        self._state = declare_publisher(session, keys.state(robot_id))
        self._pose = declare_publisher(session, keys.pose(robot_id))
        self._path = declare_publisher(session, keys.path(robot_id))
        self._sent_path: list[XY] | None = None
        self._path_at = 0
        """State tick of the last RobotPath."""

    def wait_listeners(self, timeout: float) -> bool:
        """Wait until someone (the control center) subscribes to this robot's state."""
        return wait_matched([self._state], timeout)

    def publish(self, tick: int, state: Callable[[], RobotState], path: Callable[[], npt.ArrayLike]) -> None:
        """Publish what is due at control tick `tick`; `state` and `path` are asked only then.

        `path` gives the planned path, shape (n, 2) in metres, empty without one.
        """
        if tick % self.ticks_per_state:
            return
        n = tick // self.ticks_per_state
        msg = state()
        self._state.put(encode(msg))
        if n % POSE_EVERY == 0:
            self._pose.put(encode(RobotPose(robot_id=self.robot_id, stamp=msg.stamp, pose=msg.pose)))
        since = n - self._path_at
        if self._sent_path is not None and since < PATH_EVERY:
            return
        points = path_corners(path())
        if points != self._sent_path or since >= PATH_REFRESH:
            self._path.put(encode(RobotPath(robot_id=self.robot_id, stamp=msg.stamp, points=points)))
            self._sent_path, self._path_at = points, n

    def close(self) -> None:
        for pub in (self._state, self._pose, self._path):
            pub.undeclare()
