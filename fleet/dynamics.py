"""The `policy` locomotion backend: every robot a full-dynamics G1, walking on its own legs.

The plant's MuJoCo world is stepped at 200 Hz (`shared.locomotion_policy.PHYSICS_DT`). Each
robot's 29 actuators become its motor drivers: affine actuators computing
    tau = kp * (q_target - q) - kd * qdot,   clamped to the joint's torque limit (shared.g1),
at every physics step, with (q_target, kp, kd) from the robot's latest low-level command
(`apply`). Every 50 Hz control step (every DECIMATION physics steps) the backend calls its
`controller` with the physics time: the simulator publishes each robot's `LowState` there and
applies the `LowCmd`s that answer it (fleet/low_level.py). This is the training env's PD law
(fleet/legged/env.py), so a policy meets here the physics it was trained on.

Velocity commands do not move these robots: the agent's policy turns them into PD targets.
Until its first low-level command a robot hangs on its gantry, as a real G1 does before its
controller starts: it is stood in the default pose at its start pose at every control step, so
a fleet whose agents start after the simulator does not begin with every robot on the floor.
A robot whose low-level commands stop for `command_timeout` holds the default pose with the
contract's gains (which alone tips it over within about a second). A fallen robot (pelvis below `fall_height` or tilted past `fall_gravity_z`,
the training env's termination) is counted and logged, and after `reset_delay` seconds stood
up at its own position, standing still in the default pose; that is counted and logged too.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np
import numpy.typing as npt

from fleet.legged.env import EnvConfig
from fleet.locomotion import BaseState, Locomotion, _wrap
from fleet.world import World
from shared import locomotion_policy as lp
from shared.g1 import (
    G1_DEFAULT_JOINT_POS,
    G1_FREE_JOINT_NAME,
    G1_JOINT_NAMES,
    G1_JOINT_TORQUE_LIMITS,
    G1_STANDING_HEIGHT,
)

log = logging.getLogger(__name__)

_TERMINATION = EnvConfig()


@dataclass(frozen=True)
class DynamicsConfig:
    """Settings of the `policy` backend."""

    fall_height: float = _TERMINATION.fall_height
    """m, a pelvis below this is a fall (the training env's termination)."""
    fall_gravity_z: float = _TERMINATION.fall_gravity_z
    """Body-frame gravity z above this (tilted over 60 degrees) is a fall."""
    reset_delay: float = 3.0
    """Simulated seconds a robot lies fallen before the simulator stands it up."""
    command_timeout: float = 0.1
    """Simulated seconds without a low-level command after which a robot holds the default pose."""
    push_duration: float = 0.2
    """s, how long a scheduled push (`push`) lasts."""


@dataclass(frozen=True)
class MotorCommand:
    """One robot's motor-driver command, 29 joints in wire order (see `shared.messages.LowCmd`)."""

    q: npt.NDArray[np.float64]
    """rad, position targets."""
    kp: npt.NDArray[np.float64]
    """N m / rad."""
    kd: npt.NDArray[np.float64]
    """N m s / rad."""


HOLD = MotorCommand(np.asarray(G1_DEFAULT_JOINT_POS, dtype=np.float64), np.asarray(lp.KP), np.asarray(lp.KD))
"""The default pose with the contract's gains: what a robot holds without commands."""


class DynamicsLocomotion(Locomotion):
    """Full G1 dynamics for every robot of a world, PD motor drivers, falls and resets.

    Args:
        world: the compiled plant; its model's timestep, integrator and actuators are set
            here (200 Hz, implicitfast, PD drivers), so build a world for this backend alone.
        data: the MjData the robots live in.
        config: thresholds and delays; None takes the defaults.

    Raises:
        ValueError: for a G1 model that lacks one of the 29 joints or its actuator.
    """

    def __init__(self, world: World, data: mujoco.MjData, config: DynamicsConfig | None = None) -> None:
        self._model = model = world.model
        self._data = data
        self._cfg = config or DynamicsConfig()
        self._robots = world.index.robots
        self._ids = tuple(r.robot_id for r in self._robots)
        self._slot = {rid: i for i, rid in enumerate(self._ids)}
        model.opt.timestep = lp.PHYSICS_DT
        model.opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        self._act = np.array([[self._actuator(rid, name) for name in G1_JOINT_NAMES] for rid in self._ids],
                             dtype=np.int64).reshape(len(self._ids), len(G1_JOINT_NAMES))
        self._make_drivers()
        self._qadr = np.stack([r.joint_qpos for r in self._robots]) if self._robots else np.zeros((0, 29), int)
        self._vadr = np.array([[model.jnt_dofadr[model.joint(f"{rid}/{n}").id] for n in G1_JOINT_NAMES]
                               for rid in self._ids], dtype=np.int64).reshape(self._qadr.shape)
        self._pelvis = np.array([model.jnt_bodyid[model.joint(f"{rid}/{G1_FREE_JOINT_NAME}").id] for rid in self._ids],
                                dtype=np.int64)
        self._owner = np.full(model.ngeom, -2, dtype=np.int64)  # -2: floor, decals; -1: obstacle; i: robot i
        self._owner[world.index.obstacle_geom_ids] = -1
        for i, r in enumerate(self._robots):
            self._owner[r.geom_ids] = i
        n = len(self._ids)
        self.controller: Callable[[float], None] | None = None
        """Called at every control step with the physics time (s since start), before the physics."""
        self._steps = 0
        self._cmd_time = np.full(n, -math.inf)
        self._holding = np.ones(n, dtype=bool)  # on HOLD until the first command
        self._fallen_since = np.full(n, math.nan)
        self._falls = np.zeros(n, dtype=np.int64)
        self._resets = np.zeros(n, dtype=np.int64)
        self._collisions = np.zeros(n, dtype=np.int64)
        self._touching = np.zeros(n, dtype=bool)
        self._distance = np.zeros(n)
        self._pushes: list[tuple[float, int, tuple[float, float]]] = []
        self._push_until = np.full(n, -math.inf)
        self._gantry = [r.spawn for r in self._robots]
        """Where each robot hangs until its first command."""
        for i, r in enumerate(self._robots):
            self._stand(i, *r.spawn)
        mujoco.mj_forward(model, data)
        self._last_xy = self._xy().copy()

    # ------------------------------------------------------------------ Locomotion

    @property
    def robot_ids(self) -> tuple[str, ...]:
        return self._ids

    @property
    def time(self) -> float:
        """Physics seconds since the start."""
        return self._steps * lp.PHYSICS_DT

    def command(self, robot: str, vx: float, vy: float, wz: float) -> None:
        """Ignored: a policy robot walks by the PD targets of its low-level commands."""
        if robot not in self._slot:
            raise KeyError(robot)

    def step(self, dt: float) -> None:
        """Advance `dt` seconds (a whole number of physics steps), running the control steps due."""
        n = dt / lp.PHYSICS_DT
        if dt <= 0 or abs(n - round(n)) > 1e-6:
            raise ValueError(f"dt must be a positive multiple of {lp.PHYSICS_DT} s, got {dt}")
        left = round(n)
        while left:
            if self._steps % lp.DECIMATION == 0:
                self._control_step()
            chunk = min(left, lp.DECIMATION - self._steps % lp.DECIMATION)
            mujoco.mj_step(self._model, self._data, nstep=chunk)
            self._steps += chunk
            left -= chunk
        self._count_contacts()
        xy = self._xy()
        self._distance += np.hypot(*(xy - self._last_xy).T)
        self._last_xy = xy.copy()

    def state(self, robot: str) -> BaseState:
        i = self._slot[robot]
        r = self._robots[i]
        qpos, qvel = self._data.qpos, self._data.qvel
        x, y, z = qpos[r.free_qpos: r.free_qpos + 3]
        w, qx, qy, qz = qpos[r.free_qpos + 3: r.free_qpos + 7]
        yaw = math.atan2(2 * (w * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
        vxw, vyw = qvel[r.free_dof], qvel[r.free_dof + 1]
        c, s = math.cos(yaw), math.sin(yaw)
        # Free-joint angular velocity is in the body frame; the world's z rate is its third row.
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, np.array([w, qx, qy, qz]))
        wz = float(rot[6:9] @ qvel[r.free_dof + 3: r.free_dof + 6])
        return BaseState(float(x), float(y), _wrap(yaw), float(z),
                         float(c * vxw + s * vyw), float(-s * vxw + c * vyw), wz)

    def place(self, robot: str, x: float, y: float, yaw: float) -> None:
        i = self._slot[robot]
        self._gantry[i] = (x, y, yaw)
        self._stand(i, x, y, yaw)
        mujoco.mj_forward(self._model, self._data)
        self._last_xy[i] = (x, y)

    def collisions(self, robot: str) -> int:
        """Contacts begun with an obstacle or another robot (the floor never counts)."""
        return int(self._collisions[self._slot[robot]])

    def distance(self, robot: str) -> float:
        return float(self._distance[self._slot[robot]])

    # ------------------------------------------------------------------ low level

    def low_state(self, robot: str) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64],
                                             npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """(q (29,), qd (29,), pelvis quaternion wxyz (4,), body-frame gyro (3,)) now."""
        i = self._slot[robot]
        r = self._robots[i]
        d = self._data
        quat = d.qpos[r.free_qpos + 3: r.free_qpos + 7]
        quat = quat / np.linalg.norm(quat)
        return (d.qpos[self._qadr[i]].copy(), d.qvel[self._vadr[i]].copy(), quat,
                d.qvel[r.free_dof + 3: r.free_dof + 6].copy())

    def apply(self, robot: str, command: MotorCommand) -> None:
        """Drive a robot's motors with `command` from now until the next one."""
        i = self._slot[robot]
        self._set_drivers(i, command)
        self._cmd_time[i] = self.time
        if self._holding[i]:
            log.info("%s: taking low-level commands from t=%.2f s", robot, self.time)
            self._holding[i] = False

    def push(self, robot: str, at: float, force_xy: tuple[float, float]) -> None:
        """Schedule a horizontal push on the robot's pelvis (N) from physics time `at` on, lasting
        `push_duration` (tests and evaluations: how a fall is caught)."""
        self._pushes.append((at, self._slot[robot], force_xy))
        self._pushes.sort(key=lambda p: (p[0], p[1]))

    def fallen(self, robot: str) -> bool:
        """The robot lies fallen now."""
        return not math.isnan(self._fallen_since[self._slot[robot]])

    def falls(self, robot: str) -> int:
        """Falls so far."""
        return int(self._falls[self._slot[robot]])

    def resets(self, robot: str) -> int:
        """Times the simulator stood the robot up so far."""
        return int(self._resets[self._slot[robot]])

    # ------------------------------------------------------------------ internals

    def _control_step(self) -> None:
        """Falls and resets, pushes, the watchdog, then the controller (LowState out, LowCmd in)."""
        t = self.time
        for i in range(len(self._ids)):
            self._watch_fall(i, t)
        self._start_pushes(t)
        stale = (t - self._cmd_time > self._cfg.command_timeout) & ~self._holding
        for i in np.flatnonzero(~np.isfinite(self._cmd_time)):
            self._stand(i, *self._gantry[i])  # still on its gantry
        for i in np.flatnonzero(stale & np.isfinite(self._cmd_time)):
            log.warning("%s: no low-level command for %.2f s: holding the default pose", self._ids[i],
                        t - self._cmd_time[i])
            self._set_drivers(i, HOLD)
            self._holding[i] = True
        if self.controller is not None:
            self.controller(t)

    def _watch_fall(self, i: int, t: float) -> None:
        r = self._robots[i]
        z = float(self._data.qpos[r.free_qpos + 2])
        gravity_z = float(lp.projected_gravity(self._data.qpos[r.free_qpos + 3: r.free_qpos + 7])[2])
        down = z < self._cfg.fall_height or gravity_z > self._cfg.fall_gravity_z
        since = self._fallen_since[i]
        if down and math.isnan(since):
            self._fallen_since[i] = t
            self._falls[i] += 1
            log.warning("%s fell at t=%.2f s (pelvis %.2f m, gravity z %.2f); standing it up in %.1f s",
                        self._ids[i], t, z, gravity_z, self._cfg.reset_delay)
        elif not down and not math.isnan(since):
            self._fallen_since[i] = math.nan
            log.info("%s is up again by itself at t=%.2f s", self._ids[i], t)
        elif down and t - since >= self._cfg.reset_delay - 1e-9:
            x, y, yaw = self._pose2d(i)
            self._stand(i, x, y, yaw)
            mujoco.mj_forward(self._model, self._data)
            self._last_xy[i] = (x, y)
            self._fallen_since[i] = math.nan
            self._resets[i] += 1
            log.warning("%s stood up by the simulator at (%.2f, %.2f) at t=%.2f s (reset %d)",
                        self._ids[i], x, y, t, self._resets[i])

    def _start_pushes(self, t: float) -> None:
        xfrc = self._data.xfrc_applied
        for i in np.flatnonzero(self._push_until <= t):
            xfrc[self._pelvis[i], :3] = 0.0
        self._push_until[self._push_until <= t] = -math.inf
        while self._pushes and self._pushes[0][0] <= t + 1e-9:
            _, i, (fx, fy) = self._pushes.pop(0)
            xfrc[self._pelvis[i], :3] = (fx, fy, 0.0)
            self._push_until[i] = t + self._cfg.push_duration - 1e-9
            log.info("%s pushed with (%.0f, %.0f) N for %.2f s at t=%.2f s", self._ids[i], fx, fy,
                     self._cfg.push_duration, t)

    def _stand(self, i: int, x: float, y: float, yaw: float) -> None:
        """Robot i standing still in the default pose at (x, y, yaw), holding it."""
        r = self._robots[i]
        d = self._data
        d.qpos[r.free_qpos: r.free_qpos + 7] = (x, y, G1_STANDING_HEIGHT + 0.005,
                                                math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        d.qpos[self._qadr[i]] = G1_DEFAULT_JOINT_POS
        d.qvel[r.free_dof: r.free_dof + 6] = 0.0
        d.qvel[self._vadr[i]] = 0.0
        d.qacc_warmstart[r.free_dof: r.free_dof + 6] = 0.0  # the solver's last answer is of the fall
        d.qacc_warmstart[self._vadr[i]] = 0.0
        self._set_drivers(i, HOLD)

    def _set_drivers(self, i: int, command: MotorCommand) -> None:
        m, ids = self._model, self._act[i]
        m.actuator_gainprm[ids, 0] = command.kp
        m.actuator_biasprm[ids, 1] = -command.kp
        m.actuator_biasprm[ids, 2] = -command.kd
        self._data.ctrl[ids] = command.q

    def _make_drivers(self) -> None:
        """Turn the model's torque motors into PD drivers: force = kp * ctrl - kp * q - kd * qdot."""
        m = self._model
        limits = np.asarray(G1_JOINT_TORQUE_LIMITS)
        for ids in self._act:
            m.actuator_gaintype[ids] = mujoco.mjtGain.mjGAIN_FIXED
            m.actuator_biastype[ids] = mujoco.mjtBias.mjBIAS_AFFINE
            m.actuator_biasprm[ids, :] = 0.0
            m.actuator_ctrllimited[ids] = 0
            m.actuator_forcelimited[ids] = 1
            m.actuator_forcerange[ids, 0] = -limits
            m.actuator_forcerange[ids, 1] = limits

    def _actuator(self, robot: str, joint: str) -> int:
        aid = mujoco.mj_name2id(self._model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{robot}/{joint}")
        if aid < 0 or self._model.actuator_trnid[aid, 0] != self._model.joint(f"{robot}/{joint}").id:
            raise ValueError(f"{robot}: the G1 model has no actuator on {joint}; the policy backend needs all 29")
        return int(aid)

    def _xy(self) -> npt.NDArray[np.float64]:
        return np.array([self._data.qpos[r.free_qpos: r.free_qpos + 2] for r in self._robots]).reshape(-1, 2)

    def _pose2d(self, i: int) -> tuple[float, float, float]:
        s = self.state(self._ids[i])
        return s.x, s.y, s.yaw

    def _count_contacts(self) -> None:
        d = self._data
        touching = np.zeros(len(self._ids), dtype=bool)
        if d.ncon:
            owner = self._owner[d.contact.geom[: d.ncon]]
            pairs = owner[(owner != -2).all(axis=1) & (owner >= 0).any(axis=1)]
            touching[pairs[pairs >= 0]] = True
        self._collisions += touching & ~self._touching
        self._touching = touching

