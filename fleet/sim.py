"""`python -m fleet.sim`: the simulated plant and its G1 robots on the Zenoh wire.

One control tick (1 / --control-rate seconds) goes:
  1. publish each robot's Odometry, its RgbdFrame on camera ticks, its ThermalFrame on
     thermal ticks and its LidarScan on lidar ticks;
  2. publish ClockTick (and SimStatus once per simulated second);
  3. in --sync, wait until every sync participant has sent TickDone for this tick;
     in real time, sleep until the tick's wall-clock deadline;
  4. apply each robot's latest VelocityCommand (zero once it is older than 0.5 s of fleet
     time: the watchdog) and advance the locomotion by one tick. With `--locomotion policy`
     the robots are full-dynamics G1s instead (fleet/dynamics.py): the tick's physics runs at
     200 Hz and every 20 ms exchanges LowState and LowCmd with the agents (fleet/low_level.py).
So what a participant sends while handling tick n moves the robots before tick n+1.
Stamps are simulation seconds from 0 under --sync and Unix time (start time plus simulation
time) otherwise.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; must precede importing mujoco

import argparse
import dataclasses
import faulthandler
import logging
import math
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
import zenoh

from fleet.battery import Battery, BatteryConfig
from fleet.bms import DEFAULT_MAX_SKEW_S, Actuators, AuditLog, Bms, BmsNode, default_audit_path
from fleet.hazards.groundtruth import GroundTruth, ground_truth
from fleet.hazards.manager import Hazards
from fleet.locomotion import LOCOMOTION_BACKENDS, make_locomotion
from fleet.low_level import LowLevelLink
from fleet.scenarios import SCENARIOS, make_scenario
from fleet.sensors import CameraConfig, RgbdCamera, odometry
from fleet.lidar import Lidar, LidarConfig
from fleet.thermal import SegmentationCamera, ThermalCamera, ThermalConfig
from fleet.truth import TruthLog
from fleet.world import MAX_ROBOTS, build_world
from shared.clock import TickBarrier
from shared.codec import encode
from shared.facility import Facility, FacilityError, load_facility
from shared.keys import DEFAULT_SITE, Keys
from shared.locomotion_policy import PHYSICS_DT
from shared.messages import (
    ClockTick,
    Pose2D,
    RobotSimStats,
    SimStatus,
    VelocityCommand,
    check_id,
)
from shared.signing import KeyFileError, load_keys
from shared.transport import (
    DropCounter,
    TransportConfig,
    add_transport_args,
    declare_publisher,
    declare_sensor_publisher,
    open_session,
    wait_matched,
    transport_from_args,
    typed_handler,
)

log = logging.getLogger("fleet.sim")

EXIT_NO_PARTICIPANTS = 3
"""Exit status when --sync participants did not all join in time."""


@dataclass(frozen=True)
class SimConfig:
    """What `fleet.sim` simulates and how it keeps time."""

    facility: str = "default"
    """Facility name (a file in shared/facilities) or path to a facility YAML file."""
    robots: int = 3
    """Number of G1 robots."""
    robot_prefix: str = "g1_"
    """Robot ids are this prefix plus 0..robots-1."""
    seed: int = 0
    """Seed of every random choice in the simulator."""
    duration: float = 0.0
    """Simulated seconds to run; 0 runs until SIGTERM or Ctrl-C."""
    sync: bool = False
    """Advance a tick only after every sync participant has reported it done."""
    sync_participants: int | None = None
    """Participants to wait for before tick 0 under --sync; None means robots + 1."""
    sync_join_timeout: float = 120.0
    """Wall seconds to wait for the participants before giving up."""
    site: str = DEFAULT_SITE
    """Site id, the key-expression chunk after `safeguard/`."""
    control_rate: float = 20.0
    """Control ticks per simulated second."""
    camera_rate: float = 5.0
    """RGB-D frames per simulated second and robot."""
    cameras: bool = True
    """Render and publish RGB-D frames."""
    camera: CameraConfig = field(default_factory=CameraConfig)
    """Head-camera resolution and encoding."""
    thermal: bool = True
    """Render and publish ThermalFrames (only with `cameras`: --no-cameras turns both off)."""
    thermal_rate: float = 9.0
    """Thermal frames per simulated second and robot, rounded to whole ticks."""
    thermal_camera: ThermalConfig = field(default_factory=ThermalConfig)
    lidar: bool = True
    """Cast and publish each robot's LidarScan (rays are cheap: on even with --no-cameras)."""
    lidar_rate: float = 10.0
    """Lidar scans per simulated second and robot, rounded to whole ticks (the MID-360's 10 Hz)."""
    lidar_config: LidarConfig = field(default_factory=LidarConfig)
    scenario: str = "patrol"
    """Hazard schedule, one of fleet.scenarios.SCENARIOS."""
    locomotion: str = "kinematic"
    """Locomotion backend, one of fleet.locomotion.LOCOMOTION_BACKENDS."""
    g1_model: str | None = None
    """A G1 MJCF file; None uses fleet/assets/g1.xml."""
    command_timeout: float = 0.5
    """Fleet seconds after which a robot's last VelocityCommand counts as zero."""
    status_period: float = 1.0
    """Simulated seconds between SimStatus messages."""
    truth: str | None = None
    """Write the ground-truth event log (fleet/truth.py) to this JSONL file; None: none."""
    bms_keys: str | None = None
    """Key file of the senders the BMS trusts (shared/signing.py); None: it answers `status` only."""
    bms_audit: str | None = None
    """The BMS's append-only audit log (JSONL); None: ~/.cache/safeguard/fleet/bms_audit.jsonl."""
    bms_max_skew: float = DEFAULT_MAX_SKEW_S
    """Fleet seconds a BMS request's stamp may lie from the simulator's clock, either way."""
    actuator_faults: tuple[str, ...] = ()
    """Suppression systems offline and valves not responding for the whole run."""
    actuator_fault_rate: float = 0.0
    """Probability that each actuator the scenario's hazards call for fails (fleet/scenarios.py)."""
    battery: BatteryConfig = field(default_factory=BatteryConfig)
    """Every robot's battery and the docks' chargers (fleet/battery.py)."""
    pushes: tuple[tuple[str, float, float, float], ...] = ()
    """(robot id, simulated s, fx N, fy N): horizontal pushes on a policy robot's pelvis, 0.2 s each."""

    @property
    def robot_ids(self) -> list[str]:
        return [f"{self.robot_prefix}{i}" for i in range(self.robots)]

    @property
    def dt(self) -> float:
        """Seconds per control tick."""
        return 1.0 / self.control_rate

    @property
    def camera_every(self) -> int:
        """Ticks between camera frames."""
        return max(1, round(self.control_rate / self.camera_rate))

    @property
    def thermal_every(self) -> int:
        """Ticks between thermal frames."""
        return max(1, round(self.control_rate / self.thermal_rate))

    @property
    def lidar_every(self) -> int:
        """Ticks between lidar scans."""
        return max(1, round(self.control_rate / self.lidar_rate))

    @property
    def thermal_on(self) -> bool:
        return self.cameras and self.thermal

    @property
    def status_every(self) -> int:
        """Ticks between SimStatus messages."""
        return max(1, round(self.status_period * self.control_rate))

    @property
    def total_ticks(self) -> int | None:
        """Ticks in the run, None when it runs until stopped."""
        return round(self.duration * self.control_rate) if self.duration > 0 else None

    @property
    def participants(self) -> int:
        """Sync participants to wait for before tick 0."""
        return self.robots + 1 if self.sync_participants is None else self.sync_participants


