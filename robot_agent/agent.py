"""The robot agent: wires the layers on one loop and one clock.

It sees only what its sensors publish (odometry, RGB-D) and the control center's tasks, and
acts only through velocity commands and messages. Each RGB-D frame feeds the obstacle layer
and the perception pipeline (fire, smoke, people, re-identification); confirmed hazards are
alerted. `python -m robot_agent --id g1_0 ...`.
"""

from __future__ import annotations

import argparse
import faulthandler
import logging
import math
import os
import signal
import threading
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import zenoh

from robot_agent.action.actuation import BmsClient
from robot_agent.action.alerts import AlertSender, default_state_dir
from robot_agent.action.legs import Intent, Legs
from robot_agent.action.locomotion import LOCOMOTION_BACKENDS, make_locomotion
from robot_agent.action.policy_locomotion import DEFAULT_POLICY, load_policy
from robot_agent.adapters import LegsMobility, NoBms, ZenohComms
from robot_agent.decision.context import Percepts, ToolContext
from robot_agent.decision.fire_zones import FireZones
from robot_agent.decision.hazard_watch import HazardAlert, HazardWatch
from robot_agent.decision.orchestra import default_orchestra
from robot_agent.decision.glance import Glance
from robot_agent.decision.goals import HeldGoal
from robot_agent.decision.patrol import Patrol
from robot_agent.decision.react import Budget
from robot_agent.decision.reasoners import REASONERS, make_reasoner
from robot_agent.decision.reasoners.llm import LlmConfig
from robot_agent.decision.shadow import Shadow
from robot_agent.decision.thermal_watch import ThermalWatch
from robot_agent.memory.baselines import BaselineStore
from robot_agent.memory.personnel import PersonnelDatabase
from robot_agent.perception.depth import DepthDecodeError, obstacle_points
from robot_agent.perception.fire_smoke import FireSmokeDetector
from robot_agent.perception.lidar_people import LidarPeople, LidarScanError
from robot_agent.perception.pipeline import FrameError, Perception, Sighting
from robot_agent.perception.reid import ReidEncoder
from robot_agent.perception.thermal import ThermalFrameError
from robot_agent.perception.thermal_fire import ThermalFireFinder
from robot_agent.perception.yolo_onnx import YoloOnnxDetector
from robot_agent.planning.mppi import MPPI, MPPIConfig
from robot_agent.planning.navigator import Navigator
from robot_agent.planning.obstacle_layer import ObstacleLayer
from robot_agent.planning.occupancy import OccupancyGrid
from robot_agent.planning.zone_cells import ZoneCells
from robot_agent.responder import Responder
from robot_agent.state_publisher import StatePublisher
from shared.clock import Clock, RealtimeClock, SyncClock
from shared.facility import Checkpoint, Facility, FacilityError, load_facility
from shared.g1 import G1_BODY_RADIUS, G1_MAX_LATERAL_SPEED, G1_MAX_YAW_RATE, G1_PATROL_SPEED
from shared.keys import Keys
from shared.messages import (
    MAX_RECENT_VISITS, Alert, CheckpointVisit, ClockTick, Odometry, PatrolTask, Pose2D, RgbdFrame,
    GoalTask, LidarScan, RobotPose, RobotState, ThermalFrame, TraceStep, check_id,
)
from shared.signing import KeyFileError, key_of
from shared.transport import DropCounter, add_transport_args, open_session, put, transport_from_args, typed_handler

log = logging.getLogger("robot_agent")
SENSOR_WAIT_S = 30.0
"""Sync mode: how long to wait for a tick's sensor data before going on without it. Long: going
on without it makes the run depend on the machine's load, so only a simulator that died should
get here (on a loaded 2-core machine a frame has taken over 5 s)."""
THERMAL_MAX_AGE_S = 0.5
"""A thermal frame older than this at a checkpoint was taken elsewhere."""
THERMAL_PAIR_S = 0.15
"""A thermal frame this near an RGB-D frame's stamp looks where it looked: its fires join that
frame's sightings (the thermal camera runs at about twice the RGB-D rate)."""
LISTENER_WAIT_S = 10.0
"""Sync mode: how long to wait for the control center's subscription before joining the ticks."""
AT_CHECKPOINT_M = 1.0
"""The robot still stands at the checkpoint it reached while within its radius plus this (a pipe
response holds it there: the thermal baselines are the checkpoint's)."""
EXIT_MARGIN_M = 1.0
"""A robot leaving a closed zone walks to a point at least this far outside it."""
LLM_ENV = {"url": "SAFEGUARD_LLM_URL", "model": "SAFEGUARD_LLM_MODEL"}
"""Environment defaults of --llm-url and --llm-model (simulate_fleet.py's agents inherit them)."""
LOOK_SETTLE_S = 0.2
"""A thermal frame for a look at a valve is taken at least this long after the turn ended."""
LOOK_TIMEOUT_S = 2.0
"""A look with no such thermal frame this long after the turn (no thermal camera, or its frames
lost) ends without the pipe inspection: the patrol goes on."""
KEEP_OUT = "keep_out"
"""The legs' owner while the robot walks out of a closed zone."""
FALL_SEVERITY = 0.4
"""A fallen robot's alert: it is out of service, but no hazard to people (below dispatch's 0.5)."""
REVISIT_S = 30.0
"""A robot whose next checkpoint is the one it stands at (a loop of one) visits it again after
this long, not at every tick (20 CheckpointVisits a second, its states full of them)."""
PEER_RADIUS_M = 1.0
"""A person sighting this near another robot's latest reported position (2 Hz poses: up to
0.5 m stale at walking speed, plus the sighting's own error) is that robot."""


