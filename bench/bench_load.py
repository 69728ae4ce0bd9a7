"""Load benchmark: 20 headless robot agents and one control center under an alert storm.

The fleet of tests/deploy/load.py (a site of deploy/make_site.py on loopback, mutual TLS and
access control on): `fleet.sim --robots N --no-cameras --no-thermal`, N `python -m
robot_agent --no-perception`, one headless control center, a probe, and --senders
processes raising --rate alerts/s in all through the robots' real AlertSenders for
--seconds, then draining. It reports the alerts raised, stored and lost, the drain time,
every process's peak RSS (VmHWM) and its RSS growth over the storm (highest RSS in the
storm's second half less the highest in its first half, sampled from /proc every second),
the robot states per robot and second, the state traffic (RobotState, RobotPose, RobotPath:
messages per robot and second, mean and largest bytes), the load average before and after,
each process's CPU seconds per second over the storm, and whether every process was alive at the end.

    python bench/bench_load.py [--robots 20] [--seconds 300] [--rate 20] [--senders 4]
                               [--agent-control-rate HZ] [--json PATH]
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import sys
import tempfile
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))  # run as a script from anywhere

from tests.deploy.load import run_load


def report(res: dict[str, Any]) -> str:
    """The result as docs/BENCHMARKS.md shows it: six lines and a table."""
    a, st = res["alerts"], res["states_per_robot_s"]
    run = (f"{res['robots']} agents, {res['seconds']:.0f} s storm at {res['rate']:g} alerts/s (achieved "
           f"{a['achieved_rate']}), {res['senders']} sender processes; fleet up after {res['up_after_s']} s")
    alerts = (f"alerts: {a['raised']} raised, {a['stored']} stored ({a['distinct']} distinct), {a['lost']} lost; "
              f"outboxes empty {a['drained_after_storm_s']} s after the last alert")
    fleet = (f"robot states per robot and second during the storm: {st['min']} to {st['max']}; robots patrolling "
             f"at its start {res['robots_patrolling']['at_start']}, during it {res['robots_patrolling']['during_storm']}; lost by the control center (5 s without a state): "
             f"{res['robots_lost_by_the_center']}; all alive at the end: {all(res['alive'].values())}")
    traffic = "traffic during the storm: " + "; ".join(
        f"{kind} {t['per_robot_s']}/s per robot, {t['mean_bytes']} B mean, {t['max_bytes']} B largest"
        for kind, t in res["state_traffic"].items())
    table = ["| process | peak RSS (MiB) | RSS growth over the storm (MiB) |", "|---|---:|---:|"]
    table += [f"| {name} | {m['peak']} | {m['growth']} |" for name, m in res["memory_mib"].items()]
    during = res["load_average"]
    load = (f"load average (1 min) {res['load_before']:.1f} before the fleet, {during['storm_start']:.1f} as the storm "
            f"started, {during['storm_end']:.1f} as it ended, {res['load_after']:.1f} after")
    cpu = res["cpu_per_s"]
    agents = sorted(v for k, v in cpu.items() if k.startswith("g1_"))
    share = ("CPU seconds per second over the storm: " + ", ".join(f"{k} {v}" for k, v in cpu.items()
                                                                  if not k.startswith("g1_"))
             + (f", agents {agents[0]} to {agents[-1]} ({sum(agents):.2f} together)" if agents else ""))
    return "\n".join([run, alerts, fleet, traffic, load, share, "", *table])


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robots", type=int, default=20)
    ap.add_argument("--seconds", type=float, default=300.0, help="length of the alert storm")
    ap.add_argument("--rate", type=float, default=20.0, help="alerts per second, all robots together")
    ap.add_argument("--senders", type=int, default=4, help="processes the robots' AlertSenders share")
    ap.add_argument("--agent-control-rate", type=float, default=None, metavar="HZ",
                    help="the agents' --control-rate (default: the agent's own)")
    ap.add_argument("--json", type=Path, default=None, help="write the result here")
    args = ap.parse_args(argv)
    if args.robots < 1 or args.seconds <= 0 or args.rate <= 0 or args.senders < 1:
        ap.error("--robots, --seconds, --rate and --senders must be positive")
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="bench_load.") as tmp:
        rate = ("--control-rate", str(args.agent_control_rate)) if args.agent_control_rate else ()
        res = run_load(Path(tmp), args.robots, args.seconds, args.rate, args.senders, agent_args=rate)
    res.update(date=datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"), machine=platform.node(),
               cpus=os.cpu_count(), load_before=load_before, load_after=os.getloadavg()[0],
               command=" ".join(["python", "bench/bench_load.py", *(argv or sys.argv[1:])]))
    print(report(res))
    if args.json:
        args.json.write_text(json.dumps(res, indent=2) + "\n")


if __name__ == "__main__":
    main()
