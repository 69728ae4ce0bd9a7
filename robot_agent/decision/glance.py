"""Look at whoever the lidar sees and the camera has not named yet (L4).

The head camera sees 73 degrees across, and a patrolling robot walks past a person beside or
behind it without knowing they were there: an intruder crossing the plant is then found only
once a later round reaches the room they went into. The lidar sees all round
(`robot_agent.perception.lidar_people`), but it cannot tell a worker from an intruder. So the
robot tracks the lidar's person-sized things (`LidarTrack`) and, when one within `GLANCE_M`
that stands within `APPROACH_M` of a restricted zone is not named yet, turns to face it and
walks to within `IDENTIFY_M`, where the camera can name them. (Far from the restricted rooms
nobody is an intruder yet, and the workers there would draw the robot from its patrol all
day: in trials, most looks named workers on the production floor.) A lidar track is named when a camera person track near it has been identified: a known
person (the patrol goes on), or an unknown one with the votes `Shadow` needs (it takes over and
keeps them in sight). A thing the camera faces from near for `CHECK_S` without seeing a person
is no person (a trolley, a robot whose pose is late); one not named within `GLANCE_MAX_S` is
given up on. A track lost before it was named (round a wall, through a door) within 8 m of a
restricted zone is looked for inside it, as the shadow looks for a person it lost
(`shadow.look_into`). Either way the robot does not look at that track again, nor at a track that starts
where a done one was lost (`REMEMBER_S`: a worker walking out from behind a machine). A track
another robot of the fleet stands `HANDOFF_M` nearer to is that robot's to look at, and of two
robots about as near (within `HANDOFF_M`) the one whose id sorts first looks, so that two robots
walking side by side do not both walk to the same person.
"""

from __future__ import annotations

import itertools
import logging
import math
from dataclasses import dataclass, field

from robot_agent.action.legs import Intent
from robot_agent.decision.hazard_watch import HazardWatch
from robot_agent.decision.shadow import MIN_VOTES, ZoneLook, follow, look_into
from shared.facility import Facility

log = logging.getLogger(__name__)

GLANCE_M = 15.0
"""Lidar tracks farther than this are left alone: by the time the robot got there they are gone."""
IDENTIFY_M = 6.0
"""The robot walks to within this of the thing: a person is about 24 px tall at 6 m, enough to name."""
NAMED_M = 1.5
"""A camera person track this near a lidar track sees the same person."""
CAMERA_FRESH_S = 1.0
"""A camera track last seen longer ago than this says nothing about where the lidar track is now."""
ASSOCIATE_M = 0.8
"""A scan's thing this near a lidar track's last position continues it, plus `WALK_MPS` for each
second the track went unseen."""
WALK_MPS = 1.5
LOST_S = 3.0
"""A lidar track unseen this long is dropped (behind a machine for longer)."""
LIVE_S = 0.5
"""A lidar track seen this recently is where it was (scans come at 10 Hz)."""
REMEMBER_S = 15.0
"""A done track dropped this long ago still marks a new track that starts where it could have
walked to (`ASSOCIATE_M` plus `WALK_MPS` a second) as done."""
PEER_M = 1.2
"""A thing this near another robot's reported position is that robot (poses come at 2 Hz)."""
CHECK_S = 2.0
"""Facing a thing from within IDENTIFY_M this long without a camera person track near it: no person."""
GLANCE_MAX_S = 20.0
"""Longest a robot spends on one lidar track."""
APPROACH_M = 10.0
"""Only things this near a restricted zone (metres to its edge) are looked at: the ways in."""
HANDOFF_M = 1.0
"""A track is left to another robot this much nearer to it, or about as near (within this) with
an id that sorts first (the fleet's poses arrive at 2 Hz: at the start every robot at the docks
sees the same first track)."""


@dataclass
class LidarTrack:
    """Something person-sized the lidar follows from scan to scan.

    Attributes:
        track_id: "lidar-N", this robot's own.
        position: where the last scan saw it.
        last_seen: fleet time of that scan.
        done: named, no person, or given up on: not looked at again.
    """

    track_id: str
    position: tuple[float, float]
    last_seen: float
    done: bool = False


