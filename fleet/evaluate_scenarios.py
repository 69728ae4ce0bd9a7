"""Scenario trials, the paper's Experiments: `python -m fleet.evaluate scenarios --seeds A-B --out DIR`.

Each trial is one seeded `simulate_fleet.py --sync` run of a scenario with one reasoner, started
as its own process tree with its own Zenoh router and site (`--jobs` of them at a time). Its
run report (what the fleet did, from the wire) is scored against the simulator's ground-truth
log (what happened, `fleet/truth.py`) by `fleet.scenario_scoring`: success, partial or failure,
and the response time split into detection, reasoning, alert transmission, navigation and
intervention (docs/EVALUATION.md defines every rule). The results go to DIR/results.json and
DIR/results.md (the paper's tables), with plots in DIR/outcomes.png and DIR/response_times.png;
each trial keeps its report, truth and log in DIR/trials/{scenario}-{reasoner}-{seed}/.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from fleet.dataset import format_seeds, parse_seeds
from fleet.scenario_scoring import (
    CHALLENGE_RANGE_M,
    DETECT_LIMIT_S,
    OUTCOMES,
    PHASES,
    POSITION_TOLERANCE_M,
    SCENARIO_NAMES,
    TOO_LATE_S,
    TRACK_GAP_S,
    Trial,
    TrialScore,
    score_files,
)

REASONERS = ("planner", "rule", "llm")
"""simulate_fleet.REASONERS (not imported: the launcher is no module of the package; a test keeps them equal)."""
SIMULATE_FLEET = Path(__file__).resolve().parents[1] / "simulate_fleet.py"

DURATION_S = {"fire": 180.0, "thermal": 420.0, "intruder": 120.0}
"""Simulated seconds per trial: the hazard (fire 1-5 s in, valve 150-210 s, intruder 2-10 s) and
room for the whole protocol (suppression puts a fire out in ~1 min; a reset valve needs ~1.5 min
to be back in the band)."""
TRIAL_TIMEOUT_S = 1800.0
GOAL_SUCCESS = 0.97
GOAL_REASONING_P95_MS = 50.0
GOAL_WALL_S = 900.0
"""The issue's goals: success in every scenario, reasoning per decision, 20 trials x 3 scenarios."""

PAPER_OUTCOMES = {"fire": (0.92, 0.06, 0.02), "thermal": (0.88, 0.08, 0.04), "intruder": (0.88, 0.10, 0.02),
                  "overall": (0.893, 0.080, 0.027)}
"""The paper's Table: scenario success rate (success, partial, failure), N = 20 per scenario."""
PAPER_PHASES = {"fire": (0.13, 0.85, 0.42, 8.50, 2.50), "thermal": (0.08, 1.23, 0.38, 6.20, 3.40),
                "intruder": (0.15, 0.72, 0.35, 5.80, 1.80)}
"""The paper's response time breakdown (s), in PHASES order."""
PAPER_BASELINE = {"rule": (14.2, 0.76), "planner": (12.4, 0.89)}
"""The paper's comparison with baseline systems: (response s, success) of Rule-Based and ASF."""


# ---------------------------------------------------------------- running


@dataclass(frozen=True)
class RunSettings:
    """How every trial runs.

    Attributes:
        robots: robots per trial.
        duration: simulated seconds per trial; None: DURATION_S of its scenario.
        timeout_s: wall seconds after which a trial is stopped (and scores a failure).
        actuator_fault_rate: probability that each actuator a trial's hazard calls for fails.
        extra: further simulate_fleet.py flags, e.g. ["--no-cameras"].
    """

    robots: int = 3
    duration: float | None = None
    timeout_s: float = TRIAL_TIMEOUT_S
    actuator_fault_rate: float = 0.0
    extra: tuple[str, ...] = ()

    def duration_of(self, scenario: str) -> float:
        return self.duration if self.duration is not None else DURATION_S[scenario]


