"""Every message on the wire, one frozen dataclass each.

Times (`stamp`) are seconds on the fleet clock (simulation time under `--sync`, Unix time
otherwise). Positions are metres in the facility frame (x east, y north, z up), angles are
radians, counter-clockwise from +x. `docs/PROTOCOL.md` lists the key each message travels on.
"""

from __future__ import annotations

import math
import re

from shared.codec import bounded, message
from shared.g1 import G1_JOINT_NAMES, G1_JOINT_RANGES, G1_NUM_JOINTS

ID_PATTERN = re.compile(r"^[A-Za-z0-9_\-]{1,48}$")
"""Ids become key-expression chunks, so they exclude '/', '*', '$', '?', '#' and spaces."""

MAX_PATH_POINTS = 512
MAX_IMAGE_BYTES = 4 * 1024 * 1024
MAX_RECENT_VISITS = 8
"""A state's visits heal a lost CheckpointVisit; a few cover minutes of patrol at 10 states/s."""

ROBOT_MODES = ("idle", "patrol", "dispatched", "charging", "fallen", "stopped")


def check_id(value: str, what: str) -> None:
    """Raise ValueError unless `value` is a valid id for key expressions."""
    if not ID_PATTERN.match(value):
        raise ValueError(f"{what} {value!r} must match {ID_PATTERN.pattern}")


ROTATION_TOLERANCE = 1e-3
"""How far a camera rotation's R R^T may stray from the identity (float32 poses pass easily)."""


def check_rotation(r: tuple[float, ...], what: str) -> None:
    """Raise ValueError unless row-major `r` is a proper rotation: orthonormal, determinant +1."""
    rows = [r[0:3], r[3:6], r[6:9]]
    for i in range(3):
        for j in range(3):
            dot = sum(a * b for a, b in zip(rows[i], rows[j]))
            if abs(dot - (i == j)) > ROTATION_TOLERANCE:
                raise ValueError(f"{what} is not a rotation: rows {i} and {j} have dot product {dot:.4g}")
    (a, b, c), (d, e, f), (g, h, k) = rows
    if a * (e * k - f * h) - b * (d * k - f * g) + c * (d * h - e * g) < 0:
        raise ValueError(f"{what} is a reflection, not a rotation")


@message
class Pose2D:
    """A planar pose.

    Attributes:
        x: metres.
        y: metres.
        yaw: radians, counter-clockwise from +x.
    """

    x: float = bounded(0.0, lo=-1e4, hi=1e4)
    y: float = bounded(0.0, lo=-1e4, hi=1e4)
    yaw: float = bounded(0.0, lo=-10.0, hi=10.0)


@message
class Twist2D:
    """A planar velocity in the robot's body frame.

    Attributes:
        vx: forward, m/s.
        vy: left, m/s.
        wz: yaw rate, rad/s.
    """

    vx: float = bounded(0.0, lo=-10.0, hi=10.0)
    vy: float = bounded(0.0, lo=-10.0, hi=10.0)
    wz: float = bounded(0.0, lo=-20.0, hi=20.0)


@message
class VelocityCommand:
    """The agent's command to its locomotion controller (`robot/{id}/cmd/vel`).

    Attributes:
        robot_id: the robot commanded.
        stamp: fleet time of the command.
        twist: desired body velocity; the controller clamps it to the G1's limits.
    """

    robot_id: str
    stamp: float = bounded(lo=0.0)
    twist: Twist2D

    def __post_init__(self) -> None:
        check_id(self.robot_id, "robot_id")


@message
class Odometry:
    """Base pose and velocity as the robot's state estimator reports it (`robot/{id}/sensor/odom`).

    Attributes:
        robot_id: the robot.
        stamp: fleet time of the measurement.
        pose: base pose in the facility frame.
        twist: base velocity in the body frame.
        z: pelvis height, metres.
        battery: the state estimator's battery reading, state of charge 0..1, so that the
            agent can report it in RobotState.
    """

    robot_id: str
    stamp: float = bounded(lo=0.0)
    pose: Pose2D
    twist: Twist2D
    z: float = bounded(0.0, lo=-10.0, hi=10.0)
    battery: float = bounded(1.0, lo=0.0, hi=1.0)

    def __post_init__(self) -> None:
        check_id(self.robot_id, "robot_id")


