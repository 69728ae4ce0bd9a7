"""The control center: registry, patrol planning and the web map on one loop and one clock.

Each tick: take in what arrived (`FleetRegistry.update`), file alerts (in real time the
alert service files them as they arrive and tells the web map at once) and store
notifications, let docking, the perimeter and dispatch hold robots to goals or release them
(`GoalBook`), re-split the patrol among the robots no goal holds if that set changed, re-send
any task or goal a robot does not report running (once per fleet second at most, so a lost
message heals), hand the web map a snapshot, and in sync mode report the tick done.
"""

from __future__ import annotations

import dataclasses
import logging
import secrets
import threading
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import zenoh

from control_center.alerts import ESCALATE_AFTER, GROUP_DISTANCE, GROUP_WINDOW, AlertService, WebhookSender
from control_center.cameras import CameraFeed
from control_center.dispatch import DISPATCH_HOLD, Dispatcher
from control_center.docking import DOCK_BELOW, DOCK_CRITICAL, UNDOCK_ABOVE, DockingService
from control_center.goals import GoalBook
from control_center.intruders import LOST_AFTER, PerimeterService
from control_center.notifications import NotificationService
from control_center.patrol import PatrolPlanner
from control_center.registry import STATE_TIMEOUT, FleetRegistry
from control_center.snapshot import FleetSnapshot, RobotView
from control_center.store import DEFAULT_DB, AlertStore
from shared.clock import Clock, RealtimeClock, SyncClock
from shared.facility import Facility, load_facility
from shared.keys import CONTROL_CENTER, DEFAULT_SITE, Keys
from shared.messages import NOTIFY_CHANNELS, GoalTask, PatrolTask, check_id
from shared.transport import TransportConfig, open_session, put

if TYPE_CHECKING:
    from control_center.webmap import WebMap

log = logging.getLogger(__name__)

TASK_RESEND_PERIOD = 1.0
"""Fleet seconds between re-sends of a task a robot does not report running."""
REALTIME_TICK = 0.1
"""Seconds between ticks without --sync (10 Hz)."""


@dataclass(frozen=True)
class CenterConfig:
    """How to run the control center.

    Attributes:
        facility: facility name or YAML path.
        site: site id, the key-expression chunk after `safeguard/`.
        transport: how to join the Zenoh network.
        sync: follow the simulator's ticks and report each done, as participant
            `control_center`; otherwise tick on the wall clock at 10 Hz.
        seed: fixes the patrol planner's search (and task ids under sync).
        headless: no web map.
        ui_host: interface the web map serves on.
        ui_port: TCP port the web map serves on.
        db: the SQLite file of alerts and incidents.
        group_distance: metres within which alerts of one hazard join an open incident.
        group_window: seconds within which they must follow its latest alert.
        escalate_after: seconds an incident may stay unacknowledged.
        webhook_url: escalations are POSTed here, signed with `webhook_secret`, and so are
            notifications of channels without their own URL.
        webhook_secret: the HMAC key of the webhook.
        notify_urls: channel -> URL that receives that channel's notifications.
        intruder_lost_after: fleet seconds without a sighting before a perimeter is released.
        dispatch_hold: fleet seconds a dispatched backup holds its post at most.
        dock_below: a patrolling robot below this battery level is sent to the nearest free dock.
        undock_above: a docked robot at or above this level is released back into the patrol.
        dock_critical: a robot holding another goal (perimeter, dispatch) docks only below this.
    """

    facility: str = "default"
    site: str = DEFAULT_SITE
    transport: TransportConfig = field(default_factory=TransportConfig)
    sync: bool = False
    seed: int = 0
    headless: bool = False
    ui_host: str = "127.0.0.1"
    ui_port: int = 8080
    db: str = DEFAULT_DB
    group_distance: float = GROUP_DISTANCE
    group_window: float = GROUP_WINDOW
    escalate_after: float = ESCALATE_AFTER
    webhook_url: str | None = None
    webhook_secret: bytes = b""
    notify_urls: Mapping[str, str] = field(default_factory=dict)
    intruder_lost_after: float = LOST_AFTER
    dispatch_hold: float = DISPATCH_HOLD
    dock_below: float = DOCK_BELOW
    undock_above: float = UNDOCK_ABOVE
    dock_critical: float = DOCK_CRITICAL


