"""Locomotion training env throughput: policy steps (samples) per second, upper body PD vs rigid.

Both variants of `fleet.legged.env.G1LeggedEnv` take the same random actions, interleaved
round by round so that a busy machine slows both alike. Rates are per CPU second of this
process (`time.process_time`, one thread), which a shared machine disturbs far less than
wall time; wall-time rates are reported beside them.

    python bench/bench_legged_env.py [--num-envs 64] [--steps 100] [--rounds 3] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run as a script from anywhere

from fleet.legged.env import UPPER_BODIES, EnvConfig, G1LeggedEnv  # noqa: E402
from shared import locomotion_policy as lp  # noqa: E402


def run(num_envs: int, steps: int, rounds: int, seed: int = 0) -> dict:
    """Median samples per CPU second and per wall second of each upper body, and their ratio."""
    envs = {ub: G1LeggedEnv(EnvConfig(num_envs=num_envs, upper_body=ub), seed=seed) for ub in UPPER_BODIES}
    for env in envs.values():
        env.reset()
    rng = np.random.default_rng(seed)
    cpu: dict[str, list[float]] = {ub: [] for ub in UPPER_BODIES}
    wall: dict[str, list[float]] = {ub: [] for ub in UPPER_BODIES}
    for _ in range(rounds):
        actions = rng.normal(0.0, 0.5, (steps, num_envs, lp.NUM_ACTIONS))
        for ub, env in envs.items():
            c0, w0 = time.process_time(), time.perf_counter()
            for a in actions:
                env.step(a)
            cpu[ub].append(steps * num_envs / (time.process_time() - c0))
            wall[ub].append(steps * num_envs / (time.perf_counter() - w0))
    for env in envs.values():
        env.close()
    out = {ub: {"samples_per_cpu_s": float(np.median(cpu[ub])), "samples_per_wall_s": float(np.median(wall[ub]))}
           for ub in UPPER_BODIES}
    out["rigid_over_pd_cpu"] = out["rigid"]["samples_per_cpu_s"] / out["pd"]["samples_per_cpu_s"]
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--num-envs", type=int, default=64)
    p.add_argument("--steps", type=int, default=100, help="policy steps per env per round")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--json", type=Path, default=None)
    a = p.parse_args()
    if min(a.num_envs, a.steps, a.rounds) < 1:
        p.error("--num-envs, --steps and --rounds must be at least 1")
    load_before = os.getloadavg()[0]
    result = run(a.num_envs, a.steps, a.rounds)
    result |= {"num_envs": a.num_envs, "steps": a.steps, "rounds": a.rounds, "machine": platform.machine(),
               "cpus": os.cpu_count(), "load_before": load_before, "load_after": os.getloadavg()[0],
               "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
               "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}
    for ub in UPPER_BODIES:
        r = result[ub]
        print(f"{ub:5s}: {r['samples_per_cpu_s']:7.0f} samples per CPU s, {r['samples_per_wall_s']:7.0f} per wall s")
    print(f"rigid / pd (CPU): {result['rigid_over_pd_cpu']:.2f}x; peak RSS {result['peak_rss_mib']:.0f} MiB; "
          f"load {load_before:.1f} -> {result['load_after']:.1f}")
    if a.json:
        a.json.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
