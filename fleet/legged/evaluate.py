"""Evaluate an exported locomotion policy, and Unitree's as a peer, on the same tests.

    python -m fleet.legged.evaluate --policy runs/legged/policy.npz --out DIR

Writes DIR/results.json, DIR/results.md and DIR/results.png (bars): per command (vx, vy, wz) the velocity tracking
RMSE (xy in m/s, yaw in rad/s, body frame, after `--settle` s) and falls; under pushes (0.2 s
horizontal force at the pelvis, random direction, every 3 s, walking at 0.5 m/s) how many of
`--push-runs` runs fell. Ours runs on the project's G1 (fleet/assets/g1.xml, no domain
randomization, waist and arms PD-held) and, as `ours_on_unitree`, on Unitree's scene_12dof.xml
(its 12 leg joints, arms fixed) through the same contract (observation, gains, 200 / 50 Hz).
The peer, Unitree's pre-trained policy (motion.pt with its own g1.yaml observation, gains and
500 / 50 Hz), runs on that same scene, stepped as its deploy_mujoco.py does; it is only
measured, never shipped or learned from. Both runs on Unitree's scene are skipped with a
message if the reference folder (or, for the peer, torch) is absent.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Protocol

import mujoco
import numpy as np

from fleet.legged.curriculum import CommandConfig
from fleet.legged.env import EnvConfig, G1LeggedEnv, quat_rotate_inverse
from fleet.legged.randomization import PushConfig, RandomizationConfig
from shared import locomotion_policy as lp
from shared.g1 import G1_DEFAULT_JOINT_POS
from shared.locomotion_policy import MlpPolicy, projected_gravity

REPO = Path(__file__).resolve().parents[2]
DEFAULT_REFERENCE = REPO.parent / "shared" / "reference"
COMMANDS = ((0.5, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.3, 0.0), (0.0, 0.0, 0.5), (0.0, 0.0, 0.0))
PUSH_FORCES = (50.0, 100.0, 150.0)
RUNS = ("ours", "ours_on_unitree", "peer")
"""The results' runs: our policy on our G1, on Unitree's scene, and Unitree's policy there."""


@dataclass(frozen=True)
class EvalConfig:
    commands: tuple[tuple[float, float, float], ...] = COMMANDS
    duration: float = 20.0
    """s measured per command / push run."""
    settle: float = 3.0
    """s of walking before measuring starts (and before the first push)."""
    push_forces: tuple[float, ...] = PUSH_FORCES
    push_runs: int = 10
    push_interval: float = 3.0
    push_duration: float = 0.2
    push_command: tuple[float, float, float] = (0.5, 0.0, 0.0)
    seed: int = 0


def _fell(z: np.ndarray, gz: np.ndarray) -> np.ndarray:
    return (z < 0.5) | (gz > -0.5)


class _Metrics:
    def __init__(self, n: int, command: np.ndarray) -> None:
        self.cmd, self.fallen = command, np.zeros(n, dtype=bool)
        self.exy, self.eyaw, self.count = np.zeros(n), np.zeros(n), np.zeros(n)

    def add(self, lin_b: np.ndarray, ang_b: np.ndarray, measuring: bool) -> None:
        ok = ~self.fallen
        if measuring:
            self.exy += ok * np.sum((lin_b[:, :2] - self.cmd[:2]) ** 2, axis=1)
            self.eyaw += ok * (ang_b[:, 2] - self.cmd[2]) ** 2
            self.count += ok

    def result(self) -> dict:
        c = max(float(self.count.sum()), 1.0)
        return {"falls": int(self.fallen.sum()), "xy_rmse": float(np.sqrt(self.exy.sum() / c)),
                "yaw_rmse": float(np.sqrt(self.eyaw.sum() / c))}


# -- ours -----------------------------------------------------------------------------------------
def _run_ours(policy: MlpPolicy, n: int, command, cfg: EvalConfig, push: float | None, seed: int) -> _Metrics:
    total = cfg.settle + cfg.duration
    pushes = PushConfig(enabled=push is not None, force=(push or 0.0, push or 0.0), duration=cfg.push_duration,
                        interval=(cfg.push_interval, cfg.push_interval), with_curriculum=False)
    env = G1LeggedEnv(EnvConfig(num_envs=n, episode_length_s=total + 1.0,
                                randomization=RandomizationConfig(enabled=False), pushes=pushes,
                                commands=CommandConfig(resample_time=1e9), init_joint_noise=0.0,
                                upper_body="pd"), seed=seed)
    env.set_commands(np.asarray(command, dtype=np.float64))
    obs = env.reset()
    m = _Metrics(n, np.asarray(command, dtype=np.float64))
    for k in range(int(round(total / 0.02))):
        obs, _, term, _, _ = env.step(policy(obs))
        s = env.state  # after auto-reset for fallen envs; count the fall and stop measuring them
        m.fallen |= term
        m.add(s["lin_vel_b"], s["ang_vel_b"], measuring=(k + 1) * 0.02 > cfg.settle)
    env.close()
    return m