@dataclass(frozen=True)
class AgentConfig:
    """Settings of one robot agent.

    Attributes:
        robot_id: this robot's id, as in its keys.
        facility: facility name or YAML path (the agent's map).
        site: Zenoh site id.
        seed: seed for everything random (MPPI's sampling).
        sync: follow the simulator's ticks instead of the wall clock.
        control_rate: control loop rate, Hz.
        state_rate: RobotState publishing rate, Hz.
        grid_resolution: planning grid cell size, metres.
        inflation_margin: clearance kept beyond the body radius by the global planner, metres.
        locomotion: locomotion backend name, one of LOCOMOTION_BACKENDS.
        policy: the `policy` backend's exported policy file; None: the committed one.
        state_dir: the alert sequence number and outbox; None: ~/.cache/safeguard/{robot_id}.
        perception: run the hazard detectors on each RGB-D frame.
        personnel_db: the personnel database (SQLite) people are recognised against; None:
            nobody is known, and everyone in a restricted zone is an intruder.
        utc_offset_h: plant local time minus fleet time, hours (zone access hours are local).
        yolo_onnx: a YOLOv8 detector exported to ONNX (e.g. trained on D-Fire) to use instead
            of the project's fire / smoke / person network; None: the project's.
        reasoner: the decision layer's reasoner, one of REASONERS.
        bms_keys: a key file holding this robot's BMS key (shared/signing.py); None: no
            BmsClient, the robot cannot act on the plant.
        llm_url: the llm reasoner's OpenAI-compatible endpoint (reasoners/llm.py LlmConfig.url).
        llm_model: the model name the endpoint serves.
        llm_api_key_env: the environment variable holding the endpoint's API key ("" for none).
        llm_timeout_s: per connect and per read; the agent's loop may block this long per decision.
    """

    robot_id: str
    facility: str = "default"
    site: str = "default"
    seed: int = 0
    sync: bool = False
    control_rate: float = 20.0
    state_rate: float = 10.0
    grid_resolution: float = 0.1
    inflation_margin: float = 0.15
    locomotion: str = "kinematic"
    policy: str | None = None
    state_dir: str | None = None
    perception: bool = True
    personnel_db: str | None = None
    utc_offset_h: float = 0.0
    yolo_onnx: str | None = None
    reasoner: str = "planner"
    bms_keys: str | None = None
    llm_url: str | None = None
    llm_model: str | None = None
    llm_api_key_env: str = ""
    llm_timeout_s: float = 10.0

    @property
    def period(self) -> float:
        return 1.0 / self.control_rate

    def llm(self) -> LlmConfig | None:
        """The llm reasoner's settings (ValueError where they do not hold), None without a URL and model."""
        if self.llm_url is None or self.llm_model is None:
            return None
        key = os.environ.get(self.llm_api_key_env) if self.llm_api_key_env else None
        return LlmConfig(url=self.llm_url, model=self.llm_model, api_key=key or None, timeout_s=self.llm_timeout_s,
                         seed=self.seed)


