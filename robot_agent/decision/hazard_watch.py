"""Which sightings become alerts: the rule-based baseline of the decision layer (L4).

Sightings of each frame feed world-frame tracks (`understanding.tracks`); a hazard is alerted
once its track is confirmed (three hits in five frames: one noisy frame alerts nobody):

* fire: with its severity S_fire and the four-stage model's stage; alerted again when the
  stage rises (growth to fully developed is news to an operator). A fire the thermal camera
  placed is heat to the model: incipient while its flame is too small to count as seen;
* smoke with no fire track within `SMOKE_FIRE_RADIUS_M`: smoke from a fire out of sight;
* a person the personnel database does not know, or knows but the zone's access rule
  excludes at this hour (`perception.access`: restricted zone, time not allowed, not
  authorised), as an intruder. Who a person is, is the track's vote: every frame that
  identified them (near enough, whole in view) votes for a personnel id or for "unknown",
  and the decision waits for `MIN_ID_VOTES` votes; one bad crop names nobody.

An alerted hazard is not alerted again while it stays within `realert_radius_m` of where it
was alerted, for `realert_s` seconds, so a robot passing the same fire on every round sends
one alert, not one per round. The paper's ReAct loop replaces these rules in another layer.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

from robot_agent.memory.personnel import Match
from robot_agent.perception.access import check_access
from robot_agent.perception.pipeline import Sighting
from robot_agent.understanding.fire_stage import FireStage, FireStageEstimator
from robot_agent.understanding.tracks import MultiTracker, Observation, Track
from shared.facility import Facility

SMOKE_FIRE_RADIUS_M = 3.0
MIN_ID_VOTES = 3
SECONDS_PER_HOUR = 3600.0


@dataclass(frozen=True)
class HazardAlert:
    """What to raise: `AlertSender.raise_alert`'s arguments."""

    hazard: str
    position: tuple[float, float, float]
    severity: float
    stage: int
    summary: str
    track_id: str


@dataclass
class _Alerted:
    hazard: str
    xy: tuple[float, float]
    t: float
    stage: int


