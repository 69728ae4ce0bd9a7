"""A vectorized MuJoCo env of the project's G1 (fleet/assets/g1.xml) for locomotion training.

The 12 leg joints act (PD targets from the policy, shared.locomotion_policy). The waist and
arms are either welded in the default pose (`upper_body="rigid"`, the training default: the
12-DoF model Unitree trains on, about twice the physics steps per second) or held there by
their PD gains (`"pd"`, the fleet's own 29-DoF robot, which the evaluation measures). PD runs
inside MuJoCo at 200 Hz as affine position actuators (force = kp * (ctrl - q) - kd * qdot,
clamped to the G1's torque limits); the policy runs at 50 Hz (decimation 4). One MjModel per env carries that env's randomized physics.
Stepping is a plain loop over MjData (`mj_step(nstep=4)`), optionally split over a thread pool
(mujoco releases the GIL while stepping).
"""

from __future__ import annotations

import copy
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import mujoco
import numpy as np

from fleet.legged import randomization, rewards
from fleet.legged.curriculum import CommandConfig, CommandCurriculum
from fleet.legged.randomization import PushConfig, RandomizationConfig
from fleet.robot_model import load_g1_spec
from shared import locomotion_policy as lp
from shared.g1 import G1_DEFAULT_JOINT_POS, G1_JOINT_NAMES, G1_JOINT_TORQUE_LIMITS, G1_STANDING_HEIGHT

UPPER_BODIES = ("rigid", "pd")
PRIVILEGED_DIM = 9
"""Critic-only extras: body lin vel (3), base height (1), push force / 100 (2), friction (1),
foot contacts (2)."""


@dataclass(frozen=True)
class EnvConfig:
    """Everything the env needs; never mutated."""

    num_envs: int = 32
    episode_length_s: float = 20.0
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)
    pushes: PushConfig = field(default_factory=PushConfig)
    commands: CommandConfig = field(default_factory=CommandConfig)
    reward_scales: dict[str, float] = field(default_factory=lambda: dict(rewards.DEFAULT_SCALES))
    fall_height: float = 0.5
    """m, pelvis below this ends the episode as a fall."""
    fall_gravity_z: float = -0.5
    """Body-frame gravity z above this (tilt over 60 degrees) is a fall."""
    init_joint_noise: float = 0.05
    """rad, uniform noise on the leg joints at reset."""
    num_threads: int = 1
    upper_body: str = "rigid"
    """"rigid": waist and arm joints welded in the default pose; "pd": PD-held, as in the fleet."""

    def __post_init__(self) -> None:
        if self.upper_body not in UPPER_BODIES:
            raise ValueError(f"upper_body must be one of {UPPER_BODIES}, not {self.upper_body!r}")

    @property
    def max_episode_steps(self) -> int:
        return int(round(self.episode_length_s / lp.CONTROL_DT))


def build_model(upper_body: str = "pd") -> mujoco.MjModel:
    """The G1 on a floor, 200 Hz, with PD position actuators (gains from the contract).

    Args:
        upper_body: "pd" keeps all 29 joints and actuators; "rigid" deletes the waist and arm
            joints (their bodies stay, welded in the default pose) and their actuators.
    """
    spec = load_g1_spec()
    spec.option.timestep = lp.PHYSICS_DT
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    floor = spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05])
    floor.contype, floor.conaffinity = 1, 1  # the robot file's default class would make it robot-like
    if upper_body == "rigid":
        _weld_upper_body(spec)
    for act in spec.actuators:
        i = G1_JOINT_NAMES.index(act.target)
        kp, kd, lim = lp.KP[i], lp.KD[i], G1_JOINT_TORQUE_LIMITS[i]
        act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        act.gainprm[0] = kp
        act.biasprm[0:3] = [0.0, -kp, -kd]
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-lim, lim]
    model = spec.compile()
    names = tuple(model.actuator(i).name for i in range(model.nu))
    assert names == (G1_JOINT_NAMES if upper_body == "pd" else lp.ACTION_JOINT_NAMES), names
    return model


def _weld_upper_body(spec: mujoco.MjSpec) -> None:
    # The default pose of the waist and arms is their zero angle, so deleting a joint welds
    # its body exactly where the PD would hold it.
    keep = set(lp.ACTION_JOINT_NAMES)
    assert all(G1_DEFAULT_JOINT_POS[i] == 0.0 for i, n in enumerate(G1_JOINT_NAMES) if n not in keep)
    for act in list(spec.actuators):
        if act.target not in keep:
            spec.delete(act)
    for joint in list(spec.joints):
        if joint.type != mujoco.mjtJoint.mjJNT_FREE and joint.name not in keep:
            spec.delete(joint)