@dataclass
class Glance:
    """This robot's lidar tracks and the one it is turning to, if any.

    Attributes:
        robot_id: for the log.
        facility: the restricted zones a lost target is looked for in.
        tracks: the live lidar tracks.
        target: the track being looked at; None while none is.
        look: the look into a restricted zone the target was lost near; None while not looking.
    """

    robot_id: str
    facility: Facility
    look: ZoneLook | None = None
    tracks: list[LidarTrack] = field(default_factory=list)
    target: LidarTrack | None = None
    _gone: list[LidarTrack] = field(default_factory=list)
    """Done tracks dropped within REMEMBER_S."""
    _peers: dict[str, tuple[float, float]] = field(default_factory=dict)
    _since: float = 0.0
    _near_since: float | None = None
    _intent: Intent | None = None
    _aim: tuple[float, float] | None = None
    _ids: itertools.count = field(default_factory=itertools.count)

    def observe(self, now: float, things: list[tuple[float, float]], peers: dict[str, tuple[float, float]]) -> None:
        """Take in one scan's person-sized things (`LidarPeople.find`), less the fleet's robots
        (`peers`: robot id -> position, this robot's left out)."""
        self._peers = peers
        self._gone = [t for t in self._gone if now - t.last_seen <= REMEMBER_S]
        self._gone += [t for t in self.tracks if now - t.last_seen > LOST_S and t.done]
        self.tracks = [t for t in self.tracks if now - t.last_seen <= LOST_S]
        free = list(self.tracks)
        for xy in things:
            if any(math.dist(xy, p) <= PEER_M for p in peers.values()):
                continue
            near = [t for t in free if _reaches(t, xy, now)]
            if near:
                track = min(near, key=lambda t: math.dist(t.position, xy))
                free.remove(track)
                track.position, track.last_seen = xy, now
            else:
                done = any(_reaches(t, xy, now) for t in self._gone)
                self.tracks.append(LidarTrack(f"lidar-{next(self._ids)}", xy, now, done=done))
        if self.target is not None and self.target not in self.tracks and self.look is None:
            self.target.done = True
            self.look = look_into(self.facility, self.target.position, now)
            if self.look is None:
                log.info("%s: lost lidar track %s", self.robot_id, self.target.track_id)
                self._release()
            else:
                log.info("%s: lost lidar track %s near %s: looks in there from (%.1f, %.1f)", self.robot_id,
                         self.target.track_id, self.look.zone.id, *self.look.post)

    def people(self, now: float) -> list[tuple[float, float]]:
        """Where the live tracks were in the scans of the last `LIVE_S`: for a response that lost
        a person from the camera's view (`Percepts.lidar_people`)."""
        return [t.position for t in self.tracks if now - t.last_seen <= LIVE_S]

    def update(self, now: float, watch: HazardWatch, xy: tuple[float, float]) -> Intent | None:
        """The legs' intent now, from `xy`: facing and nearing the track looked at; None: nothing to look at."""
        named = self._named(now, watch)
        for t in self.tracks:
            if t.track_id in named:
                t.done = True
        if self.look is not None:
            if not self.look.over(now):
                return self.look.intent(now, xy)
            log.info("%s: nobody found in %s", self.robot_id, self.look.zone.id)
            self._release()
        if self.target is not None:
            peer = self._peer_to_look(self.target.position, xy)
            why = (named.get(self.target.track_id) or self._no_person(now, watch, xy)
                   or ("given up" if now - self._since > GLANCE_MAX_S else None)
                   or (f"left to {peer}" if peer is not None else None))
            if why is not None:
                log.info("%s: lidar track %s at (%.1f, %.1f): %s", self.robot_id, self.target.track_id,
                         *self.target.position, why)
                self.target.done = True
                self._release()
        if self.target is None:
            todo = [t for t in self.tracks if not t.done and math.dist(t.position, xy) <= GLANCE_M
                    and self._near_a_way_in(t.position) and self._peer_to_look(t.position, xy) is None]
            if not todo:
                return None
            self.target, self._since = min(todo, key=lambda t: math.dist(t.position, xy)), now
            log.info("%s: looks at lidar track %s at (%.1f, %.1f)", self.robot_id, self.target.track_id,
                     *self.target.position)
        self._intent, self._aim = follow(self._intent, self._aim, xy, self.target.position, IDENTIFY_M - 1.0)
        return self._intent

    def _named(self, now: float, watch: HazardWatch) -> dict[str, str]:
        """Lidar track id -> who the camera says is there, for the tracks a camera person track
        near them names: a known person, or an unknown one with MIN_VOTES."""
        who = watch.identities()
        people = [t for t in watch.tracker.tracks(include_tentative=True)
                  if t.kind == "person" and now - t.last_seen <= CAMERA_FRESH_S and t.track_id in who]
        out = {}
        for lt in self.tracks:
            for p in people:
                match, votes = who[p.track_id]
                if math.dist(lt.position, p.position) <= NAMED_M and (match.person_id is not None or votes >= MIN_VOTES):
                    out[lt.track_id] = f"{match.person_id}" if match.person_id else "an unknown person"
        return out

    def _no_person(self, now: float, watch: HazardWatch, xy: tuple[float, float]) -> str | None:
        """'no person' once the robot has faced the target from within IDENTIFY_M for CHECK_S
        and no camera person track is near it."""
        where = self.target.position
        close = (self._intent is not None and self._intent.arrived and math.dist(xy, where) <= IDENTIFY_M)
        seen = any(t.kind == "person" and now - t.last_seen <= CAMERA_FRESH_S and math.dist(t.position, where) <= NAMED_M
                   for t in watch.tracker.tracks(include_tentative=True))
        if not close or seen:
            self._near_since = None
            return None
        self._near_since = now if self._near_since is None else self._near_since
        return "no person" if now - self._near_since >= CHECK_S else None

    def _peer_to_look(self, where: tuple[float, float], xy: tuple[float, float]) -> str | None:
        """The robot of the fleet whose turn it is to look at `where` rather than this one's, if any:
        one `HANDOFF_M` nearer, or one about as near whose id sorts first."""
        mine = math.dist(where, xy)
        for peer, p in sorted(self._peers.items()):
            theirs = math.dist(where, p)
            if theirs < mine - HANDOFF_M or (theirs <= mine + HANDOFF_M and peer < self.robot_id):
                return peer
        return None

    def _near_a_way_in(self, where: tuple[float, float]) -> bool:
        return any(z.access is not None and z.distance(*where) <= APPROACH_M for z in self.facility.zones)

    def _release(self) -> None:
        self.target, self._intent, self._aim, self._near_since, self.look = None, None, None, None, None


def _reaches(track: LidarTrack, xy: tuple[float, float], now: float) -> bool:
    """Whether whoever the track follows could stand at `xy` now."""
    return math.dist(track.position, xy) <= ASSOCIATE_M + WALK_MPS * (now - track.last_seen)
