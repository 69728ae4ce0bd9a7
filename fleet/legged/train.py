"""Train the G1 locomotion policy with rsl-rl-lib's PPO on the fleet/legged env.

    python -m fleet.legged.train --num-envs 32 --iterations 300 --seed 0 --device cpu \
        --log-dir runs/legged [--resume]

Every `--save-interval` iterations it writes LOG_DIR/model_{it}.pt and LOG_DIR/latest.pt
(actor, critic, optimizer, curriculum level, history); `--resume` continues from latest.pt
(or `--resume PATH`). At the end: LOG_DIR/history.json (mean per-second episode reward of
every term, per iteration), LOG_DIR/training.png and the exported policy LOG_DIR/policy.npz.
Needs the `train` extra: torch==2.13.0, rsl-rl-lib.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
from rsl_rl.env import VecEnv
from rsl_rl.runners import OnPolicyRunner
from tensordict import TensorDict
from tqdm import tqdm

from fleet.legged.env import UPPER_BODIES, EnvConfig, G1LeggedEnv
from fleet.legged.export import export_actor
from fleet.legged.rewards import DEFAULT_SCALES
from fleet.legged.symmetry import augment


@dataclass(frozen=True)
class TrainConfig:
    """Training run settings (CLI flags of the same names)."""

    num_envs: int = 32
    iterations: int = 300
    seed: int = 0
    device: str = "cpu"
    horizon: int = 24
    """Env steps per env per PPO iteration (rsl_rl num_steps_per_env)."""
    log_dir: str = "runs/legged"
    resume: str | None = None
    """Checkpoint path; "latest" means LOG_DIR/latest.pt."""
    save_interval: int = 50
    max_wall_s: float | None = None
    """Stop early (checkpoint, plot, export as usual) once training has run this long."""
    learning_rate: float = 1e-3
    episode_length_s: float = 20.0
    num_threads: int = 1
    upper_body: str = "rigid"
    """The env's waist and arms: welded ("rigid", 12 DoF) or PD-held ("pd", the fleet's 29 DoF)."""
    hidden_dims: tuple[int, ...] = (512, 256, 128)
    reward_scales: tuple[tuple[str, float], ...] = ()
    """(term, scale) pairs that replace the env's defaults (rewards.DEFAULT_SCALES)."""
    symmetry: bool = False
    """Train on every mini-batch and its left-right mirror image (fleet/legged/symmetry.py)."""
    env: EnvConfig | None = None
    """Overrides the env config (num_envs and episode length are still taken from above)."""
    extra: dict = field(default_factory=dict)

    @property
    def env_config(self) -> EnvConfig:
        base = self.env or EnvConfig()
        return replace(base, num_envs=self.num_envs, episode_length_s=self.episode_length_s,
                       num_threads=self.num_threads, upper_body=self.upper_body,
                       reward_scales=base.reward_scales | dict(self.reward_scales))

    def runner_config(self) -> dict:
        """rsl_rl OnPolicyRunner train_cfg (rsl-rl-lib 5.x schema). A fresh dict every call."""
        mlp = {"class_name": "MLPModel", "hidden_dims": list(self.hidden_dims), "activation": "elu",
               "obs_normalization": True}
        return {
            "num_steps_per_env": self.horizon,
            "save_interval": self.save_interval,
            "obs_groups": {"actor": ["policy"], "critic": ["policy", "privileged"]},
            "algorithm": {"class_name": "PPO", "num_learning_epochs": 5, "num_mini_batches": 4,
                          "clip_param": 0.2, "gamma": 0.99, "lam": 0.95, "value_loss_coef": 1.0,
                          "entropy_coef": 0.01, "learning_rate": self.learning_rate, "max_grad_norm": 1.0,
                          "schedule": "adaptive", "desired_kl": 0.01,
                          "symmetry_cfg": {"data_augmentation_func": augment, "use_data_augmentation": True}
                          if self.symmetry else None},
            "actor": mlp | {"distribution_cfg": {"class_name": "GaussianDistribution", "init_std": 0.8}},
            "critic": dict(mlp),
            "check_for_nan": True,
        }


