"""The fleet registry: which robots are live, their latest state and path, and checkpoint visits.

Zenoh callbacks run on zenoh's threads and only enqueue. The control center's loop calls
`update(now)` once per tick; it drains the queue and applies events grouped by robot id in
sorted order (arrival order within a robot), so a sync run sees the same sequence of
changes every time. In real time only each robot's newest state and path wait for the loop:
each is a snapshot (a state's `visited` carries the visits before it), and queuing every one
let a loop held up by an alert storm fall behind without bound (docs/RELIABILITY.md, guarantee 10).
"""

from __future__ import annotations

import logging
import queue
import threading
from dataclasses import dataclass

import zenoh

from shared.codec import WireError
from shared.keys import Keys
from shared.messages import CheckpointVisit, RobotPath, RobotState, check_id
from shared.transport import DropCounter, typed_handler

log = logging.getLogger(__name__)

STATE_TIMEOUT = 5.0
"""Real-time mode: a robot with no state for this long (fleet seconds) is no longer live."""


@dataclass
class RobotRecord:
    """What the registry knows about one robot.

    Attributes:
        robot_id: the robot.
        token: its liveliness token is present (True), withdrawn (False), or not heard of
            yet (None).
        state: its latest RobotState, None until one arrives.
        last_seen: fleet time of the tick at which its latest state was taken in.
        path: its latest RobotPath's points, () until one arrives.
    """

    robot_id: str
    token: bool | None = None
    state: RobotState | None = None
    last_seen: float = 0.0
    path: tuple[tuple[float, float], ...] = ()


@dataclass(frozen=True)
class RegistryUpdate:
    """What changed in one `FleetRegistry.update`.

    Attributes:
        joined: robots that became live, sorted.
        left: robots that stopped being live, sorted.
        visits: new checkpoint visits, in (robot id, stamp) order.
    """

    joined: tuple[str, ...] = ()
    left: tuple[str, ...] = ()
    visits: tuple[CheckpointVisit, ...] = ()

    @property
    def membership_changed(self) -> bool:
        return bool(self.joined or self.left)


@dataclass(frozen=True)
class _Event:
    robot_id: str
    kind: str  # "token", "state", "path" or "visit"
    payload: bool | RobotState | RobotPath | CheckpointVisit


