"""Crash and restart: an agent, the router and the control center SIGKILLed mid-patrol; the
fleet recovers by itself.

Each test runs a site of deploy/make_site.py on loopback (tests/deploy/local_site.py: the
router with mutual TLS and access control, and the real programs as its clients, each with
its own certificate and deploy/zenoh/client.json5). The control center's crash midway through
a stream of 50 alerts, without a fleet, is also tests/control_center/test_alerts_crash.py.

Slow: a fleet starts in 10-40 s on two cores.
"""

from __future__ import annotations

import json
import re
import shutil
import signal
import sqlite3
import subprocess
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from simulate_fleet import enrol_roster
from tests.deploy.fleet import wait_until
from tests.deploy.local_site import LocalSite
from tests.support.procs import stop

pytestmark = [pytest.mark.slow, pytest.mark.skipif(shutil.which("openssl") is None, reason="openssl not installed")]

STARTUP = 120.0
"""Seconds a fleet may take to come up on a loaded two-core machine."""
RAISED = re.compile(r"alert (\S+) raised")


def stored_alerts(db: Path, robot: str) -> list[str]:
    """The alert ids of `robot` in the control center's database, one per row."""
    with sqlite3.connect(db) as conn:
        return [row[0] for row in conn.execute("SELECT alert_id FROM alerts WHERE robot_id = ?", (robot,))]


def working_hours() -> float:
    """The plant's --utc-offset (hours, within ±12) that makes its local time now about 10:00."""
    return round((10.0 - time.gmtime().tm_hour + 12.0) % 24.0 - 12.0, 1)


def outbox(site: LocalSite, robot: str) -> list[str]:
    """The alert ids waiting in the robot's outbox for a receipt."""
    return sorted(p.stem for p in (site.state_dir(robot) / "outbox").glob("*.msgpack"))


@pytest.fixture
def local_site(tmp_path: Path) -> Iterator[Callable[..., LocalSite]]:
    """Returns `local_site(*robots)`: a LocalSite under tmp_path, closed at teardown."""
    sites: list[LocalSite] = []

    def make(*robots: str) -> LocalSite:
        sites.append(LocalSite(tmp_path, robots))
        return sites[-1]

    yield make
    for s in sites:
        s.close()


def test_an_agent_killed_with_unreceipted_alerts_rejoins_and_each_alert_arrives_once(
        local_site: Callable[..., LocalSite]) -> None:
    site = local_site("g1_0")
    # The fire scenario of seed 10: compressor_01 burns 10 m from g1_0's dock, in view of its
    # first steps, and the agent raises alerts (its detector and its fire response) within
    # seconds. It knows the plant's two workers and the plant's clock says working hours: else
    # it would shadow the workers as strangers wherever they walk, and meet the fire by chance.
    site.start_router()
    site.start_plant("--scenario", "fire", "--seed", "10")
    site.start_center()
    site.start_probe()
    knows_the_workers = ["--personnel-db", str(enrol_roster(site.root, seed=0)), "--utc-offset", str(working_hours())]
    site.start_agent("g1_0", *knows_the_workers)
    wait_until(lambda: site.seen.on_task("g1_0"), STARTUP, "g1_0 patrolling", site.procs)
    # The control center goes down for maintenance, so nothing receipts the robot's alerts.
    assert site.kill("center", signal.SIGTERM) == 0
    center_down = time.monotonic()
    # It walks on under its task (patrol, or its own fire response), its alerts unreceipted.
    wait_until(lambda: len(outbox(site, "g1_0")) >= 2 and site.seen.on_task("g1_0", since=center_down), 180.0,
               "g1_0 walking on, holding unreceipted alerts", site.procs)
    killed = time.monotonic()
    assert site.kill("g1_0") == -signal.SIGKILL
    held = outbox(site, "g1_0")
    before = RAISED.findall(site.procs.log("g1_0").read_text())
    assert held and set(held) <= set(before)

    site.start_center("center-again")
    site.start_agent("g1_0", *knows_the_workers, name="g1_0-again")
    wait_until(lambda: not outbox(site, "g1_0"), 120.0, "the outbox drained", site.procs)
    wait_until(lambda: site.seen.runs_newest_task("g1_0", since=killed), 120.0, "g1_0 on its newest task", site.procs)
    back = min(s["t"] for s in site.seen.states("g1_0", since=killed))

    # The restarted agent may see the smoke again and raise more: once all it raised so far
    # is stored, stop it, so that the lists below are final.
    def raised_again() -> list[str]:
        return RAISED.findall(site.procs.log("g1_0-again").read_text())

    wait_until(lambda: not outbox(site, "g1_0") and set(raised_again()) <= set(stored_alerts(site.db, "g1_0")),
               120.0, "every alert of the second life stored", site.procs)
    assert site.kill("g1_0-again", signal.SIGTERM) == 0
    again = site.procs.log("g1_0-again").read_text()
    assert f"{len(held)} unreceipted alerts in the outbox: sending them again" in again
    after = raised_again()
    assert not set(after) & set(before)  # ids never repeat across the restart
    stored = stored_alerts(site.db, "g1_0")
    # Every alert raised is stored, each once; one raised as the agent stopped waits in its outbox.
    assert set(before) <= set(stored) and set(after) - set(stored) <= set(outbox(site, "g1_0"))
    assert set(stored) <= set(before + after)
    assert "robot g1_0 joined" in site.procs.log("center-again").read_text()
    figures = {"held_at_kill": len(held), "raised_before": len(before), "raised_after": len(after),
               "stored": len(stored), "state_back_after_s": round(back - killed, 2)}
    (site.root / "agent_crash.json").write_text(json.dumps(figures))
    print("agent crash:", figures)


