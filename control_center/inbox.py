"""Messages from zenoh callbacks, handed to the tick loop in an order that repeats.

Zenoh callbacks run on zenoh's threads and only `put`. The loop's `drain(now)` returns what
arrived, sorted by (robot id, stamp) with arrival order kept for ties. Under sync
(`lockstep`) it hands out only messages stamped before `now` and holds the rest for a later
tick: a robot handles tick n while we do, so whether its tick-n message has arrived yet is a
race, and holding it makes the run a function of the seed.
"""

from __future__ import annotations

import queue
from typing import Generic, Protocol, TypeVar


class Stamped(Protocol):
    """A message from one robot at one fleet time."""

    @property
    def robot_id(self) -> str: ...

    @property
    def stamp(self) -> float: ...


M = TypeVar("M", bound=Stamped)


class Inbox(Generic[M]):
    """A thread-safe queue of robot messages, drained once per tick.

    Args:
        lockstep: hold messages stamped at or after the tick's time (sync mode).
    """

    def __init__(self, *, lockstep: bool = False) -> None:
        self.lockstep = lockstep
        self._queue: queue.SimpleQueue[M] = queue.SimpleQueue()
        self._held: list[M] = []

    def put(self, msg: M) -> None:
        """Enqueue a message (thread-safe)."""
        self._queue.put(msg)

    def get(self, timeout: float) -> M | None:
        """The next message as it arrives, None after `timeout` seconds (real time only: it
        bypasses the lockstep hold)."""
        try:
            return self._queue.get(timeout=timeout)
        except queue.Empty:
            return None

    def drain(self, now: float) -> list[M]:
        """Everything that arrived and is due at fleet time `now`, sorted by (robot id, stamp)."""
        items, self._held = self._held, []
        while True:
            try:
                items.append(self._queue.get_nowait())
            except queue.Empty:
                break
        if self.lockstep:
            self._held = [m for m in items if m.stamp >= now]
            items = [m for m in items if m.stamp < now]
        return sorted(items, key=lambda m: (m.robot_id, m.stamp))