LOW_MAX_Q = 10.0
"""rad, largest joint position a LowState may report (the G1's limits are within +-3.1)."""
LOW_MAX_QD = 1000.0
"""rad/s, largest joint or gyro rate a LowState may report."""
LOW_MAX_KP = 1000.0
"""N m / rad, largest stiffness a LowCmd may ask for (the policy contract's stiffest is 200)."""
LOW_MAX_KD = 100.0
"""N m s / rad, largest damping a LowCmd may ask for."""


def _check_joint_vector(values: tuple[float, ...], what: str, lo: float, hi: float) -> None:
    """Raise ValueError unless `values` holds one finite number per G1 joint within [lo, hi]."""
    if len(values) != G1_NUM_JOINTS:
        raise ValueError(f"{what} has {len(values)} values, expected {G1_NUM_JOINTS} (shared.g1 order)")
    bad = [i for i, v in enumerate(values) if not lo <= v <= hi]  # NaN fails both comparisons
    if bad:
        raise ValueError(f"{what}[{bad[0]}] = {values[bad[0]]!r} outside {lo} .. {hi}")


@message
class LowState:
    """The body's joint states and IMU at 50 Hz (`robot/{id}/sensor/lowstate`), like Unitree's LowState.

    Published by the plant in `--locomotion policy` runs (the G1's motor bus on hardware); the
    agent's policy answers each with one LowCmd carrying the same stamp.

    Attributes:
        robot_id: the robot.
        stamp: fleet time of the measurement (a multiple of 0.02 s under --sync).
        q: joint positions, rad, 29 values in `shared.g1.G1_JOINT_NAMES` order.
        qd: joint velocities, rad/s, same order.
        imu_quat: pelvis orientation in the facility frame, unit quaternion (w, x, y, z).
        imu_gyro: pelvis angular velocity, rad/s, body frame.
    """

    robot_id: str
    stamp: float = bounded(lo=0.0)
    q: tuple[float, ...] = bounded(max_len=G1_NUM_JOINTS)
    qd: tuple[float, ...] = bounded(max_len=G1_NUM_JOINTS)
    imu_quat: tuple[float, float, float, float]
    imu_gyro: tuple[float, float, float]

    def __post_init__(self) -> None:
        check_id(self.robot_id, "robot_id")
        _check_joint_vector(self.q, "q", -LOW_MAX_Q, LOW_MAX_Q)
        _check_joint_vector(self.qd, "qd", -LOW_MAX_QD, LOW_MAX_QD)
        norm = sum(c * c for c in self.imu_quat) ** 0.5
        if not abs(norm - 1.0) <= 1e-3:
            raise ValueError(f"imu_quat has norm {norm!r}, expected a unit quaternion")
        if not all(abs(w) <= LOW_MAX_QD for w in self.imu_gyro):
            raise ValueError(f"imu_gyro {self.imu_gyro!r} outside +-{LOW_MAX_QD} rad/s")


@message
class LowCmd:
    """The agent's motor command for every joint (`robot/{id}/cmd/low`), like Unitree's LowCmd.

    The motor drivers apply tau = kp * (q - q_joint) - kd * qd_joint at physics rate, clamped
    to the joint's torque limit (`shared.g1.G1_JOINT_TORQUE_LIMITS`), until the next command.

    Attributes:
        robot_id: the robot commanded.
        stamp: the stamp of the LowState this command answers, fleet time.
        q: position targets, rad, 29 values in `shared.g1.G1_JOINT_NAMES` order, each within
            its joint's range (`shared.g1.G1_JOINT_RANGES`).
        kp: stiffness per joint, N m / rad, 0 .. LOW_MAX_KP.
        kd: damping per joint, N m s / rad, 0 .. LOW_MAX_KD.
    """

    robot_id: str
    stamp: float = bounded(lo=0.0)
    q: tuple[float, ...] = bounded(max_len=G1_NUM_JOINTS)
    kp: tuple[float, ...] = bounded(max_len=G1_NUM_JOINTS)
    kd: tuple[float, ...] = bounded(max_len=G1_NUM_JOINTS)

    def __post_init__(self) -> None:
        check_id(self.robot_id, "robot_id")
        _check_joint_vector(self.q, "q", -LOW_MAX_Q, LOW_MAX_Q)
        outside = [n for n, v, (lo, hi) in zip(G1_JOINT_NAMES, self.q, G1_JOINT_RANGES) if not lo <= v <= hi]
        if outside:
            raise ValueError(f"q targets outside their joint's range: {outside[:3]}")
        _check_joint_vector(self.kp, "kp", 0.0, LOW_MAX_KP)
        _check_joint_vector(self.kd, "kd", 0.0, LOW_MAX_KD)