class Simulator:
    """The plant, its robots and their sensors, advanced one control tick at a time.

    Thread-safe where it must be: `on_command` may be called from Zenoh's threads while the
    loop runs `sense` and `advance`.
    """

    def __init__(self, config: SimConfig, facility: Facility) -> None:
        self.config = config
        self.world = build_world(facility, config.robot_ids, config.g1_model)
        self.data = mujoco.MjData(self.world.model)
        rng = np.random.default_rng(config.seed)
        self.locomotion = make_locomotion(config.locomotion, self.world, self.data, rng=rng)
        for rid, at, fx, fy in config.pushes:
            self.locomotion.push(rid, at, (fx, fy))  # parse_args allows --push with policy only
        docks = [d.position for d in facility.docks]
        self.batteries = {rid: Battery(config.battery, docks, self.locomotion.distance(rid))
                          for rid in self.locomotion.robot_ids}
        self.camera = (RgbdCamera(self.world.model, self.world.index.robots, config.camera)
                       if config.cameras else None)
        # Hazards and thermal noise draw from their own seeded streams, so adding them leaves
        # the locomotion's random sequence as it was.
        self.scenario = make_scenario(config.scenario, facility, config.seed,
                                      actuator_fault_rate=config.actuator_fault_rate)
        self.hazards = Hazards(self.world, self.scenario)
        self.actuators = Actuators(self.hazards, self.scenario.actuator_faults)
        for actuator in config.actuator_faults:
            self.actuators.set_fault(actuator)
        self.plant_lock = threading.RLock()
        """Held while the hazards change or are read: the BMS acts on them from Zenoh's threads."""
        self._segmentation: SegmentationCamera | None = None
        self.thermal = (ThermalCamera(self.world.model, config.thermal_camera,
                                      rng=np.random.default_rng([config.seed, 0x7E4]),
                                      segmentation=self.segmentation)
                        if config.thermal_on else None)
        self.lidar = (Lidar(self.world.model, config.lidar_config, rng=np.random.default_rng([config.seed, 0x11DA]))
                      if config.lidar else None)
        self.hazards.update(self.data, 0.0)
        mujoco.mj_kinematics(self.world.model, self.data)
        self.tick = 0
        self.stamp0 = 0.0
        """Fleet time of tick 0: 0 under --sync, the Unix start time in real time."""
        self._lock = threading.Condition()
        self._commands: dict[str, tuple[VelocityCommand, float]] = {}
        self.truth: TruthLog | None = None
        """Observes the hazards after every tick when set."""

    @property
    def robot_ids(self) -> tuple[str, ...]:
        return self.locomotion.robot_ids

    @property
    def segmentation(self) -> SegmentationCamera:
        """The segmentation renderer (created on first use)."""
        if self._segmentation is None:
            self._segmentation = SegmentationCamera(self.world.model)
        return self._segmentation

    # ---------------------------------------------------------------- hazard control
    # Direct control for tests and tools (over Zenoh, fleet/bms.py acts); each acts at the current tick.

    def suppress(self, zone_id: str) -> list[str]:
        """Discharge the zone's suppression; the ids of the fires it hits."""
        return self.hazards.suppress(zone_id)

    def isolate(self, circuit_id: str) -> list[str]:
        """Isolate a power circuit; the ids of the electrical fires it fed (they stop growing)."""
        return self.hazards.isolate(circuit_id)

    def reset_valve(self, valve_id: str) -> bool:
        """Remote valve reset: its hot spot relaxes over ~5 minutes; False if it had no fault."""
        return self.hazards.reset_valve(valve_id)

    def ground_truth(self, robot_id: str, camera: str = "rgb") -> GroundTruth:
        """Fire, smoke and person masks and boxes and the true temperature map as `robot_id`'s
        head camera sees them now ("rgb": the RGB-D intrinsics; "thermal": the Lepton's).

        For training and scoring only: agents never see it, and it is not on the wire.
        """
        robot = self.world.index.robot(robot_id)
        if camera == "rgb":
            from fleet.sensors import d455_intrinsics
            k = (self.camera.intrinsics if self.camera is not None
                 else d455_intrinsics(self.config.camera.width, self.config.camera.height))
        elif camera == "thermal":
            from fleet.thermal import lepton_intrinsics
            c = self.config.thermal_camera
            k = lepton_intrinsics(c.width, c.height, c.hfov_deg)
        else:
            raise ValueError(f"camera must be 'rgb' or 'thermal', got {camera!r}")
        return ground_truth(self.hazards, self.segmentation, self.data, robot, k, camera, self.stamp)

    @property
    def sim_time(self) -> float:
        """Simulated seconds since tick 0."""
        return self.tick * self.config.dt

    @property
    def stamp(self) -> float:
        """Fleet time of the current tick."""
        return self.stamp0 + self.sim_time

    def on_command(self, cmd: VelocityCommand) -> None:
        """Keep a robot's latest command with the fleet time it arrived at."""
        if cmd.robot_id not in self.robot_ids:
            return
        with self._lock:
            self._commands[cmd.robot_id] = (cmd, self.stamp)
            self._lock.notify_all()

    def wait_commands(self, robot_ids: set[str], timeout: float) -> set[str]:
        """Wait until each robot's latest command is stamped with this tick; returns the late.

        Sync mode: an agent sends its command before its TickDone, but Zenoh orders messages
        per key, not across keys, so the TickDone may overtake the command.
        """
        def late() -> set[str]:
            return {r for r in robot_ids
                    if r not in self._commands or self._commands[r][0].stamp < self.stamp}

        with self._lock:
            self._lock.wait_for(lambda: not late(), timeout)
            return late()

    def sense(self) -> list[tuple[str, str, object]]:
        """This tick's sensor messages as (robot_id, sensor kind, message)."""
        stamp = self.stamp
        out: list[tuple[str, str, object]] = []
        for rid in self.robot_ids:
            odom = odometry(rid, stamp, self.locomotion.state(rid))
            out.append((rid, "odom", dataclasses.replace(odom, battery=self.batteries[rid].level)))
        if self.lidar is not None and self.tick % self.config.lidar_every == 0:
            for rid in self.robot_ids:
                s = self.locomotion.state(rid)
                out.append((rid, "lidar", self.lidar.scan(self.data, rid, s.x, s.y, s.yaw, stamp)))
        if self.camera is not None and self.tick % self.config.camera_every == 0:
            for robot in self.world.index.robots:
                out.append((robot.robot_id, "rgbd", self.camera.capture(self.data, robot, stamp)))
        if self.thermal is not None and self.tick % self.config.thermal_every == 0:
            temps = self.hazards.geom_temperatures(self.data)
            for robot in self.world.index.robots:
                try:
                    frame = self.thermal.capture(self.data, robot, stamp, temps, self.hazards.emissivity,
                                                 self.hazards.ambient, self.hazards.puffs)
                except ValueError as exc:  # a non-finite temperature: refuse the frame
                    log.error("tick %d: thermal frame of %s refused: %s", self.tick, robot.robot_id, exc)
                    continue
                out.append((robot.robot_id, "thermal", frame))
        return out

    def advance(self) -> None:
        """Apply the latest commands (watchdog: stale ones count as zero) and step one tick."""
        with self._lock:
            commands = dict(self._commands)
        now = self.stamp
        for rid in self.robot_ids:
            twist = (0.0, 0.0, 0.0)
            if rid in commands and not self.batteries[rid].empty:  # a flat robot stands still
                cmd, received = commands[rid]
                # A command stamped in the future (clock skew) ages from its arrival instead.
                if now - min(cmd.stamp, received) <= self.config.command_timeout:
                    twist = (cmd.twist.vx, cmd.twist.vy, cmd.twist.wz)
            self.locomotion.command(rid, *twist)
        self.locomotion.step(self.config.dt)
        for rid, battery in self.batteries.items():
            s = self.locomotion.state(rid)
            battery.update(self.config.dt, self.locomotion.distance(rid), (s.x, s.y))
        with self.plant_lock:  # a BMS request sees the plant before this tick or after it
            self.tick += 1
            self.hazards.update(self.data, self.sim_time)
            mujoco.mj_kinematics(self.world.model, self.data)  # hazard bodies moved
            self.observe_truth()

    def observe_truth(self) -> None:
        """Log this tick's hazard changes to the truth log, if one is open."""
        if self.truth is not None:
            states = {rid: self.locomotion.state(rid) for rid in self.robot_ids}
            self.truth.observe(self.sim_time, self.hazards, {rid: (s.x, s.y) for rid, s in states.items()})

    def stats(self) -> list[RobotSimStats]:
        """Ground-truth per-robot counters."""
        out = []
        for rid in self.robot_ids:
            s = self.locomotion.state(rid)
            out.append(RobotSimStats(robot_id=rid, collisions=self.locomotion.collisions(rid),
                                     distance=self.locomotion.distance(rid),
                                     pose=Pose2D(x=s.x, y=s.y, yaw=s.yaw), falls=self.locomotion.falls(rid),
                                     resets=self.locomotion.resets(rid), fallen=self.locomotion.fallen(rid)))
        return out

    def close(self) -> None:
        if self.camera is not None:
            self.camera.close()
        if self._segmentation is not None:
            self._segmentation.close()


