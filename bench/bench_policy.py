"""The `policy` locomotion backend: simulator real-time factor, the agent's policy step, peak RSS.

Part 1, in-process physics (no wire): `fleet.dynamics.DynamicsLocomotion` in the default plant
with N robots, the committed policy run in the same process through the shared contract, 20 Hz
ticks back to back. What the 200 Hz full dynamics of the plant costs by itself.

Part 2, the processes as they run: a router, `python -m fleet.sim --sync --locomotion policy
--no-cameras --robots N --sync-participants N` and N agents `python -m robot_agent --sync
--locomotion policy --no-perception` (no control center: the robots stand and balance, which
is what today's policy does). The simulator's RTF is its own "finished X simulated s in Y wall
s"; the agents' policy step times are their "locomotion policy: ..." log lines (wall time of
`PolicyRuntime.step`, one per LowState); peak RSS is each process's VmHWM, sampled every 0.2 s.

Part 3 (`--fleet`): `simulate_fleet.py --sync --locomotion policy --no-cameras --headless`
with 3 robots and the control center's patrol, the simulator's RTF as above.

    python bench/bench_policy.py [--robots 1,3] [--duration 20] [--fleet] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))  # run as a script from anywhere

from bench.procfs import proc_status

FINISHED = re.compile(r"finished ([\d.]+) simulated s in ([\d.]+) wall s")
POLICY = re.compile(r"locomotion policy: (\d+) policy steps, mean ([\d.]+) ms, max ([\d.]+) ms; falls (\d+)")


def in_process(robots: int, seconds: float) -> dict[str, Any]:
    """RTF of the dynamics backend with the policy closed in-process."""
    import mujoco
    import numpy as np

    from fleet.dynamics import DynamicsLocomotion, MotorCommand
    from fleet.world import build_world
    from shared import locomotion_policy as lp
    from shared.facility import load_facility

    world = build_world(load_facility("default"), [f"g1_{i}" for i in range(robots)])
    loco = DynamicsLocomotion(world, mujoco.MjData(world.model))
    policy = lp.MlpPolicy.load(REPO / "fleet" / "legged" / "policies" / "cpu_seed2.npz")
    actions = {r: (np.zeros(12), np.zeros(12)) for r in loco.robot_ids}

    def control(t: float) -> None:
        for rid in loco.robot_ids:
            last, prev = actions[rid]
            q, qd, quat, gyro = loco.low_state(rid)
            obs = lp.build_observation(np.array([0.3, 0.0, 0.0]), gyro, lp.projected_gravity(quat), q, qd, last, prev,
                                       lp.gait_phase(t))
            a = np.clip(policy(obs).astype(np.float64), -lp.ACTION_CLIP, lp.ACTION_CLIP)
            actions[rid] = (a, last)
            loco.apply(rid, MotorCommand(lp.action_to_targets(a), np.asarray(lp.KP), np.asarray(lp.KD)))

    loco.controller = control
    ticks = round(seconds / 0.05)
    start = time.perf_counter()
    for _ in range(ticks):
        loco.step(0.05)
    wall = time.perf_counter() - start
    return {"robots": robots, "sim_s": seconds, "wall_s": round(wall, 3), "rtf": round(seconds / wall, 2),
            "falls": sum(loco.falls(r) for r in loco.robot_ids)}


class PeakSampler(threading.Thread):
    """Keeps each watched process's largest VmHWM (KiB) until stopped."""

    def __init__(self, procs: dict[str, subprocess.Popen]) -> None:
        super().__init__(daemon=True)
        self.procs = procs
        self.peak: dict[str, int] = {name: 0 for name in procs}
        self.done = threading.Event()

    def run(self) -> None:
        while not self.done.is_set():
            for name, p in self.procs.items():
                self.peak[name] = max(self.peak[name], proc_status(p.pid).get("VmHWM", 0))
            self.done.wait(0.2)


def _start(args: list[str], log: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, *args], cwd=REPO, stdout=open(log, "w"), stderr=subprocess.STDOUT,
                            start_new_session=True)


def _stop(p: subprocess.Popen) -> None:
    if p.poll() is None:
        os.killpg(p.pid, signal.SIGTERM)
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()