@message
class CameraIntrinsics:
    """Pinhole intrinsics in pixels for a width x height image."""

    width: int = bounded(lo=1, hi=4096)
    height: int = bounded(lo=1, hi=4096)
    fx: float = bounded(lo=1e-3, hi=1e5)
    fy: float = bounded(lo=1e-3, hi=1e5)
    cx: float = bounded(lo=-1e4, hi=1e4)
    cy: float = bounded(lo=-1e4, hi=1e4)


@message
class RgbdFrame:
    """One head RGB-D frame (`robot/{id}/sensor/rgbd`).

    Attributes:
        robot_id: the robot.
        stamp: fleet time of capture.
        intrinsics: shared by colour and depth (aligned, as the D455 can deliver them).
        camera_position: camera origin in the facility frame, metres (x, y, z).
        camera_rotation: row-major 3x3 rotation, camera frame to facility frame; the camera
            frame is OpenCV's: x right, y down, z forward.
        rgb_jpeg: colour image, JPEG.
        depth_png: depth, 16-bit PNG, millimetres, 0 where no return.
    """

    robot_id: str
    stamp: float = bounded(lo=0.0)
    intrinsics: CameraIntrinsics
    camera_position: tuple[float, float, float]
    camera_rotation: tuple[float, float, float, float, float, float, float, float, float]
    rgb_jpeg: bytes = bounded(max_len=MAX_IMAGE_BYTES)
    depth_png: bytes = bounded(max_len=MAX_IMAGE_BYTES)

    def __post_init__(self) -> None:
        check_id(self.robot_id, "robot_id")
        check_rotation(self.camera_rotation, "camera_rotation")


@message(since=2)
class RobotState:
    """What a robot agent says about itself at 10 Hz (`robot/{id}/state`), for the control center.

    Small on purpose (well under 1 KiB): the planned path travels on its own key at a low rate
    (RobotPath), and the other robots hear only the pose (RobotPose).

    Attributes:
        robot_id: the robot.
        stamp: fleet time.
        pose: estimated base pose.
        twist: last commanded body velocity.
        mode: one of ROBOT_MODES.
        task_id: the task being executed, "" when none.
        goal_checkpoint: the checkpoint being walked to, "" when none.
        visited: the most recent checkpoint visits, oldest first (at most MAX_RECENT_VISITS;
            the full history travels as CheckpointVisit events).
        battery: state of charge, 0..1.
    """

    robot_id: str
    stamp: float = bounded(lo=0.0)
    pose: Pose2D
    twist: Twist2D
    mode: str = bounded("idle", max_len=16)
    task_id: str = bounded("", max_len=64)
    goal_checkpoint: str = bounded("", max_len=64)
    visited: list[CheckpointVisit] = bounded(default_factory=list, max_len=MAX_RECENT_VISITS)
    battery: float = bounded(1.0, lo=0.0, hi=1.0)

    def __post_init__(self) -> None:
        check_id(self.robot_id, "robot_id")
        if self.mode not in ROBOT_MODES:
            raise ValueError(f"mode {self.mode!r} not one of {ROBOT_MODES}")


@message(since=2)
class RobotPose:
    """Where a robot stands, for the other robots (`robot/{id}/pose`, 2 Hz).

    Attributes:
        robot_id: the robot.
        stamp: fleet time.
        pose: estimated base pose.
    """

    robot_id: str
    stamp: float = bounded(lo=0.0)
    pose: Pose2D

    def __post_init__(self) -> None:
        check_id(self.robot_id, "robot_id")


