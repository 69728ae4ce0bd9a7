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

import functools
import json
import shutil
import sqlite3
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from tests.deploy.fleet import ProbeLog, Processes, wait_until
from tests.deploy.netns import Lab, unavailable
from tests.deploy.site import S, identity_flags, make_certs, make_site, wait_log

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
    procs: Processes
    up_after: float = 0.0
    """Seconds from starting the router to both robots patrolling."""

    @functools.cached_property
    def seen(self) -> ProbeLog:
        return ProbeLog(self.procs.logs / "probe.jsonl")

    def log(self, name: str) -> Path:
        return self.procs.log(name)

    def run(self, name: str, host: str, *args: str) -> subprocess.Popen:
        return self.procs.add(name, self.lab.run(host, self.log(name), *args))


@pytest.fixture(scope="module")
def fleet(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Fleet]:
    root = tmp_path_factory.mktemp("netns")
    site = make_site(root / "site", *ROBOTS, args=("-n", "10.77.0.1"))
    keys = root / "bms_keys.yaml"
    subprocess.run([sys.executable, "-m", "shared.signing", "keygen", "--out", str(keys), *ROBOTS], check=True,
                   capture_output=True, timeout=60)
    logs = root / "logs"
    logs.mkdir()
    with Lab() as lab:
        for host, octet in (("router", 1), ("center", 2), ("plant", 3), ("g1_0", 10), ("g1_1", 11), ("intruder", 66)):
            lab.add_host(host, octet)
        f = Fleet(lab, site, Processes(logs))
        started = time.monotonic()
        f.run("router", "router", "-m", "shared.router", "--zenoh-config",
                                    str(site / "zenoh" / "router.json5"), "--listen", ROUTER)
        assert wait_log(f.log("router"), "zenoh router listening", timeout=60.0), f.log("router").read_text()
        connect = ["--connect", ROUTER]
        f.run("center", "center", "-m", "control_center", "run", "--headless",
                                    "--log-level", "INFO", "--db", str(root / "center.db"), *connect,
                                    *identity_flags(site, "control_center"))
        f.run("probe", "center", "-m", "tests.deploy.probe", "--out",
                                   str(logs / "probe.jsonl"), *connect, *identity_flags(site, "control_center"))
        f.run("plant", "plant", "-m", "fleet.sim", "--robots", str(len(ROBOTS)),
                                   "--no-cameras", "--no-thermal", "--bms-keys", str(keys), "--bms-audit",
                                   str(root / "bms_audit.jsonl"), *connect, *identity_flags(site, "plant"))
        for robot in ROBOTS:
            own = root / f"{robot}.bms_key.yaml"
            subprocess.run([sys.executable, "-m", "shared.signing", "extract", str(keys), robot, "--out", str(own)],
                           check=True, capture_output=True, timeout=60)
            f.run(robot, robot, "-m", "robot_agent", "--id", robot, "--no-perception",
                                     "--state-dir", str(root / robot), "--bms-keys", str(own), *connect,
                                     *identity_flags(site, robot))
        wait_until(lambda: all(f.seen.on_task(r) for r in ROBOTS), STARTUP, "both robots patrolling", f.procs)
        f.up_after = time.monotonic() - started
        yield f


def test_the_fleet_patrols_across_hosts(fleet: Fleet) -> None:
    # Robot states reached the control center's host, and the robots run the control
    # center's tasks: the task ids they report are ones the probe saw the control center send.
    sent = {(r["robot_id"], r["task_id"]) for r in fleet.seen.rows() if r["type"] == "PatrolTask"}
    for robot in ROBOTS:
        assert {(robot, s["task_id"]) for s in fleet.seen.states(robot) if s["task_id"]} <= sent
    center = fleet.log("center").read_text()
    assert all(f"robot {r} joined" in center for r in ROBOTS)
    assert "refused" not in fleet.log("router").read_text()  # the real programs need nothing forbidden
    print(f"fleet up: both robots patrolling {fleet.up_after:.1f} s after the router started")



def test_an_intruder_on_the_network(fleet: Fleet, tmp_path: Path) -> None:
    report = tmp_path / "intruder.json"
    other_ca = make_certs(tmp_path / "other-ca", "g1_0")
    started = time.monotonic()
    attack = subprocess.run([*fleet.lab.prefix("intruder"), sys.executable, "-m", "tests.deploy.intruder",
                             "--router", ROUTER, "--site-dir", str(fleet.site), "--other-ca", str(other_ca),
                             "--out", str(report)], check=False, capture_output=True, text=True, timeout=120)
    assert attack.returncode == 0, attack.stderr[-3000:]
    found = json.loads(report.read_text())
    # Without a certificate of the site's CA there is no session at all.
    assert found["plain_tcp"] is False
    assert found["tls_without_certificate"] is False
    assert found["certificate_of_another_ca"] is False
    # With g1_0's certificate: nothing published for others got through, and no fake BMS
    # answered; the real BMS refused the request the intruder could not sign.
    assert found["bms_replies"] == ["bad signature for sender g1_0"]
    seen = [r for r in fleet.seen.rows() if r["t"] >= started]
    assert not [r for r in seen if r["task_id"] in ("intruder", "intruder-task")]
    assert fleet.seen.states("g1_1", since=started)[-1]["task_id"] in {  # g1_1 went on with the center's task
        r["task_id"] for r in fleet.seen.tasks("g1_1")}
    router = fleet.log("router")
    for refused_link in ("peer sent no certificates", "invalid peer certificate"):  # zenoh's TLS warnings
        assert refused_link in router.read_text()
    for refused in (f"Put on {S}/robot/g1_1/state", f"Put on {S}/robot/g1_1/task", f"Put on {S}/alert/g1_1-1/ack",
                    f"Declare Queryable on {S}/bms/request"):
        assert wait_log(router, f"refused {refused} from cn=g1_0"), refused
    audit = [json.loads(line) for line in (fleet.site.parent / "bms_audit.jsonl").read_text().splitlines()]
    assert [(a["request_id"], a["authenticated"], a["ok"]) for a in audit if "intruder" in a["request_id"]] == [
        ("g1_0-intruder-1", False, False)]