def evaluate_ours(policy_path: str | Path, cfg: EvalConfig) -> dict:
    policy = MlpPolicy.load(policy_path)
    out = {"policy": str(policy_path), "model": "fleet/assets/g1.xml", "commands": [], "pushes": []}
    for i, c in enumerate(cfg.commands):
        out["commands"].append({"command": list(c)} | _run_ours(policy, 1, c, cfg, None, cfg.seed + i).result())
    for f in cfg.push_forces:
        r = _run_ours(policy, cfg.push_runs, cfg.push_command, cfg, f, cfg.seed + 100 + int(f)).result()
        out["pushes"].append({"force_n": f, "runs": cfg.push_runs, "fell": r["falls"]})
    return out


# -- Unitree's scene, with Unitree's policy (the peer) or ours -------------------------------------
class _UnitreeScene:
    """Unitree's scene_12dof.xml stepped as unitree_rl_gym's deploy_mujoco.py does: PD torques
    every physics step, the controller's new targets every `decimation` steps."""

    def __init__(self, reference: Path) -> None:
        self.model = mujoco.MjModel.from_xml_path(str(reference / "unitree_g1" / "scene_12dof.xml"))
        self.pelvis = self.model.body("pelvis").id
        names = tuple(self.model.joint(i).name for i in range(1, self.model.njnt))
        assert names == lp.ACTION_JOINT_NAMES, names  # the same 12 legs in the same order

    def run(self, ctl: _Controller, command, cfg: EvalConfig, push: float | None,
            rng: np.random.Generator) -> _Metrics:
        m = self.model
        m.opt.timestep = ctl.dt
        d = mujoco.MjData(m)
        d.qpos[7:19] = ctl.default
        mujoco.mj_forward(m, d)
        cmd = np.asarray(command, float)
        ctl.reset()
        target = ctl.default.copy()
        met = _Metrics(1, cmd)
        total = cfg.settle + cfg.duration
        next_push, push_end, force = cfg.push_interval, -1.0, np.zeros(2)
        for k in range(int(round(total / ctl.dt))):
            t = k * ctl.dt
            if push is not None and t >= next_push:
                a = rng.uniform(0, 2 * np.pi)
                force, push_end, next_push = push * np.array([np.cos(a), np.sin(a)]), t + cfg.push_duration, \
                    next_push + cfg.push_interval
            d.xfrc_applied[self.pelvis, :2] = force if t < push_end else 0.0
            d.ctrl[:] = (target - d.qpos[7:19]) * ctl.kp - d.qvel[6:18] * ctl.kd
            mujoco.mj_step(m, d)
            if (k + 1) % ctl.decimation == 0:
                quat = d.qpos[3:7]
                target = ctl.act(d, (k + 1) * ctl.dt, cmd)
                lin_b = quat_rotate_inverse(quat[None], d.qvel[None, 0:3])
                met.fallen |= _fell(d.qpos[2:3], projected_gravity(quat)[None, 2])
                met.add(lin_b, d.qvel[None, 3:6], measuring=(k + 1) * ctl.dt > cfg.settle)
                if met.fallen[0]:
                    break
        return met


class _Controller(Protocol):
    dt: float
    decimation: int
    kp: np.ndarray
    kd: np.ndarray
    default: np.ndarray
    """(12,) leg targets at rest, rad."""

    def reset(self) -> None: ...

    def act(self, d: mujoco.MjData, t: float, cmd: np.ndarray) -> np.ndarray:
        """New (12,) leg targets from the state in `d` at time `t` (s) under command `cmd`."""


class _PeerController:
    """Unitree's policy (motion.pt) with its own g1.yaml observation, gains and rates."""

    def __init__(self, reference: Path) -> None:
        import torch
        import yaml

        self.torch = torch
        c = yaml.safe_load((reference / "unitree_rl_gym_policy" / "g1.yaml").read_text())
        self.c = c
        self.policy = torch.jit.load(str(reference / "unitree_rl_gym_policy" / "motion.pt"), map_location="cpu")
        self.dt, self.decimation = c["simulation_dt"], c["control_decimation"]
        self.kp, self.kd = np.asarray(c["kps"], float), np.asarray(c["kds"], float)
        self.default = np.asarray(c["default_angles"], float)
        self.reset()

    def reset(self) -> None:
        self.action = np.zeros(12)

    def act(self, d: mujoco.MjData, t: float, cmd: np.ndarray) -> np.ndarray:
        c, phase = self.c, t % 0.8 / 0.8
        obs = np.concatenate([d.qvel[3:6] * c["ang_vel_scale"], projected_gravity(d.qpos[3:7]),
                              cmd * np.asarray(c["cmd_scale"]), (d.qpos[7:19] - self.default) * c["dof_pos_scale"],
                              d.qvel[6:18] * c["dof_vel_scale"], self.action,
                              [np.sin(2 * np.pi * phase), np.cos(2 * np.pi * phase)]]).astype(np.float32)
        with self.torch.inference_mode():
            self.action = self.policy(self.torch.from_numpy(obs)[None])[0].numpy().astype(float)
        return self.action * c["action_scale"] + self.default