@message(since=2)
class RobotPath:
    """The robot's planned global path, for the map (`robot/{id}/path`): sent when it changes.

    Attributes:
        robot_id: the robot.
        stamp: fleet time.
        points: facility-frame (x, y) points from the robot to its goal, metres, reduced to
            the path's corners (at most MAX_PATH_POINTS); empty when the robot plans no path.
    """

    robot_id: str
    stamp: float = bounded(lo=0.0)
    points: list[tuple[float, float]] = bounded(default_factory=list, max_len=MAX_PATH_POINTS)

    def __post_init__(self) -> None:
        check_id(self.robot_id, "robot_id")


@message
class CheckpointVisit:
    """A robot reached a patrol checkpoint (`robot/{id}/checkpoint`, and inside RobotState).

    Attributes:
        robot_id: the robot.
        checkpoint_id: the facility checkpoint.
        stamp: fleet time it came within the checkpoint's radius.
    """

    robot_id: str
    checkpoint_id: str = bounded(max_len=64)
    stamp: float = bounded(lo=0.0)

    def __post_init__(self) -> None:
        check_id(self.robot_id, "robot_id")
        check_id(self.checkpoint_id, "checkpoint_id")


@message
class PatrolTask:
    """The control center's patrol assignment for one robot (`robot/{id}/task`).

    Attributes:
        robot_id: the robot assigned.
        task_id: unique per assignment; a robot ignores a task id it already runs.
        checkpoints: checkpoint ids to visit in this order, then loop; empty means hold.
        stamp: fleet time of issue.
    """

    robot_id: str
    task_id: str = bounded(max_len=64)
    checkpoints: list[str] = bounded(default_factory=list, max_len=256)
    stamp: float = bounded(lo=0.0)

    def __post_init__(self) -> None:
        check_id(self.robot_id, "robot_id")
        check_id(self.task_id, "task_id")


GOAL_KINDS = ("perimeter", "dispatch", "dock")
"""Why the control center sends a robot somewhere (`GoalTask.kind`)."""


@message
class GoalTask:
    """The control center sends one robot to a point and has it hold there (`robot/{id}/goal`).

    The robot walks to `goal`, stands there facing `face` and reports mode "dispatched" with
    this `task_id`, until the control center sends it a PatrolTask (the release) or, with
    `until` > 0, fleet time reaches `until`; then it patrols again. docs/PROTOCOL.md has the rules.

    Attributes:
        robot_id: the robot sent.
        task_id: unique per goal; a robot ignores a task id it already runs.
        stamp: fleet time of issue.
        kind: one of GOAL_KINDS: "perimeter" (block a zone's exit), "dispatch" (backup at an
            incident), "dock" (go and charge).
        goal: (x, y) to stand at, metres, facility frame.
        face: (x, y) to face once there (the doorway guarded, the hazard).
        incident_id: the incident it serves, "" when none or not yet known.
        until: fleet time at which the robot resumes patrol by itself; 0 holds until released.
    """

    robot_id: str
    task_id: str = bounded(max_len=64)
    stamp: float = bounded(lo=0.0)
    kind: str = bounded(max_len=16)
    goal: tuple[float, float]
    face: tuple[float, float]
    incident_id: str = bounded("", max_len=48)
    until: float = bounded(0.0, lo=0.0)

    def __post_init__(self) -> None:
        check_id(self.robot_id, "robot_id")
        check_id(self.task_id, "task_id")
        if self.kind not in GOAL_KINDS:
            raise ValueError(f"kind {self.kind!r} not one of {GOAL_KINDS}")
        if self.incident_id:
            check_id(self.incident_id, "incident_id")


@message
class ClockTick:
    """The simulator's clock (`sim/clock`), one per control tick.

    Attributes:
        tick: tick index from 0.
        stamp: simulation time at this tick, seconds.
        sync: True when the simulator waits for every participant's TickDone before the next.
        sensors: the sensor kinds ("odom", "rgbd" ...) published for every robot just before
            this tick and stamped with it. Zenoh keeps order per key, not across keys, so in
            sync mode an agent waits for these before it handles the tick.
    """

    tick: int = bounded(lo=0)
    stamp: float = bounded(lo=0.0)
    sync: bool = False
    sensors: list[str] = bounded(default_factory=list, max_len=8)


