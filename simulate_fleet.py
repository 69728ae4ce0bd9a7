"""Launch the whole fleet on one machine: router, simulator, N robot agents, control center.

Each runs as its own process, all talking over Zenoh through the router, exactly as they
would across machines. Ctrl-C, SIGTERM, `--duration` or a child's crash stops every child
within 5 s; a crash is named and makes the exit code non-zero.

    python simulate_fleet.py                      # 3 robots, web map at http://127.0.0.1:8080
    python simulate_fleet.py --headless --robots 2 --duration 60 --sync --seed 1 --report run.json
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from shared.facility import FacilityError, load_facility
from shared.keys import Keys
from shared.report import RunRecorder
from shared.signing import new_keys, write_keys
from shared.transport import TransportConfig, open_session

SCENARIOS = ("patrol", "fire", "thermal", "intruder", "mixed")
"""fleet.scenarios.SCENARIOS (not imported: this launcher imports no wing; a test keeps them equal)."""
LOCOMOTION = ("kinematic", "policy")
"""fleet.locomotion.LOCOMOTION_BACKENDS and robot_agent.action.locomotion.LOCOMOTION_BACKENDS (not imported)."""
REASONERS = ("planner", "rule", "llm")
"""robot_agent.agent.REASONERS (not imported, as SCENARIOS)."""
STOP_GRACE_S = 4.0
SYNC_START_HOUR = 8.0
"""A --sync run's fleet time starts at 0 (midnight UTC); the agents take it as 08:00 local, the
day shift, so workers in their zones keep the access rules' hours."""
ENROL_PHOTOS = 48
"""Photos of the roster rendered for enrolment (six per worker)."""
"""SIGTERM-to-SIGKILL grace per child; all children are signalled at once, so the whole
fleet is down well within the 5 s the command-line contract promises."""
BMS_KEYS = "bms_keys.yaml"
"""The run's BMS key file, in the run's folder (all robots) and in each robot's (its own)."""


@dataclass(frozen=True)
class Child:
    """A process of the fleet."""

    name: str
    argv: list[str]


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--facility", default="default", help="facility name or YAML path")
    p.add_argument("--robots", type=int, default=3, help="number of G1 robots (1-20)")
    p.add_argument("--scenario", choices=SCENARIOS, default="patrol")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--duration", type=float, default=0.0,
                   help="simulated seconds to run; 0 runs until Ctrl-C")
    p.add_argument("--headless", action="store_true", help="no web map")
    p.add_argument("--ui-port", type=int, default=8080)
    p.add_argument("--sync", action="store_true",
                   help="lock-step simulation: reproducible from the seed, as fast as the machine allows")
    p.add_argument("--report", type=Path, default=None, metavar="PATH.json")
    p.add_argument("--db", type=Path, default=None, metavar="PATH.db",
                   help="keep the control center's SQLite file here (a new file); default: a fresh "
                        "one in the run's temporary folder")
    p.add_argument("--locomotion", choices=LOCOMOTION, default="kinematic")
    p.add_argument("--reasoner", choices=REASONERS, default="planner", help="every robot's reasoner")
    p.add_argument("--truth", type=Path, default=None, metavar="PATH.jsonl",
                   help="the simulator writes its ground-truth event log here (for scoring)")
    p.add_argument("--actuator-fault-rate", type=float, default=0.0, metavar="P",
                   help="probability that each actuator the scenario's hazards call for fails (0..1)")
    p.add_argument("--listen", default=None, metavar="ENDPOINT",
                   help="router endpoint, e.g. tcp/127.0.0.1:7447 (default: a free loopback port)")
    p.add_argument("--site", default="default")
    p.add_argument("--no-cameras", action="store_true", help="simulate without rendering cameras")
    p.add_argument("--no-lidar", action="store_true", help="simulate without the robots' head lidars")
    args = p.parse_args(argv)
    if not 1 <= args.robots <= 20:
        p.error("--robots must be between 1 and 20")
    if args.duration < 0:
        p.error("--duration must be >= 0")
    if not 1 <= args.ui_port <= 65535:
        p.error("--ui-port must be a TCP port")
    try:
        facility = load_facility(args.facility)
        Keys(args.site)
        if args.listen:
            TransportConfig(mode="router", listen=(args.listen,))
    except (FacilityError, ValueError) as exc:
        p.error(str(exc))
    if not 0.0 <= args.actuator_fault_rate <= 1.0:
        p.error(f"--actuator-fault-rate must be 0..1, got {args.actuator_fault_rate}")
    if args.truth is not None and not args.truth.resolve().parent.is_dir():
        p.error(f"--truth {args.truth}: no such folder")
    if args.db is not None and (args.db.exists() or not args.db.resolve().parent.is_dir()):
        # The run's robots start with fresh outboxes, so their alert ids repeat from run to run:
        # an old database would take every new alert for a copy of an old one.
        p.error(f"--db {args.db}: " + ("already exists; a run needs a new database" if args.db.exists()
                                       else "no such folder"))
    if args.robots > len(facility.docks):
        p.error(f"--robots {args.robots}: facility {facility.name!r} has {len(facility.docks)} docks")
    return args