class _Inbox:
    """The latest sensor data and tasks, filled by Zenoh callbacks, drained by the loop.

    In lockstep (sync) mode a task (or another robot's pose) stamped at the current tick or
    later waits for the next tick: the control center works on tick n while we do, so whether
    its tick-n task has arrived yet is a race, and holding it makes the run a function of the
    seed. (Sensor data needs no such rule: the simulator publishes it before the tick itself.)
    """

    def __init__(self, lockstep: bool) -> None:
        self._lock = threading.Condition()
        self._lockstep = lockstep
        self.odom: Odometry | None = None
        self.frame: RgbdFrame | None = None
        self.thermal: ThermalFrame | None = None
        self.lidar: LidarScan | None = None
        self._tasks: list[PatrolTask] = []
        self._goals: list[GoalTask] = []
        self._poses: dict[str, deque[RobotPose]] = {}

    def put(self, attr: str, value: object) -> None:
        with self._lock:
            setattr(self, attr, value)
            self._lock.notify_all()

    def wait_sensors(self, kinds: list[str], stamp: float, timeout: float) -> bool:
        """Wait until odometry (and RGB-D frames, thermal frames and lidar scans, if listed)
        stamped `stamp` or later are in."""
        def fresh(msg: Odometry | RgbdFrame | ThermalFrame | LidarScan | None) -> bool:
            return msg is not None and msg.stamp >= stamp

        def arrived() -> bool:
            return (fresh(self.odom) and ("rgbd" not in kinds or fresh(self.frame))
                    and ("thermal" not in kinds or fresh(self.thermal))
                    and ("lidar" not in kinds or fresh(self.lidar)))

        with self._lock:
            return self._lock.wait_for(arrived, timeout)

    def put_task(self, task: PatrolTask) -> None:
        with self._lock:
            self._tasks.append(task)

    def put_goal(self, goal: GoalTask) -> None:
        with self._lock:
            self._goals.append(goal)

    def take_goals(self, now: float) -> list[GoalTask]:
        """The goals due at `now` (as tasks), oldest first."""
        with self._lock:
            due = [g for g in self._goals if not (self._lockstep and g.stamp >= now)]
            self._goals = [g for g in self._goals if g not in due]
            return due

    def put_pose(self, pose: RobotPose) -> None:
        with self._lock:
            self._poses.setdefault(pose.robot_id, deque(maxlen=2)).append(pose)  # the newest, and one due before it

    def fleet(self, now: float, me: str) -> dict[str, tuple[float, float]]:
        """The other robots' latest positions, from poses due at `now` (as tasks)."""
        with self._lock:
            due = {rid: [p for p in poses if not (self._lockstep and p.stamp >= now)]
                   for rid, poses in self._poses.items() if rid != me}
        return {rid: (poses[-1].pose.x, poses[-1].pose.y) for rid, poses in sorted(due.items()) if poses}

    def take(self, now: float) -> tuple[Odometry | None, RgbdFrame | None, PatrolTask | None]:
        """The latest odometry, a frame not taken before, and the newest task due at `now`."""
        with self._lock:
            frame, self.frame = self.frame, None
            due = [t for t in self._tasks if not (self._lockstep and t.stamp >= now)]
            self._tasks = [t for t in self._tasks if t not in due]
            return self.odom, frame, due[-1] if due else None