@message
class TickDone:
    """A sync participant finished a tick (`sim/tick/{participant}`).

    Attributes:
        participant: robot id, or "control_center".
        tick: the tick completed.
    """

    participant: str
    tick: int = bounded(lo=0)

    def __post_init__(self) -> None:
        check_id(self.participant, "participant")


@message
class RobotSimStats:
    """Ground-truth counters the simulator keeps per robot (for reports and scoring only).

    Attributes:
        robot_id: the robot.
        collisions: moves stopped by contact (kinematic) or contacts begun with an obstacle or
            another robot (policy).
        distance: planar distance the base travelled, metres.
        pose: the true base pose.
        falls: times the robot fell (pelvis low or tilted; `--locomotion policy` only).
        resets: times the simulator stood a fallen robot up again.
        fallen: the robot lies fallen now.
    """

    robot_id: str
    collisions: int = bounded(0, lo=0)
    distance: float = bounded(0.0, lo=0.0)
    pose: Pose2D
    falls: int = bounded(0, lo=0)
    resets: int = bounded(0, lo=0)
    fallen: bool = False

    def __post_init__(self) -> None:
        check_id(self.robot_id, "robot_id")


@message
class SimStatus:
    """The simulator's status (`sim/status`), at 1 Hz and once more when it finishes.

    Attributes:
        stamp: simulation time.
        tick: ticks done.
        real_time_factor: simulated seconds per wall second over the last interval.
        robots: per-robot ground-truth counters.
        finished: True on the last status of a run with a duration.
    """

    stamp: float = bounded(lo=0.0)
    tick: int = bounded(lo=0)
    real_time_factor: float = bounded(0.0, lo=0.0, hi=1e6)
    robots: list[RobotSimStats] = bounded(default_factory=list, max_len=256)
    finished: bool = False


HAZARDS = ("fire", "smoke", "thermal", "intruder", "fall", "robot_fall", "other")
"""`fall`: a person fell; `robot_fall`: the alerting robot itself fell (it lies until stood up)."""
INCIDENT_STATUSES = ("open", "acknowledged", "escalated", "resolved")
MAX_EVIDENCE_BYTES = 512 * 1024
MAX_THERMAL_PIXELS = 640 * 512


@message
class ThermalFrame:
    """One radiometric thermal image (`robot/{id}/sensor/thermal`), FLIR Lepton-like.

    Attributes:
        robot_id: the robot.
        stamp: fleet time of capture.
        intrinsics: pinhole intrinsics of the thermal camera.
        camera_position: camera origin in the facility frame, metres.
        camera_rotation: row-major 3x3, camera (OpenCV convention) to facility frame.
        centikelvin: temperatures, little-endian uint16 in 0.01 K, row-major, width x height
            (the Lepton's TLinear output: 27315 is 0 °C).
    """

    robot_id: str
    stamp: float = bounded(lo=0.0)
    intrinsics: CameraIntrinsics
    camera_position: tuple[float, float, float]
    camera_rotation: tuple[float, float, float, float, float, float, float, float, float]
    centikelvin: bytes = bounded(max_len=2 * MAX_THERMAL_PIXELS)

    def __post_init__(self) -> None:
        check_id(self.robot_id, "robot_id")
        check_rotation(self.camera_rotation, "camera_rotation")
        expected = 2 * self.intrinsics.width * self.intrinsics.height
        if len(self.centikelvin) != expected:
            raise ValueError(f"centikelvin holds {len(self.centikelvin)} bytes, expected {expected}")


MAX_LIDAR_BEAMS = 4096
LIDAR_NO_RETURN = 0
"""`LidarScan.ranges_mm` value of a beam that hit nothing within range."""