def trial_command(trial: Trial, folder: Path, settings: RunSettings) -> list[str]:
    """The simulate_fleet.py command line of one trial, writing into `folder`."""
    return [sys.executable, str(SIMULATE_FLEET), "--headless", "--sync", "--scenario", trial.scenario,
            "--seed", str(trial.seed), "--reasoner", trial.reasoner, "--robots", str(settings.robots),
            "--duration", str(settings.duration_of(trial.scenario)), "--site", f"eval_{trial.name}",
            "--report", str(folder / "report.json"), "--truth", str(folder / "truth.jsonl"),
            "--actuator-fault-rate", str(settings.actuator_fault_rate), *settings.extra]


def run_trial(trial: Trial, out: Path, settings: RunSettings, running: set[subprocess.Popen] | None = None
              ) -> TrialScore:
    """Run one trial as its own process tree (its own router on a free port, its own site) and score it.

    `running` holds the trial's process while it runs, for whoever must stop every trial at once.
    """
    running = set() if running is None else running
    folder = out / "trials" / trial.name
    folder.mkdir(parents=True, exist_ok=True)
    for stale in ("report.json", "truth.jsonl"):
        (folder / stale).unlink(missing_ok=True)
    started = time.monotonic()
    with (folder / "log.txt").open("w", encoding="utf-8") as log:
        # A session of its own: the whole tree stops with one killpg, and a Ctrl-C reaches us only.
        proc = subprocess.Popen(trial_command(trial, folder, settings), stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
        running.add(proc)
        try:
            proc.wait(settings.timeout_s)
            timed_out = False
        except subprocess.TimeoutExpired:
            _stop_groups([proc])
            timed_out = True
        finally:
            running.discard(proc)
    score = score_files(trial, folder / "report.json", folder / "truth.jsonl")
    if timed_out or (proc.returncode != 0 and not any(r.startswith("crashed") for r in score.reasons)):
        score.outcome = "failure"
        score.reasons.insert(0, f"timed out ({settings.timeout_s:g} s wall)" if timed_out else
                             f"simulate_fleet.py failed (exit {proc.returncode}, see {folder / 'log.txt'})")
    score.wall_s = round(time.monotonic() - started, 1)
    return score


def _stop_groups(procs: Sequence[subprocess.Popen], grace_s: float = 10.0) -> None:
    """SIGTERM the trials' process groups at once (simulate_fleet writes its report), SIGKILL
    whoever is left after the grace."""
    for proc in procs:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGTERM)
    deadline = time.monotonic() + grace_s
    for proc in procs:
        try:
            proc.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def run_trials(trials: Sequence[Trial], out: Path, settings: RunSettings, jobs: int) -> list[TrialScore]:
    """Run the trials, `jobs` at a time, with a progress bar; scores in the trials' order.

    An interrupt (Ctrl-C, or SIGTERM turned into one by `main`) stops every running trial first.
    """
    scores: dict[Trial, TrialScore] = {}
    running: set[subprocess.Popen] = set()
    with ThreadPoolExecutor(max_workers=jobs) as pool, tqdm(total=len(trials), unit="trial") as bar:
        futures = {pool.submit(run_trial, t, out, settings, running): t for t in trials}
        try:
            for future in as_completed(futures):
                trial = futures[future]
                scores[trial] = future.result()
                bar.set_postfix_str(f"{trial.name}: {scores[trial].outcome}")
                bar.update()
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            _stop_groups(list(running))
            raise
    return [scores[t] for t in trials]


# ---------------------------------------------------------------- tables


def _mean(values: list[float]) -> float | None:
    return round(float(np.mean(values)), 3) if values else None