class SimNode:
    """The simulator's side of the wire: publishers and the command subscriber."""

    def __init__(self, sim: Simulator, session: zenoh.Session, keys: Keys, lossless: bool,
                 bms: Bms | None = None) -> None:
        """Declare publishers and the command subscriber.

        Args:
            sim: the simulator whose messages go out.
            session: an open Zenoh session.
            keys: key builders of the site.
            lossless: block instead of dropping sensor data under congestion (sync runs
                must see every frame to be reproducible).
            bms: the plant's BMS to serve (its state goes out with every SimStatus); None: none.
        """
        self.sim = sim
        self.bms = BmsNode(bms, session, keys) if bms is not None else None
        self.keys = keys
        self.drops = DropCounter()
        self.published = 0
        kinds = ("odom", "rgbd") + ("thermal",) * (sim.thermal is not None) + ("lidar",) * (sim.lidar is not None)
        self._pubs = {
            (rid, kind): declare_sensor_publisher(session, keys.sensor(rid, kind), lossless=lossless)
            for rid in sim.robot_ids for kind in kinds
        }
        self._clock = declare_publisher(session, keys.clock)
        self._last_clock = b""
        self._status = declare_publisher(session, keys.sim_status)

        def on_cmd(key: str, cmd: VelocityCommand) -> None:
            if keys.robot_of(key) != cmd.robot_id:
                log.warning("dropped VelocityCommand for %s on %s", cmd.robot_id, key)
                self.drops.count += 1
                return
            sim.on_command(cmd)

        self._cmd_sub = session.declare_subscriber(
            keys.cmd_vel("*"), typed_handler(VelocityCommand, on_cmd, self.drops))

    def wait_subscribers(self, timeout: float) -> bool:
        """Wait until every robot's odom and rgbd topics have a subscriber (see wait_matched).

        Thermal and lidar topics are not waited for: an agent without perception takes neither,
        and the wait would hold its sync run for the full timeout.
        """
        return wait_matched([p for (_, kind), p in self._pubs.items() if kind in ("odom", "rgbd")], timeout)

    def publish_tick(self, sync: bool) -> None:
        """Publish this tick's sensor data, then its ClockTick."""
        kinds = set()
        with self.sim.plant_lock:  # a BMS request must not change the hazards mid-frame
            messages = self.sim.sense()
        for rid, kind, msg in messages:
            self._pubs[(rid, kind)].put(encode(msg))
            kinds.add(kind)
            self.published += 1
        self._last_clock = encode(ClockTick(tick=self.sim.tick, stamp=self.sim.stamp, sync=sync,
                                            sensors=sorted(kinds)))
        self._clock.put(self._last_clock)
        self.published += 1

    def resend_clock(self) -> None:
        """Publish the current tick's ClockTick again."""
        if self._last_clock:
            self._clock.put(self._last_clock)

    def publish_status(self, rtf: float, finished: bool = False) -> None:
        """Publish SimStatus for the current tick with the given real-time factor."""
        status = SimStatus(stamp=self.sim.stamp, tick=self.sim.tick, real_time_factor=min(rtf, 1e6),
                           robots=self.sim.stats(), finished=finished)
        self._status.put(encode(status))
        if self.bms is not None:
            self.bms.publish_state()

    def close(self) -> None:
        if self.bms is not None:
            self.bms.close()
        self._cmd_sub.undeclare()
        for pub in (*self._pubs.values(), self._clock, self._status):
            pub.undeclare()