@message
class LidarScan:
    """One planar 360 degree lidar scan (`robot/{id}/sensor/lidar`), from the head's lidar.

    Beam i points at yaw + angle_min + i * angle_increment in the facility frame's xy plane,
    from `origin`.

    Attributes:
        robot_id: the robot.
        stamp: fleet time of the scan.
        origin: the sensor in the facility frame, metres.
        yaw: the sensor's heading, radians.
        angle_min: the first beam's angle from the heading, radians.
        angle_increment: between beams, radians.
        range_max: returns beyond this are dropped, metres.
        ranges_mm: little-endian uint16 per beam, millimetres; LIDAR_NO_RETURN where nothing
            was hit within range_max.
    """

    robot_id: str
    stamp: float = bounded(lo=0.0)
    origin: tuple[float, float, float]
    yaw: float = bounded(lo=-10.0, hi=10.0)
    angle_min: float = bounded(lo=-7.0, hi=7.0)
    angle_increment: float = bounded(lo=1e-4, hi=1.0)
    range_max: float = bounded(lo=0.1, hi=65.0)
    ranges_mm: bytes = bounded(max_len=2 * MAX_LIDAR_BEAMS)

    def __post_init__(self) -> None:
        check_id(self.robot_id, "robot_id")
        if not all(math.isfinite(c) for c in self.origin):
            raise ValueError(f"lidar origin {self.origin} is not finite")
        if len(self.ranges_mm) % 2:
            raise ValueError(f"ranges_mm holds {len(self.ranges_mm)} bytes, not whole uint16 beams")


@message
class Alert:
    """A robot's alert about a hazard (`alert/{alert_id}`), sent until a receipt comes back.

    Attributes:
        alert_id: unique, chosen by the robot (e.g. "{robot_id}-{sequence}").
        robot_id: the robot that raised it.
        stamp: fleet time of detection.
        hazard: one of HAZARDS.
        severity: 0..1 (the paper's S_fire for fires).
        stage: fire stage 1..4, 0 where it does not apply.
        position: the hazard's position in the facility frame, metres.
        summary: one line for the operator.
        rgb_jpeg: evidence crop, JPEG, may be empty.
        thermal_jpeg: evidence thermal crop, false-colour JPEG, may be empty.
        trace: the reasoning trace so far, one line per step.
    """

    alert_id: str
    robot_id: str
    stamp: float = bounded(lo=0.0)
    hazard: str = bounded(max_len=16)
    severity: float = bounded(0.0, lo=0.0, hi=1.0)
    stage: int = bounded(0, lo=0, hi=4)
    position: tuple[float, float, float]
    summary: str = bounded("", max_len=512)
    rgb_jpeg: bytes = bounded(b"", max_len=MAX_EVIDENCE_BYTES)
    thermal_jpeg: bytes = bounded(b"", max_len=MAX_EVIDENCE_BYTES)
    trace: list[str] = bounded(default_factory=list, max_len=64)

    def __post_init__(self) -> None:
        check_id(self.alert_id, "alert_id")
        check_id(self.robot_id, "robot_id")
        if self.hazard not in HAZARDS:
            raise ValueError(f"hazard {self.hazard!r} not one of {HAZARDS}")


@message
class AlertReceipt:
    """The control center has stored an alert (`alert/{alert_id}/receipt`).

    Attributes:
        alert_id: the alert stored.
        incident_id: the incident it was filed under.
        stamp: fleet time of storage.
    """

    alert_id: str
    incident_id: str
    stamp: float = bounded(lo=0.0)

    def __post_init__(self) -> None:
        check_id(self.alert_id, "alert_id")
        check_id(self.incident_id, "incident_id")


@message
class AlertAck:
    """An operator acknowledged an alert (`alert/{alert_id}/ack`), published by the control center.

    Attributes:
        alert_id: the alert.
        incident_id: its incident.
        operator: who acknowledged it.
        note: what they wrote, may be empty.
        stamp: fleet time of the acknowledgement.
    """

    alert_id: str
    incident_id: str
    operator: str = bounded(max_len=64)
    note: str = bounded("", max_len=1024)
    stamp: float = bounded(lo=0.0)

    def __post_init__(self) -> None:
        check_id(self.alert_id, "alert_id")
        check_id(self.incident_id, "incident_id")
        if not self.operator.strip():
            raise ValueError("operator must be named")