def quat_rotate_inverse(quat_wxyz: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate world vectors v (N, 3) into the body frames of quat_wxyz (N, 4)."""
    w, xyz = quat_wxyz[:, :1], quat_wxyz[:, 1:]
    t = 2.0 * np.cross(xyz, v)
    return v - w * t + np.cross(xyz, t)  # R^T v with R from (w, -xyz)


class G1LeggedEnv:
    """Batched G1 env. Shapes: obs (num_envs, OBS_DIM), action (num_envs, NUM_ACTIONS)."""

    def __init__(self, cfg: EnvConfig | None = None, seed: int = 0) -> None:
        self.cfg = cfg or EnvConfig()
        self.num_envs = self.cfg.num_envs
        self.num_actions = lp.NUM_ACTIONS
        self.obs_dim = lp.OBS_DIM
        self.rng = np.random.default_rng(seed)
        self.curriculum = CommandCurriculum(self.cfg.commands)
        base = build_model(self.cfg.upper_body)
        self.models = [copy.deepcopy(base) for _ in range(self.num_envs)]
        self.datas = [mujoco.MjData(m) for m in self.models]
        self._nominal = {k: getattr(base, k).copy() for k in
                         ("geom_friction", "body_mass", "body_inertia", "actuator_gainprm", "actuator_biasprm")}
        self._base_bodies = [base.body(n).id for n in ("pelvis", "torso_link")]
        self._pelvis = base.body("pelvis").id
        self._feet = [base.geom("left_foot").id, base.geom("right_foot").id]
        self._foot_half = float(base.geom_size[self._feet[0], 2])
        # Wire-order columns (of G1_JOINT_NAMES) that the model has as joints and as actuators.
        joint_ids = [mujoco.mj_name2id(base, mujoco.mjtObj.mjOBJ_JOINT, n) for n in G1_JOINT_NAMES]
        self._joint_cols = np.array([i for i, j in enumerate(joint_ids) if j >= 0])
        self._qadr = np.array([base.jnt_qposadr[joint_ids[i]] for i in self._joint_cols])
        self._vadr = np.array([base.jnt_dofadr[joint_ids[i]] for i in self._joint_cols])
        self._act_cols = np.array([G1_JOINT_NAMES.index(base.actuator(i).name) for i in range(base.nu)])
        self._leg_acts = np.array([list(self._act_cols).index(i) for i in lp.ACTION_JOINT_INDICES])
        """Actuator indices of the 12 leg joints, in action order."""
        self._leg = np.asarray(lp.ACTION_JOINT_INDICES)
        self._default_q = np.asarray(G1_DEFAULT_JOINT_POS, dtype=np.float64)
        self._pool = ThreadPoolExecutor(self.cfg.num_threads) if self.cfg.num_threads > 1 else None
        n = self.num_envs
        self.commands = np.zeros((n, 3))
        self.fixed_commands: np.ndarray | None = None
        self.episode_step = np.zeros(n, dtype=np.int64)
        self.last_action = np.zeros((n, lp.NUM_ACTIONS))
        self.prev_action = np.zeros((n, lp.NUM_ACTIONS))
        self.last_qd = np.zeros((n, lp.NUM_ACTIONS))
        self.last_foot_xy = np.zeros((n, 2, 2))
        self.friction = np.ones(n)
        self.push_force = np.zeros((n, 2))
        self.push_left = np.zeros(n, dtype=np.int64)
        self.next_push = np.zeros(n)
        self.episode_sums: dict[str, np.ndarray] = {k: np.zeros(n) for k in self.cfg.reward_scales}
        self.state: dict[str, np.ndarray] = {}

    # -- resets ------------------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        self._reset_envs(np.arange(self.num_envs))
        return self.observation()

    def _reset_envs(self, ids: np.ndarray) -> None:
        cfg = self.cfg
        for i in ids:
            m, d = self.models[i], self.datas[i]
            s = randomization.sample(cfg.randomization, self.rng, m.nu)
            m.geom_friction[:, 0] = self._nominal["geom_friction"][:, 0] * 0 + s.friction
            m.body_mass[:] = self._nominal["body_mass"]
            m.body_inertia[:] = self._nominal["body_inertia"]
            m.body_mass[self._base_bodies] *= s.base_mass_scale
            m.body_inertia[self._base_bodies] *= s.base_mass_scale
            m.actuator_gainprm[:] = self._nominal["actuator_gainprm"]
            m.actuator_biasprm[:] = self._nominal["actuator_biasprm"]
            m.actuator_gainprm[:, 0] *= s.motor_strength
            m.actuator_biasprm[:, 1:3] *= s.motor_strength[:, None]
            self.friction[i] = s.friction
            mujoco.mj_resetData(m, d)
            d.qpos[2] = G1_STANDING_HEIGHT + 0.005
            q = self._default_q.copy()
            q[self._leg] += self.rng.uniform(-1, 1, lp.NUM_ACTIONS) * cfg.init_joint_noise
            d.qpos[self._qadr] = q[self._joint_cols]
            d.ctrl[:] = self._default_q[self._act_cols]
            mujoco.mj_forward(m, d)
            self.last_foot_xy[i] = d.geom_xpos[self._feet, :2]
        self.commands[ids] = self._new_commands(len(ids))
        self.episode_step[ids] = 0
        self.last_action[ids] = 0.0
        self.prev_action[ids] = 0.0
        self.last_qd[ids] = 0.0
        self.push_force[ids] = 0.0
        self.push_left[ids] = 0
        self.next_push[ids] = self.rng.uniform(*cfg.pushes.interval, size=len(ids))
        for v in self.episode_sums.values():
            v[ids] = 0.0

    def _new_commands(self, n: int) -> np.ndarray:
        if self.fixed_commands is not None:
            return np.broadcast_to(self.fixed_commands, (n, 3)).copy()
        return self.curriculum.sample(self.rng, n)

    def set_commands(self, command: np.ndarray | None) -> None:
        """Fix every env's command (3,) or (N, 3) (evaluation); None returns to sampling."""
        self.fixed_commands = None if command is None else np.asarray(command, dtype=np.float64)
        if command is not None:
            self.commands[:] = np.broadcast_to(self.fixed_commands, self.commands.shape)

    # -- state -------------------------------------------------------------------------------
    def _read_state(self) -> dict[str, np.ndarray]:
        qpos = np.stack([d.qpos for d in self.datas])
        qvel = np.stack([d.qvel for d in self.datas])
        quat = qpos[:, 3:7]
        feet = np.stack([d.geom_xpos[self._feet] for d in self.datas])
        tau = np.stack([d.actuator_force[self._leg_acts] for d in self.datas])
        q = np.tile(self._default_q, (self.num_envs, 1))  # welded joints read their default pose
        q[:, self._joint_cols] = qpos[:, self._qadr]
        qd = np.zeros_like(q)
        qd[:, self._joint_cols] = qvel[:, self._vadr]
        foot_z = feet[:, :, 2] - self._foot_half
        return {
            "base_z": qpos[:, 2],
            "quat": quat,
            "lin_vel_b": quat_rotate_inverse(quat, qvel[:, 0:3]),
            "ang_vel_b": qvel[:, 3:6],  # free-joint angular velocity is in the body frame
            "gravity_b": lp.projected_gravity(quat),
            "q": q,
            "qd": qd,
            "tau": tau,
            "foot_z": foot_z,
            "foot_xy": feet[:, :, :2],
            "contact": foot_z < 0.01,
        }

    def phase(self) -> np.ndarray:
        return lp.gait_phase(self.episode_step * lp.CONTROL_DT)

    def observation(self) -> np.ndarray:
        self.state = self._read_state()
        s = self.state
        return lp.build_observation(self.commands, s["ang_vel_b"], s["gravity_b"], s["q"], s["qd"],
                                    self.last_action, self.prev_action, self.phase())

    def privileged(self) -> np.ndarray:
        s = self.state
        return np.concatenate([s["lin_vel_b"] * 2.0, (s["base_z"] - 0.78)[:, None] * 10.0,
                               self.push_force / 100.0, self.friction[:, None],
                               s["contact"].astype(np.float64)], axis=1).astype(np.float32)

    # -- stepping ----------------------------------------------------------------------------
    def _physics(self, ids: range) -> None:
        for i in ids:
            mujoco.mj_step(self.models[i], self.datas[i], nstep=lp.DECIMATION)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """Advance one policy step. Returns obs, reward (N,), terminated (N,), truncated (N,), info.

        Envs that ended are reset before returning; obs is their first observation. info has
        "reward_terms" (name -> (N,) unscaled values) and, when some env ended, "episode"
        (name -> mean per-second sum over the ended envs)."""
        cfg = self.cfg
        action = np.clip(np.asarray(action, dtype=np.float64), -lp.ACTION_CLIP, lp.ACTION_CLIP)
        targets = lp.action_to_targets(action)
        t = self.episode_step * lp.CONTROL_DT
        if cfg.pushes.enabled:
            start = (t >= self.next_push) & (self.push_left == 0)
            for i in np.flatnonzero(start):
                scale = self.curriculum.progress if cfg.pushes.with_curriculum else 1.0
                self.push_force[i] = randomization.sample_push(cfg.pushes, self.rng) * scale
                self.push_left[i] = max(1, int(round(cfg.pushes.duration / lp.CONTROL_DT)))
                self.next_push[i] = t[i] + self.rng.uniform(*cfg.pushes.interval)
        for i, d in enumerate(self.datas):
            d.ctrl[:] = targets[i, self._act_cols]
            d.xfrc_applied[self._pelvis, :2] = self.push_force[i] if self.push_left[i] > 0 else 0.0
        if self._pool is None:
            self._physics(range(self.num_envs))
        else:
            k = self.cfg.num_threads
            list(self._pool.map(self._physics, [range(j, self.num_envs, k) for j in range(k)]))
        self.push_left = np.maximum(self.push_left - 1, 0)
        self.push_force[self.push_left == 0] = 0.0
        self.episode_step += 1

        s = self._read_state()
        self.state = s
        qd = s["qd"][:, self._leg]
        foot_vel = (s["foot_xy"] - self.last_foot_xy) / lp.CONTROL_DT
        fallen = (s["base_z"] < cfg.fall_height) | (s["gravity_b"][:, 2] > cfg.fall_gravity_z)
        phase = self.phase()
        n = self.num_envs
        terms = {
            "track_lin_vel_xy": rewards.track_lin_vel_xy(s["lin_vel_b"], self.commands),
            "track_ang_vel_z": rewards.track_ang_vel_z(s["ang_vel_b"], self.commands),
            "upright": rewards.upright(s["gravity_b"]),
            "flat_orientation": rewards.flat_orientation(s["gravity_b"]),
            "lin_vel_z": rewards.lin_vel_z(s["lin_vel_b"]),
            "ang_vel_xy": rewards.ang_vel_xy(s["ang_vel_b"]),
            "torques": rewards.torques(s["tau"]),
            "dof_acc": rewards.dof_acc((qd - self.last_qd) / lp.CONTROL_DT),
            "action_rate": rewards.action_rate(action, self.last_action),
            "feet_slip": rewards.feet_slip(foot_vel, s["contact"]),
            "feet_height": rewards.feet_height(s["foot_z"], lp.swing_height_target(phase)),
            "gait_contact": rewards.gait_contact(s["contact"], lp.stance_mask(phase)),
            "base_height": rewards.base_height(s["base_z"]),
            "hip_pos": rewards.hip_pos(s["q"][:, self._leg] - np.asarray(G1_DEFAULT_JOINT_POS)[self._leg]),
            "alive": rewards.alive(n),
            "termination": rewards.termination(fallen),
        }
        reward = np.zeros(n)
        for name, scale in cfg.reward_scales.items():
            weighted = scale * terms[name] * lp.CONTROL_DT
            reward += weighted
            self.episode_sums[name] += weighted
        self.prev_action = self.last_action
        self.last_action = action
        self.last_qd = qd
        self.last_foot_xy = s["foot_xy"]

        truncated = (self.episode_step >= cfg.max_episode_steps) & ~fallen
        resample = (self.episode_step % max(1, int(round(cfg.commands.resample_time / lp.CONTROL_DT)))) == 0
        if resample.any():
            self.commands[resample] = self._new_commands(int(resample.sum()))
        info: dict = {"reward_terms": terms}
        done = np.flatnonzero(fallen | truncated)
        if len(done):
            secs = np.maximum(self.episode_step[done], 1) * lp.CONTROL_DT
            info["episode"] = {k: float(np.mean(v[done] / secs)) for k, v in self.episode_sums.items()}
            info["episode_length_s"] = float(np.mean(secs))
            info["fell"] = float(np.mean(fallen[done]))
            self._reset_envs(done)
        return self.observation(), reward, fallen, truncated, info

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
