"""Locomotion backends: how a velocity command becomes robot motion in the plant.

`Locomotion` is the interface the simulator loop drives; `make_locomotion(name, ...)` builds
a backend. `kinematic` (the default): the base follows the command within the
G1's speed and acceleration limits, the legs play the kinematic gait, and a move that would
make the robot penetrate a wall, a machine or another robot is rejected (the robot stops and a
collision is counted), so a robot never passes through anything. `policy` (fleet/dynamics.py):
full G1 dynamics driven by PD targets from the agent's locomotion policy.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import mujoco
import numpy as np
import numpy.typing as npt

from fleet.gait import advance_phase, gait_joint_targets, gait_speed
from fleet.world import RobotIndex, World
from shared.g1 import (
    G1_MAX_FORWARD_SPEED,
    G1_MAX_LATERAL_SPEED,
    G1_MAX_LINEAR_ACCEL,
    G1_MAX_YAW_ACCEL,
    G1_MAX_YAW_RATE,
    G1_STANDING_HEIGHT,
)

LOCOMOTION_BACKENDS = ("kinematic", "policy")


@dataclass(frozen=True)
class BaseState:
    """A robot base's pose and velocity.

    Attributes:
        x: metres, facility frame.
        y: metres, facility frame.
        yaw: radians, counter-clockwise from +x, wrapped to [-pi, pi).
        z: pelvis height, metres.
        vx: forward velocity, m/s, body frame.
        vy: leftward velocity, m/s, body frame.
        wz: yaw rate, rad/s.
    """

    x: float
    y: float
    yaw: float
    z: float
    vx: float
    vy: float
    wz: float


class Locomotion(ABC):
    """Moves the robots of one world; the simulator calls `command` then `step` each tick."""

    @property
    @abstractmethod
    def robot_ids(self) -> tuple[str, ...]:
        """The robots this backend moves, in world order."""

    @abstractmethod
    def command(self, robot: str, vx: float, vy: float, wz: float) -> None:
        """Set a robot's desired body velocity until the next command.

        Args:
            robot: robot id.
            vx: forward velocity, m/s (body frame).
            vy: leftward velocity, m/s (body frame).
            wz: yaw rate, rad/s (counter-clockwise positive).
            The backend clamps the command to the G1's limits.
        """

    @abstractmethod
    def step(self, dt: float) -> None:
        """Advance every robot by `dt` seconds; leaves MjData kinematics (xpos, geom poses) current."""

    @abstractmethod
    def state(self, robot: str) -> BaseState:
        """The robot's current base pose and body-frame velocity."""

    @abstractmethod
    def place(self, robot: str, x: float, y: float, yaw: float) -> None:
        """Put a robot at a pose at once, standing still, without a collision check; leaves
        MjData kinematics current. Data-set rendering aims the cameras this way."""

    @abstractmethod
    def collisions(self, robot: str) -> int:
        """How many moves of this robot were stopped by contact so far."""

    @abstractmethod
    def distance(self, robot: str) -> float:
        """Planar distance the robot's base has travelled so far, metres."""

    def fallen(self, robot: str) -> bool:
        """The robot lies fallen now (a kinematic robot never falls)."""
        return False

    def falls(self, robot: str) -> int:
        """Falls so far."""
        return 0

    def resets(self, robot: str) -> int:
        """Times the simulator stood the fallen robot up so far."""
        return 0


@dataclass(frozen=True)
class KinematicConfig:
    """Limits and tolerances of the kinematic backend."""

    max_forward_speed: float = G1_MAX_FORWARD_SPEED
    """m/s."""
    max_backward_speed: float = G1_MAX_LATERAL_SPEED
    """m/s; the G1 steps backwards no faster than sideways."""
    max_lateral_speed: float = G1_MAX_LATERAL_SPEED
    """m/s."""
    max_yaw_rate: float = G1_MAX_YAW_RATE
    """rad/s."""
    max_linear_accel: float = G1_MAX_LINEAR_ACCEL
    """m/s^2, on the planar velocity vector."""
    max_yaw_accel: float = G1_MAX_YAW_ACCEL
    """rad/s^2."""
    standing_height: float = G1_STANDING_HEIGHT
    """Pelvis height, metres."""
    max_substep: float = 0.05
    """Metres a body point may sweep between two collision checks, so no move jumps a wall."""
    sweep_radius: float = 0.6
    """Metres from the base axis to the farthest body point (hands), for turning sweeps."""
    penetration_tolerance: float = 1e-4
    """Metres of contact depth that still count as touching, not penetrating."""