class ControlCenter:
    """The control center process's state; use as a context manager.

    Args:
        config: how to run.
        facility: the plant, if already loaded; else loaded from `config.facility`.
    """

    def __init__(self, config: CenterConfig, facility: Facility | None = None) -> None:
        self.config = config
        self.facility = facility or load_facility(config.facility)
        self.keys = Keys(config.site)
        self.planner = PatrolPlanner(self.facility, seed=config.seed)
        self.store = AlertStore(config.db)
        # Task ids must differ from a previous control center's, or a robot still running an
        # old task with the same id would ignore the new one; sync runs stay reproducible.
        self._run_tag = f"{config.seed & 0xFFFF:04x}" if config.sync else secrets.token_hex(2)
        try:
            self.session: zenoh.Session = open_session(config.transport)
        except BaseException:
            self.store.close()
            raise
        try:
            webhook = (WebhookSender(config.webhook_url, config.webhook_secret) if config.webhook_url else None)
            self.alerts = AlertService(self.store, self.keys, group_distance=config.group_distance,
                                       group_window=config.group_window, escalate_after=config.escalate_after,
                                       realtime=not config.sync, webhook=webhook)
            self.alerts.attach(self.session)
            self.notifications = NotificationService(
                self.store, self.keys, routes=_notify_routes(config, webhook), lockstep=config.sync,
                on_stored=self.alerts.changed)
            self.notifications.attach(self.session)
            self.goals = GoalBook(self.store, self._run_tag)
            self.docking = DockingService(self.facility, dock_below=config.dock_below,
                                          undock_above=config.undock_above, critical=config.dock_critical)
            self.perimeter = PerimeterService(self.facility, self.keys, self.store,
                                              lost_after=config.intruder_lost_after, lockstep=config.sync)
            self.perimeter.attach(self.session)
            self.dispatcher = Dispatcher(self.facility, self.keys, self.store, hold=config.dispatch_hold,
                                         lockstep=config.sync)
            self.dispatcher.attach(self.session)
            self.registry = FleetRegistry(self.keys, state_timeout=None if config.sync else STATE_TIMEOUT,
                                          lockstep=config.sync)
            self.registry.attach(self.session)
            self.clock: Clock = (SyncClock(self.session, self.keys, CONTROL_CENTER) if config.sync
                                 else RealtimeClock(REALTIME_TICK))
            self.webmap: WebMap | None = None if config.headless else _open_webmap(self.facility, config)
            self.camera: CameraFeed | None = None
            if self.webmap is not None:
                self.webmap.on_acknowledge(lambda a, o, n: self.alerts.acknowledge(a, o, n, source="web"))
                self.webmap.on_resolve(lambda i, o, n: self.alerts.resolve(i, o, n, source="web"))
                self.webmap.watch_alerts(self.alerts.view)
                self.alerts.on_change(self.webmap.alerts_changed)
                camera = self.camera = CameraFeed(self.session, self.keys)
                self.webmap.watch_camera(lambda: camera.latest, camera.watch)
        except BaseException:
            self.session.close()  # its declarations go with it
            self.store.close()
            raise
        self._epoch = 0
        self._tasks: dict[str, PatrolTask] = {}
        self._sent: dict[str, tuple[str, float]] = {}
        """robot id -> (task id, fleet time) of the latest task or goal sent to it."""

    def __enter__(self) -> ControlCenter:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    @property
    def tasks(self) -> dict[str, PatrolTask]:
        """The current patrol assignment, robot id -> task (robots held by a goal have none)."""
        return dict(self._tasks)

    def run(self, stop: threading.Event) -> None:
        """Tick until `stop` is set."""
        while not stop.is_set():
            tick = self.clock.wait_tick(timeout=0.2)
            if tick is None:
                continue
            self.step(tick.stamp)
            self.clock.tick_done(tick.tick)

    def step(self, now: float) -> None:
        """One tick of work at fleet time `now`."""
        update = self.registry.update(now)
        for v in update.visits:
            log.debug("%s visited %s at %.1f", v.robot_id, v.checkpoint_id, v.stamp)
        filed = self.alerts.step(now)
        self.notifications.step(now)
        before = self.goals.held
        for r in update.left:
            self.goals.release(r, now, "robot left")
        robots = {r: self.registry.record(r).state for r in self.registry.live}
        self.docking.step(now, robots, self.goals)  # first: a low robot is no one's guard or backup
        self.perimeter.step(now, robots, self.goals)  # type: ignore[arg-type]
        self.dispatcher.step(now, filed, robots, self.goals)  # type: ignore[arg-type]
        held = self.goals.held
        if held != before:
            self.alerts.changed()
        if update.membership_changed or held.keys() != before.keys():
            self._replan(now)
        self._heal(now)
        if self.webmap is not None:
            self.webmap.show(self._snapshot(now))

    def _replan(self, now: float) -> None:
        # Robots held by a goal are out of the patrol; releasing one re-plans it back in.
        live = [r for r in self.registry.live if self.goals.task(r) is None]
        poses = {}
        for r in live:
            pose = self.registry.record(r).state.pose
            poses[r] = (pose.x, pose.y)
        plan = self.planner.plan(poses)
        self._epoch += 1
        self._tasks = {
            r: PatrolTask(robot_id=r, task_id=self._task_id(r), checkpoints=list(plan.loops[r]), stamp=now)
            for r in live
        }
        log.info("patrol epoch %d for %d robots, longest loop %.1f m: %s", self._epoch, len(live),
                 plan.longest, {r: f"{len(plan.loops[r])} cps, {plan.lengths[r]:.1f} m" for r in live})

    def _task_id(self, robot_id: str) -> str:
        # Epoch before robot id: truncation to the id limit can only cut the robot id.
        task_id = f"patrol-{self._run_tag}-{self._epoch}-{robot_id}"[:48]
        check_id(task_id, "task_id")
        return task_id

    def _heal(self, now: float) -> None:
        for r in self.registry.live:
            goal = self.goals.task(r)
            task: PatrolTask | GoalTask | None = goal or self._tasks.get(r)
            state = self.registry.record(r).state
            if task is None or (state is not None and state.task_id == task.task_id):
                continue
            sent = self._sent.get(r)
            if sent is None or sent[0] != task.task_id or now - sent[1] >= TASK_RESEND_PERIOD:
                put(self.session, self.keys.goal(r) if goal else self.keys.task(r), task)
                self._sent[r] = (task.task_id, now)

    def _snapshot(self, now: float) -> FleetSnapshot:
        views = []
        for r in self.registry.live:
            rec = self.registry.record(r)
            goal = self.goals.task(r)
            task = goal or self._tasks.get(r)
            views.append(RobotView(rec.state, task.task_id if task else "", rec.last_seen, goal, rec.path))
        visits = {cp: v.stamp for cp, v in self.registry.last_visits.items()}
        return FleetSnapshot(now, self.config.sync, tuple(views), visits, self.perimeter.views())

    def close(self) -> None:
        """Stop the web map, undeclare everything and close the session."""
        if self.webmap is not None:
            self.webmap.close()
        if self.camera is not None:
            self.camera.close()
        self.clock.close()
        self.dispatcher.close()
        self.perimeter.close()
        self.notifications.close()
        self.alerts.close()
        self.registry.close()
        self.session.close()
        self.store.close()


def _notify_routes(config: CenterConfig, webhook: WebhookSender | None) -> dict[str, WebhookSender]:
    """Channel -> the sender of its notifications: its own URL, else the escalation webhook's."""
    senders = {config.webhook_url: webhook} if config.webhook_url and webhook else {}
    routes = {}
    for channel in NOTIFY_CHANNELS:
        url = config.notify_urls.get(channel) or config.webhook_url
        if url:
            if url not in senders:
                senders[url] = WebhookSender(url, config.webhook_secret)
            routes[channel] = senders[url]
    return routes


def _open_webmap(facility: Facility, config: CenterConfig) -> WebMap:
    # Imported here so that a headless control center never loads viser (about 20 MB).
    from control_center.webmap import WebMap

    return WebMap(facility, host=config.ui_host, port=config.ui_port)


def with_default_listen(transport: TransportConfig) -> TransportConfig:
    """A router with no endpoints given listens on tcp/127.0.0.1:7447: the fleet's router."""
    if transport.mode == "router" and not transport.connect and not transport.listen:
        return dataclasses.replace(transport, listen=("tcp/127.0.0.1:7447",))
    return transport