@message
class IncidentUpdate:
    """The control center's view of an incident (`incident/{incident_id}`), on every change.

    Attributes:
        incident_id: the incident.
        hazard: one of HAZARDS.
        status: "open", "acknowledged", "escalated" or "resolved".
        position: best estimate of the hazard's position, metres.
        severity: highest severity reported, 0..1.
        alert_ids: every alert filed under it.
        robots: robots that reported it.
        stamp: fleet time of this update.
        acknowledged_by: operator, "" while unacknowledged.
        resolved_by: the operator who resolved it, "" until resolved.
    """

    incident_id: str
    hazard: str = bounded(max_len=16)
    status: str = bounded("open", max_len=16)
    position: tuple[float, float, float]
    severity: float = bounded(0.0, lo=0.0, hi=1.0)
    alert_ids: list[str] = bounded(default_factory=list, max_len=1024)
    robots: list[str] = bounded(default_factory=list, max_len=256)
    stamp: float = bounded(lo=0.0)
    acknowledged_by: str = bounded("", max_len=64)
    resolved_by: str = bounded("", max_len=64)

    def __post_init__(self) -> None:
        check_id(self.incident_id, "incident_id")
        if self.hazard not in HAZARDS:
            raise ValueError(f"hazard {self.hazard!r} not one of {HAZARDS}")
        if self.status not in INCIDENT_STATUSES:
            raise ValueError(f"status {self.status!r} is not an incident status")


BMS_ACTIONS = ("valve_setpoint", "valve_reset", "suppress", "isolate_power", "restore_power", "status")
"""What a BMS request may ask; `target` is a valve, suppression system or circuit id."""
MAX_TEXT = 2048


@message
class BmsRequest:
    """A request to the plant's building-management system (a query on `bms/request`).

    Attributes:
        request_id: unique per sender (e.g. "{sender}-{sequence}"); the BMS answers a repeated
            id with its first reply and never acts twice on it.
        sender: the robot or operator id the request is signed for.
        action: one of BMS_ACTIONS.
        target: valve id (valve_*), suppression system id (suppress), circuit id
            (isolate_power, restore_power); "" for status.
        value: valve setpoint 0..1 for valve_setpoint, else 0.
        stamp: fleet time when sent; the BMS rejects requests too far from its own clock.
        signature: HMAC-SHA256, hex, over the other fields with the sender's key
            (`shared.signing`).
    """

    request_id: str
    sender: str
    action: str = bounded(max_len=16)
    target: str = bounded("", max_len=48)
    value: float = bounded(0.0, lo=0.0, hi=1.0)
    stamp: float = bounded(0.0, lo=0.0)
    signature: str = bounded("", max_len=64)

    def __post_init__(self) -> None:
        check_id(self.request_id, "request_id")
        check_id(self.sender, "sender")
        if self.action not in BMS_ACTIONS:
            raise ValueError(f"action {self.action!r} not one of {BMS_ACTIONS}")
        if self.target:
            check_id(self.target, "target")


@message
class ValveState:
    """One valve as the BMS sees it.

    Attributes:
        valve_id: the valve.
        setpoint: commanded opening, 0..1.
        opening: measured opening, 0..1 (below the setpoint while stuck).
        responding: False while the actuator ignores commands (a fault the scenario sets).
    """

    valve_id: str
    setpoint: float = bounded(lo=0.0, hi=1.0)
    opening: float = bounded(lo=0.0, hi=1.0)
    responding: bool = True


@message
class SuppressionState:
    """One fire suppression system.

    Attributes:
        system_id: the system.
        zone: the zone it covers.
        online: False while it cannot discharge (maintenance, a fault the scenario sets).
        discharged: it has discharged in this run.
    """

    system_id: str
    zone: str
    online: bool = True
    discharged: bool = False


@message
class CircuitState:
    """One power circuit.

    Attributes:
        circuit_id: the circuit.
        energized: False once isolated.
    """

    circuit_id: str
    energized: bool = True


@message
class BmsState:
    """Every actuator's state (`bms/state`, published at 1 Hz and in every reply).

    Attributes:
        stamp: fleet time of the snapshot.
        valves, suppression, circuits: one entry per actuator of the facility.
    """

    stamp: float = bounded(0.0, lo=0.0)
    valves: list[ValveState] = bounded(default_factory=list, max_len=1024)
    suppression: list[SuppressionState] = bounded(default_factory=list, max_len=256)
    circuits: list[CircuitState] = bounded(default_factory=list, max_len=256)