class Agent:
    """One robot's stack: perception, hazard alerts and responses, patrol, planning, locomotion."""

    def __init__(self, config: AgentConfig, facility: Facility, session: zenoh.Session) -> None:
        self.config = config
        self.facility = facility
        self.keys = keys = Keys(config.site)
        self._session = session
        rid = config.robot_id
        static = OccupancyGrid.from_polygons(*facility.bounds, facility.obstacle_footprints(),
                                             config.grid_resolution)
        self.layer = ObstacleLayer(static, G1_BODY_RADIUS + config.inflation_margin)
        mppi = MPPI(MPPIConfig(seed=config.seed, model_dt=config.period, vx_max=G1_PATROL_SPEED,
                               vy_max=min(0.4, G1_MAX_LATERAL_SPEED), wz_max=min(1.0, G1_MAX_YAW_RATE),
                               robot_radius=G1_BODY_RADIUS))
        self.navigator = Navigator(self.layer, mppi)
        self.legs = Legs(self.navigator)
        self.zone_cells = ZoneCells(static)
        self.patrol = Patrol(facility)
        self.held = HeldGoal(config.robot_id)
        """The control center's goal (perimeter post, backup post, dock), held over the patrol."""
        self.locomotion = make_locomotion(config.locomotion, session, keys, rid, config.policy)
        self._down = False
        """The robot lies fallen (policy backend): it reports mode "fallen" and waits to be stood up."""
        self.alerts = AlertSender(session, keys, rid, state_dir=config.state_dir)
        self.watch = HazardWatch(facility, rid, utc_offset_h=config.utc_offset_h)
        self.shadow = Shadow(rid, facility)
        self.glance = Glance(rid, facility)
        self.lidar_people = LidarPeople(static)
        self._last_scan_stamp = -1.0
        self.perception, self._personnel = None, None
        if config.perception:
            encoder = ReidEncoder()
            if config.personnel_db is not None:
                self._personnel = PersonnelDatabase(config.personnel_db, encoder)
            detector = YoloOnnxDetector(config.yolo_onnx) if config.yolo_onnx else FireSmokeDetector()
            fires = ThermalFireFinder(facility)
            self.perception = Perception(detector, encoder, self._personnel, thermal_fires=fires, solids=fires.solids)
        state_dir = Path(config.state_dir) if config.state_dir else default_state_dir(rid)
        self.thermal_watch = ThermalWatch(facility, BaselineStore(state_dir / "baselines"))
        self.now = 0.0
        """Fleet time of the tick being handled: the stamp of BMS requests, speech, notifications."""
        self.bms = (BmsClient(session, keys, rid, key_of(config.bms_keys, rid), lambda: self.now,
                              state_dir=state_dir, lockstep=config.sync)
                    if config.bms_keys else None)
        self.fire_zones = FireZones(facility, rid, lockstep=config.sync)
        context = ToolContext(robot_id=rid, facility=facility, percepts=Percepts(),
                              mobility=LegsMobility(self.legs, lambda: self.responder.percepts.pose),
                              bms=self.bms or NoBms(lambda: self.now),
                              comms=ZenohComms(session, keys, rid, self.alerts, lambda: self.now, list),
                              thermal_watch=self.thermal_watch, personnel=self._personnel)
        reasoner = make_reasoner(config.reasoner, llm=config.llm())
        # A language model may block for its timeout on every call: one call per tick keeps that bounded.
        budget = Budget(calls_per_tick=1) if config.reasoner == "llm" else Budget()
        self.responder = Responder(rid, context, reasoner, default_orchestra(), self.legs, session, keys,
                                   self.alerts, lambda: self.now, self.fire_zones, budget)
        self.visits: list[CheckpointVisit] = []
        self._at: Checkpoint | None = None
        """The checkpoint reached last."""
        self._exit: Intent | None = None
        """The walk out of a closed zone, while the robot stands in one."""
        self._looks: list[Intent] = []
        """At a checkpoint: the valves still to face and inspect (Patrol.looks)."""
        self._faced_at: float | None = None
        """When the robot came to face the current look's valve."""
        self.drops = DropCounter()
        self._inbox = inbox = _Inbox(lockstep=config.sync)
        self._last_frame_stamp = -1.0
        self._subs = [
            session.declare_subscriber(keys.sensor(rid, "odom"), typed_handler(
                Odometry, lambda _k, m: inbox.put("odom", m), self.drops)),
            session.declare_subscriber(keys.sensor(rid, "rgbd"), typed_handler(
                RgbdFrame, lambda _k, m: inbox.put("frame", m), self.drops)),
            session.declare_subscriber(keys.sensor(rid, "thermal"), typed_handler(
                ThermalFrame, lambda _k, m: inbox.put("thermal", m), self.drops)),
            session.declare_subscriber(keys.sensor(rid, "lidar"), typed_handler(
                LidarScan, lambda _k, m: inbox.put("lidar", m), self.drops)),
            session.declare_subscriber(keys.task(rid), typed_handler(
                PatrolTask, lambda _k, m: inbox.put_task(m), self.drops)),
            session.declare_subscriber(keys.goal(rid), typed_handler(
                GoalTask, lambda _k, m: inbox.put_goal(m), self.drops)),
            # Where the others stand (a fire response waits for its discharge zone to clear): their
            # 2 Hz poses, not their 10 Hz states, which only the control center needs.
            session.declare_subscriber(keys.pose("*"), typed_handler(
                RobotPose, lambda k, m: inbox.put_pose(m) if keys.robot_of(k) == m.robot_id else None, self.drops)),
            # The fleet's fire alerts and ends of responses: which zones another robot may flood.
            session.declare_subscriber(keys.alert("*"), typed_handler(
                Alert, lambda _k, m: self.fire_zones.hear(m), self.drops)),
            session.declare_subscriber(keys.trace("*"), typed_handler(
                TraceStep, lambda k, m: self.fire_zones.hear(m) if keys.robot_of(k) == m.robot_id else None,
                self.drops)),
        ]
        self.reporter = StatePublisher(session, keys, rid, round(config.control_rate / config.state_rate))
        self._token = session.liveliness().declare_token(keys.alive(rid))

    def wait_listeners(self, timeout: float) -> bool:
        """Wait until someone (the control center) subscribes to this robot's state."""
        return self.reporter.wait_listeners(timeout)

    def step(self, tick: ClockTick) -> None:
        """One control period, at the tick's fleet time."""
        self.now = now = tick.stamp
        if tick.sync and not self._inbox.wait_sensors(tick.sensors, now, SENSOR_WAIT_S):
            log.warning("tick %d: sensor data %s did not arrive", tick.tick, tick.sensors)
        odom, frame, task = self._inbox.take(now)
        self.alerts.pump(now)
        if task is not None and task.robot_id == self.config.robot_id and self.held.task is not None:
            self.held.release()  # any PatrolTask ends a goal (docs/PROTOCOL.md, "Goals")
            self.legs.release()
        if task is not None and task.robot_id == self.config.robot_id and task.task_id != self.patrol.task_id:
            unknown = self.patrol.assign(task, now)
            self._looks = []
            if unknown:
                log.warning("task %s names unknown checkpoints %s; skipping them", task.task_id, unknown)
            self.legs.release()
        for goal in self._inbox.take_goals(now):
            if self.held.offer(goal, now):
                log.info("goal %s (%s): to (%.1f, %.1f)", goal.task_id, goal.kind, *goal.goal)
                self.legs.release()
        if self.held.expire(now):
            self.legs.release()
        if odom is None:
            self.locomotion.command(0.0, 0.0, 0.0, now)  # no pose yet: nothing to plan from
            return
        pose = (odom.pose.x, odom.pose.y, odom.pose.yaw)
        velocity = (odom.twist.vx, odom.twist.vy, odom.twist.wz)
        if self._watch_fall(odom, now):
            self.locomotion.command(0.0, 0.0, 0.0, now)  # nothing to walk on until stood up
            self._publish_state(tick.tick, odom, now)
            return
        self.fire_zones.take_in(now)
        self._scan(now)
        looked = None
        if frame is not None and frame.stamp > self._last_frame_stamp:
            self._last_frame_stamp = frame.stamp
            looked = self._sense(frame, now, pose)
        self.responder.refresh(now, self.watch.hour(now), pose, self._checkpoint_at(pose), self._inbox.thermal,
                               self._inbox.fleet(now, self.config.robot_id), self.watch, looked,
                               self.glance.people(now))
        self.responder.step(now)
        self.locomotion.command(*self._drive(pose, velocity, now), now)
        self._publish_state(tick.tick, odom, now)

    def _watch_fall(self, odom: Odometry, now: float) -> bool:
        """Whether the robot lies fallen; alert when it has just fallen."""
        down = self.locomotion.fallen(odom.z)
        if down and not self._down:
            x, y = odom.pose.x, odom.pose.y
            summary = f"{self.config.robot_id} fell at ({x:.1f}, {y:.1f}) and waits to be stood up"
            log.warning("%s", summary)
            self.alerts.raise_alert("robot_fall", (x, y, odom.z), stamp=now, severity=FALL_SEVERITY,
                                    summary=summary, trace=["IMU tilted or pelvis low: fallen", summary])
        elif self._down and not down:
            log.info("standing again at (%.1f, %.1f)", odom.pose.x, odom.pose.y)
            self.legs.release()  # re-plan from where it stands now
        self._down = down
        return down

    def _sense(self, frame: RgbdFrame, now: float,
               pose: tuple[float, float, float]) -> tuple[float, list[Sighting]] | None:
        """Obstacles and hazards in one RGB-D frame; (its stamp, its sightings) when perception ran."""
        try:
            points = obstacle_points(frame)
        except DepthDecodeError as exc:
            self.drops.drop(self.keys.sensor(self.config.robot_id, "rgbd"), exc)
            return None
        changed = self.layer.update(points, now, exclude_xy=pose[:2])
        self.navigator.map_changed(changed)
        if self.perception is None:
            return None
        try:
            sightings = self.perception.rgbd(frame)
        except FrameError as exc:
            self.drops.drop(self.keys.sensor(self.config.robot_id, "rgbd"), exc)
            return None
        thermal = self._inbox.thermal
        if thermal is not None and abs(thermal.stamp - frame.stamp) <= THERMAL_PAIR_S:
            try:
                sightings = self.perception.with_thermal(sightings, thermal)
            except ThermalFrameError as exc:
                self.drops.drop(self.keys.sensor(self.config.robot_id, "thermal"), exc)
        peers = list(self._inbox.fleet(now, self.config.robot_id).values())
        sightings = [s for s in sightings if not _is_peer(s, peers)]
        for a in self.watch.observe(now, sightings):
            self._alert(a, now, rgb_jpeg=frame.rgb_jpeg)
        return frame.stamp, sightings

    def _scan(self, now: float) -> None:
        """The person-sized things in a lidar scan not taken in before, for the glance."""
        scan = self._inbox.lidar
        if self.perception is None or scan is None or scan.stamp <= self._last_scan_stamp:
            return
        self._last_scan_stamp = scan.stamp
        try:
            things = self.lidar_people.find(scan)
        except LidarScanError as exc:
            self.drops.drop(self.keys.sensor(self.config.robot_id, "lidar"), exc)
            return
        self.glance.observe(now, things, self._inbox.fleet(now, self.config.robot_id))

    def _inspect_pipes(self, checkpoint_id: str, now: float) -> None:
        """At a checkpoint: the latest thermal frame against the view's baseline."""
        frame = self._inbox.thermal
        if frame is None or now - frame.stamp > THERMAL_MAX_AGE_S:
            return
        try:
            alerts = self.thermal_watch.inspect(checkpoint_id, frame, now)
        except ThermalFrameError as exc:
            self.drops.drop(self.keys.sensor(self.config.robot_id, "thermal"), exc)
            return
        for a in alerts:
            self._alert(a, now)

    def _alert(self, a: HazardAlert, now: float, rgb_jpeg: bytes = b"") -> None:
        """Alert first (hybrid safety: nothing waits for the reasoning), then respond."""
        alert_id = self.alerts.raise_alert(a.hazard, a.position, stamp=now, severity=a.severity, stage=a.stage,
                                           summary=a.summary, rgb_jpeg=rgb_jpeg,
                                           trace=[f"{a.track_id} confirmed", a.summary])
        self.shadow.alerted(a.hazard, a.track_id)
        self.responder.open_for(a, alert_id, now)

    def _checkpoint_at(self, pose: tuple[float, float, float]) -> str | None:
        at = self._at
        if at is None or math.dist(pose[:2], at.position) > at.radius + AT_CHECKPOINT_M:
            return None
        return at.id

    def _drive(self, pose: tuple[float, float, float], velocity: tuple[float, float, float],
               now: float) -> tuple[float, float, float]:
        """This tick's command: out of a closed zone first, then the leading response, then the
        control center's goal, then an unknown person to keep in sight, then somebody the lidar
        sees and the camera has not named, else the patrol."""
        exit_walk = self._keep_out(pose)
        driver = self.responder.driver()
        held = self.held.intent(pose[:2])
        free = self.perception is not None and driver is None and held is None
        shadow = self.shadow.update(now, self.watch, pose[:2]) if free else None
        glance = self.glance.update(now, self.watch, pose[:2]) if free and shadow is None else None
        if any(x is not None for x in (exit_walk, driver, held, shadow, glance)):
            self.patrol.goal_since = now  # the patrol's clock for the next checkpoint waits too
        if exit_walk is not None:
            return self.legs.drive(KEEP_OUT, exit_walk, pose, velocity)
        if driver is not None:
            return self.legs.drive(driver, driver.intent, pose, velocity)
        if held is not None:
            return self.legs.drive(self.held, held, pose, velocity)
        if shadow is not None:
            return self.legs.drive(self.shadow, shadow, pose, velocity)
        if glance is not None:
            return self.legs.drive(self.glance, glance, pose, velocity)
        return self._patrol(pose, velocity, now)

    def _keep_out(self, pose: tuple[float, float, float]) -> Intent | None:
        """Keep out of zones another robot may flood: the walk out while inside one, else None
        (with the zones kept off the planners' map)."""
        closed = self.fire_zones.closed()
        inside = any(z.contains(*pose[:2]) for z in closed)
        blocked = None if inside or not closed else self.zone_cells.cells(closed)
        self.navigator.map_changed(self.layer.keep_out(blocked))
        if not inside:
            self._exit = None
            return None
        if self._exit is None or self._exit.blocked:
            routes = self.legs.routes
            routes.update(self.layer.inflated, pose[:2])
            out = routes.nearest(~self.layer.inflated & self.zone_cells.outside(closed, EXIT_MARGIN_M))
            self._exit = Intent(goal=out[0]) if out is not None else Intent.hold()
            log.info("zone %s is closed for another robot's fire response: %s",
                     ", ".join(z.id for z in closed), f"leaving it for ({out[0][0]:.1f}, {out[0][1]:.1f})"
                     if out is not None else "no way out, holding")
        return self._exit

    def _patrol(self, pose: tuple[float, float, float], velocity: tuple[float, float, float],
                now: float) -> tuple[float, float, float]:
        patrol = self.patrol
        if patrol.goal is None:
            return 0.0, 0.0, 0.0
        if self._looks:
            return self._look(pose, velocity, now)
        if patrol.reached(pose[0], pose[1]):
            if self._just_visited(patrol.goal.id, now):
                patrol.goal_since = now  # holding at it is not being overdue
                return 0.0, 0.0, 0.0
            visit = CheckpointVisit(robot_id=self.config.robot_id, checkpoint_id=patrol.goal.id, stamp=now)
            self.visits = [*self.visits[-(MAX_RECENT_VISITS - 1):], visit]
            put(self._session, self.keys.checkpoint(self.config.robot_id), visit)
            self._at = patrol.goal
            self._looks = [Intent(face=v) for v in patrol.looks(patrol.goal, pose[2])]
            if self._looks:
                return self._look(pose, velocity, now)
            self._inspect_pipes(patrol.goal.id, now)
            patrol.advance(now)
        elif patrol.overdue(now):
            log.warning("giving up on checkpoint %s for now", patrol.goal.id)
            patrol.advance(now)
        closed = self.fire_zones.closed()
        for _ in patrol.route:  # checkpoints in a zone closed for a discharge wait for the next round
            if not any(z.contains(*patrol.goal.position) for z in closed):
                break
            patrol.advance(now)
        else:
            return 0.0, 0.0, 0.0
        return self.legs.drive(patrol, Intent(goal=patrol.goal.position), pose, velocity)

    def _just_visited(self, checkpoint_id: str, now: float) -> bool:
        """The robot's last visit was to this checkpoint, under REVISIT_S ago."""
        last = self.visits[-1] if self.visits else None
        return last is not None and last.checkpoint_id == checkpoint_id and now - last.stamp < REVISIT_S

    def _look(self, pose: tuple[float, float, float], velocity: tuple[float, float, float],
              now: float) -> tuple[float, float, float]:
        """At a checkpoint: turn to the next valve, inspect the pipes with a thermal frame taken
        once facing it, and move on after the last."""
        if self._checkpoint_at(pose) is None:  # a response walked it away: on to the next checkpoint
            self._looks, self._faced_at = [], None
            self.patrol.advance(now)
            return 0.0, 0.0, 0.0
        look = self._looks[0]
        command = self.legs.drive(self.patrol, look, pose, velocity)
        if not look.arrived:
            return command
        if self._faced_at is None:
            self._faced_at = now
        frame = self._inbox.thermal
        settled = frame is not None and frame.stamp >= self._faced_at + LOOK_SETTLE_S
        if settled or now >= self._faced_at + LOOK_TIMEOUT_S:
            if settled and self._at is not None:
                self._inspect_pipes(self._at.id, now)
            self._looks.pop(0)
            self._faced_at = None
            if not self._looks:
                self.patrol.advance(now)
        return command

    def _publish_state(self, tick: int, odom: Odometry, now: float) -> None:
        self.reporter.publish(tick, lambda: self._state(odom, now), lambda: self.navigator.path_xy)

    def _state(self, odom: Odometry, now: float) -> RobotState:
        held = self.held.task
        goal = self.patrol.goal if held is None else None
        responding = (self._exit is not None or self.responder.busy or held is not None
                      or self.shadow.track_id is not None)
        return RobotState(
            robot_id=self.config.robot_id, stamp=now,
            pose=Pose2D(x=odom.pose.x, y=odom.pose.y, yaw=odom.pose.yaw),
            twist=self.locomotion.last,
            mode="fallen" if self._down else "dispatched" if responding else "patrol" if goal else "idle",
            task_id=held.task_id if held is not None else self.patrol.task_id,
            goal_checkpoint=goal.id if goal else "",
            visited=self.visits,
            battery=odom.battery,
        )

    def close(self) -> None:
        self.locomotion.command(0.0, 0.0, 0.0, 0.0)
        self.locomotion.close()
        self.responder.close()
        self.alerts.close()
        if self.bms is not None:
            self.bms.close()
        if self._personnel is not None:
            self._personnel.close()
        self._token.undeclare()
        self.reporter.close()
        for sub in self._subs:
            sub.undeclare()


