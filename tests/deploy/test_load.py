"""Load, the short version: 5 headless agents and an alert storm for 30 s lose nothing.

tests/deploy/load.py runs the fleet (5 agents, the plant, the control center, all TLS
clients of the site router on loopback) and 10 alerts/s from 2 sender processes; the full
version (20 agents, 5 minutes) is `python bench/bench_load.py` (docs/RELIABILITY.md).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from tests.deploy.load import run_load

pytestmark = [pytest.mark.slow, pytest.mark.skipif(shutil.which("openssl") is None, reason="openssl not installed")]

GROWTH_MIB = 25.0
"""Most a process's RSS may grow from the storm's first half to its second: allocator noise
and SQLite's page cache, not a leak (one alert's outbox entry or row is about 1 KiB)."""

STATE_BYTES = 2048
"""Most a RobotState may weigh (with the path inside it, up to 12 KB went out ten times a second)."""
PATH_REFRESH_RATE = 0.2
"""RobotPaths per second an unchanged path is sent again (every 5 s)."""


def test_five_agents_under_an_alert_storm_lose_nothing(tmp_path: Path) -> None:
    result = run_load(tmp_path, robots=5, seconds=30.0, rate=10.0, senders=2)
    (tmp_path / "load.json").write_text(json.dumps(result, indent=1))
    print("load:", json.dumps(result))
    alerts = result["alerts"]
    assert alerts["raised"] == 300 and alerts["stored"] == alerts["distinct"] == 300 and alerts["lost"] == 0
    assert set(alerts["senders_rc"].values()) == {0}
    assert all(result["alive"].values()), result["alive"]
    assert result["states_per_robot_s"]["min"] > 0  # every robot kept reporting through the storm
    assert result["robots_patrolling"]["at_start"] == 5
    assert result["robots_lost_by_the_center"] == 0
    assert not any(result["bad_messages_dropped"].values()), result["bad_messages_dropped"]
    for name, mem in result["memory_mib"].items():
        assert mem["growth"] <= GROWTH_MIB, (name, mem)
    traffic = result["state_traffic"]  # the real fleet's: states stay small, the path has its own key
    assert 0 < traffic["state"]["max_bytes"] < STATE_BYTES and traffic["pose"]["per_robot_s"] > 0, traffic
    assert traffic["path"]["per_robot_s"] <= traffic["pose"]["per_robot_s"] + PATH_REFRESH_RATE, traffic