class _OurController:
    """Our exported policy through the shared contract (observation, PD gains, 200 / 50 Hz)."""

    def __init__(self, policy: MlpPolicy) -> None:
        self.policy = policy
        self.dt, self.decimation = lp.PHYSICS_DT, lp.DECIMATION
        legs = list(lp.ACTION_JOINT_INDICES)
        self.legs = legs
        self.kp, self.kd = np.asarray(lp.KP)[legs], np.asarray(lp.KD)[legs]
        self.q0 = np.asarray(G1_DEFAULT_JOINT_POS, float)
        self.default = self.q0[legs]
        self.reset()

    def reset(self) -> None:
        self.last, self.prev = np.zeros(lp.NUM_ACTIONS), np.zeros(lp.NUM_ACTIONS)

    def act(self, d: mujoco.MjData, t: float, cmd: np.ndarray) -> np.ndarray:
        q, qd = self.q0.copy(), np.zeros_like(self.q0)  # the scene has no waist or arm joints
        q[self.legs], qd[self.legs] = d.qpos[7:19], d.qvel[6:18]
        obs = lp.build_observation(cmd, d.qvel[3:6], projected_gravity(d.qpos[3:7]), q, qd, self.last, self.prev,
                                   lp.gait_phase(t))
        action = np.clip(self.policy(obs[None])[0].astype(float), -lp.ACTION_CLIP, lp.ACTION_CLIP)
        self.prev, self.last = self.last, action
        return lp.action_to_targets(action[None])[0][self.legs]


def _on_unitree_scene(ctl: _Controller, scene: _UnitreeScene, cfg: EvalConfig, policy: str) -> dict:
    rng = np.random.default_rng(cfg.seed)
    out: dict = {"policy": policy, "model": "unitree_g1/scene_12dof.xml", "commands": [], "pushes": []}
    for c in cfg.commands:
        out["commands"].append({"command": list(c)} | scene.run(ctl, c, cfg, None, rng).result())
    for f in cfg.push_forces:
        fell = sum(scene.run(ctl, cfg.push_command, cfg, f, rng).fallen[0] for _ in range(cfg.push_runs))
        out["pushes"].append({"force_n": f, "runs": cfg.push_runs, "fell": int(fell)})
    return out


def _reference_missing(reference: Path, *files: str) -> dict | None:
    missing = [p for p in files if not (reference / p).exists()]
    return {"skipped": f"reference folder {reference} lacks {', '.join(missing)}"} if missing else None


def evaluate_peer(reference: Path, cfg: EvalConfig) -> dict:
    """Unitree's policy on Unitree's scene (measured only, never shipped or learned from)."""
    skipped = _reference_missing(reference, "unitree_g1/scene_12dof.xml", "unitree_rl_gym_policy/motion.pt",
                                 "unitree_rl_gym_policy/g1.yaml")
    if skipped:
        return skipped
    try:
        ctl = _PeerController(reference)
    except ImportError as exc:
        return {"skipped": f"the peer needs torch to load motion.pt ({exc})"}
    return _on_unitree_scene(ctl, _UnitreeScene(reference), cfg, "unitree_rl_gym motion.pt (peer, measured only)")


def evaluate_ours_on_unitree(policy_path: str | Path, reference: Path, cfg: EvalConfig) -> dict:
    """Our policy on Unitree's scene_12dof.xml: its 12 legs, its arms fixed to the pelvis."""
    skipped = _reference_missing(reference, "unitree_g1/scene_12dof.xml")
    if skipped:
        return skipped
    return _on_unitree_scene(_OurController(MlpPolicy.load(policy_path)), _UnitreeScene(reference), cfg,
                             str(policy_path))