@dataclass
class HazardWatch:
    """One robot's tracks of what it saw, and the alerts they call for.

    Attributes:
        facility: zones and their access rules.
        robot_id: the tracks' source.
        utc_offset_h: the plant's local time minus fleet time (UTC), hours, for access hours.
        realert_radius_m, realert_s: see the module's docstring.
    """

    facility: Facility
    robot_id: str
    utc_offset_h: float = 0.0
    realert_radius_m: float = 2.5
    realert_s: float = 600.0
    tracker: MultiTracker = field(init=False)
    fire_stages: dict[str, FireStage] = field(init=False, default_factory=dict)
    """Fire track id -> its latest four-stage estimate (live tracks only)."""
    _stages: dict[str, FireStageEstimator] = field(init=False, default_factory=dict)
    _alerted: list[_Alerted] = field(init=False, default_factory=list)
    _votes: dict[str, Counter] = field(init=False, default_factory=dict)
    """Person track id -> (person_id or None, role, authorized) -> frames that said so."""
    _similarity: dict[str, dict[tuple, float]] = field(init=False, default_factory=dict)
    """Person track id -> identity -> the best similarity a frame voting for it gave."""

    def __post_init__(self) -> None:
        self.tracker = MultiTracker(self.robot_id)

    def hour(self, stamp: float) -> float:
        """Local hour of day (0..24) of a fleet time (Unix seconds; 0 under --sync)."""
        return (stamp / SECONDS_PER_HOUR + self.utc_offset_h) % 24.0

    def observe(self, now: float, sightings: list[Sighting]) -> list[HazardAlert]:
        """Fold in one frame's sightings (pass every frame looked at, empty ones too)."""
        observations = [Observation(s.kind, (s.world[0], s.world[1]), attributes=_attributes(s))
                        for s in sightings if s.world is not None]
        tracks = self.tracker.update(now, observations)
        fires = [t for t in tracks if t.kind == "fire"]
        smoke = {t.track_id: t for t in tracks if t.kind == "smoke"}
        alerts = []
        for t in fires:
            near = [s for s in smoke.values() if _dist(s.position, t.position) <= SMOKE_FIRE_RADIUS_M]
            s_smoke = max((float(s.attributes.get("severity", 0.0)) for s in near), default=0.0)
            stage = self._stages.setdefault(t.track_id, FireStageEstimator()).observe(
                now, min(float(t.attributes.get("severity", 0.0)), 1.0), min(s_smoke, 1.0),
                heat=bool(t.attributes.get("heat", False)))
            self.fire_stages[t.track_id] = stage
            alerts += self._maybe("fire", t, now, stage.number, _fire_summary(t, stage))
        for t in smoke.values():
            if all(_dist(f.position, t.position) > SMOKE_FIRE_RADIUS_M for f in fires):
                alerts += self._maybe("smoke", t, now, 0,
                                      f"{t.attributes.get('density', '')} smoke, no flame in sight".strip())
        for t in self.tracker.tracks(include_tentative=True):
            if t.kind == "person" and t.last_seen == now and "similarity" in t.attributes:
                a = t.attributes
                who = (a["person_id"], a["role"], a["authorized"])
                self._votes.setdefault(t.track_id, Counter())[who] += 1
                best = self._similarity.setdefault(t.track_id, {})
                best[who] = max(best.get(who, 0.0), float(a["similarity"]))
        for t in tracks:
            votes = self._votes.get(t.track_id)
            # Where the person was seen, not where the filter coasts them: a track that went
            # unseen walks on through walls (in trials, out of the lab into the chemical storage).
            if t.kind != "person" or t.last_seen != now or votes is None or sum(votes.values()) < MIN_ID_VOTES:
                continue
            (person_id, role, authorized), _ = votes.most_common(1)[0]
            decision = check_access(self.facility, t.position, self.hour(now), Match(person_id, 0.0, role, authorized))
            if decision.alert:
                alerts += self._maybe("intruder", t, now, 0, f"{decision.reason} ({decision.zone})")
        live = {t.track_id for t in self.tracker.tracks(include_tentative=True)}
        self._stages = {k: v for k, v in self._stages.items() if k in live}
        self.fire_stages = {k: v for k, v in self.fire_stages.items() if k in live}
        self._votes = {k: v for k, v in self._votes.items() if k in live}
        self._similarity = {k: v for k, v in self._similarity.items() if k in live}
        return alerts

    def identities(self) -> dict[str, tuple[Match, int]]:
        """Person track id -> (who the track's frames voted they are, their votes), for the tracks
        with MIN_ID_VOTES votes or more (the ones an access decision rests on); the match's
        similarity is the best a frame voting for it gave."""
        out = {}
        for track_id, votes in self._votes.items():
            (person_id, role, authorized), n = votes.most_common(1)[0]
            if sum(votes.values()) >= MIN_ID_VOTES:
                similarity = self._similarity[track_id][(person_id, role, authorized)]
                out[track_id] = (Match(person_id, similarity, role, authorized), n)
        return out

    def _maybe(self, hazard: str, track: Track, now: float, stage: int, summary: str) -> list[HazardAlert]:
        self._alerted = [a for a in self._alerted if now - a.t <= self.realert_s]
        for a in self._alerted:
            if a.hazard == hazard and _dist(a.xy, track.position) <= self.realert_radius_m:
                if stage <= a.stage:
                    return []
                a.stage = stage  # the fire grew: tell the operator, keep one record
                break
        else:
            self._alerted.append(_Alerted(hazard, track.position, now, stage))
        severity = min(max(float(track.attributes.get("severity", 0.0)), 0.0), 1.0)
        z = float(track.attributes.get("z", 0.0))
        return [HazardAlert(hazard, (track.position[0], track.position[1], z), severity, stage, summary,
                            track.track_id)]


def _attributes(s: Sighting) -> dict:
    out: dict = {"severity": s.severity, "confidence": s.detection.confidence, "z": s.world[2] if s.world else 0.0}
    if s.density:
        out["density"] = s.density
    if s.heat:
        out["heat"] = 1.0
    if s.match is not None:
        out.update(person_id=s.match.person_id, similarity=s.match.similarity, role=s.match.role,
                   authorized=s.match.authorized)
    return out


def _fire_summary(track: Track, stage: FireStage) -> str:
    return (f"fire, {stage.stage.replace('_', ' ')} stage, S_fire {float(track.attributes.get('severity', 0.0)):.3f}"
            f", smoke {stage.smoke_density}")


def _dist(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])
