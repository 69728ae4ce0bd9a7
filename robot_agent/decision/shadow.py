"""Keep an unknown person in sight while they walk the open floor (L4).

The access rule alerts on a person the personnel database does not know only once they stand
in a restricted zone, and a patrolling robot that walks on loses them before they get there:
the intrusion is then found on a later round, or never. So a robot that has identified
somebody as unknown (`HazardWatch.identities`, `MIN_VOTES` frames) leaves its patrol and
shadows them: it turns to face them and walks to within `SHADOW_RANGE_M`, re-aiming as they
move. The moment they step into a restricted zone their track is still live, the watch alerts,
and the intruder protocol takes over. Out of sight (behind a machine, `LOST_S`), the robot walks
on to where they should be by now and takes up the person track that starts there. Nobody
turning up for `SEARCH_S` near a restricted zone (`SUSPECT_M`) means they have most likely gone
in, round a wall the robot could not see past: it walks to the zone's checkpoint nearest to
where they were and looks all round (`ZoneLook`), so the watch sees them inside. It goes back to
its patrol when nobody turns up for `SEARCH_S` (and the look finds nobody), when later frames
name a known person, or after `MAX_SHADOW_S` (they stay on the open floor: the patrol has other
places to watch); a person given up on is not shadowed again.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

from robot_agent.action.legs import Intent
from robot_agent.decision.hazard_watch import HazardWatch
from robot_agent.understanding.tracks import Track
from shared.facility import Facility, Zone

log = logging.getLogger(__name__)

SHADOW_RANGE_M = 4.0
"""How near the robot walks to the person: close enough to keep re-identifying them (a person
is 22 px tall at ~8 m), not in their way."""
REAIM_M = 1.0
"""The walk's goal moves when the person has moved this far from where it was aimed."""
LOST_S = 4.0
"""A track unseen this long is out of sight (the tracker keeps it up to 10 s, coasting)."""
SEARCH_S = 10.0
"""Out of sight, the robot walks on to where the person should be by now for this long, and
takes up a person track that starts near there (`PICK_UP_M`): the same person, seen again."""
PICK_UP_M = 3.0
MIN_VOTES = 5
"""Frames that named nobody before a robot leaves its patrol for a person: the watch alerts on
three, but a worker seen small and far can draw three "unknown" votes and cost a patrol minutes
(a fire scenario's robot turned away from the first smoke after one)."""
MAX_SHADOW_S = 120.0
"""Longest a robot shadows one person."""
SUSPECT_M = 8.0
"""A person lost this near a restricted zone (metres to its edge) is looked for inside it."""
LOOKS = 6
"""Headings of a look round, 60 deg apart: the RGB camera sees 73 deg across at 160x120."""
LOOK_DWELL_S = 1.0
"""Seconds the robot holds each heading: five frames, enough for the watch to name a person."""
ZONE_LOOK_S = 60.0
"""Longest the walk into a zone and the look round take together."""


@dataclass
class Shadow:
    """The unknown person this robot keeps in sight, if any, and the legs' intent for it.

    Attributes:
        robot_id: for the log.
        track_id: the person's track in the robot's watch; None while not shadowing.
    """

    robot_id: str
    facility: Facility
    track_id: str | None = None
    since: float = 0.0
    look: ZoneLook | None = None
    """The look into a restricted zone the person was lost near; None while not looking."""
    _last: Track | None = None
    """The shadowed track when last seen: where a search for them starts."""
    _intent: Intent | None = None
    _aim: tuple[float, float] | None = None
    _done: set[str] = field(default_factory=set)

    def update(self, now: float, watch: HazardWatch, xy: tuple[float, float]) -> Intent | None:
        """What the legs should do to keep the person in sight from `xy`; None: nobody to shadow."""
        tracks = watch.tracker.tracks(include_tentative=True)
        self._done &= {t.track_id for t in tracks}  # a dropped track never comes back: forget it
        people = {t.track_id: t for t in tracks if t.kind == "person" and now - t.last_seen <= LOST_S}
        who = watch.identities()
        known = {tid for tid, (match, _) in who.items() if match.person_id is not None}
        unknown = {tid for tid, (match, votes) in who.items() if match.person_id is None and votes >= MIN_VOTES}
        if self.track_id is not None and self.track_id not in people:
            self._pick_up(now, people, known)
        if self.track_id is not None:
            lost = self.track_id not in people and now - self._last.last_seen > SEARCH_S
            if lost and self.look is None and (look := look_into(self.facility, self._last.position, now)) is not None:
                self.look = look
                log.info("%s: lost %s near %s: looks in there from (%.1f, %.1f)", self.robot_id, self.track_id,
                         look.zone.id, *look.post)
            why = ("not in " + self.look.zone.id if self.look is not None and self.look.over(now)
                   else "lost them" if lost and self.look is None
                   else "they are known after all" if self.track_id in known
                   else "shadowed long enough" if now - self.since > MAX_SHADOW_S else None)
            if why is not None:
                log.info("%s: stops shadowing %s (%s)", self.robot_id, self.track_id, why)
                self.stop()
        if self.track_id is None:
            candidates = sorted((tid for tid in unknown & people.keys() if tid not in self._done),
                                key=lambda tid: math.dist(xy, people[tid].position))
            if not candidates:
                return None
            self.track_id, self.since = candidates[0], now
            log.info("%s: shadows unknown person %s at (%.1f, %.1f)", self.robot_id, self.track_id,
                     *people[self.track_id].position)
        if self.track_id in people:
            self._last, self.look = people[self.track_id], None
        if self.look is not None:
            return self.look.intent(now, xy)
        self._intent, self._aim = follow(self._intent, self._aim, xy, _ahead(self._last, now), SHADOW_RANGE_M)
        return self._intent

    def _pick_up(self, now: float, people: dict[str, Track], known: set[str]) -> None:
        """The shadowed track is gone (out of sight for a moment, behind a machine): carry on
        with a person track near where they should be now that nobody has named a known person."""
        guess = _ahead(self._last, now)
        near = [t for tid, t in people.items() if tid not in self._done and t.first_seen >= self._last.first_seen
                and tid not in known and math.dist(t.position, guess) <= PICK_UP_M]
        if near:
            self._done.add(self.track_id)
            self.track_id = min(near, key=lambda t: math.dist(t.position, guess)).track_id
            self._last = people[self.track_id]

    def alerted(self, hazard: str, track_id: str) -> None:
        """An alert went out: the person shadowed, or anybody found by the look into a zone, is an
        intruder now, and the intruder protocol takes over."""
        if track_id == self.track_id or (hazard == "intruder" and self.look is not None):
            self.stop()

    def stop(self) -> None:
        """Stop shadowing: lost, known, long enough, or another owner takes the legs for good
        (an alert opened a response). A track given up on is not taken up again."""
        if self.track_id is not None:
            self._done.add(self.track_id)
        self.track_id, self._last, self._intent, self._aim, self.look = None, None, None, None, None