def _is_peer(s: Sighting, peers: list[tuple[float, float]]) -> bool:
    """A "person" where another robot of the fleet stands is that robot (a G1 is a humanoid)."""
    return s.kind == "person" and s.world is not None and any(
        math.dist(s.world[:2], p) <= PEER_RADIUS_M for p in peers)


def run(agent: Agent, clock: Clock, stop: threading.Event) -> None:
    """The agent's loop: one step per tick until `stop`."""
    while not stop.is_set():
        tick = clock.wait_tick(0.5)
        if tick is None:
            continue
        agent.step(tick)
        clock.tick_done(tick.tick)


def parse_args(argv: list[str] | None = None) -> tuple[AgentConfig, argparse.Namespace]:
    p = argparse.ArgumentParser(prog="python -m robot_agent", description="One G1 robot agent.")
    p.add_argument("--id", required=True, help="robot id, e.g. g1_0")
    p.add_argument("--facility", default="default", help="facility name or YAML path")
    p.add_argument("--site", default="default")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--sync", action="store_true", help="follow the simulator's ticks")
    p.add_argument("--control-rate", type=float, default=20.0, help="Hz")
    p.add_argument("--locomotion", choices=LOCOMOTION_BACKENDS, default="kinematic",
                   help="kinematic: velocity commands to the body's own walker; policy: run the "
                        "locomotion policy on the body's LowState and send LowCmd PD targets")
    p.add_argument("--policy", default=None, metavar="PATH.npz",
                   help=f"--locomotion policy: the exported policy (default {DEFAULT_POLICY})")
    p.add_argument("--state-dir", default=None, help="alert outbox and sequence (default ~/.cache/safeguard/ID)")
    p.add_argument("--no-perception", action="store_true", help="do not run the hazard detectors")
    p.add_argument("--personnel-db", default=None, help="personnel database (SQLite) to recognise people against")
    p.add_argument("--utc-offset", type=float, default=0.0, help="plant local time minus UTC, hours")
    p.add_argument("--yolo-onnx", default=None, metavar="PATH",
                   help="a YOLOv8 detector exported to ONNX, instead of the project's network")
    p.add_argument("--reasoner", choices=REASONERS, default="planner", help="the decision layer's reasoner")
    p.add_argument("--bms-keys", default=None, metavar="PATH",
                   help="key file with this robot's BMS key (without it the robot cannot act on the plant)")
    llm = p.add_argument_group("the llm reasoner (an OpenAI-compatible chat endpoint with tool calls)")
    llm.add_argument("--llm-url", default=os.environ.get(LLM_ENV["url"]), metavar="URL",
                     help=f"e.g. http://127.0.0.1:11434/v1 for Ollama (default ${LLM_ENV['url']})")
    llm.add_argument("--llm-model", default=os.environ.get(LLM_ENV["model"]), metavar="NAME",
                     help=f"the model the endpoint serves, e.g. qwen2.5:7b-instruct (default ${LLM_ENV['model']})")
    llm.add_argument("--llm-api-key-env", default="", metavar="VAR",
                     help="environment variable holding the endpoint's API key (sent as a Bearer token)")
    llm.add_argument("--llm-timeout", type=float, default=10.0, metavar="S",
                     help="seconds per connect and per read; the control loop may wait this long per decision")
    add_transport_args(p)
    args = p.parse_args(argv)
    try:
        check_id(args.id, "--id")
        Keys(args.site)
    except ValueError as exc:
        p.error(str(exc))
    if not 1.0 <= args.control_rate <= 200.0:
        p.error("--control-rate must be within 1..200 Hz")
    if not -14.0 <= args.utc_offset <= 14.0:
        p.error("--utc-offset must be within -14..14 hours")
    if args.yolo_onnx is not None and not os.path.isfile(args.yolo_onnx):
        p.error(f"--yolo-onnx {args.yolo_onnx} does not exist")
    if args.personnel_db is not None and not os.path.isfile(args.personnel_db):
        p.error(f"--personnel-db {args.personnel_db} does not exist (enrol with python -m robot_agent.memory.personnel)")
    if args.bms_keys is not None:
        try:
            key_of(args.bms_keys, args.id)
        except KeyFileError as exc:
            p.error(f"--bms-keys: {exc}")
    if args.policy is not None and args.locomotion != "policy":
        p.error("--policy needs --locomotion policy")
    if args.locomotion == "policy":
        try:
            load_policy(args.policy or DEFAULT_POLICY)
        except ValueError as exc:
            p.error(f"--policy: {exc}")
    if args.llm_api_key_env and not args.llm_api_key_env.isidentifier():
        p.error(f"--llm-api-key-env {args.llm_api_key_env!r} is not an environment variable name")
    config = AgentConfig(robot_id=args.id, facility=args.facility, site=args.site, seed=args.seed,
                         sync=args.sync, control_rate=args.control_rate, locomotion=args.locomotion,
                         policy=args.policy,
                         state_dir=args.state_dir, perception=not args.no_perception,
                         personnel_db=args.personnel_db, utc_offset_h=args.utc_offset,
                         yolo_onnx=args.yolo_onnx, reasoner=args.reasoner, bms_keys=args.bms_keys,
                         llm_url=args.llm_url, llm_model=args.llm_model, llm_api_key_env=args.llm_api_key_env,
                         llm_timeout_s=args.llm_timeout)
    if args.reasoner == "llm" and (args.llm_url is None or args.llm_model is None):
        p.error(f"--reasoner llm needs --llm-url and --llm-model (or ${LLM_ENV['url']} and ${LLM_ENV['model']})")
    try:
        config.llm()
    except ValueError as exc:
        p.error(f"--llm-*: {exc}")
    return config, args


