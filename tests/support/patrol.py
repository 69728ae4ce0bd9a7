"""Checks on the patrol tasks stand-in robots received."""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from typing import Any


def split_covers_all(robots: Iterable[Any], checkpoints: Iterable[str]) -> bool:
    """True if the robots' latest PatrolTasks are one plan (one stamp) visiting every
    checkpoint exactly once between them."""
    tasks = [r.task for r in robots]
    if any(t is None for t in tasks) or len({t.stamp for t in tasks}) != 1:
        return False
    counts = Counter(cp for t in tasks for cp in t.checkpoints)
    return sorted(counts) == sorted(checkpoints) and set(counts.values()) == {1}
