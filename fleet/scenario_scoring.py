"""Scoring a scenario trial: its run report (what the fleet did, from the wire) against the
simulator's ground-truth log (what happened, `fleet/truth.py`).

`score_trial` decides success, partial or failure and splits the response time into
detection, reasoning, alert transmission, navigation and intervention, by the rules of
docs/EVALUATION.md; the constants below are its thresholds.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fleet.truth import HazardTruth, Truth, TruthError, read_truth

SCENARIO_NAMES = ("fire", "thermal", "intruder")
OUTCOMES = ("success", "partial", "failure")
PHASES = ("detection", "reasoning", "transmission", "navigation", "intervention")

ALERT_HAZARDS = {"fire": ("fire", "smoke"), "thermal": ("thermal",), "intruder": ("intruder",)}
"""Alert hazards that report each kind of truth hazard (a fire shows as flame or as smoke)."""
DETECT_LIMIT_S = {"fire": 30.0, "thermal": 120.0, "intruder": 30.0}
"""An alert within this long after the hazard became detectable is on time."""
TOO_LATE_S = {"fire": 90.0, "thermal": 240.0, "intruder": 90.0}
"""... one later than this is too late to matter (a fire is fully developed by then; an intruder
has had minutes in the zone): a failure."""
POSITION_TOLERANCE_M = 3.0
"""An alert's position must be this close to the hazard's true position at the alert's time."""
CHALLENGE_RANGE_M = 8.0
"""A verbal challenge counts when the speaking robot is this close to the intruder."""
TRACK_GAP_S = 10.0
"""An intruder is kept tracked when its last sighting is this close to its leaving (or the trial's end)."""

class ReportError(ValueError):
    """A run report that lacks what scoring needs."""


@dataclass(frozen=True)
class Trial:
    """One seeded run of one scenario with one reasoner."""

    scenario: str
    seed: int
    reasoner: str

    @property
    def name(self) -> str:
        return f"{self.scenario}-{self.reasoner}-{self.seed}"


@dataclass
class TrialScore:
    """What one trial scored; times in seconds, None where the phase did not happen.

    Attributes:
        outcome: "success", "partial" or "failure".
        reasons: why it is not a success, one short phrase each.
        hazard: the truth hazard's id, None if the run had none.
        detection, reasoning, transmission, navigation, intervention: the response phases.
        decisions_ms: `elapsed_ms` of every trace step of the trial (all responses).
        false_alerts: alerts that match no hazard of the run.
        sim_time: simulated seconds the trial ran.
        wall_s: wall-clock seconds it took (0 when scored from files).
    """

    scenario: str
    seed: int
    reasoner: str
    outcome: str = "failure"
    reasons: list[str] = field(default_factory=list)
    hazard: str | None = None
    detection: float | None = None
    reasoning: float | None = None
    transmission: float | None = None
    navigation: float | None = None
    intervention: float | None = None
    decisions_ms: list[float] = field(default_factory=list)
    false_alerts: int = 0
    sim_time: float = 0.0
    wall_s: float = 0.0

    @property
    def total(self) -> float | None:
        """The phases that happened, summed (the paper's Total); None when none did."""
        parts = [getattr(self, p) for p in PHASES if getattr(self, p) is not None]
        return sum(parts) if parts else None


_NUM = (int, float)
_OPT_XY = (list, type(None))
REPORT_FIELDS: dict[str, dict[str, Any]] = {
    "report": {"schema": str, "sim_time": _NUM, "crashed": list, "alerts": list, "incidents": list},
    "alerts": {"id": str, "hazard": str, "time": _NUM, "position": list},
    "incidents": {"responses": list, "notifications": list, "sightings": list},
    "responses": {"id": str, "robot": str, "started": _NUM, "reasoning_ms": _NUM, "navigation_s": _NUM,
                  "steps": list, "speech": list},
    "steps": {"elapsed_ms": _NUM},
    "speech": {"time": _NUM, "position": _OPT_XY},
    "notifications": {"channel": str, "alert": str, "time": _NUM},
    "sightings": {"alert": str, "first": _NUM, "last": _NUM},
}
"""What scoring reads of a run report (docs/PROTOCOL.md): per level, its fields and their JSON types."""
_CHILDREN = {"report": ("alerts", "incidents"), "incidents": ("responses", "notifications", "sightings"),
             "responses": ("steps", "speech")}


