"""Load: N headless robot agents, the plant and the control center under an alert storm.

One site of deploy/make_site.py on loopback (tests/deploy/local_site.py: mutual TLS and
access control on), with `fleet.sim --robots N --no-cameras --no-thermal`, `python -m
robot_agent --no-perception` per robot and one headless control center. Once every robot
runs a task from the control center and walks it (or `patrol_wait` s have passed),
`senders` processes (tests/deploy/alert_source.py, each a client with the certificate of
the first of its robots; robots may publish any alert) raise `rate` alerts per second in
all, every robot's share through its own real AlertSender, for `seconds` seconds, then pump
until every alert is receipted. Meanwhile the resident memory (VmRSS) of every process is
sampled from /proc each `sample_s` seconds, and a meter (a client of the router as the control
center) counts the robots' state, pose and path messages and their bytes.

What it returns (`run_load`), JSON-ready: the alerts raised, stored (rows in the control
center's database) and lost; how long the outboxes took to drain after the storm; each
process's peak RSS (VmHWM) and its growth over the storm (the highest RSS in the storm's
second half less the highest in its first half); the robot states the probe saw per robot
and second during the storm, how many robots patrolled (moved under a task) during it and how
often the control center lost one; the state traffic during the storm (per message kind: per
robot and second, bytes per message, largest); the 1-minute load average as the storm starts
and ends; each process's CPU seconds per second over the storm; and which processes were still alive at the end.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import sqlite3
import subprocess
import threading
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import zenoh

from bench.procfs import cpu_seconds, proc_status
from shared.keys import Keys
from tests.deploy.fleet import wait_until
from tests.deploy.local_site import LocalSite
from tests.deploy.site import client
from tests.support.procs import stop

MIB = 1024.0
"""KiB per MiB (/proc reports KiB)."""
FIRST_SEQ = 1000
"""The storm's alert ids: ROBOT-1000 and up."""