_IGNORED = -2  # floor and decals: contact with them is never a collision
_OBSTACLE = -1


class KinematicLocomotion(Locomotion):
    """Moves bases by integrating the commanded twist; rejects moves that penetrate anything.

    Every robot's free joint is written directly (no physics step): the pelvis stays at the
    standing height, level, and the joint angles follow `fleet.gait`. After each proposed
    substep, `mj_kinematics` and `mj_collision` run on the whole world; a robot that moved and
    now penetrates a static obstacle or another robot goes back to its previous pose, its
    velocity drops to zero and its collision count rises by one.
    """

    def __init__(self, world: World, data: mujoco.MjData, config: KinematicConfig | None = None,
                 rng: np.random.Generator | None = None) -> None:
        self._model = world.model
        self._data = data
        self._cfg = config or KinematicConfig()
        self._robots = world.index.robots
        self._ids = tuple(r.robot_id for r in self._robots)
        self._slot = {rid: i for i, rid in enumerate(self._ids)}
        n = len(self._robots)
        self._pose = np.array([r.spawn for r in self._robots], dtype=float).reshape(n, 3)
        self._vel = np.zeros((n, 3))
        self._cmd = np.zeros((n, 3))
        # Random phases so robots do not march in lockstep.
        self._phase = (rng or np.random.default_rng(0)).uniform(0.0, 1.0, n)
        self._collisions = np.zeros(n, dtype=np.int64)
        self._distance = np.zeros(n)
        self._owner = np.full(self._model.ngeom, _IGNORED, dtype=np.int64)
        self._owner[world.index.obstacle_geom_ids] = _OBSTACLE
        for i, r in enumerate(self._robots):
            self._owner[r.geom_ids] = i
        self._qpos_slices = [self._qpos_indices(r) for r in self._robots]
        for i in range(n):
            self._write(i)
        offenders = self._offenders(np.ones(n, dtype=bool))
        if offenders:
            names = [self._ids[i] for i in sorted(offenders)]
            raise ValueError(f"robots {names} spawn inside an obstacle or another robot")

    @property
    def robot_ids(self) -> tuple[str, ...]:
        return self._ids

    def command(self, robot: str, vx: float, vy: float, wz: float) -> None:
        c = self._cfg
        self._cmd[self._slot[robot]] = (
            float(np.clip(vx, -c.max_backward_speed, c.max_forward_speed)),
            float(np.clip(vy, -c.max_lateral_speed, c.max_lateral_speed)),
            float(np.clip(wz, -c.max_yaw_rate, c.max_yaw_rate)),
        )

    def state(self, robot: str) -> BaseState:
        i = self._slot[robot]
        x, y, yaw = self._pose[i]
        vx, vy, wz = self._vel[i]
        return BaseState(float(x), float(y), _wrap(float(yaw)), self._cfg.standing_height,
                         float(vx), float(vy), float(wz))

    def place(self, robot: str, x: float, y: float, yaw: float) -> None:
        i = self._slot[robot]
        self._pose[i] = (x, y, _wrap(yaw))
        self._vel[i] = self._cmd[i] = 0.0
        self._write(i)
        mujoco.mj_kinematics(self._model, self._data)

    def collisions(self, robot: str) -> int:
        return int(self._collisions[self._slot[robot]])

    def distance(self, robot: str) -> float:
        return float(self._distance[self._slot[robot]])

    def step(self, dt: float) -> None:
        if dt <= 0:
            raise ValueError(f"dt must be positive, got {dt}")
        self._vel = self._accelerate(self._vel, self._cmd, dt)
        c = self._cfg
        sweep = np.hypot(self._vel[:, 0], self._vel[:, 1]) + np.abs(self._vel[:, 2]) * c.sweep_radius
        substeps = max(1, math.ceil(float(np.max(sweep, initial=0.0)) * dt / c.max_substep))
        h = dt / substeps
        for _ in range(substeps):
            self._substep(h)

    # -------------------------------------------------------------- internals

    def _accelerate(self, vel: npt.NDArray[np.float64], cmd: npt.NDArray[np.float64],
                    dt: float) -> npt.NDArray[np.float64]:
        """Move velocities towards the commands within the acceleration limits."""
        c = self._cfg
        out = vel.copy()
        dv = cmd[:, :2] - vel[:, :2]
        norm = np.linalg.norm(dv, axis=1)
        # Clip the change of the planar velocity vector to a*dt, keeping its direction.
        scale = np.minimum(1.0, c.max_linear_accel * dt / np.maximum(norm, 1e-12))
        out[:, :2] += dv * scale[:, None]
        out[:, 2] += np.clip(cmd[:, 2] - vel[:, 2], -c.max_yaw_accel * dt, c.max_yaw_accel * dt)
        return out

    def _substep(self, h: float) -> None:
        n = len(self._robots)
        prev_pose = self._pose.copy()
        prev_phase = self._phase.copy()
        prev_qpos = self._data.qpos.copy()
        vx, vy, wz = self._vel.T
        # Midpoint-heading integration of the body twist: exact for straight lines, second
        # order on arcs.
        mid = self._pose[:, 2] + 0.5 * wz * h
        self._pose[:, 0] += h * (np.cos(mid) * vx - np.sin(mid) * vy)
        self._pose[:, 1] += h * (np.sin(mid) * vx + np.cos(mid) * vy)
        self._pose[:, 2] = (self._pose[:, 2] + h * wz + math.pi) % (2 * math.pi) - math.pi
        for i in range(n):
            self._phase[i] = advance_phase(self._phase[i], h, gait_speed(vx[i], vy[i], wz[i]))
            self._write(i)
        moved = np.array([not np.array_equal(self._data.qpos[s], prev_qpos[s]) for s in self._qpos_slices])
        while offenders := self._offenders(moved):
            for i in offenders:
                self._pose[i] = prev_pose[i]
                self._phase[i] = prev_phase[i]
                self._data.qpos[self._qpos_slices[i]] = prev_qpos[self._qpos_slices[i]]
                self._vel[i] = 0.0
                self._collisions[i] += 1
                moved[i] = False
        self._distance += np.hypot(*(self._pose[:, :2] - prev_pose[:, :2]).T)

    def _offenders(self, moved: npt.NDArray[np.bool_]) -> set[int]:
        """Robots that moved and now penetrate an obstacle or another robot (runs kinematics)."""
        m, d = self._model, self._data
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        if d.ncon == 0:
            return set()
        owner = self._owner[d.contact.geom[: d.ncon]]
        deep = d.contact.dist[: d.ncon] < -self._cfg.penetration_tolerance
        hits = owner[deep & (owner != _IGNORED).all(axis=1)]
        robots = hits[hits >= 0]
        return {int(i) for i in robots if moved[i]}

    def _qpos_indices(self, r: RobotIndex) -> npt.NDArray[np.int64]:
        joints = r.joint_qpos[r.joint_qpos >= 0]
        return np.concatenate([np.arange(r.free_qpos, r.free_qpos + 7), joints])

    def _write(self, i: int) -> None:
        """Write robot i's pose and gait joint angles into qpos."""
        r = self._robots[i]
        x, y, yaw = self._pose[i]
        q = self._data.qpos
        q[r.free_qpos: r.free_qpos + 7] = (x, y, self._cfg.standing_height,
                                           math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        angles = gait_joint_targets(self._phase[i], *self._vel[i])
        present = r.joint_qpos >= 0
        q[r.joint_qpos[present]] = angles[present]


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def make_locomotion(name: str, world: World, data: mujoco.MjData, *,
                    rng: np.random.Generator | None = None,
                    kinematic: KinematicConfig | None = None) -> Locomotion:
    """Build a locomotion backend.

    Args:
        name: one of LOCOMOTION_BACKENDS.
        world: the compiled plant.
        data: the MjData the backend writes robot state into.
        rng: randomness (the kinematic gait's initial phases; the policy backend draws none).
        kinematic: settings of the kinematic backend; None takes the defaults.

    Raises:
        ValueError: for an unknown backend, or robots spawned inside obstacles.
    """
    if name == "kinematic":
        return KinematicLocomotion(world, data, kinematic, rng)
    if name == "policy":
        from fleet.dynamics import DynamicsLocomotion  # it builds on this module's interface

        return DynamicsLocomotion(world, data)
    raise ValueError(f"unknown locomotion backend {name!r} (known: {list(LOCOMOTION_BACKENDS)})")