def run_ticks(node: SimNode, ticks: int) -> None:
    """Run `ticks` control ticks as fast as possible: no pacing, no sync wait (benchmarks)."""
    for _ in range(ticks):
        node.publish_tick(sync=False)
        node.sim.advance()


def run(config: SimConfig, transport: TransportConfig, stop: threading.Event) -> int:
    """Run the simulator until the duration is reached or `stop` is set; returns the exit status."""
    facility = load_facility(config.facility)
    keys = Keys(config.site)
    sim = Simulator(config, facility)
    try:
        if config.truth is not None:
            try:
                faults = {"suppression_offline": sim.actuators.offline,
                          "valves_unresponsive": sim.actuators.unresponsive}
                sim.truth = TruthLog.open(Path(config.truth), facility, config.scenario, config.seed,
                                          sim.robot_ids, faults)
            except OSError as exc:
                raise RuntimeError(f"--truth {config.truth}: {exc.strerror}") from None
            sim.observe_truth()
        with open_session(transport) as session:
            node = SimNode(sim, session, keys, lossless=config.sync, bms=_bms(sim, config))
            barrier = TickBarrier(session, keys) if config.sync else None
            link = (LowLevelLink(session, keys, sim.locomotion, lambda t: sim.stamp0 + t,
                                 (lambda: barrier.participants) if barrier is not None else None, node.drops,
                                 sync_timeout=COMMAND_WAIT_S)
                    if config.locomotion == "policy" else None)
            try:
                cameras = (f"{config.camera.width}x{config.camera.height} at "
                           f"{config.control_rate / config.camera_every:g} Hz" if config.cameras else "off")
                thermal = (f"{config.thermal_camera.width}x{config.thermal_camera.height} at "
                           f"{config.control_rate / config.thermal_every:g} Hz" if config.thermal_on else "off")
                lidar = (f"{config.lidar_config.beams} beams at {config.control_rate / config.lidar_every:g} Hz"
                         if config.lidar else "off")
                log.info("facility %s, robots %s, %s at %g Hz, cameras %s, thermal %s, lidar %s, scenario %s",
                         facility.name, ",".join(sim.robot_ids), "sync" if config.sync else "real time",
                         config.control_rate, cameras, thermal, lidar, config.scenario)
                if barrier is not None:
                    if not _wait_participants(barrier, config, stop):
                        return EXIT_NO_PARTICIPANTS
                    if not (node.wait_subscribers(SUBSCRIBER_WAIT_S)
                            and (link is None or link.wait_subscribers(SUBSCRIBER_WAIT_S))):
                        log.warning("some robots' sensor topics have no subscriber after %.0f s",
                                    SUBSCRIBER_WAIT_S)
                _loop(sim, node, barrier, stop)
                log.info("stopped at tick %d (t=%.2f s); bad messages dropped: %d",
                         sim.tick, sim.sim_time, node.drops.count + (barrier.drops.count if barrier else 0))
            finally:
                if link is not None:
                    link.close()
                if barrier is not None:
                    barrier.close()
                node.close()
    finally:
        if sim.truth is not None:
            sim.truth.close(sim.sim_time)
        sim.close()
    return 0


