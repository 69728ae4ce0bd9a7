"""The scenario harness: its tables and plots, its command line, and one real --sync trial of
the whole fleet (the scoring rules are tested in test_scenario_scoring.py)."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

import simulate_fleet
from fleet import evaluate
from fleet import evaluate_scenarios as ev
from fleet.truth import parse_truth
from robot_agent.agent import REASONERS as AGENT_REASONERS
from tests.support.procs import REPO

# ---------------------------------------------------------------- tables and command line


def _scores() -> list[ev.TrialScore]:
    good = dict(detection=2.0, reasoning=0.01, transmission=0.05, navigation=8.0, intervention=40.0)
    return [ev.TrialScore("fire", 0, "planner", "success", decisions_ms=[1.0, 2.0], **good),
            ev.TrialScore("fire", 1, "planner", "partial", reasons=["late alert (40.0 s > 30 s)"],
                          **{**good, "detection": 40.0}),
            ev.TrialScore("fire", 0, "rule", "failure", reasons=["missed (no alert)"]),
            ev.TrialScore("fire", 1, "rule", "success", decisions_ms=[0.1], **good)]


def test_summary_tables_and_plots(tmp_path: Path) -> None:
    summary = ev.summarize(_scores())
    fire = summary["planner"]["scenarios"]["fire"]
    assert (fire["trials"], fire["success"], fire["partial"], fire["failure"]) == (2, 1, 1, 0)
    assert fire["success_rate"] == 0.5 and fire["phases_s"]["detection"] == 21.0
    assert fire["reasons"] == {"late alert": 1}
    assert summary["rule"]["scenarios"]["overall"]["failure_rate"] == 0.5
    assert summary["planner"]["reasoning_ms_p95"] == pytest.approx(1.95)
    results = {"summary": summary, "seeds": [0, 1], "robots": 3, "trials": [{}] * 4, "wall_s": 12.0, "jobs": 2}
    md = ev.markdown(results)
    assert "| fire | planner | 2 | 50 % | 50 % | 0 % | 0 | 92 % / 6 % / 2 % |" in md
    assert "| overall | rule | 2 | 50 % | 0 % | 50 % | 0 | 89 % / 8 % / 3 % |" in md
    assert "| detection | 21.00 | 0.13 |" in md
    assert "| planner | " in md and "| rule | " in md and "12.4 / 89 %" in md and "14.2 / 76 %" in md
    ev.plot(results, tmp_path)
    assert (tmp_path / "outcomes.png").stat().st_size > 1000 and (tmp_path / "response_times.png").exists()


@pytest.mark.parametrize(("argv", "message"), [
    (["--scenario", "flood"], "--scenario 'flood'"),
    (["--reasoner", "planner,oracle"], "--reasoner 'planner,oracle'"),
    (["--trials", "5"], "--trials must be 1..2"),
    (["--jobs", "0"], "--jobs must be"),
    (["--duration", "-1"], "--duration must be > 0"),
    (["--actuator-fault-rate", "1.5"], "--actuator-fault-rate must be 0..1"),
])
def test_bad_flags_are_refused(argv: list[str], message: str, tmp_path: Path,
                               capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        evaluate.main(["scenarios", "--seeds", "0-1", "--out", str(tmp_path), *argv])
    assert exit_.value.code == 2 and message in capsys.readouterr().err


def test_reasoners_agree_with_the_launcher_and_the_agent() -> None:
    assert ev.REASONERS == simulate_fleet.REASONERS == AGENT_REASONERS


def test_trial_command_isolates_each_trial(tmp_path: Path) -> None:
    settings = ev.RunSettings(robots=2, actuator_fault_rate=0.2)
    cmd = ev.trial_command(ev.Trial("thermal", 7, "rule"), tmp_path, settings)
    assert cmd[:2] == [sys.executable, str(REPO / "simulate_fleet.py")]
    flags = dict(zip(cmd, cmd[1:]))
    assert "--sync" in cmd and "--headless" in cmd and "--listen" not in cmd  # a free port per trial
    assert flags["--site"] == "eval_thermal-rule-7" and flags["--duration"] == "420.0"
    assert flags["--truth"] == str(tmp_path / "truth.jsonl") and flags["--reasoner"] == "rule"
    assert flags["--actuator-fault-rate"] == "0.2" and flags["--robots"] == "2"


def test_a_hung_trial_is_stopped_with_its_children_and_fails(tmp_path: Path,
                                                              monkeypatch: pytest.MonkeyPatch) -> None:
    hang = tmp_path / "hang.py"  # stands in for a launcher whose run never ends; its child neither
    hang.write_text("import subprocess, sys, time\n"
                    "child = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(120)'])\n"
                    "print(child.pid, flush=True)\n"
                    "time.sleep(120)\n")
    monkeypatch.setattr(ev, "SIMULATE_FLEET", hang)
    score = ev.run_trial(ev.Trial("fire", 0, "planner"), tmp_path, ev.RunSettings(timeout_s=3.0))
    assert score.outcome == "failure" and score.reasons[0] == "timed out (3 s wall)"
    assert any(r.startswith("unscorable") for r in score.reasons)  # it left no report
    child = int((tmp_path / "trials" / "fire-planner-0" / "log.txt").read_text().split()[0])
    time.sleep(0.2)
    assert not Path(f"/proc/{child}").exists() or "Z" in Path(f"/proc/{child}/stat").read_text().split()[2]


# ---------------------------------------------------------------- the real fleet


@pytest.mark.slow
def test_one_real_sync_trial_end_to_end(tmp_path: Path) -> None:
    out = tmp_path / "eval"
    done = subprocess.run([sys.executable, "-m", "fleet.evaluate", "scenarios", "--scenario", "intruder",
                           "--seeds", "1", "--robots", "2", "--duration", "25", "--jobs", "1", "--out", str(out)],
                          cwd=REPO, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    results = json.loads((out / "results.json").read_text())
    (trial,) = results["trials"]
    assert trial["scenario"] == "intruder" and trial["seed"] == 1 and trial["hazard"] == "intruder_0"
    broken = ("unscorable", "crashed", "simulate_fleet.py failed", "timed out")
    assert not any(r.startswith(broken) for r in trial["reasons"])
    assert trial["outcome"] in ev.OUTCOMES and trial["sim_time"] == 25.0
    report = json.loads((out / "trials" / "intruder-planner-1" / "report.json").read_text())
    assert report["finished"] and report["reasoner"] == "planner" and report["crashed"] == []
    truth = parse_truth((out / "trials" / "intruder-planner-1" / "truth.jsonl").read_text())
    assert truth.end == 25.0 and [h.hazard for h in truth.hazards()] == ["intruder"]
    md = (out / "results.md").read_text()
    assert "### Scenario success rate" in md and "### Response time breakdown" in md
    assert "| intruder | planner | 1 |" in md
    assert (out / "outcomes.png").exists() and (out / "response_times.png").exists()