def _status(path: Path) -> list[dict[str, Any]]:
    """A sender's status lines: {"t", "raised", "pending"} at each change."""
    return [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []


def _raised(path: Path) -> int:
    lines = _status(path)
    return lines[-1]["raised"] if lines else 0


def _drain_s(paths: list[Path]) -> float:
    """Seconds from the storm's last alert raised to its last one receipted, over all senders."""
    raised, done = [], []
    for path in paths:
        lines = _status(path)
        raised.append(next(line["t"] for line in lines if line["raised"] == lines[-1]["raised"]))
        done.append(lines[-1]["t"])
    return max(done) - max(raised)


def _runs_a_task(site: LocalSite, robot: str) -> bool:
    """The robot reports a task id the control center sent it."""
    sent = {t["task_id"] for t in site.seen.tasks(robot)}
    return any(s["task_id"] in sent for s in site.seen.states(robot))


def _left(site: LocalSite) -> int:
    """How often the control center has found a robot gone (no state for 5 s, or its token lost)."""
    return len(re.findall(r"robot \S+ left", site.procs.log("center").read_text(errors="replace")))


class _Meter:
    """Counts the robots' state, pose and path samples (and bytes) while `on` is set."""

    KINDS = ("state", "pose", "path")

    def __init__(self) -> None:
        self.on = False
        self._lock = threading.Lock()
        self._seen: dict[str, list[int]] = defaultdict(list)

    def __call__(self, sample: zenoh.Sample) -> None:
        if self.on:
            with self._lock:
                self._seen[Keys.last_chunk(str(sample.key_expr))].append(len(sample.payload))

    def report(self, robots: int, seconds: float) -> dict[str, dict[str, float]]:
        with self._lock:
            seen = {k: list(v) for k, v in self._seen.items()}
        return {k: {"per_robot_s": round(len(seen.get(k, [])) / robots / seconds, 2) if seconds > 0 else 0.0,
                    "mean_bytes": round(sum(seen[k]) / len(seen[k])) if seen.get(k) else 0,
                    "max_bytes": max(seen.get(k) or [0])} for k in self.KINDS}


def _growth(samples: list[tuple[float, int]], start: float, end: float) -> float:
    """Highest RSS in [mid, end] less the highest in [start, mid], in MiB."""
    mid = (start + end) / 2
    first = [rss for t, rss in samples if start <= t < mid]
    second = [rss for t, rss in samples if mid <= t <= end]
    return (max(second) - max(first)) / MIB if first and second else float("nan")


def run_load(root: Path, robots: int, seconds: float, rate: float, senders: int = 4, sample_s: float = 1.0,
             startup: float = 300.0, patrol_wait: float = 120.0, drain: float = 180.0,
             agent_args: tuple[str, ...] = ()) -> dict[str, Any]:
    """Run the fleet of `robots` under `rate` alerts/s for `seconds` s; see the module docstring.

    `agent_args` go to every `python -m robot_agent`.
    """
    ids = [f"g1_{i}" for i in range(robots)]
    site = LocalSite(root, ids)
    storm: dict[str, subprocess.Popen] = {}
    samples: dict[str, list[tuple[float, int]]] = {}
    meter, meter_session = _Meter(), None
    try:
        started = time.monotonic()
        site.start_router()
        site.start_plant("--no-cameras", "--no-thermal")
        site.start_center()
        site.start_probe()
        for robot in ids:
            site.start_agent(robot, "--no-perception", *agent_args)
        wait_until(lambda: all(_runs_a_task(site, r) for r in ids), startup, "every robot on a task", site.procs)
        # Then, for at most patrol_wait s, until every robot walks its patrol (a starved
        # agent may never; the storm goes on regardless and the figures say so).
        with contextlib.suppress(AssertionError):
            wait_until(lambda: all(site.seen.on_task(r) for r in ids), patrol_wait, "every robot patrolling",
                       site.procs)
        patrolling_at_start = sum(site.seen.on_task(r) for r in ids)
        meter_session = client(site.dir, "control_center", site.connect)
        for kind in _Meter.KINDS:
            meter_session.declare_subscriber(f"{Keys().prefix}/robot/*/{kind}", meter)
        up_after = time.monotonic() - started
        left_before = _left(site)

        groups = [ids[k::senders] for k in range(min(senders, robots))]
        per_robot = max(1, round(seconds * rate / robots))
        for k, group in enumerate(groups):
            name = f"storm{k}"
            site.run(name, group[0], "-m", "tests.deploy.alert_source", *(a for r in group for a in ("--robot", r)),
                     "--state-dir", str(root / "storm"), "--first-seq", str(FIRST_SEQ), "--count", str(per_robot),
                     "--every", str(robots / rate), "--status", str(root / f"{name}.jsonl"))
            storm[name] = site.procs.remove(name)  # each exits once its alerts are receipted
        storm_start, meter.on = time.monotonic(), True
        load = {"storm_start": os.getloadavg()[0]}
        cpu_start = {name: cpu_seconds(p.pid) for name, p in site.procs.running.items()}
        raised_all = per_robot * robots
        storm_end = None
        deadline = storm_start + seconds + drain + 60.0
        while time.monotonic() < deadline and any(p.poll() is None for p in storm.values()):
            now = time.monotonic()
            for name, proc in {**site.procs.running, **storm}.items():
                rss = proc_status(proc.pid).get("VmRSS")
                if rss is not None:
                    samples.setdefault(name, []).append((now, rss))
            if storm_end is None and sum(_raised(root / f"{n}.jsonl") for n in storm) >= raised_all:
                storm_end, meter.on = now, False
            dead = {n: rc for n, rc in site.procs.alive().items() if rc is not None}
            assert not dead, f"processes died under load: {dead}"
            time.sleep(sample_s)
        peaks = {name: proc_status(p.pid).get("VmHWM", 0) / MIB for name, p in site.procs.running.items()}
        alive = {name: rc is None for name, rc in site.procs.alive().items()}
        storm_rc = {name: p.poll() for name, p in storm.items()}
        storm_end = storm_end or time.monotonic()
        window = storm_end - storm_start
        meter.on = False
        traffic = meter.report(robots, window)
        load["storm_end"] = os.getloadavg()[0]
        cpu = {name: round((cpu_seconds(p.pid) - cpu_start[name]) / window, 3) if window > 0 else None
               for name, p in site.procs.running.items() if name in cpu_start}
        states = {r: len(site.seen.states(r, storm_start)) - len(site.seen.states(r, storm_end)) for r in ids}
        patrolling = sum(site.seen.on_task(r, storm_start) for r in ids)
        left = _left(site) - left_before
        with sqlite3.connect(site.db) as db:
            rows = [r[0] for r in db.execute("SELECT alert_id FROM alerts")]
        wanted = {f"{r}-{FIRST_SEQ + i}" for r in ids for i in range(per_robot)}
        stored = [a for a in rows if a in wanted]
        drops = {name: site.procs.log(name).read_text(errors="replace").count("dropped bad message")
                 for name in site.procs.running}
    finally:
        if meter_session is not None:
            meter_session.close()
        for proc in storm.values():
            stop(proc)
        site.close()
    return {
        "robots": robots, "seconds": seconds, "rate": rate, "senders": len(storm), "up_after_s": round(up_after, 1),
        "alerts": {"raised": raised_all, "stored": len(stored), "distinct": len(set(stored)),
                   "lost": len(wanted - set(stored)), "storm_s": round(window, 1),
                   "achieved_rate": round(raised_all / window, 2) if window > 0 else None,
                   "drained_after_storm_s": round(_drain_s([root / f"{n}.jsonl" for n in storm]), 2),
                   "senders_rc": storm_rc},
        "memory_mib": {name: {"peak": round(peaks.get(name, 0.0), 1),
                              "growth": round(_growth(s, storm_start, storm_end), 1)}
                       for name, s in samples.items() if name in peaks},
        "robots_patrolling": {"at_start": patrolling_at_start, "during_storm": patrolling},
        "robots_lost_by_the_center": left,
        "state_traffic": traffic,
        "load_average": load,
        "cpu_per_s": cpu,
        "states_per_robot_s": {"min": round(min(states.values()) / window, 2) if window > 0 else None,
                               "max": round(max(states.values()) / window, 2) if window > 0 else None},
        "bad_messages_dropped": drops,
        "alive": alive,
    }