PARTITION = 20.0
"""Seconds g1_1's link stays cut."""
ALERTS = 12


def test_partition_buffers_alerts_and_delivers_each_once(fleet: Fleet) -> None:
    state_dir = fleet.procs.logs.parent / "alert_source"
    status_file = fleet.procs.logs / "alert_source.jsonl"
    left_before = fleet.log("center").read_text().count("robot g1_1 left")
    source = fleet.lab.run("g1_1", fleet.log("alert_source"), "-m", "tests.deploy.alert_source", "--robot", "g1_1",
                           "--state-dir", str(state_dir), "--count", str(ALERTS), "--every", "2.5", "--first-seq", "1001",
                           "--status", str(status_file), "--connect", ROUTER, *identity_flags(fleet.site, "g1_1"))

    def status() -> list[dict[str, Any]]:
        return [json.loads(line) for line in status_file.read_text().splitlines()] if status_file.exists() else []

    wait_until(lambda: any(s["raised"] >= 2 and s["pending"] == 0 for s in status()), 60.0,
               "the first alerts receipted", fleet.procs)
    cut = time.monotonic()
    fleet.lab.cut("g1_1")
    try:
        time.sleep(PARTITION)  # the fault itself, not a measurement
    finally:
        fleet.lab.mend("g1_1")
    mended = time.monotonic()
    wait_until(lambda: source.poll() is not None, 120.0, "every alert receipted", fleet.procs)
    assert source.returncode == 0, fleet.log("alert_source").read_text()[-3000:]
    done = status()[-1]["t"]

    # While cut off, g1_1 kept its alerts (the outbox grew) and g1_0 went on patrolling.
    during = [s for s in status() if cut <= s["t"] <= mended]
    assert max(s["pending"] for s in during) >= 4
    assert fleet.seen.on_task("g1_0", since=cut)
    assert not fleet.seen.states("g1_1", since=cut + 1.0) or min(s["t"] for s in fleet.seen.states("g1_1", since=cut + 1.0)) > mended
    # Every alert arrived, each exactly once in the control center's database.
    with sqlite3.connect(fleet.procs.logs.parent / "center.db") as db:
        stored = [row[0] for row in db.execute("SELECT alert_id FROM alerts WHERE alert_id LIKE 'g1_1-1%'")]
        arrivals = db.execute("SELECT COUNT(*) FROM receipts WHERE alert_id LIKE 'g1_1-1%'").fetchone()[0]
    assert sorted(stored) == [f"g1_1-{1001 + i}" for i in range(ALERTS)]
    # The control center saw g1_1 go and come back and gave it a new task, which g1_1 runs;
    # nothing restarted. (Whether it then walks is the navigator's business, not the network's.)
    def came_back() -> bool:  # the center takes g1_1 back when both its token and a state are in
        center = fleet.log("center").read_text()
        return (center.count("robot g1_1 left") > left_before
                and "robot g1_1 joined" in center.rsplit("robot g1_1 left", 1)[1])

    wait_until(came_back, 60.0, "the center seeing g1_1 leave and come back", fleet.procs)
    wait_until(lambda: fleet.seen.runs_newest_task("g1_1", since=mended), 60.0, "g1_1 on its newest task", fleet.procs)
    assert all(rc is None for rc in fleet.procs.alive().values())
    back = min(s["t"] for s in fleet.seen.states("g1_1", since=mended))
    # zenoh 1.10.2 may hand a reconnected client samples under another subscription's key for
    # a few seconds (docs/RELIABILITY.md); the agent's typed subscribers count and drop them.
    mislabelled = fleet.log("g1_1").read_text().count("dropped bad message")
    figures = {"partition_s": PARTITION, "alerts": ALERTS, "stored": len(stored), "arrivals": arrivals,
               "max_pending": max(s["pending"] for s in during), "mislabelled_dropped": mislabelled,
               "state_back_after_s": round(back - mended, 2), "all_receipted_after_s": round(done - mended, 2)}
    (fleet.procs.logs / "partition.json").write_text(json.dumps(figures))
    print("partition:", figures)
