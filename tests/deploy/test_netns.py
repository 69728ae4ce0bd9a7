"""The fleet on several hosts: network namespaces on one machine, mutual TLS and access control.

Hosts (tests/deploy/netns.py), each its own namespace and address on one virtual switch:
router 10.77.0.1 (`python -m shared.router` on deploy/make_site.py's router.json5), control
center .2, plant .3 (fleet.sim: the plant, its BMS and the robots' bodies), robots g1_0 .10
and g1_1 .11 (`python -m robot_agent`), and, for the intruder test, .66. Every process is a
TLS client of the router with its own certificate. A probe beside the control center
(tests/deploy/probe.py) writes down every robot state and task it sees.

Slow: the processes start in about 20-40 s on two cores. Skipped where namespaces cannot be
made (not root, no iproute2).
"""

from __future__ import annotations

import json
import shutil
import sqlite3
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from tests.deploy.netns import Lab, unavailable
from tests.deploy.site import S, extra_cert, identity_flags, make_site, wait_log

REASON = unavailable() or (None if shutil.which("openssl") else "openssl not installed")
pytestmark = [pytest.mark.slow, pytest.mark.skipif(REASON is not None, reason=REASON or "")]

ROBOTS = ("g1_0", "g1_1")
ROUTER = "tls/10.77.0.1:7447"
STARTUP = 120.0
"""Seconds the whole fleet may take to come up on a loaded two-core machine."""


@dataclass
class Fleet:
    lab: Lab
    site: Path
    logs: Path
    procs: dict[str, subprocess.Popen] = field(default_factory=dict)

    @property
    def probe(self) -> list[dict[str, Any]]:
        path = self.logs / "probe.jsonl"
        if not path.exists():
            return []
        return [json.loads(line) for line in path.read_text().splitlines() if line.endswith("}")]

    def states(self, robot: str, since: float = 0.0) -> list[dict[str, Any]]:
        return [r for r in self.probe if r["type"] == "RobotState" and r["robot_id"] == robot and r["t"] >= since]

    def log(self, name: str) -> Path:
        return self.logs / f"{name}.log"

    def alive(self) -> dict[str, int | None]:
        return {name: p.poll() for name, p in self.procs.items()}


def wait_until(check: Callable[[], bool], timeout: float, what: str, fleet: Fleet) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if check():
            return
        dead = {n: rc for n, rc in fleet.alive().items() if rc is not None}
        assert not dead, f"processes died while waiting for {what}: {dead}"
        time.sleep(0.5)
    raise AssertionError(f"{what}: not within {timeout} s")


def patrolling(fleet: Fleet, robot: str, since: float = 0.0) -> bool:
    """The robot reports a task from the control center and has moved under it since `since`."""
    states = [s for s in fleet.states(robot, since) if s["task_id"] and s["mode"] == "patrol"]
    return len(states) > 1 and abs(states[-1]["x"] - states[0]["x"]) + abs(states[-1]["y"] - states[0]["y"]) > 0.5


@pytest.fixture(scope="module")
def fleet(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Fleet]:
    root = tmp_path_factory.mktemp("netns")
    site = make_site(root / "site", *ROBOTS, args=("-n", "10.77.0.1"))
    extra_cert(site, "visitor")
    keys = root / "bms_keys.yaml"
    subprocess.run([sys.executable, "-m", "shared.signing", "keygen", "--out", str(keys), *ROBOTS], check=True,
                   capture_output=True, timeout=60)
    logs = root / "logs"
    logs.mkdir()
    with Lab() as lab:
        for host, octet in (("router", 1), ("center", 2), ("plant", 3), ("g1_0", 10), ("g1_1", 11), ("intruder", 66)):
            lab.add_host(host, octet)
        f = Fleet(lab, site, logs)
        f.procs["router"] = lab.run("router", f.log("router"), "-m", "shared.router", "--zenoh-config",
                                    str(site / "zenoh" / "router.json5"), "--listen", ROUTER)
        assert wait_log(f.log("router"), "zenoh router listening", timeout=60.0), f.log("router").read_text()
        connect = ["--connect", ROUTER]
        f.procs["center"] = lab.run("center", f.log("center"), "-m", "control_center", "run", "--headless",
                                    "--log-level", "INFO", "--db", str(root / "center.db"), *connect,
                                    *identity_flags(site, "control_center"))
        f.procs["probe"] = lab.run("center", f.log("probe"), "-m", "tests.deploy.probe", "--out",
                                   str(logs / "probe.jsonl"), *connect, *identity_flags(site, "control_center"))
        f.procs["plant"] = lab.run("plant", f.log("plant"), "-m", "fleet.sim", "--robots", str(len(ROBOTS)),
                                   "--no-cameras", "--no-thermal", "--bms-keys", str(keys), "--bms-audit",
                                   str(root / "bms_audit.jsonl"), *connect, *identity_flags(site, "plant"))
        for robot in ROBOTS:
            own = root / f"{robot}.bms_key.yaml"
            subprocess.run([sys.executable, "-m", "shared.signing", "extract", str(keys), robot, "--out", str(own)],
                           check=True, capture_output=True, timeout=60)
            f.procs[robot] = lab.run(robot, f.log(robot), "-m", "robot_agent", "--id", robot, "--no-perception",
                                     "--state-dir", str(root / robot), "--bms-keys", str(own), *connect,
                                     *identity_flags(site, robot))
        wait_until(lambda: all(patrolling(f, r) for r in ROBOTS), STARTUP, "both robots patrolling", f)
        yield f


def test_the_fleet_patrols_across_hosts(fleet: Fleet) -> None:
    # Robot states reached the control center's host, and the robots run the control
    # center's tasks: the task ids they report are ones the probe saw the control center send.
    sent = {(r["robot_id"], r["task_id"]) for r in fleet.probe if r["type"] == "PatrolTask"}
    for robot in ROBOTS:
        assert {(robot, s["task_id"]) for s in fleet.states(robot) if s["task_id"]} <= sent
    center = fleet.log("center").read_text()
    assert all(f"robot {r} joined" in center for r in ROBOTS)
    assert "refused" not in fleet.log("router").read_text()  # the real programs need nothing forbidden