def _bms(sim: Simulator, config: SimConfig) -> Bms:
    """The plant's BMS, trusting the senders of `config.bms_keys`, clocked by the ticks."""
    trusted = load_keys(config.bms_keys) if config.bms_keys else None
    if trusted is None:
        log.warning("no --bms-keys: the BMS answers status requests only")
    audit = AuditLog(config.bms_audit or default_audit_path())
    return Bms(sim.actuators, lambda: sim.stamp, sim.plant_lock, trusted, audit, config.bms_max_skew)


COMMAND_WAIT_S = 30.0
"""Sync mode: how long to wait for a participant's command after its TickDone. Long: keeping
the previous command makes the run depend on the machine's load (see the agent's SENSOR_WAIT_S)."""
SUBSCRIBER_WAIT_S = 10.0
"""How long sync mode waits for the agents' sensor subscriptions before tick 0."""


def _wait_participants(barrier: TickBarrier, config: SimConfig, stop: threading.Event) -> bool:
    expected = config.participants
    log.info("waiting up to %.0f s for %d sync participants", config.sync_join_timeout, expected)
    deadline = time.monotonic() + config.sync_join_timeout
    while not stop.is_set():
        if barrier.wait_participants(expected, timeout=0.1):
            log.info("sync participants: %s", ", ".join(sorted(barrier.participants)))
            return True
        if time.monotonic() > deadline:
            print(f"fleet.sim: only {len(barrier.participants)} of {expected} sync participants "
                  f"({sorted(barrier.participants)}) joined within {config.sync_join_timeout:.0f} s; "
                  f"start the robot agents and the control center with --sync, or pass "
                  f"--sync-participants", file=sys.stderr)
            return False
    return True  # stopped while waiting: the loop sees `stop` and ends at once


