"""Where the control center's Python memory goes: a debug aid, off unless asked for.

With `SAFEGUARD_TRACEMALLOC=FILE` in its environment the control center traces Python's
allocations (tracemalloc, 10 frames) and, every `SAFEGUARD_TRACEMALLOC_EVERY` seconds
(default 30), rewrites FILE with the traced total and the 25 allocation sites that grew
most since its first report. Memory outside Python's allocator (zenoh's, SQLite's page
cache) does not show there; compare the total with the process's RSS.
"""

from __future__ import annotations

import logging
import os
import threading
import tracemalloc
from pathlib import Path

log = logging.getLogger(__name__)

ENV_FILE = "SAFEGUARD_TRACEMALLOC"
ENV_EVERY = "SAFEGUARD_TRACEMALLOC_EVERY"
TOP = 25
"""Allocation sites per report."""


def start_from_env(stop: threading.Event) -> threading.Thread | None:
    """Start tracing and reporting if `SAFEGUARD_TRACEMALLOC` is set; the reporting thread, or None.

    Raises:
        ValueError: `SAFEGUARD_TRACEMALLOC_EVERY` is not a positive number.
    """
    path = os.environ.get(ENV_FILE)
    if not path:
        return None
    every = float(os.environ.get(ENV_EVERY, "30"))
    if not every > 0:
        raise ValueError(f"{ENV_EVERY} must be a positive number of seconds")
    tracemalloc.start(10)
    thread = threading.Thread(target=_report, args=(Path(path), every, stop), name="memtrace", daemon=True)
    thread.start()
    log.info("tracing allocations; reports every %.0f s in %s", every, path)
    return thread


def _report(path: Path, every: float, stop: threading.Event) -> None:
    first = tracemalloc.take_snapshot()
    while not stop.wait(every):
        snap = tracemalloc.take_snapshot()
        lines = [f"traced {tracemalloc.get_traced_memory()[0] / 1024:.0f} KiB"]
        for stat in snap.compare_to(first, "traceback")[:TOP]:
            lines.append(f"{stat.size_diff / 1024:+.1f} KiB in {stat.count_diff:+d} blocks")
            lines += [f"    {line}" for line in stat.traceback.format(limit=10)]
        path.write_text("\n".join(lines) + "\n")