def processes(robots: int, seconds: float, port: int) -> dict[str, Any]:
    """Router, simulator and agents under --sync; the simulator's RTF, policy step times, peak RSS."""
    run = Path(tempfile.mkdtemp(prefix="bench-policy-"))
    endpoint = f"tcp/127.0.0.1:{port}"
    common = ["--mode", "client", "--connect", endpoint, "--sync", "--locomotion", "policy"]
    router = _start(["-m", "shared.router", "--listen", endpoint], run / "router.log")
    time.sleep(1.0)
    procs = {f"g1_{i}": _start(["-m", "robot_agent", "--id", f"g1_{i}", *common, "--seed", str(i),
                                "--no-perception", "--state-dir", str(run / f"g1_{i}")], run / f"g1_{i}.log")
             for i in range(robots)}
    procs["fleet.sim"] = _start(["-m", "fleet.sim", *common, "--robots", str(robots), "--sync-participants",
                                 str(robots), "--no-cameras", "--duration", str(seconds), "--seed", "1",
                                 "--bms-audit", str(run / "audit.jsonl")], run / "sim.log")
    sampler = PeakSampler(procs)
    sampler.start()
    try:
        procs["fleet.sim"].wait(600)
    finally:
        for name, p in procs.items():
            if name != "fleet.sim":
                _stop(p)
        sampler.done.set()
        sampler.join()
        _stop(router)
    sim_log = (run / "sim.log").read_text()
    m = FINISHED.search(sim_log)
    steps = [POLICY.search((run / f"g1_{i}.log").read_text()) for i in range(robots)]
    return {
        "robots": robots, "sim_s": seconds,
        "rtf": round(float(m.group(1)) / float(m.group(2)), 2) if m else None,
        "falls": sim_log.count(" fell at "),
        "policy_step_ms_mean": [float(s.group(2)) for s in steps if s],
        "policy_step_ms_max": [float(s.group(3)) for s in steps if s],
        "policy_steps": [int(s.group(1)) for s in steps if s],
        "peak_rss_mib": {name: round(kib / 1024, 1) for name, kib in sampler.peak.items()},
    }


def fleet(seconds: float) -> dict[str, Any]:
    """simulate_fleet.py with 3 robots and the control center's patrol."""
    with tempfile.TemporaryDirectory() as tmp:
        out = subprocess.run([sys.executable, "simulate_fleet.py", "--locomotion", "policy", "--robots", "3", "--sync",
                              "--headless", "--no-cameras", "--duration", str(seconds), "--seed", "1",
                              "--report", f"{tmp}/report.json"], cwd=REPO, capture_output=True, text=True,
                             timeout=900, check=False)  # a crash shows in the report's `crashed`
        report = json.loads(Path(f"{tmp}/report.json").read_text())
    m = FINISHED.search(out.stdout + out.stderr)
    return {"robots": 3, "sim_s": seconds, "rtf": round(float(m.group(1)) / float(m.group(2)), 2) if m else None,
            "falls": (out.stdout + out.stderr).count(" fell at "), "crashed": report["crashed"],
            "alerts": [a["hazard"] for a in report["alerts"]]}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robots", default="1,3")
    p.add_argument("--duration", type=float, default=20.0, help="simulated seconds per run")
    p.add_argument("--fleet", action="store_true", help="also run simulate_fleet.py with the patrol")
    p.add_argument("--json", type=Path, default=None)
    a = p.parse_args()
    counts = [int(n) for n in a.robots.split(",")]
    results: dict[str, Any] = {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                               "load": os.getloadavg(), "in_process": [], "processes": []}
    for n in counts:
        results["in_process"].append(in_process(n, a.duration))
        print("in-process", results["in_process"][-1], flush=True)
    for k, n in enumerate(counts):
        results["processes"].append(processes(n, a.duration, 27400 + k))
        print("processes", results["processes"][-1], flush=True)
    if a.fleet:
        results["fleet"] = fleet(a.duration)
        print("fleet", results["fleet"], flush=True)
    results["load_after"] = os.getloadavg()
    if a.json:
        a.json.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