def markdown(results: dict) -> str:
    lines = []
    for who in RUNS:
        r = results.get(who, {})
        if "skipped" in r or not r:
            lines.append(f"## {who}\n\nskipped: {r.get('skipped', 'not run')}\n")
            continue
        lines += [f"## {who}: {r['policy']} on {r['model']}\n", "| command (vx, vy, wz) | falls | xy RMSE (m/s) | yaw RMSE (rad/s) |",
                  "|---|---|---|---|"]
        lines += [f"| ({c['command'][0]:g}, {c['command'][1]:g}, {c['command'][2]:g}) | {c['falls']} | "
                  f"{c['xy_rmse']:.3f} | {c['yaw_rmse']:.3f} |" for c in r["commands"]]
        if r["pushes"]:
            lines += ["", "| push (N) | runs fell |", "|---|---|"]
            lines += [f"| {p['force_n']:g} | {p['fell']} / {p['runs']} |" for p in r["pushes"]]
        lines.append("")
    cfg = results["config"]
    lines.append(f"{cfg['duration']:g} s per run after {cfg['settle']:g} s settling; pushes of "
                 f"{cfg['push_duration']:g} s every {cfg['push_interval']:g} s while walking at "
                 f"{tuple(cfg['push_command'])}.")
    return "\n".join(lines) + "\n"


def plot(results: dict, path: str | Path) -> None:
    """Bars per command (xy and yaw RMSE) and per push force (falls), one colour per run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [(who, r) for who, r in results.items() if who in RUNS and r and "skipped" not in r]
    fig, ax = plt.subplots(1, 3, figsize=(16, 4.5))
    width = 0.8 / max(len(runs), 1)
    for k, (who, r) in enumerate(runs):
        x = np.arange(len(r["commands"])) + k * width
        label = f"{who} ({Path(r['model']).name})"
        ax[0].bar(x, [c["xy_rmse"] for c in r["commands"]], width, label=label)
        ax[1].bar(x, [c["yaw_rmse"] for c in r["commands"]], width, label=label)
        ax[2].bar(np.arange(len(r["pushes"])) + k * width, [p["fell"] for p in r["pushes"]], width, label=label)
    for a, title in zip(ax[:2], ("xy velocity RMSE (m/s)", "yaw rate RMSE (rad/s)")):
        a.set_title(title)
        if runs:
            a.set_xticks(np.arange(len(runs[0][1]["commands"])) + 0.4 - width / 2,
                         [str(tuple(c["command"])) for c in runs[0][1]["commands"]], fontsize=8)
    ax[0].axhline(0.07, color="k", lw=0.8, ls="--", label="goal 0.07 m/s")
    ax[2].set_title(f"falls in {results['config']['push_runs']} runs")
    if runs and runs[0][1]["pushes"]:
        ax[2].set_xticks(np.arange(len(runs[0][1]["pushes"])) + 0.4 - width / 2,
                         [f"{p['force_n']:g} N" for p in runs[0][1]["pushes"]])
    ax[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def evaluate(policy: str | Path, out: str | Path, cfg: EvalConfig, reference: Path | None = DEFAULT_REFERENCE) -> dict:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results = {"config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in cfg.__dict__.items()},
               "ours": evaluate_ours(policy, cfg)}
    if reference is None:
        results["ours_on_unitree"] = results["peer"] = {"skipped": "--no-peer"}
    else:
        results["ours_on_unitree"] = evaluate_ours_on_unitree(policy, reference, cfg)
        results["peer"] = evaluate_peer(reference, cfg)
    for who in ("ours_on_unitree", "peer"):
        if "skipped" in results[who]:
            print(f"{who} skipped: {results[who]['skipped']}")
    (out / "results.json").write_text(json.dumps(results, indent=1))
    (out / "results.md").write_text(markdown(results))
    plot(results, out / "results.png")
    return results


def _parse_commands(text: str) -> tuple[tuple[float, float, float], ...]:
    cmds = tuple(tuple(float(x) for x in c.split(",")) for c in text.split(";") if c.strip())
    if any(len(c) != 3 for c in cmds):
        raise argparse.ArgumentTypeError("commands are 'vx,vy,wz;vx,vy,wz;...'")
    return cmds  # type: ignore[return-value]


def main(argv: list[str] | None = None) -> None:
    d = EvalConfig()
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", default="runs/legged/policy.npz", help="exported .npz policy")
    p.add_argument("--out", required=True)
    p.add_argument("--commands", type=_parse_commands, default=d.commands, help="'vx,vy,wz;...'")
    p.add_argument("--duration", type=float, default=d.duration)
    p.add_argument("--settle", type=float, default=d.settle)
    p.add_argument("--push-forces", default=",".join(f"{f:g}" for f in d.push_forces), help="N, comma list ('' none)")
    p.add_argument("--push-runs", type=int, default=d.push_runs)
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--reference", type=Path, default=DEFAULT_REFERENCE, help="Unitree reference folder")
    p.add_argument("--no-peer", action="store_true")
    a = p.parse_args(argv)
    forces = tuple(float(f) for f in a.push_forces.split(",") if f.strip())
    cfg = replace(d, commands=a.commands, duration=a.duration, settle=a.settle, push_forces=forces,
                  push_runs=a.push_runs, seed=a.seed)
    results = evaluate(a.policy, a.out, cfg, None if a.no_peer else a.reference)
    print(markdown(results))


if __name__ == "__main__":
    main()