def _check(obj: Any, level: str, where: str) -> None:
    """Raise ReportError unless `obj` has the fields scoring reads at `level`, all the way down."""
    for name, kind in REPORT_FIELDS[level].items():
        value = obj.get(name) if isinstance(obj, dict) else None
        if (not isinstance(obj, dict) or name not in obj or not isinstance(value, kind)
                or (kind is _NUM and isinstance(value, bool))):
            raise ReportError(f"{where}: missing or malformed {name!r}")
        if name == "position" and value is not None and (
                len(value) != 2 or not all(isinstance(v, _NUM) and math.isfinite(v) for v in value)):
            raise ReportError(f"{where}.position must be [x, y]")
    for child in _CHILDREN.get(level, ()):
        for i, item in enumerate(obj[child]):
            _check(item, child, f"{where}.{child}[{i}]")


def _matches(alert: dict, hazard: HazardTruth) -> bool:
    """The alert names this hazard: its kind, after it appeared, where it was at the time."""
    if alert["hazard"] not in ALERT_HAZARDS[hazard.hazard] or alert["time"] < hazard.injected:
        return False
    return math.dist(alert["position"], hazard.position_at(alert["time"])) <= POSITION_TOLERANCE_M


def _responses(report: dict, alert_ids: set[str]) -> list[dict]:
    """The responses opened by these alerts, earliest first."""
    found = [r for inc in report["incidents"] for r in inc["responses"] if r["id"] in alert_ids]
    return sorted(found, key=lambda r: (r["started"], r["robot"]))


def score_trial(trial: Trial, report: dict, truth: Truth) -> TrialScore:
    """Score one trial's run report against its ground truth (docs/EVALUATION.md).

    ReportError if the report lacks what scoring needs.
    """
    _check(report, "report", "report")
    score = TrialScore(trial.scenario, trial.seed, trial.reasoner, sim_time=float(report["sim_time"]))
    alerts = report["alerts"]
    hazards = truth.hazards()
    score.false_alerts = sum(not any(_matches(a, h) for h in hazards) for a in alerts)
    score.decisions_ms = [float(s["elapsed_ms"]) for inc in report["incidents"] for r in inc["responses"]
                          for s in r["steps"]]
    crashed = report["crashed"]
    if crashed:
        score.reasons.append(f"crashed ({', '.join(map(str, crashed))})")
        return score
    ours = [h for h in hazards if h.hazard == trial.scenario]
    if not ours:
        score.reasons.append(f"no {trial.scenario} hazard in the truth log (trial too short?)")
        return score
    hazard = ours[0]
    score.hazard = hazard.id
    correct = sorted((a for a in alerts if _matches(a, hazard)), key=lambda a: (a["time"], a["id"]))
    if not correct:
        score.reasons.append(_miss_reason(alerts, hazard))
        return score
    first = correct[0]
    detectable = hazard.detectable if hazard.detectable is not None else hazard.injected
    score.detection = max(0.0, first["time"] - detectable)
    if score.detection > TOO_LATE_S[trial.scenario]:
        score.reasons.append(f"alerted too late ({score.detection:.1f} s after it was detectable)")
        return score
    if score.detection > DETECT_LIMIT_S[trial.scenario]:
        score.reasons.append(f"late alert ({score.detection:.1f} s > {DETECT_LIMIT_S[trial.scenario]:g} s)")
    if isinstance(first.get("received"), _NUM):
        score.transmission = max(0.0, first["received"] - first["time"])
    ids = {a["id"] for a in correct}
    responses = _responses(report, ids)
    if responses:
        score.reasoning = float(responses[0]["reasoning_ms"]) / 1000.0
        score.navigation = float(responses[0]["navigation_s"])
    case = _Case(hazard, truth, report, ids, responses, truth.end if truth.end is not None else score.sim_time)
    outcome = {"fire": _fire_outcome, "thermal": _thermal_outcome, "intruder": _intruder_outcome}[trial.scenario]
    actuated, done, missing = outcome(case)
    if actuated is not None and done is not None:
        score.intervention = max(0.0, done - actuated)
    score.reasons += missing
    score.outcome = "partial" if score.reasons else "success"
    return score


@dataclass(frozen=True)
class _Case:
    """What an outcome rule looks at: the hazard, the run, the correct alerts and their responses."""

    hazard: HazardTruth
    truth: Truth
    report: dict
    alert_ids: set[str]
    responses: list[dict]
    end: float

    def notified(self, channel: str) -> list[float]:
        """Times of the notifications on `channel` about the correct alerts."""
        return [n["time"] for inc in self.report["incidents"] for n in inc["notifications"]
                if n["channel"] == channel and n["alert"] in self.alert_ids]