def _loop(sim: Simulator, node: SimNode, barrier: TickBarrier | None, stop: threading.Event) -> None:
    cfg = sim.config
    sim.stamp0 = 0.0 if cfg.sync else time.time()
    start = time.monotonic()
    status_wall, status_sim = start, 0.0
    total = cfg.total_ticks
    while not stop.is_set():
        node.publish_tick(sync=cfg.sync)
        if sim.tick % cfg.status_every == 0:
            now = time.monotonic()
            rtf = (sim.sim_time - status_sim) / max(now - status_wall, 1e-9)
            node.publish_status(rtf if sim.tick else 0.0)
            status_wall, status_sim = now, sim.sim_time
        if barrier is not None:
            _wait_done(barrier, sim.tick, stop, node.resend_clock)
            late = sim.wait_commands(barrier.participants & set(sim.robot_ids), COMMAND_WAIT_S)
            if late:
                log.warning("tick %d: no command from %s; keeping their previous one", sim.tick,
                            ", ".join(sorted(late)))
        else:
            stop.wait(max(0.0, start + (sim.tick + 1) * cfg.dt - time.monotonic()))
        if stop.is_set():
            return
        sim.advance()
        if total is not None and sim.tick >= total:
            wall = time.monotonic() - start
            node.publish_status(sim.sim_time / max(wall, 1e-9), finished=True)
            log.info("finished %.2f simulated s in %.2f wall s (RTF %.2f)", sim.sim_time, wall,
                     sim.sim_time / max(wall, 1e-9))
            return


def _wait_done(barrier: TickBarrier, tick: int, stop: threading.Event, resend: Callable[[], None]) -> None:
    waited = 0.0
    while not stop.is_set():
        laggards = barrier.wait_done(tick, timeout=0.1)
        if not laggards:
            return
        waited += 0.1
        if round(waited * 10) % 10 == 0:
            # A participant whose clock subscription was still on its way missed the tick;
            # participants ignore ticks they have already seen, so re-sending is safe.
            resend()
        if waited >= 10.0:  # say who holds the run up, every 10 s
            log.warning("tick %d: still waiting for %s", tick, ", ".join(sorted(laggards)))
            waited = 0.0