def main(argv: list[str] | None = None) -> int:
    config, args = parse_args(argv)
    logging.basicConfig(level=logging.INFO,
                        format=f"%(asctime)s {config.robot_id} %(levelname)s %(message)s")
    faulthandler.enable()  # a native crash (onnxruntime, OpenCV) prints every thread's stack into the run's log
    try:
        facility = load_facility(config.facility)
        transport = transport_from_args(args)
    except (FacilityError, ValueError, OSError) as exc:
        log.error("%s", exc)
        return 2
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    with open_session(transport) as session:
        try:
            agent = Agent(config, facility, session)
        except (FileNotFoundError, ValueError) as exc:  # weights or personnel database unusable
            log.error("%s", exc)
            return 2
        if config.sync and not agent.wait_listeners(LISTENER_WAIT_S):
            log.warning("nobody subscribes to our state after %.0f s; joining the ticks anyway",
                        LISTENER_WAIT_S)
        clock: Clock = (SyncClock(session, agent.keys, config.robot_id) if config.sync
                        else RealtimeClock(config.period))
        log.info("agent %s up (%s)", config.robot_id, "sync" if config.sync else "real time")
        try:
            run(agent, clock, stop)
        finally:
            clock.close()
            agent.close()
            log.info("agent %s stopped; bad messages dropped: %d", config.robot_id, DropCounter.total)
    return 0
