"""Whole-fleet benchmark: wall time, sim/wall ratio, checkpoint visits and every process's peak RSS.

Part 1 runs the launcher as a user would and watches its process tree:

    python simulate_fleet.py --headless --sync --robots N --duration D --seed 1   (N = 1, 3)
    python simulate_fleet.py --headless --robots 3 --duration D                  (real time)

A sampler thread walks the launcher's descendants every 0.2 s (parent ids from
/proc/*/stat; this kernel has no /proc/PID/task/*/children) and keeps each process's VmHWM,
the kernel's own peak-RSS counter, so a peak between two samples is not missed; only growth
in the last 0.2 s of a process's life could be.

Part 2 runs the control center alone (`python -m control_center run --headless --mode peer
--listen tcp/127.0.0.1:PORT`) and plays 20 robots at it from this process: a liveliness token
each (keys.alive), RobotStates at 10 Hz with 300-point paths along their patrol loops,
CheckpointVisits when they pass a checkpoint, and the task ids the center assigned (so it
does not re-send tasks as it would to a robot that ignores them). After the run it reports
the center's VmHWM and VmRSS (target < 500 MB) and its CPU use.

    python bench/bench_fleet.py [--duration 30] [--robots 1,3] [--center-robots 20]
                                [--center-seconds 60] [--center-map] [--json PATH]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))  # run as a script from anywhere

from bench.procfs import cpu_seconds, proc_status  # noqa: E402

MB = 1_000_000
CENTER_TARGET_BYTES = 500 * MB
AGENT_TARGET_BYTES = 1500 * MB
PATH_POINTS = 300
PATH_EVERY = 5
"""States per RobotPath (2 Hz), as an agent sends it."""
STATE_RATE_HZ = 10.0
WALK_SPEED = 0.6
"""m/s along the loop, about the G1's patrol pace."""