def free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def enrol_roster(run_dir: Path, seed: int) -> Path:
    """The plant's personnel database for this run: the simulator renders each roster worker's
    enrolment photos, the robot side enrols them, as HR would on a real site."""
    photos, db = run_dir / "roster_photos", run_dir / "personnel.db"
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    for argv in (["-m", "fleet.dataset", "reid", "--roster", "--seeds", str(seed), "--samples", str(ENROL_PHOTOS),
                  "--out", str(photos), "--quiet"],
                 ["-m", "robot_agent.memory.personnel", "--db", str(db), "enroll", "--dataset", str(photos)]):
        subprocess.run([sys.executable, *argv], cwd=Path(__file__).parent, env=env, check=True,
                       stdout=subprocess.DEVNULL)
    return db


def robot_ids(args: argparse.Namespace) -> list[str]:
    """The run's robot ids, g1_0 ... g1_{N-1}."""
    return [f"g1_{i}" for i in range(args.robots)]


def write_bms_keys(run_dir: Path, robots: list[str]) -> None:
    """Fresh BMS keys for the run: every robot's for the simulator's BMS, each robot's own in
    its state folder (`run_dir/{id}/`), as each G1 would hold only its own."""
    keys = new_keys(robots)
    write_keys(run_dir / BMS_KEYS, keys)
    for rid, key in keys.items():
        (run_dir / rid).mkdir(exist_ok=True)
        write_keys(run_dir / rid / BMS_KEYS, {rid: key})


def bms_audit_path(args: argparse.Namespace, run_dir: Path) -> Path:
    """Beside the report (NAME.bms_audit.jsonl) when there is one, else in the run's folder."""
    return args.report.resolve().with_suffix(".bms_audit.jsonl") if args.report else run_dir / "bms_audit.jsonl"


def children(args: argparse.Namespace, endpoint: str, run_dir: Path, personnel: Path | None) -> list[Child]:
    common = ["--mode", "client", "--connect", endpoint, "--site", args.site]
    sync = ["--sync"] if args.sync else []
    db = args.db.resolve() if args.db else run_dir / "safeguard.db"
    center = ["-m", "control_center", "run", *common, "--facility", args.facility, "--db", str(db),
              "--ui-port", str(args.ui_port), "--seed", str(args.seed), *sync]
    if args.headless:
        center.append("--headless")
    sim = ["-m", "fleet.sim", *common, "--facility", args.facility, "--robots", str(args.robots),
           "--seed", str(args.seed), "--duration", str(args.duration),
           "--locomotion", args.locomotion, "--scenario", args.scenario, *sync,
           "--bms-keys", str(run_dir / BMS_KEYS), "--bms-audit", str(bms_audit_path(args, run_dir))]
    if args.no_cameras:
        sim.append("--no-cameras")
    if args.no_lidar:
        sim.append("--no-lidar")
    if args.truth is not None:
        sim += ["--truth", str(args.truth.resolve())]  # the simulator runs in the repo folder
    if args.actuator_fault_rate:
        sim += ["--actuator-fault-rate", str(args.actuator_fault_rate)]
    # Each simulated robot starts fresh: its own alert outbox and thermal baselines, in the run's folder.
    perception = ["--personnel-db", str(personnel)] if personnel else ["--no-perception"]
    if args.sync:
        perception += ["--utc-offset", str(SYNC_START_HOUR)]
    agents = [Child(rid, ["-m", "robot_agent", "--id", rid, *common, "--facility", args.facility,
                          "--seed", str(args.seed + i), "--state-dir", str(run_dir / rid),
                          "--reasoner", args.reasoner, "--bms-keys", str(run_dir / rid / BMS_KEYS),
                          "--locomotion", args.locomotion, *perception, *sync])
              for i, rid in enumerate(robot_ids(args))]
    return [Child("control_center", center), *agents, Child("fleet.sim", sim)]


