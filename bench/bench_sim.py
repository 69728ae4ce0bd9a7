"""Simulator real-time factor with 1, 3 and 6 robots, cameras on and off.

Each configuration runs in a fresh process (so its peak RSS is its own): build the plant,
open a Zenoh session, then run control ticks back to back through the simulator's own loop
body (`fleet.sim.run_ticks`: odometry, camera rendering + JPEG/PNG encoding on camera ticks,
publishing, locomotion with collision checks), with no pacing, no sync wait and no agents.
The robots walk forward while turning slowly so that the gait and collision checks do work.

    python bench/bench_sim.py [--ticks 200] [--min-seconds 3] [--robots 1,3,6] [--json PATH]
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; must precede importing mujoco

import argparse
import json
import multiprocessing as mp
import platform
import resource
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run as a script from anywhere


def measure(robots: int, cameras: bool, ticks: int, min_seconds: float) -> dict[str, float]:
    """Run one configuration in this process; returns its timings and peak RSS.

    Runs at least `ticks` ticks and, in whole batches of `ticks`, at least `min_seconds` of
    wall time, so that fast configurations are timed over more than a few milliseconds.
    """
    from fleet.sim import SimConfig, SimNode, Simulator, run_ticks
    from shared.facility import load_facility
    from shared.keys import Keys
    from shared.messages import Twist2D, VelocityCommand
    from shared.transport import TransportConfig, open_session

    config = SimConfig(robots=robots, cameras=cameras)
    sim = Simulator(config, load_facility(config.facility))
    try:
        with open_session(TransportConfig()) as session:
            node = SimNode(sim, session, Keys(), lossless=False)

            def walk(n: int) -> None:
                for _ in range(n):
                    for rid in sim.robot_ids:
                        sim.on_command(VelocityCommand(robot_id=rid, stamp=sim.stamp,
                                                       twist=Twist2D(vx=0.5, wz=0.2)))
                    run_ticks(node, 1)

            walk(config.camera_every)  # warm-up: the first frame compiles shaders
            start = time.perf_counter()
            done = 0
            while done == 0 or time.perf_counter() - start < min_seconds:
                walk(ticks)
                done += ticks
            wall = time.perf_counter() - start
            published = node.published
            node.close()
    finally:
        sim.close()
    return {
        "robots": robots,
        "cameras": cameras,
        "ticks": done,
        "sim_seconds": done * config.dt,
        "wall_seconds": wall,
        "real_time_factor": done * config.dt / wall,
        "ms_per_tick": 1e3 * wall / done,
        "messages": published,
        "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }


def _child(robots: int, cameras: bool, ticks: int, min_seconds: float, out: mp.Queue) -> None:
    out.put(measure(robots, cameras, ticks, min_seconds))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--ticks", type=int, default=200, help="measured control ticks per batch")
    p.add_argument("--min-seconds", type=float, default=3.0,
                   help="run batches until at least this much wall time has passed")
    p.add_argument("--robots", default="1,3,6", help="comma-separated robot counts")
    p.add_argument("--json", default=None, metavar="PATH", help="also write the results as JSON")
    a = p.parse_args(argv)
    try:
        counts = [int(v) for v in a.robots.split(",")]
    except ValueError:
        p.error(f"--robots must be comma-separated integers, got {a.robots!r}")
    if a.ticks < 1 or a.min_seconds < 0 or any(n < 1 for n in counts):
        p.error("--ticks and every robot count must be >= 1, --min-seconds >= 0")

    ctx = mp.get_context("spawn")
    results = []
    load_before = os.getloadavg()[0]
    for n in counts:
        for cameras in (True, False):
            q = ctx.Queue()
            proc = ctx.Process(target=_child, args=(n, cameras, a.ticks, a.min_seconds, q))
            proc.start()
            results.append(q.get())
            proc.join()
    load_after = os.getloadavg()[0]

    print(f"Simulator RTF (20 Hz control ticks, cameras 160x120 at 5 Hz; "
          f"{os.cpu_count()} CPUs, {platform.processor() or platform.machine()}; "
          f"load average {load_before:.2f} -> {load_after:.2f})\n")
    print("| robots | cameras | ticks | RTF | ms / tick | messages | peak RSS (MiB) |")
    print("|---:|:---:|---:|---:|---:|---:|---:|")
    for r in results:
        print(f"| {r['robots']} | {'on' if r['cameras'] else 'off'} | {r['ticks']} | "
              f"{r['real_time_factor']:.2f} | {r['ms_per_tick']:.2f} | {r['messages']} | "
              f"{r['peak_rss_mib']:.0f} |")
    if a.json:
        Path(a.json).write_text(json.dumps({"load_average": [load_before, load_after],
                                            "results": results}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