def parents() -> dict[int, int]:
    """pid -> parent pid for every process we can see."""
    out = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat", encoding="ascii") as f:
                # The command name may hold spaces and parentheses: split after the last ')'.
                out[int(entry)] = int(f.read().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
    return out


def descendants(root: int) -> list[int]:
    """root and every process below it."""
    kids: dict[int, list[int]] = {}
    for pid, ppid in parents().items():
        kids.setdefault(ppid, []).append(pid)
    out, todo = [], [root]
    while todo:
        pid = todo.pop()
        out.append(pid)
        todo += kids.get(pid, [])
    return out


def process_name(pid: int) -> str | None:
    """A fleet process's name from its command line: router, fleet.sim, g1_0, ..."""
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            argv = [a.decode(errors="replace") for a in f.read().split(b"\0") if a]
    except OSError:
        return None
    if "-m" in argv[:-1]:
        module = argv[argv.index("-m") + 1]
        if module == "robot_agent" and "--id" in argv[:-1]:
            return argv[argv.index("--id") + 1]
        return {"shared.router": "router"}.get(module, module)
    for arg in argv[1:]:
        if arg.endswith(".py"):
            return Path(arg).stem
    return Path(argv[0]).name if argv else None


class TreeSampler:
    """Keeps the peak VmHWM of every process under `root`, by name, sampling in a thread."""

    def __init__(self, root: int, period: float = 0.2) -> None:
        self.root = root
        self.period = period
        self.peak_kib: dict[str, int] = {}
        self.pids: dict[str, int] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def sample(self) -> None:
        for pid in descendants(self.root):
            name = process_name(pid)
            hwm = proc_status(pid).get("VmHWM")
            if name is None or hwm is None:
                continue
            self.pids.setdefault(name, pid)
            self.peak_kib[name] = max(self.peak_kib.get(name, 0), hwm)

    def _run(self) -> None:
        while not self._stop.is_set():
            self.sample()
            self._stop.wait(self.period)

    def stop(self) -> dict[str, int]:
        self._stop.set()
        self._thread.join()
        return dict(self.peak_kib)


# ----------------------------------------------------------------------------- part 1: the launcher


@dataclass
class FleetRun:
    label: str
    command: str
    robots: int
    sync: bool
    exit_code: int
    wall_s: float
    sim_s: float
    sim_per_wall: float
    checkpoint_visits: int
    collisions: int
    finished: bool
    peak_rss_mib: dict[str, float] = field(default_factory=dict)


def run_fleet(label: str, robots: int, duration: float, sync: bool, timeout: float) -> FleetRun:
    """Run simulate_fleet.py once with a report file and sample its process tree."""
    with tempfile.TemporaryDirectory() as tmp:
        report_path = Path(tmp) / "report.json"
        argv = ["simulate_fleet.py", "--headless", *(["--sync"] if sync else []),
                "--robots", str(robots), "--duration", f"{duration:g}",
                *(["--seed", "1"] if sync else [])]
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        env.setdefault("MUJOCO_GL", "egl")
        start = time.monotonic()
        proc = subprocess.Popen([sys.executable, *argv, "--report", str(report_path)], cwd=REPO, env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        sampler = TreeSampler(proc.pid)
        try:
            out, _ = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGINT)  # the launcher stops its children and still reports
            out, _ = proc.communicate(timeout=30)
        wall = time.monotonic() - start
        peaks = sampler.stop()
        report: dict[str, Any] = {}
        if report_path.exists():
            report = json.loads(report_path.read_text(encoding="utf-8"))
    if proc.returncode != 0:
        print(f"[{label}] exit code {proc.returncode}; last output:\n{out[-3000:]}", file=sys.stderr)
    sim = float(report.get("sim_time", 0.0))
    return FleetRun(
        label=label, command="python " + " ".join(argv), robots=robots, sync=sync,
        exit_code=proc.returncode, wall_s=wall, sim_s=sim, sim_per_wall=sim / wall if wall else 0.0,
        checkpoint_visits=sum(len(r["checkpoints_visited"]) for r in report.get("robots", [])),
        collisions=int(report.get("collisions", 0)), finished=bool(report.get("finished")),
        peak_rss_mib={name: kib / 1024 for name, kib in sorted(peaks.items())})


# ----------------------------------------------------------------------------- part 2: 20 robots at the center


@dataclass
class CenterRun:
    label: str
    command: str
    robots: int
    seconds: float
    states_published: int
    states_late: int
    tasks_received: int
    robots_with_task: int
    joined_logged: int
    largest_patrol_epoch_robots: int
    state_bytes: int
    hwm_mib: float
    rss_end_mib: float
    cpu_percent: float
    rss_timeline_mib: list[tuple[float, float]]


class FakeRobot:
    """One robot's 10 Hz state: walks its patrol loop and reports a 300-point path ahead."""

    def __init__(self, robot_id: str, start: tuple[float, float], loop: list[tuple[str, tuple[float, float]]]):
        self.robot_id = robot_id
        self.task_id = ""
        self.mode = "idle"
        self.visits: list[Any] = []
        self.s = 0.0  # metres along the loop
        self.set_loop(start, loop)

    def set_loop(self, start: tuple[float, float], loop: list[tuple[str, tuple[float, float]]]) -> None:
        """Densify start -> checkpoints -> back to the first checkpoint at 10 cm spacing."""
        corners = [start] + [p for _, p in loop] + [loop[0][1]]
        self.points: list[tuple[float, float]] = []
        self.cp_at: list[tuple[int, str]] = []  # index in points where each checkpoint lies
        for (x0, y0), (x1, y1), (cp, _) in zip(corners[:-1], corners[1:], [*loop, loop[0]], strict=True):
            n = max(1, int(math.hypot(x1 - x0, y1 - y0) / 0.1))
            self.points += [(x0 + (x1 - x0) * k / n, y0 + (y1 - y0) * k / n) for k in range(n)]
            self.cp_at.append((len(self.points), cp))
        self.s = 0.0

    def state(self, now: float) -> tuple[Any, Any | None]:
        """The RobotState at wall time `now`, and a CheckpointVisit if one was just passed."""
        from shared.messages import MAX_RECENT_VISITS, CheckpointVisit, Pose2D, RobotState, Twist2D

        n = len(self.points)
        i0 = int(self.s / 0.1)
        self.s += WALK_SPEED / STATE_RATE_HZ
        i1 = int(self.s / 0.1)
        visit = None
        for idx, cp in self.cp_at:
            if i0 < idx <= i1 or i0 < idx + n <= i1:
                visit = CheckpointVisit(robot_id=self.robot_id, checkpoint_id=cp, stamp=now)
                self.visits = (self.visits + [visit])[-MAX_RECENT_VISITS:]
        here = i1 % n
        x, y = self.points[here]
        nx, ny = self.points[(here + 1) % n]
        goal = next((cp for idx, cp in self.cp_at if idx > here), self.cp_at[0][1])
        state = RobotState(
            robot_id=self.robot_id, stamp=now,
            pose=Pose2D(x=x, y=y, yaw=math.atan2(ny - y, nx - x)),
            twist=Twist2D(vx=WALK_SPEED, wz=0.0), mode=self.mode, task_id=self.task_id,
            goal_checkpoint=goal, visited=list(self.visits), battery=max(0.2, 1.0 - 1e-4 * self.s))
        return state, visit

    def path(self, now: float) -> Any:
        """The next PATH_POINTS points of its loop: more than an agent's path corners, at their 2 Hz."""
        from shared.messages import RobotPath

        here, n = int(self.s / 0.1) % len(self.points), len(self.points)
        return RobotPath(robot_id=self.robot_id, stamp=now,
                         points=[self.points[(here + k) % n] for k in range(PATH_POINTS)])


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_line(proc: subprocess.Popen, prefix: str, lines: list[str], timeout: float) -> bool:
    """Collect proc's output into `lines` in a thread; True once a line starts with `prefix`."""
    seen = threading.Event()

    def reader() -> None:
        for line in proc.stdout:
            lines.append(line)
            if line.startswith(prefix):
                seen.set()

    threading.Thread(target=reader, daemon=True).start()
    return seen.wait(timeout)


def run_center(label: str, robots: int, seconds: float, webmap: bool) -> CenterRun:
    """Start the control center, play `robots` robots at it for `seconds`, measure it."""
    from shared.codec import encode
    from shared.facility import load_facility
    from shared.keys import Keys
    from shared.messages import PatrolTask
    from shared.transport import DropCounter, TransportConfig, open_session, put, typed_handler

    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    argv = ["-m", "control_center", "run", "--mode", "peer", "--listen", endpoint]
    argv += ["--ui-port", str(free_port())] if webmap else ["--headless"]
    proc = subprocess.Popen([sys.executable, *argv], cwd=REPO, env={**os.environ, "PYTHONUNBUFFERED": "1"},
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    try:
        if not wait_line(proc, "control center ready", lines, 60):
            raise RuntimeError(f"control center did not start: {''.join(lines)[-2000:]}")
        facility = load_facility("default")
        keys = Keys()
        checkpoints = [(c.id, c.position) for c in facility.checkpoints]
        fakes: dict[str, FakeRobot] = {}
        for i in range(robots):
            dock = facility.docks[i % len(facility.docks)].position
            start = (dock[0] - 0.8 * (i // len(facility.docks)), dock[1])
            # Until the center assigns a loop, walk all checkpoints from a robot-specific one.
            k = i % len(checkpoints)
            fakes[f"g1_{i}"] = FakeRobot(f"g1_{i}", start, checkpoints[k:] + checkpoints[:k])
        lock = threading.Lock()
        tasks_received = 0
        # This process's session opens after the center's process has started.
        session = open_session(TransportConfig(mode="peer", connect=(endpoint,)))
        try:
            def on_task(_key: str, task: PatrolTask) -> None:
                nonlocal tasks_received
                with lock:
                    tasks_received += 1
                    fake = fakes.get(task.robot_id)
                    if fake is None or fake.task_id == task.task_id:
                        return
                    fake.task_id = task.task_id
                    loop = [(c, facility.checkpoint(c).position) for c in task.checkpoints]
                    fake.mode = "patrol" if loop else "idle"
                    if loop:
                        fake.set_loop(fake.points[int(fake.s / 0.1) % len(fake.points)], loop)

            drops = DropCounter()
            task_sub = session.declare_subscriber(keys.task("*"), typed_handler(PatrolTask, on_task, drops))
            tokens = [session.liveliness().declare_token(keys.alive(r)) for r in fakes]
            cpu0, t0 = cpu_seconds(proc.pid), time.monotonic()
            published = late = 0
            state_bytes = 0
            timeline: list[tuple[float, float]] = []
            next_tick = t0
            period = 1.0 / STATE_RATE_HZ
            while (elapsed := time.monotonic() - t0) < seconds:
                now = time.time()
                with lock:
                    for rid, fake in fakes.items():
                        state, visit = fake.state(now)
                        data = encode(state)
                        state_bytes = max(state_bytes, len(data))
                        session.put(keys.state(rid), data)
                        if visit is not None:
                            put(session, keys.checkpoint(rid), visit)
                        if published // len(fakes) % PATH_EVERY == 0:
                            put(session, keys.path(rid), fake.path(now))
                        published += 1
                if not timeline or elapsed - timeline[-1][0] >= 5.0:
                    timeline.append((round(elapsed, 1), proc_status(proc.pid).get("VmRSS", 0) / 1024))
                next_tick += period
                delay = next_tick - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                else:
                    late += 1
                    next_tick = time.monotonic()  # fell behind: skip rather than burst
            wall = time.monotonic() - t0
            cpu = cpu_seconds(proc.pid) - cpu0
            status = proc_status(proc.pid)
            timeline.append((round(wall, 1), status.get("VmRSS", 0) / 1024))
            with lock:
                with_task = sum(1 for f in fakes.values() if f.task_id)
            for tok in tokens:
                tok.undeclare()
            task_sub.undeclare()
        finally:
            session.close()
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    log = "".join(lines)
    epochs = [int(m) for m in re.findall(r"patrol epoch \d+ for (\d+) robots", log)]
    return CenterRun(
        label=label, command="python " + " ".join(argv), robots=robots, seconds=wall,
        states_published=published, states_late=late, tasks_received=tasks_received,
        robots_with_task=with_task, joined_logged=len(re.findall(r"robot \S+ joined", log)),
        largest_patrol_epoch_robots=max(epochs, default=0), state_bytes=state_bytes,
        hwm_mib=status.get("VmHWM", 0) / 1024, rss_end_mib=status.get("VmRSS", 0) / 1024,
        cpu_percent=100.0 * cpu / wall, rss_timeline_mib=timeline)


# ----------------------------------------------------------------------------- output


def cpu_model() -> str:
    with contextlib.suppress(OSError), open("/proc/cpuinfo", encoding="utf-8") as f:
        for line in f:
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return "unknown CPU"


def print_tables(fleet: list[FleetRun], centers: list[CenterRun], load: tuple[float, float]) -> dict[str, Any]:
    """Print the markdown tables; return the targets' verdicts."""
    print(f"Fleet benchmark: {os.cpu_count()} CPUs, {cpu_model()}; load average "
          f"{load[0]:.2f} -> {load[1]:.2f}\n")
    verdict: dict[str, Any] = {}
    if fleet:
        print("| run | robots | wall (s) | sim (s) | sim / wall | checkpoint visits | collisions | finished | exit |")
        print("|---|---:|---:|---:|---:|---:|---:|:---:|---:|")
        for r in fleet:
            print(f"| {r.label} | {r.robots} | {r.wall_s:.1f} | {r.sim_s:.1f} | {r.sim_per_wall:.2f} | "
                  f"{r.checkpoint_visits} | {r.collisions} | {'yes' if r.finished else 'no'} | {r.exit_code} |")
        names = sorted({n for r in fleet for n in r.peak_rss_mib},
                       key=lambda n: (not n.startswith("simulate"), n.startswith("g1_"), n))
        print("\nPeak RSS (VmHWM, MiB) of every process:\n")
        print("| run | " + " | ".join(names) + " |")
        print("|---|" + "---:|" * len(names))
        for r in fleet:
            cells = [f"{r.peak_rss_mib[n]:.0f}" if n in r.peak_rss_mib else "-" for n in names]
            print(f"| {r.label} | " + " | ".join(cells) + " |")
        agent = max(((v, n, r.label) for r in fleet for n, v in r.peak_rss_mib.items()
                     if n.startswith("g1_")), default=None)
        if agent:
            ok = agent[0] * 1024 * 1024 < AGENT_TARGET_BYTES
            verdict["agent_peak_mib"] = agent[0]
            verdict["agent_target_met"] = ok
            print(f"\nLargest robot agent: {agent[1]} in {agent[2]}, {agent[0]:.0f} MiB "
                  f"({agent[0] * 1.048576:.0f} MB; target < 1500 MB: {'met' if ok else 'NOT met'})")
    if centers:
        print("\n| control center | robots | s | states sent | state size (B) | robots in largest patrol plan | "
              "VmHWM (MiB) | VmRSS at end (MiB) | CPU (% of one core) | < 500 MB |")
        print("|---|---:|---:|---:|---:|---:|---:|---:|---:|:---:|")
        for c in centers:
            ok = c.hwm_mib * 1024 * 1024 < CENTER_TARGET_BYTES
            slug = c.label.replace(" ", "_")
            verdict[f"center_{slug}_hwm_mib"] = c.hwm_mib
            verdict[f"center_{slug}_target_met"] = ok
            print(f"| {c.label} | {c.robots} | {c.seconds:.0f} | {c.states_published} | {c.state_bytes} | "
                  f"{c.largest_patrol_epoch_robots} | {c.hwm_mib:.0f} | {c.rss_end_mib:.0f} | "
                  f"{c.cpu_percent:.0f} | {'yes' if ok else 'NO'} |")
        for c in centers:
            print(f"\n{c.label}: VmRSS over time (s, MiB): "
                  + ", ".join(f"{t:g}: {m:.0f}" for t, m in c.rss_timeline_mib)
                  + f"; {c.robots_with_task}/{c.robots} robots got a task, {c.tasks_received} task messages, "
                  f"{c.states_late} late 10 Hz rounds")
    return verdict


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=30.0, help="simulated seconds per launcher run")
    p.add_argument("--robots", default="1,3", help="robot counts for the sync runs")
    p.add_argument("--no-realtime", action="store_true", help="skip the real-time 3-robot run")
    p.add_argument("--no-fleet", action="store_true", help="skip part 1 (the launcher runs)")
    p.add_argument("--center-robots", type=int, default=20, help="robots played at the control center (0 skips)")
    p.add_argument("--center-seconds", type=float, default=60.0)
    p.add_argument("--center-map", action="store_true", help="also run the control center with its web map")
    p.add_argument("--timeout", type=float, default=900.0, help="per launcher run, seconds")
    p.add_argument("--json", default=None, metavar="PATH", help="also write the results as JSON")
    a = p.parse_args(argv)
    try:
        counts = [int(v) for v in a.robots.split(",") if v]
    except ValueError:
        p.error(f"--robots must be comma-separated integers, got {a.robots!r}")
    if a.duration <= 0 or a.center_seconds <= 0 or a.center_robots < 0:
        p.error("--duration and --center-seconds must be > 0, --center-robots >= 0")

    load_before = os.getloadavg()[0]
    fleet: list[FleetRun] = []
    if not a.no_fleet:
        for n in counts:
            fleet.append(run_fleet(f"sync, {n} robot{'s' * (n > 1)}", n, a.duration, True, a.timeout))
        if not a.no_realtime:
            fleet.append(run_fleet("real time, 3 robots", 3, a.duration, False, a.timeout))
    centers: list[CenterRun] = []
    if a.center_robots:
        centers.append(run_center("headless", a.center_robots, a.center_seconds, webmap=False))
        if a.center_map:
            centers.append(run_center("with web map", a.center_robots, a.center_seconds, webmap=True))
    load = (load_before, os.getloadavg()[0])
    verdict = print_tables(fleet, centers, load)
    if a.json:
        Path(a.json).write_text(json.dumps({
            "cpus": os.cpu_count(), "cpu": cpu_model(), "load_average": list(load),
            "fleet": [asdict(r) for r in fleet], "control_center": [asdict(c) for c in centers],
            "targets": verdict}, indent=2) + "\n", encoding="utf-8")
    return 0 if all(r.exit_code == 0 for r in fleet) else 1


if __name__ == "__main__":
    sys.exit(main())
