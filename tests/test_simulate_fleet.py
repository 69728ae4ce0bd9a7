"""End to end: simulate_fleet.py starts every process, patrols, reports, and stops them all."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.support.procs import REPO, endpoint, free_port


def _processes_mentioning(marker: str) -> list[str]:
    """Command lines of live processes that contain `marker` (our router endpoint)."""
    found = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        if int(pid) == os.getpid():
            continue
        try:
            cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if marker in cmdline:
            found.append(f"{pid}: {cmdline}")
    return found


def _launch(*args: str) -> tuple[subprocess.Popen, str]:
    ep = endpoint(free_port())
    proc = subprocess.Popen(
        [sys.executable, "simulate_fleet.py", "--listen", ep, *args], cwd=REPO,
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )
    return proc, ep


def _run(tmp_path: Path, name: str) -> dict:
    report = tmp_path / f"{name}.json"
    db = tmp_path / f"{name}.db"
    proc, ep = _launch("--headless", "--robots", "2", "--duration", "60", "--sync", "--seed", "1",
                       "--report", str(report), "--db", str(db))
    out, _ = proc.communicate(timeout=600)
    assert proc.returncode == 0, out
    assert db.exists()  # the control center's own database, one per run
    assert f"zenoh router: {ep}" in out
    assert _processes_mentioning(ep) == []  # no process left behind
    return json.loads(report.read_text())


@pytest.mark.slow
def test_sync_run_patrols_without_collisions_and_repeats_exactly(tmp_path: Path) -> None:
    first = _run(tmp_path, "first")
    assert first["finished"] and first["sim_time"] == 60.0 and first["crashed"] == []
    assert [r["id"] for r in first["robots"]] == ["g1_0", "g1_1"]
    visits = [v for r in first["robots"] for v in r["checkpoints_visited"]]
    assert len(visits) >= 4
    assert all(r["checkpoints_visited"] for r in first["robots"])  # both robots patrol
    assert first["collisions"] == 0
    assert first["bad_messages"] == 0
    assert first["messages"]["robot.state"] > 0 and first["messages"]["robot.task"] >= 2
    second = _run(tmp_path, "second")
    assert _seed_fixed(second) == _seed_fixed(first)


def _wait_for_line(proc: subprocess.Popen, text: str, timeout: float = 60) -> list[str]:
    lines: list[str] = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if text in line:
            return lines
    raise AssertionError(f"{text!r} never printed:\n{''.join(lines)}")


@pytest.mark.slow
def test_sigterm_stops_every_child(tmp_path: Path) -> None:
    proc, ep = _launch("--headless", "--robots", "1", "--no-cameras")
    try:
        _wait_for_line(proc, "patrol epoch")  # the control center has split the patrol
        assert len(_processes_mentioning(ep)) >= 4  # router, center, agent, simulator (+ us)
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 0
    assert _processes_mentioning(ep) == []


@pytest.mark.slow
def test_a_crashed_child_is_named_and_fails_the_run(tmp_path: Path) -> None:
    proc, ep = _launch("--headless", "--robots", "1", "--no-cameras")
    try:
        _wait_for_line(proc, "patrol epoch")
        agent = [p for p in _processes_mentioning(ep) if "robot_agent" in p]
        assert len(agent) == 1
        os.kill(int(agent[0].split(":")[0]), signal.SIGKILL)
        out, _ = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 1
    assert "g1_0 exited unexpectedly" in out
    assert _processes_mentioning(ep) == []


def test_bad_flags_are_refused_with_a_clear_error() -> None:
    for args, message in ((["--robots", "0"], "--robots must be between"),
                          (["--facility", "nowhere"], "no facility named"),
                          (["--robots", "9"], "has 6 docks"),
                          (["--listen", "nonsense"], "must look like tcp/HOST:PORT"),
                          (["--db", "README.md"], "already exists; a run needs a new database"),
                          (["--db", "nowhere/x.db"], "no such folder")):
        done = subprocess.run([sys.executable, "simulate_fleet.py", *args], cwd=REPO,
                              capture_output=True, text=True, timeout=60)
        assert done.returncode == 2 and message in done.stderr, (args, done.stderr)


@pytest.mark.slow
def test_a_fire_in_the_plant_is_alerted_where_it_burns(tmp_path: Path) -> None:
    from fleet.scenarios import make_scenario
    from shared.facility import load_facility

    facility = load_facility("default")
    fire = make_scenario("fire", facility, 1).fires[0]
    seat = next(e.center for e in facility.equipment if e.id == fire.place)
    report = tmp_path / "fire.json"
    proc, _ = _launch("--headless", "--robots", "2", "--scenario", "fire", "--duration", "120", "--sync",
                      "--seed", "1", "--report", str(report))
    out, _ = proc.communicate(timeout=900)
    assert proc.returncode == 0, out
    alerts = json.loads(report.read_text())["alerts"]
    near = [a for a in alerts if a["hazard"] in ("fire", "smoke")
            and ((a["position"][0] - seat[0]) ** 2 + (a["position"][1] - seat[1]) ** 2) ** 0.5 < 3.0]
    assert near, f"no fire or smoke alert within 3 m of {fire.place} at {seat}: {alerts}"
    assert near[0]["time"] > fire.at
    assert near[0]["severity"] > 0 or (near[0]["hazard"], near[0]["stage"]) == ("fire", 1)  # incipient: heat, no flame


def _seed_fixed(report: dict) -> dict:
    """The report less the reasoners' own wall-clock timings, the one part a seed does not fix
    (and the truth log's path, which names the run)."""
    out = json.loads(json.dumps(report))
    out.pop("truth", None)
    for inc in out["incidents"]:
        for r in inc["responses"]:
            r.pop("reasoning_ms")
            for s in r["steps"]:
                s.pop("elapsed_ms")
    return out


@pytest.mark.slow
def test_a_fire_is_responded_to_and_the_same_seed_repeats_the_response(tmp_path: Path) -> None:
    reports = []
    for name in ("first", "second"):
        report, truth = tmp_path / f"{name}.json", tmp_path / f"{name}.truth.jsonl"
        proc, _ = _launch("--headless", "--robots", "3", "--scenario", "fire", "--duration", "60", "--sync",
                          "--seed", "1", "--report", str(report), "--truth", str(truth))
        out, _ = proc.communicate(timeout=900)
        assert proc.returncode == 0, out
        reports.append(json.loads(report.read_text()))
    first = reports[0]
    responses = [r for inc in first["incidents"] for r in inc["responses"]]
    fire = next(r for r in responses if r["id"] in {a["id"] for a in first["alerts"] if a["hazard"] in ("fire", "smoke")})
    tools = [s["tool"] for s in fire["steps"]]
    assert tools[0] == "perception_fire_smoke" and "actuation_power_isolation" in tools  # power first, then watch
    alerted = next(a["time"] for a in first["alerts"] if a["id"] == fire["id"])
    assert fire["reasoners"] == ["planner"] and fire["started"] == pytest.approx(alerted + 0.05)  # the next tick
    cut = [b for b in first["bms"] if b["kind"] == "circuit" and b["value"] is False]
    assert cut and cut[0]["time"] >= fire["started"]
    events = [json.loads(line) for line in (tmp_path / "first.truth.jsonl").read_text().splitlines()]
    assert any(e["event"] == "isolated" and e["circuit"] == "circuit_conveyor" for e in events)  # it hit the fire
    assert first["messages"]["robot.trace"] >= len(fire["steps"])
    assert _seed_fixed(reports[1]) == _seed_fixed(first)