def summarize(scores: Sequence[TrialScore]) -> dict[str, Any]:
    """Outcome counts and rates, mean phases, reasoning percentiles, per reasoner and scenario."""
    out: dict[str, Any] = {}
    for reasoner in sorted({s.reasoner for s in scores}, key=REASONERS.index):
        mine = [s for s in scores if s.reasoner == reasoner]
        per: dict[str, Any] = {}
        for scenario in [n for n in SCENARIO_NAMES if any(s.scenario == n for s in mine)] + ["overall"]:
            group = [s for s in mine if scenario in ("overall", s.scenario)]
            counts = Counter(s.outcome for s in group)
            responded = [s for s in group if s.outcome != "failure"]
            per[scenario] = {
                "trials": len(group), **{o: counts[o] for o in OUTCOMES},
                **{f"{o}_rate": round(counts[o] / len(group), 4) for o in OUTCOMES},
                "phases_s": {p: _mean([getattr(s, p) for s in responded if getattr(s, p) is not None])
                             for p in PHASES},
                "total_s": _mean([s.total for s in responded if s.total is not None]),
                "false_alerts": sum(s.false_alerts for s in group),
                "reasons": dict(Counter(r.split(" (")[0] for s in group for r in s.reasons).most_common()),
            }
        decisions = [d for s in mine for d in s.decisions_ms]
        out[reasoner] = {"scenarios": per, "decisions": len(decisions),
                         "reasoning_ms_p50": round(float(np.percentile(decisions, 50)), 3) if decisions else None,
                         "reasoning_ms_p95": round(float(np.percentile(decisions, 95)), 3) if decisions else None}
    return out


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.0f} %"


def _sec(x: float | None, unit: str = "") -> str:
    return "-" if x is None else f"{x:.2f}{unit}"


def _outcome_rows(summary: dict[str, Any]) -> list[str]:
    rows = ["| Scenario | Reasoner | N | Success | Partial | Failure | False alerts | Paper S / P / F |",
            "|---|---|---|---|---|---|---|---|"]
    for reasoner, r in summary.items():
        for scenario, s in r["scenarios"].items():
            paper = PAPER_OUTCOMES[scenario]
            rows.append(f"| {scenario} | {reasoner} | {s['trials']} | {_pct(s['success_rate'])} | "
                        f"{_pct(s['partial_rate'])} | {_pct(s['failure_rate'])} | {s['false_alerts']} | "
                        + " / ".join(map(_pct, paper)) + " |")
    return rows


def _phase_rows(r: dict[str, Any]) -> list[str]:
    names = [n for n in r["scenarios"] if n != "overall"]
    rows = ["| Phase | " + " | ".join(f"{n} | {n} (paper)" for n in names) + " |",
            "|---|" + "---|---|" * len(names)]
    for i, phase in enumerate(PHASES):
        rows.append(f"| {phase} | " + " | ".join(f"{_sec(r['scenarios'][n]['phases_s'][phase])} | "
                                                 f"{PAPER_PHASES[n][i]:.2f}" for n in names) + " |")
    rows.append("| **total** | " + " | ".join(f"{_sec(r['scenarios'][n]['total_s'])} | {sum(PAPER_PHASES[n]):.2f}"
                                              for n in names) + " |")
    return rows


def markdown(results: dict[str, Any]) -> str:
    """The paper's three tables (success rate, response time breakdown, baseline comparison) and the goals."""
    summary = results["summary"]
    lines = ["### Scenario success rate", "", *_outcome_rows(summary), ""]
    for reasoner, r in summary.items():
        lines += [f"### Response time breakdown (s), `{reasoner}`", "",
                  "Means over the successes and partials in which the phase happened.", "",
                  *_phase_rows(r), "",
                  f"Reasoning per decision: {r['decisions']} decisions, median {_sec(r['reasoning_ms_p50'], ' ms')}, "
                  f"p95 {_sec(r['reasoning_ms_p95'], ' ms')} (goal < {GOAL_REASONING_P95_MS:g} ms).", ""]
        reasons = r["scenarios"]["overall"]["reasons"]
        if reasons:
            lines += ["Why trials fell short: " + "; ".join(f"{k} ({v})" for k, v in reasons.items()) + ".", ""]
    lines += ["### Comparison with the baseline", "",
              "| System | Response (s) | Success | Paper response / success |", "|---|---|---|---|"]
    for reasoner, r in summary.items():
        paper = PAPER_BASELINE.get(reasoner)
        overall = r["scenarios"]["overall"]
        lines.append(f"| {reasoner} | {_sec(overall['total_s'])} | {_pct(overall['success_rate'])} | "
                     + (f"{paper[0]:.1f} / {_pct(paper[1])}" if paper else "-") + " |")
    lines += ["", f"Seeds {format_seeds(results['seeds'])}, {results['robots']} robots per trial, "
                  f"{len(results['trials'])} trials in {results['wall_s']:.0f} s wall, {results['jobs']} at a time."]
    return "\n".join(lines) + "\n"