@message
class BmsReply:
    """The BMS's answer to one BmsRequest.

    Attributes:
        request_id: the request answered.
        ok: the action was carried out (or, for status, the state is attached).
        error: why not, for the requester to read ("unauthenticated", "unknown valve v9",
            "suppression sup_a offline", "valve v1 not responding", ...); "" when ok.
        stamp: fleet time of the answer.
        state: every actuator's state after the action.
    """

    request_id: str
    ok: bool
    error: str = bounded("", max_len=256)
    stamp: float = bounded(0.0, lo=0.0)
    state: BmsState = bounded(default_factory=BmsState)

    def __post_init__(self) -> None:
        check_id(self.request_id, "request_id")


@message
class TraceStep:
    """One Thought / Action / Observation step of a robot's ReAct loop (`robot/{id}/trace`).

    Attributes:
        robot_id: the robot reasoning.
        response_id: the response this step belongs to (the alert id that opened it).
        step: 0, 1, ... within the response.
        stamp: fleet time of the step.
        reasoner: "planner", "rule" or "llm" (the one that chose this step).
        thought: why this action, in words.
        tool: the tool called; "" on the final step.
        arguments: the tool's arguments, JSON.
        observation: what the tool returned, or its error, in words.
        elapsed_ms: time spent choosing the action, milliseconds.
        done: the response is over.
    """

    robot_id: str
    response_id: str
    step: int = bounded(lo=0, hi=10_000)
    stamp: float = bounded(lo=0.0)
    reasoner: str = bounded(max_len=16)
    thought: str = bounded("", max_len=MAX_TEXT)
    tool: str = bounded("", max_len=64)
    arguments: str = bounded("{}", max_len=MAX_TEXT)
    observation: str = bounded("", max_len=MAX_TEXT)
    elapsed_ms: float = bounded(0.0, lo=0.0)
    done: bool = False

    def __post_init__(self) -> None:
        check_id(self.robot_id, "robot_id")
        check_id(self.response_id, "response_id")


NOTIFY_CHANNELS = ("security", "emergency_services", "operators", "maintenance")


@message
class Notification:
    """A robot asks the control center to call people (`notify/{channel}`).

    Attributes:
        robot_id: the robot asking.
        channel: one of NOTIFY_CHANNELS.
        alert_id: the alert it is about.
        stamp: fleet time.
        text: the message for the people called.
    """

    robot_id: str
    channel: str = bounded(max_len=24)
    alert_id: str
    stamp: float = bounded(lo=0.0)
    text: str = bounded("", max_len=MAX_TEXT)

    def __post_init__(self) -> None:
        check_id(self.robot_id, "robot_id")
        check_id(self.alert_id, "alert_id")
        if self.channel not in NOTIFY_CHANNELS:
            raise ValueError(f"channel {self.channel!r} not one of {NOTIFY_CHANNELS}")


@message
class IntruderSighting:
    """A robot's current estimate of an intruder (`robot/{id}/intruder`), for the perimeter.

    Attributes:
        robot_id: the robot tracking it.
        alert_id: the intruder's alert.
        zone: the restricted zone it is in.
        stamp: fleet time of the estimate.
        position: (x, y) in the facility frame, metres.
        velocity: (vx, vy), metres per second.
    """

    robot_id: str
    alert_id: str
    zone: str
    stamp: float = bounded(lo=0.0)
    position: tuple[float, float]
    velocity: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        check_id(self.robot_id, "robot_id")
        check_id(self.alert_id, "alert_id")
        check_id(self.zone, "zone")


@message
class Speech:
    """What a robot says through its loudspeaker (`robot/{id}/speech`): the verbal challenge.

    Attributes:
        robot_id: the robot speaking.
        stamp: fleet time.
        text: the words.
    """

    robot_id: str
    stamp: float = bounded(lo=0.0)
    text: str = bounded(max_len=512)

    def __post_init__(self) -> None:
        check_id(self.robot_id, "robot_id")