ALERTS = 24
DOWN = 3.0
"""Seconds the router stays dead."""


def test_the_router_killed_and_restarted_the_fleet_reconnects_and_loses_no_alert(
        local_site: Callable[..., LocalSite]) -> None:
    _kill_and_restart(local_site("g1_0", "g1_1"), "router")


def test_the_control_center_killed_mid_patrol_comes_back_and_the_fleet_follows_it(
        local_site: Callable[..., LocalSite]) -> None:
    # Its database survives: the new process re-tasks the fleet and receipts the backlog.
    _kill_and_restart(local_site("g1_0", "g1_1"), "center")


def _kill_and_restart(site: LocalSite, victim: str) -> None:
    """Two robots patrol while g1_1's AlertSender raises an alert every 0.5 s; `victim` (the
    router or the control center) is SIGKILLed, stays dead DOWN s and is started again."""
    site.start_router()
    site.start_plant("--no-cameras", "--no-thermal")
    site.start_center()
    site.start_probe()
    for robot in site.robots:
        site.start_agent(robot, "--no-perception")
    wait_until(lambda: all(site.seen.on_task(r) for r in site.robots), STARTUP, "both robots patrolling",
               site.procs)
    # A robot's real AlertSender raises an alert every 0.5 s across the crash (its own state
    # directory and ids g1_1-1001 ..., never the agent's).
    status_file = site.root / "alert_source.jsonl"
    site.run("alert_source", "g1_1", "-m", "tests.deploy.alert_source", "--robot", "g1_1", "--state-dir",
             str(site.root / "alert_source"), "--first-seq", "1001", "--count", str(ALERTS), "--every", "0.5",
             "--status", str(status_file))
    source = site.procs.remove("alert_source")  # it exits once every alert is receipted
    try:
        _crash(site, source, status_file, victim)
    finally:
        stop(source)


def _crash(site: LocalSite, source: subprocess.Popen, status_file: Path, victim: str) -> None:

    def status() -> list[dict[str, Any]]:
        return [json.loads(line) for line in status_file.read_text().splitlines()] if status_file.exists() else []

    wait_until(lambda: any(s["raised"] >= 3 and s["pending"] == 0 for s in status()), 60.0,
               "the first alerts receipted", site.procs)
    assert site.kill(victim) == -signal.SIGKILL
    killed = time.monotonic()
    time.sleep(DOWN)  # the fault itself, not a measurement
    if victim == "router":
        site.start_router("router-again")
    else:
        site.start_center("center-again")
    restarted = time.monotonic()

    wait_until(lambda: source.poll() is not None, 120.0, "every alert receipted", site.procs)
    assert source.returncode == 0, site.procs.log("alert_source").read_text()[-3000:]
    done = status()[-1]["t"]
    for robot in site.robots:
        wait_until(lambda r=robot: site.seen.runs_newest_task(r, since=restarted), 120.0, f"{robot} on its newest task",
                   site.procs)
        wait_until(lambda r=robot: site.seen.on_task(r, since=restarted), 120.0, f"{robot} patrolling again",
                   site.procs)

    # No process restarted but the victim: everyone else carried on, or reconnected, on their own.
    assert all(rc is None for rc in site.procs.alive().values())
    stored = [a for a in stored_alerts(site.db, "g1_1") if a.startswith("g1_1-1")]
    assert sorted(stored) == [f"g1_1-{1001 + i}" for i in range(ALERTS)]  # each exactly once
    pending_while_down = max(s["pending"] for s in status() if killed <= s["t"] <= restarted)
    back = {r: round(min(s["t"] for s in site.seen.states(r, since=restarted)) - restarted, 2) for r in site.robots}
    mislabelled = {r: site.procs.log(r).read_text().count("dropped bad message") for r in site.robots}
    cleared = min(s["t"] for s in status() if s["t"] > restarted and s["pending"] == 0)
    figures = {f"{victim}_down_s": DOWN, "alerts": ALERTS, "stored": len(stored), "max_pending": pending_while_down,
               "state_back_after_s": back, "backlog_cleared_after_s": round(cleared - restarted, 2),
               "all_receipted_after_s": round(done - restarted, 2),
               "mislabelled_dropped": mislabelled}
    (site.root / f"{victim}_crash.json").write_text(json.dumps(figures))
    print(f"{victim} crash:", figures)