@dataclass
class ZoneLook:
    """Walk to `post` inside `zone`, then turn through LOOKS headings, holding each LOOK_DWELL_S."""

    zone: Zone
    post: tuple[float, float]
    since: float
    _intent: Intent | None = None
    _heading: int = 0
    _held_since: float | None = None

    def intent(self, now: float, xy: tuple[float, float]) -> Intent:
        """The legs' intent now: the walk in, then the heading being looked along."""
        if self._intent is None:
            self._intent = Intent(goal=self.post)
        elif self._intent.arrived:  # at the post, or turned to a heading
            if self._intent.face is not None:  # a heading: held long enough?
                self._held_since = now if self._held_since is None else self._held_since
                if now - self._held_since < LOOK_DWELL_S:
                    return self._intent
                self._heading += 1
            if self._heading < LOOKS:
                yaw = 2 * math.pi * self._heading / LOOKS
                self._intent, self._held_since = Intent(face=(xy[0] + math.cos(yaw), xy[1] + math.sin(yaw))), None
        return self._intent

    def over(self, now: float) -> bool:
        """Every heading looked along, no way in, or ZONE_LOOK_S gone."""
        blocked = self._intent is not None and self._intent.blocked
        return self._heading >= LOOKS or blocked or now - self.since > ZONE_LOOK_S


def look_into(facility: Facility, where: tuple[float, float], now: float) -> ZoneLook | None:
    """A look into the nearest restricted zone within SUSPECT_M of `where` (a person was last
    seen there), from its checkpoint nearest to there; None without such a zone and checkpoint."""
    zones = sorted((z for z in facility.zones if z.access is not None and z.distance(*where) <= SUSPECT_M),
                   key=lambda z: z.distance(*where))
    for zone in zones:
        posts = [cp.position for cp in facility.checkpoints if zone.contains(*cp.position)]
        if posts:
            return ZoneLook(zone, min(posts, key=lambda p: math.dist(p, where)), now)
    return None


def _ahead(track: Track, now: float) -> tuple[float, float]:
    """Where the track's person should be now, walking on as they were (at most SEARCH_S ahead)."""
    dt = min(max(now - track.t, 0.0), SEARCH_S)
    return track.position[0] + track.velocity[0] * dt, track.position[1] + track.velocity[1] * dt


def follow(intent: Intent | None, aim: tuple[float, float] | None, xy: tuple[float, float],
           target: tuple[float, float], range_m: float) -> tuple[Intent, tuple[float, float]]:
    """The legs' intent to keep `target` in sight from within `range_m`, and where it is aimed:
    a new walk once the target has moved REAIM_M from the aim, else the same walk facing it."""
    if intent is None or aim is None or math.dist(target, aim) > REAIM_M:
        return Intent(goal=approach(xy, target, range_m), face=target), target
    if intent.blocked:  # no way nearer (a machine between): watch from here
        return Intent(face=target), aim
    intent.face = target  # keep facing it between re-aims
    return intent, aim


def approach(xy: tuple[float, float], person: tuple[float, float],
             range_m: float = SHADOW_RANGE_M) -> tuple[float, float] | None:
    """The point `range_m` short of the person on the line from the robot; None when nearer."""
    d = math.dist(xy, person)
    if d <= range_m:
        return None
    u = (d - range_m) / d
    return xy[0] + u * (person[0] - xy[0]), xy[1] + u * (person[1] - xy[1])