class FleetRegistry:
    """Presence, latest state and checkpoint visits of every robot of a site.

    Args:
        keys: the site's key expressions.
        state_timeout: fleet seconds without a state after which a robot leaves; None
            (sync mode) keeps a robot for as long as its token lives, since sim time
            advances only when everyone is done.
        lockstep: sync mode: `update(now)` takes in only messages stamped before `now`.
            A robot handles tick n while we do, so whether its tick-n state has arrived yet
            is a race; holding it to the next tick makes the run a function of the seed.

    Attributes:
        drops: counter of messages dropped as invalid.
    """

    def __init__(self, keys: Keys, *, state_timeout: float | None = STATE_TIMEOUT,
                 lockstep: bool = False) -> None:
        self.keys = keys
        self.state_timeout = state_timeout
        self.lockstep = lockstep
        self._held: list[_Event] = []
        self.drops = DropCounter()
        self._queue: queue.SimpleQueue[_Event] = queue.SimpleQueue()
        self._robots: dict[str, RobotRecord] = {}
        self._live: set[str] = set()
        self._last_visit: dict[str, CheckpointVisit] = {}
        self._subscribers: list[zenoh.Subscriber] = []
        self._newest: dict[tuple[str, str], _Event] = {}
        """Real time: (robot id, "state" or "path") -> its newest not yet taken in."""
        self._newest_lock = threading.Lock()

    # ------------------------------------------------------------- zenoh side

    def attach(self, session: zenoh.Session) -> None:
        """Declare the subscribers that feed the registry (undeclared by `close`)."""
        self._subscribers += [
            session.liveliness().declare_subscriber(self.keys.alive("*"), self._on_token, history=True),
            session.declare_subscriber(
                self.keys.state("*"), typed_handler(RobotState, self.on_state, self.drops)),
            session.declare_subscriber(
                self.keys.path("*"), typed_handler(RobotPath, self.on_path, self.drops)),
            session.declare_subscriber(
                self.keys.checkpoint("*"), typed_handler(CheckpointVisit, self.on_visit, self.drops)),
        ]

    def close(self) -> None:
        """Undeclare the subscribers."""
        for sub in self._subscribers:
            sub.undeclare()
        self._subscribers.clear()

    def _on_token(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        try:
            robot_id = self.keys.robot_of(key)
            check_id(robot_id, "robot_id")
        except ValueError as exc:
            self.drops.drop(key, WireError(str(exc)))
            return
        self.on_token(robot_id, sample.kind == zenoh.SampleKind.PUT)

    def on_token(self, robot_id: str, present: bool) -> None:
        """Enqueue a liveliness change (thread-safe)."""
        self._queue.put(_Event(robot_id, "token", present))

    def on_state(self, key: str, msg: RobotState) -> None:
        """Enqueue a RobotState that arrived on `key` (thread-safe)."""
        if self._key_matches(key, msg.robot_id):
            self._offer(_Event(msg.robot_id, "state", msg))

    def on_path(self, key: str, msg: RobotPath) -> None:
        """Enqueue a RobotPath that arrived on `key` (thread-safe)."""
        if self._key_matches(key, msg.robot_id):
            self._offer(_Event(msg.robot_id, "path", msg))

    def _offer(self, event: _Event) -> None:
        if self.lockstep:  # every one, each taken in at its own tick
            self._queue.put(event)
        else:
            with self._newest_lock:
                self._newest[(event.robot_id, event.kind)] = event

    def on_visit(self, key: str, msg: CheckpointVisit) -> None:
        """Enqueue a CheckpointVisit that arrived on `key` (thread-safe)."""
        if self._key_matches(key, msg.robot_id):
            self._queue.put(_Event(msg.robot_id, "visit", msg))

    def _key_matches(self, key: str, robot_id: str) -> bool:
        # A message must speak for the robot whose key it travels on.
        if self.keys.robot_of(key) == robot_id:
            return True
        self.drops.drop(key, WireError(f"robot_id {robot_id!r} does not match the key"))
        return False

    # ------------------------------------------------------------- loop side

    def update(self, now: float) -> RegistryUpdate:
        """Apply everything that arrived since the last call, as of fleet time `now`."""
        events, self._held = self._held, []
        while True:
            try:
                events.append(self._queue.get_nowait())
            except queue.Empty:
                break
        with self._newest_lock:
            newest, self._newest = self._newest, {}
        events += newest.values()
        if self.lockstep:
            events, self._held = _split_before(events, now)
        events.sort(key=lambda e: e.robot_id)  # stable: arrival order kept within a robot
        visits: list[CheckpointVisit] = []
        for e in events:
            rec = self._robots.setdefault(e.robot_id, RobotRecord(e.robot_id))
            if e.kind == "token":
                rec.token = bool(e.payload)
            elif e.kind == "path":
                rec.path = tuple(e.payload.points)
            elif e.kind == "state":
                rec.state, rec.last_seen = e.payload, now
                # A state carries the robot's recent visits too: a lost CheckpointVisit heals.
                for v in e.payload.visited:
                    self._take_visit(v, visits)
            else:
                self._take_visit(e.payload, visits)
        live = {r for r, rec in self._robots.items() if self._is_live(rec, now)}
        joined, left = sorted(live - self._live), sorted(self._live - live)
        self._live = live
        for r in joined:
            log.info("robot %s joined", r)
        for r in left:
            log.info("robot %s left", r)
        return RegistryUpdate(tuple(joined), tuple(left),
                              tuple(sorted(visits, key=lambda v: (v.robot_id, v.stamp))))

    def _take_visit(self, visit: CheckpointVisit, visits: list[CheckpointVisit]) -> None:
        last = self._last_visit.get(visit.checkpoint_id)
        if last is None or visit.stamp > last.stamp:
            self._last_visit[visit.checkpoint_id] = visit
            visits.append(visit)

    def _is_live(self, rec: RobotRecord, now: float) -> bool:
        if rec.state is None or rec.token is False:
            return False
        # Sync mode joins a robot at the tick after its first state's stamp: its token arrives
        # at some wall time, and waiting for it would make the join tick (and the patrol
        # plan) a race. Its withdrawal still makes the robot leave.
        if rec.token is None and not self.lockstep:
            return False
        return self.state_timeout is None or now - rec.last_seen <= self.state_timeout

    @property
    def live(self) -> list[str]:
        """Live robot ids, sorted."""
        return sorted(self._live)

    def record(self, robot_id: str) -> RobotRecord:
        """The record of a robot seen so far (KeyError otherwise)."""
        return self._robots[robot_id]

    @property
    def last_visits(self) -> dict[str, CheckpointVisit]:
        """Checkpoint id -> its most recent visit."""
        return dict(self._last_visit)


def _split_before(events: list[_Event], now: float) -> tuple[list[_Event], list[_Event]]:
    """(events stamped before `now` or carrying no stamp, the rest), arrival order kept."""
    ready, later = [], []
    for e in events:
        stamp = getattr(e.payload, "stamp", None)
        (later if stamp is not None and stamp >= now else ready).append(e)
    return ready, later