def start(child: Child) -> subprocess.Popen:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    env.setdefault("MUJOCO_GL", "egl")
    return subprocess.Popen([sys.executable, *child.argv], cwd=Path(__file__).parent, env=env)


def stop_all(procs: dict[str, subprocess.Popen]) -> None:
    """SIGTERM every child at once, SIGKILL whoever is still there after the grace period."""
    for proc in procs.values():
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + STOP_GRACE_S
    for proc in procs.values():
        try:
            proc.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def wait_router(endpoint: str, proc: subprocess.Popen, timeout: float = 20.0) -> None:
    host, port = endpoint.split("/", 1)[1].rsplit(":", 1)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            socket.create_connection((host.strip("[]"), int(port)), 0.2).close()
            return
        except OSError:
            time.sleep(0.05)
    raise RuntimeError(f"zenoh router did not come up on {endpoint}")


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    endpoint = args.listen or free_endpoint()
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())

    procs: dict[str, subprocess.Popen] = {}
    crashed: list[str] = []
    started = time.monotonic()
    recorder = session = None
    run_dir = Path(tempfile.mkdtemp(prefix="safeguard-fleet-"))
    try:
        procs["router"] = start(Child("router", ["-m", "shared.router", "--listen", endpoint]))
        wait_router(endpoint, procs["router"])
        print(f"zenoh router: {endpoint}", flush=True)
        # The recorder subscribes before anything else starts, so the report misses nothing.
        session = open_session(TransportConfig(mode="client", connect=(endpoint,)))
        recorder = RunRecorder(session, Keys(args.site))
        personnel = None if args.no_cameras else enrol_roster(run_dir, args.seed)
        write_bms_keys(run_dir, robot_ids(args))
        for child in children(args, endpoint, run_dir, personnel):
            procs[child.name] = start(child)
        if not args.headless:
            print(f"control center map: http://127.0.0.1:{args.ui_port}", flush=True)
        while not stop.is_set() and not recorder.finished.is_set():
            exited = {name: p.returncode for name, p in procs.items() if p.poll() is not None}
            if exited == {"fleet.sim": 0}:  # the simulator ends a run with a duration
                recorder.finished.wait(2.0)
                break
            if exited:
                crashed = sorted(exited)
                break
            stop.wait(0.1)
    except RuntimeError as exc:
        print(f"simulate_fleet: {exc}", file=sys.stderr)
        crashed = crashed or ["router"]
    except subprocess.CalledProcessError as exc:
        print(f"simulate_fleet: enrolling the roster failed: {shlex.join(exc.cmd)}", file=sys.stderr)
        crashed = ["enrolment"]
    finally:
        stop_all(procs)
        for name in (n for n in crashed if n in procs):
            print(f"simulate_fleet: {name} exited unexpectedly with code {procs[name].returncode}",
                  file=sys.stderr)
        if recorder is not None:
            report = recorder.report({
                "facility": load_facility(args.facility).name, "scenario": args.scenario,
                "seed": args.seed, "sync": args.sync, "duration": args.duration,
                "robot_count": args.robots, "locomotion": args.locomotion, "reasoner": args.reasoner,
                "truth": None if args.truth is None else str(args.truth),
                "actuator_fault_rate": args.actuator_fault_rate, "crashed": crashed,
            })
            recorder.close()
            wall = time.monotonic() - started
            print(f"simulate_fleet: {report['sim_time']:.1f} s simulated in {wall:.1f} s wall, "
                  f"{sum(len(r['checkpoints_visited']) for r in report['robots'])} checkpoint visits, "
                  f"{report['collisions']} collisions", flush=True)
            if args.report:
                args.report.parent.mkdir(parents=True, exist_ok=True)
                args.report.write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
        if session is not None:
            session.close()
        shutil.rmtree(run_dir, ignore_errors=True)
    return 1 if crashed else 0


if __name__ == "__main__":
    raise SystemExit(main())