# ---------------------------------------------------------------- command line


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m fleet.sim", description=__doc__.splitlines()[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--facility", default="default", metavar="NAME|PATH",
                   help="facility name in shared/facilities or path to a facility YAML file")
    p.add_argument("--robots", type=int, default=3, metavar="N", help="number of G1 robots")
    p.add_argument("--robot-prefix", default="g1_", help="robot ids are PREFIX0..PREFIX{N-1}")
    p.add_argument("--seed", type=int, default=0, help="seed of every random choice")
    p.add_argument("--duration", type=float, default=0.0, metavar="SIM_SECONDS",
                   help="simulated seconds to run; 0 runs until SIGTERM/Ctrl-C")
    p.add_argument("--sync", action="store_true",
                   help="advance a tick only when every sync participant has reported it done")
    p.add_argument("--sync-participants", type=int, default=None, metavar="K",
                   help="participants to wait for before tick 0 (default: robots + 1)")
    p.add_argument("--site", default=DEFAULT_SITE, help="site id in the key expressions")
    p.add_argument("--control-rate", type=float, default=20.0, metavar="HZ", help="control ticks per second")
    p.add_argument("--camera-rate", type=float, default=5.0, metavar="HZ", help="RGB-D frames per second")
    p.add_argument("--camera-width", type=int, default=160, metavar="PX")
    p.add_argument("--camera-height", type=int, default=120, metavar="PX")
    p.add_argument("--jpeg-quality", type=int, default=80, metavar="Q", help="RGB JPEG quality 1..100")
    p.add_argument("--no-cameras", action="store_true",
                   help="do not render or publish camera frames (RGB-D and thermal)")
    p.add_argument("--thermal-rate", type=float, default=9.0, metavar="HZ",
                   help="thermal frames per second, rounded to whole control ticks")
    p.add_argument("--no-thermal", action="store_true", help="do not render or publish thermal frames")
    p.add_argument("--lidar-rate", type=float, default=10.0, metavar="HZ",
                   help="lidar scans per second, rounded to whole control ticks")
    p.add_argument("--no-lidar", action="store_true", help="do not cast or publish lidar scans")
    p.add_argument("--scenario", choices=SCENARIOS, default="patrol",
                   help="seeded hazard schedule (fleet/scenarios.py)")
    p.add_argument("--locomotion", choices=LOCOMOTION_BACKENDS, default="kinematic")
    p.add_argument("--g1-model", default=None, metavar="PATH",
                   help="a G1 MJCF file (default: the project's fleet/assets/g1.xml)")
    p.add_argument("--truth", default=None, metavar="PATH.jsonl",
                   help="write the ground-truth event log here (for scoring; fleet/truth.py)")
    p.add_argument("--bms-keys", default=None, metavar="PATH",
                   help="key file of the senders the BMS trusts; without it the BMS answers status only")
    p.add_argument("--bms-audit", default=None, metavar="PATH.jsonl",
                   help="the BMS's audit log (default ~/.cache/safeguard/fleet/bms_audit.jsonl)")
    p.add_argument("--bms-max-skew", type=float, default=DEFAULT_MAX_SKEW_S, metavar="S",
                   help="fleet seconds a BMS request's stamp may lie from the simulator's clock")
    p.add_argument("--actuator-fault", action="append", default=[], metavar="ID",
                   help="a suppression system offline or a valve not responding, all run (repeatable)")
    p.add_argument("--actuator-fault-rate", type=float, default=0.0, metavar="P",
                   help="probability that each actuator the scenario's hazards call for fails")
    p.add_argument("--battery-drain-scale", type=float, default=1.0, metavar="K",
                   help="batteries drain K times faster than a G1's (~2 h of walking on 9000 mAh)")
    p.add_argument("--battery-charge-scale", type=float, default=1.0, metavar="K",
                   help="batteries charge K times faster than on a G1's charger (~2 h from empty)")
    p.add_argument("--battery-initial", type=float, default=1.0, metavar="LEVEL",
                   help="every robot's state of charge at the start, 0..1")
    p.add_argument("--push", nargs=4, action="append", default=[], metavar=("ROBOT", "T", "FX", "FY"),
                   help="--locomotion policy: push ROBOT's pelvis with (FX, FY) N for 0.2 s from "
                        "simulated second T (repeatable)")
    add_transport_args(p)
    return p


def parse_args(argv: Sequence[str] | None = None) -> tuple[SimConfig, TransportConfig]:
    """Parse and validate the command line; exits with a usage error on bad flags."""
    p = build_parser()
    a = p.parse_args(argv)
    if not 1 <= a.robots <= MAX_ROBOTS:
        p.error(f"--robots must be 1..{MAX_ROBOTS}, got {a.robots}")
    try:
        check_id(f"{a.robot_prefix}{a.robots - 1}", "robot id")
        check_id(a.site, "--site")
    except ValueError as exc:
        p.error(str(exc))
    if a.seed < 0:
        p.error(f"--seed must be >= 0, got {a.seed}")
    if not 0 < a.control_rate <= 1000 or not math.isfinite(a.control_rate):
        p.error(f"--control-rate must be in (0, 1000] Hz, got {a.control_rate}")
    if not 0 < a.camera_rate <= a.control_rate:
        p.error(f"--camera-rate must be in (0, --control-rate={a.control_rate}] Hz, got {a.camera_rate}")
    if not math.isfinite(a.duration) or a.duration < 0:
        p.error(f"--duration must be >= 0 simulated seconds, got {a.duration}")
    if 0 < a.duration < 1.0 / a.control_rate:
        p.error(f"--duration {a.duration} is shorter than one tick ({1.0 / a.control_rate} s)")
    if a.sync_participants is not None:
        if not a.sync:
            p.error("--sync-participants needs --sync")
        if a.sync_participants < 0:
            p.error(f"--sync-participants must be >= 0, got {a.sync_participants}")
    if not (16 <= a.camera_width <= 1920 and 16 <= a.camera_height <= 1200):
        p.error(f"--camera-width/--camera-height must be 16..1920 x 16..1200, "
                f"got {a.camera_width}x{a.camera_height}")
    if not 0 < a.thermal_rate <= a.control_rate:
        p.error(f"--thermal-rate must be in (0, --control-rate={a.control_rate}] Hz, got {a.thermal_rate}")
    if not 0 < a.lidar_rate <= a.control_rate:
        p.error(f"--lidar-rate must be in (0, --control-rate={a.control_rate}] Hz, got {a.lidar_rate}")
    if not 1 <= a.jpeg_quality <= 100:
        p.error(f"--jpeg-quality must be 1..100, got {a.jpeg_quality}")
    if a.g1_model is not None and not Path(a.g1_model).is_file():
        p.error(f"--g1-model {a.g1_model}: no such file")
    if a.truth is not None and not Path(a.truth).resolve().parent.is_dir():
        p.error(f"--truth {a.truth}: no such folder")
    try:
        facility = load_facility(a.facility)
    except FacilityError as exc:
        p.error(f"--facility: {exc}")
    _check_bms_args(p, a, facility)
    pushes = _check_pushes(p, a)
    try:
        battery = BatteryConfig(drain_scale=a.battery_drain_scale, charge_scale=a.battery_charge_scale,
                                initial=a.battery_initial)
    except ValueError as exc:
        p.error(f"--battery-*: {exc}")
    try:
        transport = transport_from_args(a)
    except (ValueError, OSError) as exc:
        p.error(str(exc))
    config = SimConfig(
        facility=a.facility, robots=a.robots, robot_prefix=a.robot_prefix, seed=a.seed,
        duration=a.duration, sync=a.sync, sync_participants=a.sync_participants, site=a.site,
        control_rate=a.control_rate, camera_rate=a.camera_rate, cameras=not a.no_cameras,
        camera=CameraConfig(width=a.camera_width, height=a.camera_height, jpeg_quality=a.jpeg_quality),
        locomotion=a.locomotion, g1_model=a.g1_model, thermal=not a.no_thermal,
        thermal_rate=a.thermal_rate, lidar=not a.no_lidar, lidar_rate=a.lidar_rate, scenario=a.scenario, truth=a.truth, bms_keys=a.bms_keys,
        bms_audit=a.bms_audit, bms_max_skew=a.bms_max_skew, actuator_faults=tuple(a.actuator_fault),
        actuator_fault_rate=a.actuator_fault_rate, battery=battery, pushes=pushes)
    return config, transport