def plot(results: dict[str, Any], out: Path) -> None:
    """DIR/outcomes.png (stacked outcome rates) and DIR/response_times.png (stacked mean phases)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    bars = [(f"{sc}\n{reasoner}", s) for reasoner, r in results["summary"].items()
            for sc, s in r["scenarios"].items() if sc != "overall"]
    colours = {"success": "#2e7d32", "partial": "#f9a825", "failure": "#c62828"}
    fig, ax = plt.subplots(figsize=(max(4.0, 1.1 * len(bars)), 3.8))
    bottom = np.zeros(len(bars))
    for o in OUTCOMES:
        rates = np.array([s[f"{o}_rate"] for _, s in bars]) * 100
        ax.bar([b for b, _ in bars], rates, bottom=bottom, color=colours[o], label=o)
        bottom += rates
    ax.set_ylabel("% of trials")
    ax.set_ylim(0, 100)
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title("Scenario outcomes")
    fig.tight_layout()
    fig.savefig(out / "outcomes.png", dpi=120)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(max(4.0, 1.1 * len(bars)), 3.8))
    bottom = np.zeros(len(bars))
    for phase in PHASES:
        means = np.array([s["phases_s"][phase] or 0.0 for _, s in bars])
        ax.bar([b for b, _ in bars], means, bottom=bottom, label=phase)
        bottom += means
    ax.set_ylabel("seconds (mean)")
    ax.legend(fontsize=8)
    ax.set_title("Response time by phase")
    fig.tight_layout()
    fig.savefig(out / "response_times.png", dpi=120)
    plt.close(fig)


def evaluate(trials: Sequence[Trial], out: Path, settings: RunSettings, jobs: int,
             seeds: Sequence[int]) -> dict[str, Any]:
    """Run and score the trials; write DIR/results.json, DIR/results.md and the plots."""
    started = time.monotonic()
    scores = run_trials(trials, out, settings, jobs)
    results = {
        "seeds": list(seeds), "scenarios": sorted({t.scenario for t in trials}, key=SCENARIO_NAMES.index),
        "reasoners": sorted({t.reasoner for t in trials}, key=REASONERS.index), "robots": settings.robots,
        "durations_s": {sc: settings.duration_of(sc) for sc in SCENARIO_NAMES}, "jobs": jobs,
        "actuator_fault_rate": settings.actuator_fault_rate,
        "wall_s": round(time.monotonic() - started, 1),
        "limits": {"detect_s": DETECT_LIMIT_S, "too_late_s": TOO_LATE_S, "position_m": POSITION_TOLERANCE_M,
                   "challenge_range_m": CHALLENGE_RANGE_M, "track_gap_s": TRACK_GAP_S},
        "goals": {"success": GOAL_SUCCESS, "reasoning_ms_p95": GOAL_REASONING_P95_MS, "wall_s": GOAL_WALL_S},
        "summary": summarize(scores),
        "trials": [{**asdict(s), "total": s.total} for s in scores],
    }
    (out / "results.json").write_text(json.dumps(results, indent=1) + "\n", encoding="utf-8")
    (out / "results.md").write_text(markdown(results), encoding="utf-8")
    plot(results, out)
    return results


# ---------------------------------------------------------------- command line


def add_parser(sub: argparse._SubParsersAction) -> None:
    """The `scenarios` sub-command of `python -m fleet.evaluate`."""
    s = sub.add_parser("scenarios", help="seeded end-to-end trials: success, partial, failure and response times")
    s.add_argument("--scenario", default="all", help="fire, thermal, intruder, all, or a comma list (default all)")
    s.add_argument("--seeds", required=True, type=parse_seeds, help="trial seeds, A-B or A,B,C")
    s.add_argument("--trials", type=int, default=None, help="trials per scenario: the first N seeds (default all)")
    s.add_argument("--reasoner", default="planner",
                   help="planner, rule, llm or a comma list, e.g. planner,rule for the baseline comparison")
    s.add_argument("--out", required=True, type=Path, help="output directory")
    s.add_argument("--jobs", type=int, default=2, help="trials run at once (default 2)")
    s.add_argument("--robots", type=int, default=3, help="robots per trial (default 3)")
    s.add_argument("--duration", type=float, default=None,
                   help="simulated seconds per trial (default per scenario: " + ", ".join(
                       f"{k} {v:g}" for k, v in DURATION_S.items()) + ")")
    s.add_argument("--trial-timeout", type=float, default=TRIAL_TIMEOUT_S, help="wall seconds per trial at most")
    s.add_argument("--actuator-fault-rate", type=float, default=0.0, metavar="P",
                   help="probability that each actuator a hazard calls for fails (offline suppression, a valve "
                        "that ignores the BMS), for the planner's alternatives (default 0)")
    s.add_argument("--no-cameras", action="store_true", help="simulate without cameras (nothing will be detected)")


def _choices(text: str, allowed: tuple[str, ...], flag: str) -> list[str]:
    picked = list(allowed) if text == "all" and flag == "--scenario" else [x.strip() for x in text.split(",")]
    bad = [x for x in picked if x not in allowed]
    if bad or not picked or len(set(picked)) != len(picked):
        raise ValueError(f"{flag} {text!r}: choose from {', '.join(allowed)}" + (", or all" if flag == "--scenario"
                                                                                  else "") + ", each once")
    return picked


def main(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    """Run `scenarios` with parsed arguments; usage errors exit through `parser`."""
    try:
        scenarios = _choices(args.scenario, SCENARIO_NAMES, "--scenario")
        reasoners = _choices(args.reasoner, REASONERS, "--reasoner")
    except ValueError as exc:
        parser.error(str(exc))
    trials_per = len(args.seeds) if args.trials is None else args.trials
    if not 1 <= trials_per <= len(args.seeds):
        parser.error(f"--trials must be 1..{len(args.seeds)} (the seeds given)")
    if not 1 <= args.jobs <= 16:
        parser.error("--jobs must be 1..16")
    if not 1 <= args.robots <= 20:
        parser.error("--robots must be 1..20")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        parser.error("--duration must be > 0 simulated seconds")
    if not args.trial_timeout > 0:
        parser.error("--trial-timeout must be > 0")
    if not 0.0 <= args.actuator_fault_rate <= 1.0:
        parser.error("--actuator-fault-rate must be 0..1")
    seeds = args.seeds[:trials_per]
    trials = [Trial(sc, seed, r) for sc in scenarios for r in reasoners for seed in seeds]
    settings = RunSettings(robots=args.robots, duration=args.duration, timeout_s=args.trial_timeout,
                           actuator_fault_rate=args.actuator_fault_rate,
                           extra=("--no-cameras",) if args.no_cameras else ())
    args.out.mkdir(parents=True, exist_ok=True)
    signal.signal(signal.SIGTERM, signal.default_int_handler)  # stop the trials as Ctrl-C does
    try:
        results = evaluate(trials, args.out, settings, args.jobs, seeds)
    except KeyboardInterrupt:
        print("evaluate: interrupted; the running trials were stopped", file=sys.stderr)
        return 130
    print((args.out / "results.md").read_text(encoding="utf-8"))
    goals = []
    for reasoner, r in results["summary"].items():
        low = [n for n, s in r["scenarios"].items() if s["success_rate"] < GOAL_SUCCESS]
        goals.append(f"{reasoner}: success >= {GOAL_SUCCESS:.0%} "
                     + ("met" if not low else "missed for " + ", ".join(low)))
    print("; ".join(goals) + f"; {len(trials)} trials took {results['wall_s']:.0f} s wall.")
    return 0