Outcome = tuple[float | None, float | None, list[str]]
"""An outcome rule's answer: first actuation, outcome reached (None if not), what was missing."""


def _miss_reason(alerts: list[dict], hazard: HazardTruth) -> str:
    after = [a for a in alerts if a["time"] >= hazard.injected]
    near = [a for a in after if math.dist(a["position"], hazard.position_at(a["time"])) <= POSITION_TOLERANCE_M]
    if near:
        return f"alerted wrongly ({near[0]['hazard']} at the {hazard.hazard}'s place)"
    same = [a for a in after if a["hazard"] in ALERT_HAZARDS[hazard.hazard]]
    if same:
        off = min(math.dist(a["position"], hazard.position_at(a["time"])) for a in same)
        return f"alerted wrongly ({hazard.hazard} alert {off:.1f} m off)"
    return "missed (no alert)"


def _fire_outcome(case: _Case) -> Outcome:
    hazard = case.hazard
    hits = [t for t in (hazard.time_of("suppressed"), hazard.time_of("isolated")) if t is not None]
    actuated = min(hits) if hits else None
    out = hazard.time_of("fire_out")
    missing = []
    if out is None:
        missing.append("fire not out by the end of the trial")
    elif actuated is None or actuated > out:
        missing.append("fire burned out without suppression or isolation")
    inside = next((e.fields["robots_in_zone"] for e in hazard.events if e.event == "suppressed"
                   and e.fields["robots_in_zone"]), None)
    if inside:
        missing.append(f"unsafe ({', '.join(inside)} inside the discharge zone)")
    return actuated, out, missing


def _thermal_outcome(case: _Case) -> Outcome:
    reset, normal = case.hazard.time_of("valve_reset"), case.hazard.time_of("valve_normal")
    missing = []
    if case.truth.failed(case.hazard.id):  # a valve that ignores the BMS: maintenance must come
        called = min(case.notified("maintenance"), default=None)
        return called, called, [] if called is not None else ["valve not responding and maintenance not called"]
    if reset is None:
        missing.append("valve not reset")
    elif normal is None:
        missing.append("temperature not back in the warning band by the end of the trial")
    return reset, normal, missing


def _intruder_outcome(case: _Case) -> Outcome:
    hazard = case.hazard
    security = case.notified("security")
    sightings = [s for inc in case.report["incidents"] for s in inc["sightings"] if s["alert"] in case.alert_ids]
    challenges = [s["time"] for r in case.responses for s in r["speech"]
                  if s["position"] and math.dist(s["position"], hazard.position_at(s["time"])) <= CHALLENGE_RANGE_M]
    steps = {"security not notified": min(security, default=None),
             "no perimeter requested": min((s["first"] for s in sightings), default=None),
             f"no challenge spoken within {CHALLENGE_RANGE_M:g} m": min(challenges, default=None)}
    missing = [what for what, t in steps.items() if t is None]
    until = _restricted_until(hazard, case.end)
    last = max((s["last"] for s in sightings), default=until)
    if last < until - TRACK_GAP_S:
        missing.append(f"lost track ({until - last:.0f} s before the intruder left or the trial ended)")
    times = [t for t in steps.values() if t is not None]
    return (min(times) if times else None), (max(times) if len(times) == len(steps) else None), missing


def _restricted_until(hazard: HazardTruth, end: float) -> float:
    """When the intruder was last in a restricted zone: the trial's end if it still was then."""
    inside: set[str] = set()
    left_at = None
    for e in hazard.events:
        if e.event in ("zone_entered", "zone_left") and e.fields["restricted"]:
            (inside.add if e.event == "zone_entered" else inside.discard)(e.fields["zone"])
            left_at = None if inside else e.t
    return min(end, left_at) if left_at is not None else end


def score_files(trial: Trial, report_path: Path, truth_path: Path) -> TrialScore:
    """Score a trial from its files; a missing or malformed file scores a failure saying so."""
    try:
        report = json.loads(report_path.read_text(encoding="utf-8"))
        return score_trial(trial, report, read_truth(truth_path))
    except (OSError, json.JSONDecodeError, TruthError, ReportError) as exc:
        return TrialScore(trial.scenario, trial.seed, trial.reasoner, reasons=[f"unscorable ({exc})"])