MAX_PUSH_N = 2000.0
"""Largest --push force, N."""


def _check_pushes(p: argparse.ArgumentParser, a: argparse.Namespace) -> tuple[tuple[str, float, float, float], ...]:
    """The --push flags, validated; exits with a usage error on a bad one (or on a bad
    --control-rate for the policy backend, whose ticks are whole 5 ms physics steps)."""
    if a.locomotion == "policy":
        steps = 1.0 / (a.control_rate * PHYSICS_DT)
        if abs(steps - round(steps)) > 1e-6:
            p.error(f"--locomotion policy needs a --control-rate whose tick is a whole number of "
                    f"{PHYSICS_DT * 1000:g} ms physics steps (e.g. 20, 25, 40, 50), got {a.control_rate}")
    pushes = []
    robots = {f"{a.robot_prefix}{i}" for i in range(a.robots)}
    for robot, at, fx, fy in a.push:
        if a.locomotion != "policy":
            p.error("--push needs --locomotion policy (kinematic robots do not fall)")
        if robot not in robots:
            p.error(f"--push {robot}: no such robot (robots: {', '.join(sorted(robots))})")
        try:
            t, force = float(at), (float(fx), float(fy))
        except ValueError:
            p.error(f"--push {robot} {at} {fx} {fy}: T, FX and FY must be numbers")
        if not (math.isfinite(t) and t >= 0 and all(math.isfinite(f) for f in force)
                and math.hypot(*force) <= MAX_PUSH_N):
            p.error(f"--push {robot} {at} {fx} {fy}: T must be >= 0 s and the force at most {MAX_PUSH_N:g} N")
        pushes.append((robot, t, *force))
    return tuple(pushes)


def _check_bms_args(p: argparse.ArgumentParser, a: argparse.Namespace, facility: Facility) -> None:
    """Exit with a usage error on a bad --bms-* or --actuator-fault* flag."""
    if a.bms_keys is not None:
        try:
            load_keys(a.bms_keys)
        except KeyFileError as exc:
            p.error(f"--bms-keys: {exc}")
    if not (math.isfinite(a.bms_max_skew) and a.bms_max_skew > 0):
        p.error(f"--bms-max-skew must be > 0 s, got {a.bms_max_skew}")
    if not 0.0 <= a.actuator_fault_rate <= 1.0:
        p.error(f"--actuator-fault-rate must be 0..1, got {a.actuator_fault_rate}")
    actuators = {s.id for s in facility.suppression} | {v.id for pipe in facility.pipes for v in pipe.valves}
    for actuator in a.actuator_fault:
        if actuator not in actuators:
            p.error(f"--actuator-fault {actuator}: no suppression system or valve of that id in {facility.name}")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of `python -m fleet.sim`; returns the exit status."""
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    faulthandler.enable()  # a native crash (MuJoCo, Mesa) prints every thread's stack into the run's log
    config, transport = parse_args(argv)
    stop = threading.Event()

    def on_signal(signum: int, _frame: object) -> None:
        log.info("%s: stopping", signal.Signals(signum).name)
        stop.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    try:
        return run(config, transport, stop)
    except (ValueError, RuntimeError, mujoco.FatalError) as exc:  # bad model, no GL, ...
        print(f"fleet.sim: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