class RslVecEnv(VecEnv):
    """rsl_rl VecEnv adapter: numpy G1LeggedEnv <-> torch TensorDicts {"policy", "privileged"}."""

    def __init__(self, env: G1LeggedEnv, device: str = "cpu") -> None:
        self.env = env
        self.num_envs = env.num_envs
        self.num_actions = env.num_actions
        self.max_episode_length = env.cfg.max_episode_steps
        self.device = device
        self.cfg = {"env": "fleet.legged.G1LeggedEnv"}
        self.episode_length_buf = torch.zeros(self.num_envs, dtype=torch.long, device=device)
        self._obs = env.reset()
        self.stats_reset()

    def stats_reset(self) -> None:
        self.episodes: list[dict[str, float]] = []
        self.step_reward_sum, self.steps = 0.0, 0

    def _td(self, obs: np.ndarray) -> TensorDict:
        t = lambda a: torch.as_tensor(a, dtype=torch.float32, device=self.device)  # noqa: E731
        return TensorDict({"policy": t(obs), "privileged": t(self.env.privileged())},
                          batch_size=[self.num_envs], device=self.device)

    def get_observations(self) -> TensorDict:
        return self._td(self._obs)

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        obs, rew, term, trunc, info = self.env.step(actions.detach().cpu().numpy())
        self._obs = obs
        self.episode_length_buf = torch.as_tensor(self.env.episode_step, device=self.device)
        self.step_reward_sum += float(rew.mean())
        self.steps += 1
        extras: dict = {"time_outs": torch.as_tensor(trunc, device=self.device)}
        if "episode" in info:
            ep = dict(info["episode"], episode_length_s=info["episode_length_s"], fell=info["fell"],
                      n=int((term | trunc).sum()))
            self.episodes.append(ep)
            extras["log"] = {f"/reward/{k}": v for k, v in info["episode"].items()}
        done = torch.as_tensor(term | trunc, device=self.device)
        return self._td(obs), torch.as_tensor(rew, dtype=torch.float32, device=self.device), done, extras


def make_runner(cfg: TrainConfig) -> tuple[OnPolicyRunner, RslVecEnv]:
    torch.manual_seed(cfg.seed)
    # As many torch threads as physics threads: torch's default (one per core) on a shared
    # 2-core machine made each PPO update 5x slower than one thread.
    torch.set_num_threads(cfg.num_threads)
    env = RslVecEnv(G1LeggedEnv(cfg.env_config, seed=cfg.seed), device=cfg.device)
    runner = OnPolicyRunner(env, cfg.runner_config(), log_dir=None, device=cfg.device)
    return runner, env


def _summarize(episodes: list[dict[str, float]]) -> dict[str, float]:
    if not episodes:
        return {}
    w = np.array([e["n"] for e in episodes], dtype=np.float64)
    return {k: float(np.average([e[k] for e in episodes], weights=w)) for k in episodes[0] if k != "n"}


def plot_history(history: list[dict], path: str | Path) -> None:
    """Training curves: total episode reward per second, episode length, and every term."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    its = [h["iteration"] for h in history]
    fig, ax = plt.subplots(1, 3, figsize=(16, 4.5))
    ax[0].plot(its, [h.get("step_reward", np.nan) * 50 for h in history], label="mean reward / s (all steps)")
    ax[0].plot(its, [h.get("total", np.nan) for h in history], label="episode reward / s")
    ax[0].set_xlabel("iteration"); ax[0].legend(); ax[0].set_title("reward")  # noqa: E702
    ax[1].plot(its, [h.get("episode_length_s", np.nan) for h in history], label="episode length (s)")
    ax[1].plot(its, [h.get("curriculum_level", np.nan) * 10 for h in history], label="curriculum level x10")
    ax[1].set_xlabel("iteration"); ax[1].legend(); ax[1].set_title("episodes")  # noqa: E702
    terms = [k for k in history[-1] if k.startswith("reward/")]
    for k in terms:
        ax[2].plot(its, [h.get(k, np.nan) for h in history], label=k[7:])
    ax[2].set_xlabel("iteration"); ax[2].set_title("reward terms (per s, scaled)")  # noqa: E702
    if terms:
        ax[2].legend(fontsize=6, ncol=2)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def train(cfg: TrainConfig, progress: bool = True) -> dict:
    """Run training; returns {"checkpoint", "policy", "history"} paths and the final summary."""
    log_dir = Path(cfg.log_dir)
    log_dir.mkdir(parents=True, exist_ok=True)
    runner, env = make_runner(cfg)
    history: list[dict] = []
    start = 0
    if cfg.resume:
        path = log_dir / "latest.pt" if cfg.resume == "latest" else Path(cfg.resume)
        infos = runner.load(str(path), map_location=cfg.device) or {}
        start = int(infos.get("iteration", 0))
        history = list(infos.get("history", []))
        env.env.curriculum.level = float(infos.get("curriculum_level", env.env.curriculum.level))

    def save(it: int) -> Path:
        runner.current_learning_iteration = it
        infos = {"iteration": it, "history": history, "curriculum_level": env.env.curriculum.level,
                 "seed": cfg.seed}
        ckpt = log_dir / f"model_{it}.pt"
        runner.save(str(ckpt), infos=infos)
        runner.save(str(log_dir / "latest.pt"), infos=infos)
        return ckpt

    t0 = time.time()
    bar = tqdm(range(start, start + cfg.iterations), desc="ppo", disable=not progress, dynamic_ncols=True)
    ckpt, end = None, start
    for it in bar:
        env.stats_reset()
        runner.current_learning_iteration = it
        runner.learn(1)
        ep = _summarize(env.episodes)
        ep = {(f"reward/{k}" if k in env.env.cfg.reward_scales else k): v for k, v in ep.items()}
        if ep:
            # Linear tracking alone, as legged_gym: the yaw term of the stochastic policy stayed near
            # 0.2 and held a 600-iteration run at the first level (fleet/legged/policies/README.md).
            tracking = ep["reward/track_lin_vel_xy"] / env.env.cfg.reward_scales["track_lin_vel_xy"]
            env.env.curriculum.update(tracking, ep["fell"])
            ep["total"] = sum(v for k, v in ep.items() if k.startswith("reward/"))
        row = {"iteration": it + 1, "step_reward": env.step_reward_sum / max(env.steps, 1),
               "curriculum_level": env.env.curriculum.level, "wall_s": time.time() - t0,
               "samples": (it + 1) * cfg.horizon * cfg.num_envs} | ep
        history.append(row)
        bar.set_postfix(rew=f"{row['step_reward'] * 50:.2f}/s", ep_len=f"{ep.get('episode_length_s', 0):.1f}s",
                        lvl=f"{env.env.curriculum.level:.1f}")
        end = it + 1
        if end % cfg.save_interval == 0:
            ckpt = save(end)
        if cfg.max_wall_s is not None and time.time() - t0 > cfg.max_wall_s:
            break
    if ckpt is None or ckpt.name != f"model_{end}.pt":
        ckpt = save(end)
    (log_dir / "history.json").write_text(json.dumps(history, indent=1))
    plot_history(history, log_dir / "training.png")
    policy = export_actor(runner.alg.get_policy(), log_dir / "policy.npz")
    env.env.close()
    return {"checkpoint": str(ckpt), "policy": str(policy), "history": str(log_dir / "history.json"),
            "plot": str(log_dir / "training.png"), "final": history[-1] if history else {}}


def reward_scale(text: str) -> tuple[str, float]:
    """`--reward-scale TERM=SCALE`, e.g. track_ang_vel_z=1.0."""
    name, sep, value = text.partition("=")
    if not sep or name not in DEFAULT_SCALES:
        raise argparse.ArgumentTypeError(f"{text!r}: want TERM=SCALE, TERM one of {', '.join(DEFAULT_SCALES)}")
    try:
        scale = float(value)
    except ValueError:
        scale = math.nan
    if not math.isfinite(scale):
        raise argparse.ArgumentTypeError(f"{text!r}: the scale must be a finite number")
    return name, scale


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    d = TrainConfig()
    p.add_argument("--num-envs", type=int, default=d.num_envs)
    p.add_argument("--iterations", type=int, default=d.iterations)
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--device", choices=("cpu", "cuda"), default=d.device)
    p.add_argument("--horizon", type=int, default=d.horizon, help="steps per env per iteration")
    p.add_argument("--log-dir", default=d.log_dir)
    p.add_argument("--resume", nargs="?", const="latest", default=None,
                   help="resume from LOG_DIR/latest.pt, or from the given checkpoint")
    p.add_argument("--save-interval", type=int, default=d.save_interval)
    p.add_argument("--episode-length", type=float, default=d.episode_length_s, help="s")
    p.add_argument("--num-threads", type=int, default=d.num_threads, help="physics and torch threads")
    p.add_argument("--upper-body", choices=UPPER_BODIES, default=d.upper_body,
                   help="waist and arms welded (12 DoF, faster) or held by PD (the fleet's 29 DoF)")
    p.add_argument("--max-wall-s", type=float, default=None, help="stop early after this long")
    p.add_argument("--reward-scale", type=reward_scale, action="append", default=[], metavar="TERM=SCALE",
                   help="replace one reward term's scale (repeatable)")
    p.add_argument("--symmetry", action="store_true", help="augment every batch with its left-right mirror")
    p.add_argument("--no-progress", action="store_true")
    a = p.parse_args(argv)
    cfg = TrainConfig(num_envs=a.num_envs, iterations=a.iterations, seed=a.seed, device=a.device,
                      horizon=a.horizon, log_dir=a.log_dir, resume=a.resume, save_interval=a.save_interval,
                      episode_length_s=a.episode_length, num_threads=a.num_threads,
                      upper_body=a.upper_body, max_wall_s=a.max_wall_s, reward_scales=tuple(a.reward_scale),
                      symmetry=a.symmetry)
    out = train(cfg, progress=not a.no_progress)
    print(json.dumps({k: v for k, v in out.items() if k != "final"}, indent=1))
    print("final:", json.dumps({k: round(v, 4) for k, v in out["final"].items()}))


if __name__ == "__main__":
    main()
