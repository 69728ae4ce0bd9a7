"""Zenoh round-trip time between two processes: plain zenoh-python bytes vs fleet messages.

One process (this one) pings, another (`--echo`, started with `subprocess` before this one
opens any session, never forked from it) answers every ping on a second key. Two topologies:

- `router`: both processes are zenoh clients of a real router process
  (`python -m shared.router --listen tcp/127.0.0.1:PORT`), as the fleet runs.
- `p2p`: the echo side is a peer listening on loopback, the pinger a peer connecting to it.

Multicast scouting is off everywhere, so each session talks only to the endpoint it was given.

Cases, in pairs measured back to back in the same run so their ratio is fair:

- `plain_1k`: plain bytes (as large as the encoded RobotState), `session.put` and
  `payload.to_bytes()` at both ends: the baseline.
- `fleet_state`: a RobotState of about 1 KB; `shared.codec` encode on send and
  decode + validate on receive, at both ends (the echo decodes, re-encodes and answers).
- `plain_frame`: a raw 640x480 RGB frame (921,600 bytes) as plain bytes: the baseline.
- `fleet_rgbd`: an RgbdFrame carrying a 640x480 JPEG and a 16-bit depth PNG built with cv2
  from a synthetic factory-like scene, with encode and decode + validate at both ends.
  (The images are compressed once up front; their cv2 encode/decode cost is reported apart.)

Peak RSS: each process's VmHWM over the case (reset through /proc/PID/clear_refs before it).

    python bench/bench_zenoh.py [--pings 2000] [--warmup 100] [--json PATH]
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import platform
import queue
import socket
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from importlib.metadata import version
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))  # run as a script from anywhere

import numpy as np  # noqa: E402
import zenoh  # noqa: E402

from bench.procfs import proc_status  # noqa: E402
from shared.codec import decode, encode  # noqa: E402
from shared.messages import (  # noqa: E402
    MAX_RECENT_VISITS,
    CameraIntrinsics,
    CheckpointVisit,
    Pose2D,
    RgbdFrame,
    RobotPath,
    RobotState,
    Twist2D,
)
from shared.transport import DropCounter, TransportConfig, open_session, put, typed_handler  # noqa: E402

ZENOH_VERSION = version("eclipse-zenoh")
PING = "bench/rtt/ping/"
PONG = "bench/rtt/pong/"
WIDTH, HEIGHT = 640, 480
FLEET_CASES: dict[str, type] = {"fleet_state": RobotState, "fleet_rgbd": RgbdFrame}
CASE_PAIRS = (("plain_1k", "fleet_state"), ("plain_frame", "fleet_rgbd"))
TOPOLOGY_CASES = {
    "router": ("plain_1k", "fleet_state", "plain_frame", "fleet_rgbd"),
    "p2p": ("plain_1k", "fleet_state"),
}


# ----------------------------------------------------------------------------- payloads


def robot_state(target_bytes: int = 1024) -> RobotState:
    """A patrol RobotState whose encoding is just under `target_bytes`, or the largest one
    (MAX_RECENT_VISITS visits) if that is smaller: since schema 2 the path travels apart."""
    def make(visits: int) -> RobotState:
        visited = [CheckpointVisit(robot_id="g1_3", checkpoint_id=f"cp_{k:02d}", stamp=1.7e9 + 30.0 * k)
                   for k in range(visits)]
        return RobotState(robot_id="g1_3", stamp=1.7e9, pose=Pose2D(x=12.0, y=7.5, yaw=0.41),
                          twist=Twist2D(vx=0.6, wz=0.12), mode="patrol",
                          task_id="patrol-3f2a-1-g1_3", goal_checkpoint="cp_04",
                          visited=visited, battery=0.83)

    visits = 0
    while visits < MAX_RECENT_VISITS and len(encode(make(visits + 1))) <= target_bytes:
        visits += 1
    return make(visits)


def synthetic_scene(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A 640x480 factory-aisle view: BGR image and aligned depth in millimetres (uint16).

    Perspective floor and ceiling, a back wall, shelf racks with boxes on both sides, a
    machine in the aisle, lighting falloff and sensor noise: enough texture that JPEG and
    PNG sizes are like a real camera's rather than a flat test card's.
    """
    import cv2

    rng = np.random.default_rng(seed)
    h, w = HEIGHT, WIDTH
    fy = 0.9 * w  # about 70 degrees horizontal field of view, like the head camera
    cy, cam_h = h / 2, 1.25
    rows = np.arange(h, dtype=np.float64)[:, None] * np.ones((1, w))
    depth = np.full((h, w), 14.0)  # back wall
    below = rows > cy + 1
    depth[below] = np.minimum(14.0, fy * cam_h / (rows[below] - cy))  # floor plane
    above = rows < cy - 1
    depth[above] = np.minimum(14.0, fy * (3.2 - cam_h) / (cy - rows[above]))  # ceiling
    img = np.zeros((h, w, 3), np.uint8)  # cv2 draws text on 8-bit images only
    img[:] = (150, 150, 145)
    img[below] = (95, 100, 105)
    img[above] = (180, 178, 170)
    # Floor markings: yellow aisle lines converging to the vanishing point.
    for x_world in (-1.2, 1.2):
        pts = []
        for z in (1.0, 14.0):
            pts.append((int(w / 2 + fy * x_world / z), int(cy + fy * cam_h / z)))
        cv2.line(img, pts[0], pts[1], (40, 200, 230), 6)
    # Racks on both sides: uprights, shelves and boxes of varied colours, depth per column.
    for side in (-1, 1):
        for z0 in np.arange(2.0, 13.0, 1.6):
            x_world = side * 2.2
            u0 = int(w / 2 + fy * x_world / z0)
            u1 = int(w / 2 + fy * x_world / (z0 + 1.5))
            top = int(cy - fy * (2.6 - cam_h) / z0)
            bottom = int(cy + fy * cam_h / z0)
            lo, hi = sorted((u0, u1))
            lo, hi = max(lo, 0), min(hi, w - 1)
            if hi <= lo:
                continue
            top, bottom = max(top, 0), min(bottom, h - 1)
            depth[top:bottom, lo:hi] = np.minimum(depth[top:bottom, lo:hi], z0 + 0.75)
            img[top:bottom, lo:hi] = (60, 70, 160)
            for level in np.linspace(top, bottom, 5)[:-1]:
                level = int(level)
                cv2.rectangle(img, (lo, level), (hi, level + 3), (30, 90, 200), -1)
                nboxes = rng.integers(1, 4)
                for b in range(nboxes):
                    bx0 = lo + int((hi - lo) * b / nboxes) + 2
                    bx1 = lo + int((hi - lo) * (b + 1) / nboxes) - 2
                    by0 = level + 4
                    by1 = level + int((bottom - top) / 4) - 2
                    colour = [int(c) for c in rng.integers(60, 220, 3)]
                    cv2.rectangle(img, (bx0, by0), (bx1, by1), colour, -1)
                    cv2.putText(img, f"{rng.integers(1000, 9999)}", (bx0 + 2, min(by1, by0 + 14)),
                                cv2.FONT_HERSHEY_PLAIN, 0.8, (20, 20, 20), 1)
    # A machine in the aisle 5 m ahead, slightly left.
    mz = 5.0
    mx0, mx1 = int(w / 2 + fy * -0.9 / mz), int(w / 2 + fy * 0.3 / mz)
    my0, my1 = int(cy - fy * (1.6 - cam_h) / mz), int(cy + fy * cam_h / mz)
    img[my0:my1, mx0:mx1] = (120, 140, 110)
    cv2.rectangle(img, (mx0 + 10, my0 + 10), (mx0 + 60, my0 + 40), (20, 20, 200), -1)
    depth[my0:my1, mx0:mx1] = mz
    # Lighting falloff with distance, then noise (shot noise on colour, 1% on depth).
    lit = img * np.clip(1.25 - depth[..., None] / 25.0, 0.5, 1.2)
    lit = cv2.GaussianBlur(lit, (3, 3), 0.8)
    lit += rng.normal(0, 4.0, lit.shape)
    depth_mm = depth * 1000.0 * (1 + rng.normal(0, 0.01, depth.shape))
    depth_mm[depth > 10.0] = 0  # beyond the D455's useful range: no return
    depth_mm[rng.random(depth.shape) < 0.02] = 0  # speckle dropouts
    return np.clip(lit, 0, 255).astype(np.uint8), np.clip(depth_mm, 0, 65535).astype(np.uint16)


def rgbd_frame() -> tuple[RgbdFrame, np.ndarray, dict[str, float]]:
    """The RgbdFrame to ping with, the raw RGB frame, and the cv2 codec timings (ms)."""
    import cv2

    bgr, depth = synthetic_scene()
    timings: dict[str, float] = {}

    def timed(name: str, fn: Callable[[], Any], n: int = 20) -> Any:
        out = fn()
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        timings[name] = 1e3 * (time.perf_counter() - t0) / n
        return out

    jpeg = timed("jpeg_encode_ms", lambda: cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, 80])[1].tobytes())
    png = timed("png16_encode_ms", lambda: cv2.imencode(".png", depth)[1].tobytes())
    timed("jpeg_decode_ms", lambda: cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR))
    timed("png16_decode_ms", lambda: cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED))
    timings["jpeg_bytes"] = len(jpeg)
    timings["png16_bytes"] = len(png)
    fx = 0.9 * WIDTH
    frame = RgbdFrame(
        robot_id="g1_3", stamp=0.0,
        intrinsics=CameraIntrinsics(width=WIDTH, height=HEIGHT, fx=fx, fy=fx, cx=WIDTH / 2, cy=HEIGHT / 2),
        camera_position=(12.0, 7.5, 1.25),
        camera_rotation=(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0),
        rgb_jpeg=jpeg, depth_png=png)
    rgb = bgr[..., ::-1].copy()
    return frame, rgb, timings


def codec_cost(msg: Any, n: int) -> dict[str, float]:
    """In-process encode and decode + validate time of one message, microseconds (median of 5)."""
    cls = type(msg)
    data = encode(msg)
    out: dict[str, float] = {}
    for name, fn in (("encode_us", lambda: encode(msg)), ("decode_us", lambda: decode(data, cls))):
        runs = []
        for _ in range(5):
            t0 = time.perf_counter()
            for _ in range(n):
                fn()
            runs.append(1e6 * (time.perf_counter() - t0) / n)
        out[name] = float(np.median(runs))
    return out


# ----------------------------------------------------------------------------- /proc



def reset_hwm(pid: int) -> bool:
    """Reset a process's peak RSS to its current RSS (Linux >= 4.0); False if not allowed."""
    try:
        with open(f"/proc/{pid}/clear_refs", "w", encoding="ascii") as f:
            f.write("5")
        return True
    except OSError:
        return False


# ----------------------------------------------------------------------------- echo side


def echo_main(mode: str, connect: list[str], listen: list[str]) -> int:
    """Answer every ping until stdin closes: plain cases as bytes, fleet cases decoded."""
    config = TransportConfig(mode=mode, connect=tuple(connect), listen=tuple(listen))
    drops = DropCounter()
    with open_session(config) as session:
        subs = []
        for case in TOPOLOGY_CASES["router"]:
            pong = PONG + case
            if case in FLEET_CASES:
                # Decode + validate, then encode again to answer: the fleet's path at this end.
                handler = typed_handler(FLEET_CASES[case],
                                        lambda _k, msg, pong=pong: put(session, pong, msg), drops)
            else:
                def handler(sample: zenoh.Sample, pong: str = pong) -> None:
                    session.put(pong, sample.payload.to_bytes())
            subs.append(session.declare_subscriber(PING + case, handler))
        print("ready", flush=True)
        sys.stdin.read()  # EOF: the pinger is done (or gone)
        for sub in subs:
            sub.undeclare()
    print(f"drops {drops.count}", flush=True)
    return 0


# ----------------------------------------------------------------------------- ping side


@dataclass
class CaseResult:
    topology: str
    case: str
    payload_bytes: int
    pings: int
    lost: int
    median_ms: float
    p99_ms: float
    mean_ms: float
    min_ms: float
    pinger_hwm_mib: float
    echo_hwm_mib: float
    router_hwm_mib: float | None


class Pinger:
    """Ping-pong on one case: builds a payload per sequence number, waits for its answer."""

    def __init__(self, session: zenoh.Session, case: str, payload: Any) -> None:
        self.session = session
        self.case = case
        self.replies: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self.drops = DropCounter()
        if case in FLEET_CASES:
            self._sub = session.declare_subscriber(
                PONG + case, typed_handler(FLEET_CASES[case], lambda _k, m: self.replies.put(m), self.drops))
            self.size = len(encode(payload))
        else:
            self._sub = session.declare_subscriber(
                PONG + case, lambda s: self.replies.put(s.payload.to_bytes()))
            self.size = len(payload)
        self._payload = payload
        self._buf = bytearray(payload) if case not in FLEET_CASES else None

    def send(self, seq: int) -> None:
        if self._buf is None:
            # The sequence number rides in `stamp`; encode is part of the measured path.
            put(self.session, PING + self.case, dataclasses.replace(self._payload, stamp=float(seq)))
        else:
            struct.pack_into("<Q", self._buf, 0, seq)
            self.session.put(PING + self.case, self._buf)

    @staticmethod
    def seq_of(reply: Any) -> int:
        return int(reply.stamp) if hasattr(reply, "stamp") else struct.unpack_from("<Q", reply)[0]

    def ping(self, seq: int, timeout: float) -> float | None:
        """One round trip in seconds, None if no answer came within `timeout`."""
        t0 = time.perf_counter()
        self.send(seq)
        deadline = t0 + timeout
        while True:
            left = deadline - time.perf_counter()
            if left <= 0:
                return None
            try:
                reply = self.replies.get(timeout=left)
            except queue.Empty:
                return None
            if self.seq_of(reply) == seq:  # older answers are late replies to lost pings
                return time.perf_counter() - t0

    def close(self) -> None:
        self._sub.undeclare()


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_port(port: int, proc: subprocess.Popen, timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), 0.2):
            return
        time.sleep(0.05)
    raise RuntimeError(f"nothing listens on 127.0.0.1:{port}")


@contextlib.contextmanager
def child(*args: str) -> Iterator[subprocess.Popen]:
    """`python *args` from the repo root, stopped (SIGTERM, then SIGKILL) on exit."""
    proc = subprocess.Popen([sys.executable, *args], cwd=REPO, stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        yield proc
    finally:
        with contextlib.suppress(OSError):
            proc.stdin.close()
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.terminate()
            try:
                proc.wait(5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def wait_ready(proc: subprocess.Popen, timeout: float = 30.0) -> None:
    """Wait for the echo process's 'ready' line."""
    result: list[str] = []
    reader = threading.Thread(target=lambda: result.append(proc.stdout.readline()), daemon=True)
    reader.start()
    reader.join(timeout)
    if not result or result[0].strip() != "ready":
        raise RuntimeError(f"echo process not ready: {result[0] if result else 'no output'!r}")


def run_case(session: zenoh.Session, topology: str, case: str, payload: Any, pings: int,
             warmup: int, pids: dict[str, int]) -> CaseResult:
    """Warm up until the path exists, then time `pings` round trips."""
    pinger = Pinger(session, case, payload)
    try:
        deadline = time.monotonic() + 30.0
        seq = 1
        while pinger.ping(seq, 0.5) is None:  # subscriptions are still propagating
            seq += 1
            if time.monotonic() > deadline:
                raise RuntimeError(f"{topology}/{case}: no answer in 30 s")
        for _ in range(warmup):
            seq += 1
            pinger.ping(seq, 2.0)
        for pid in pids.values():
            reset_hwm(pid)
        rtts: list[float] = []
        lost = 0
        for _ in range(pings):
            seq += 1
            rtt = pinger.ping(seq, 2.0)
            if rtt is None:
                lost += 1
            else:
                rtts.append(rtt)
        hwm = {name: proc_status(pid).get("VmHWM", 0) / 1024 for name, pid in pids.items()}
    finally:
        pinger.close()
    ms = np.asarray(rtts) * 1e3
    return CaseResult(
        topology=topology, case=case, payload_bytes=pinger.size, pings=len(rtts), lost=lost,
        median_ms=float(np.median(ms)), p99_ms=float(np.percentile(ms, 99)),
        mean_ms=float(ms.mean()), min_ms=float(ms.min()),
        pinger_hwm_mib=hwm["pinger"], echo_hwm_mib=hwm["echo"], router_hwm_mib=hwm.get("router"))


def run_topology(topology: str, payloads: dict[str, Any], pings: int, warmup: int) -> list[CaseResult]:
    """Start the router (if any) and the echo process, then run the topology's cases."""
    with contextlib.ExitStack() as stack:
        pids = {"pinger": os.getpid()}
        if topology == "router":
            port = free_port()
            endpoint = f"tcp/127.0.0.1:{port}"
            router = stack.enter_context(child("-m", "shared.router", "--listen", endpoint))
            wait_port(port, router)
            pids["router"] = router.pid
            echo_args = ["--mode", "client", "--connect", endpoint]
            mine = TransportConfig(mode="client", connect=(endpoint,))
        else:
            port = free_port()
            endpoint = f"tcp/127.0.0.1:{port}"
            echo_args = ["--mode", "peer", "--listen", endpoint]
            mine = TransportConfig(mode="peer", connect=(endpoint,))
        echo = stack.enter_context(child(str(Path(__file__).resolve()), "--echo", *echo_args))
        wait_ready(echo)
        pids["echo"] = echo.pid
        # Our session opens only now, after every child process has been started.
        session = stack.enter_context(open_session(mine))
        return [run_case(session, topology, case, payloads[case], pings, warmup, pids)
                for case in TOPOLOGY_CASES[topology]]


def ratios(results: list[CaseResult]) -> list[dict[str, Any]]:
    """fleet / plain for each pair measured in the same topology and run."""
    by = {(r.topology, r.case): r for r in results}
    out = []
    for topology in TOPOLOGY_CASES:
        for plain, fleet in CASE_PAIRS:
            p, f = by.get((topology, plain)), by.get((topology, fleet))
            if p and f:
                out.append({"topology": topology, "fleet": fleet, "plain": plain,
                            "median_ratio": f.median_ms / p.median_ms,
                            "p99_ratio": f.p99_ms / p.p99_ms,
                            "median_overhead_ms": f.median_ms - p.median_ms})
    return out


def cpu_model() -> str:
    with contextlib.suppress(OSError), open("/proc/cpuinfo", encoding="utf-8") as f:
        for line in f:
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return platform.processor() or platform.machine()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--pings", type=int, default=2000, help="timed round trips per case")
    p.add_argument("--warmup", type=int, default=100, help="untimed round trips first")
    p.add_argument("--topologies", default="router,p2p", help="comma-separated: router, p2p")
    p.add_argument("--json", default=None, metavar="PATH", help="also write the results as JSON")
    p.add_argument("--echo", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--mode", default="client", help=argparse.SUPPRESS)
    p.add_argument("--connect", action="append", default=[], help=argparse.SUPPRESS)
    p.add_argument("--listen", action="append", default=[], help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.echo:
        return echo_main(a.mode, a.connect, a.listen)
    topologies = [t for t in a.topologies.split(",") if t]
    if a.pings < 1 or a.warmup < 0 or any(t not in TOPOLOGY_CASES for t in topologies):
        p.error("--pings >= 1, --warmup >= 0, --topologies from router,p2p")

    state = robot_state()
    frame, rgb, codec_ms = rgbd_frame()
    payloads: dict[str, Any] = {
        "fleet_state": state,
        "plain_1k": os.urandom(len(encode(state))),  # same size as the fleet message
        "fleet_rgbd": frame,
        "plain_frame": rgb.tobytes(),
    }
    load_before = os.getloadavg()[0]
    # A 300-point path, more than an agent's path corners: in-process codec cost only.
    path_300 = RobotPath(robot_id="g1_3", stamp=1.7e9, points=[(12.0 + 0.1 * i, 7.5) for i in range(300)])
    codec = {"fleet_state": codec_cost(state, 200), "fleet_rgbd": codec_cost(frame, 50),
             "fleet_path_300": codec_cost(path_300, 50)}
    sizes = {"fleet_state": len(encode(state)), "fleet_rgbd": len(encode(frame)),
             "fleet_path_300": len(encode(path_300))}
    names = {"fleet_state": "RobotState (RTT case)", "fleet_rgbd": "RgbdFrame (RTT case)",
             "fleet_path_300": "RobotPath, 300 points"}
    results: list[CaseResult] = []
    for topology in topologies:
        results += run_topology(topology, payloads, a.pings, a.warmup)
    load_after = os.getloadavg()[0]
    rows = ratios(results)

    print(f"Zenoh RTT, {a.pings} pings per case after {a.warmup} warm-up; zenoh {ZENOH_VERSION}; "
          f"{os.cpu_count()} CPUs, {cpu_model()}; load average {load_before:.2f} -> {load_after:.2f}\n")
    print("| topology | case | payload (B) | median (ms) | p99 (ms) | min (ms) | lost | "
          "pinger HWM (MiB) | echo HWM (MiB) | router HWM (MiB) |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in results:
        router = f"{r.router_hwm_mib:.0f}" if r.router_hwm_mib is not None else "-"
        print(f"| {r.topology} | {r.case} | {r.payload_bytes} | {r.median_ms:.3f} | {r.p99_ms:.3f} | "
              f"{r.min_ms:.3f} | {r.lost} | {r.pinger_hwm_mib:.0f} | {r.echo_hwm_mib:.0f} | {router} |")
    print("\n| topology | fleet / plain | median ratio | p99 ratio | median overhead (ms) |")
    print("|---|---|---:|---:|---:|")
    for r in rows:
        print(f"| {r['topology']} | {r['fleet']} / {r['plain']} | {r['median_ratio']:.2f} | "
              f"{r['p99_ratio']:.2f} | {r['median_overhead_ms']:+.3f} |")
    print("\n| message | encoded (B) | encode (us) | decode + validate (us) | per round trip (us) |")
    print("|---|---:|---:|---:|---:|")
    for case, c in codec.items():
        print(f"| {names[case]} | {sizes[case]} | {c['encode_us']:.0f} | "
              f"{c['decode_us']:.0f} | {2 * (c['encode_us'] + c['decode_us']):.0f} |")
    print(f"\nImages (cv2, once per frame, not in the RTT): JPEG q80 {codec_ms['jpeg_bytes']:.0f} B, "
          f"encode {codec_ms['jpeg_encode_ms']:.2f} ms, decode {codec_ms['jpeg_decode_ms']:.2f} ms; "
          f"16-bit depth PNG {codec_ms['png16_bytes']:.0f} B, encode {codec_ms['png16_encode_ms']:.2f} ms, "
          f"decode {codec_ms['png16_decode_ms']:.2f} ms")
    if a.json:
        Path(a.json).write_text(json.dumps({
            "zenoh": ZENOH_VERSION, "cpus": os.cpu_count(), "cpu": cpu_model(),
            "load_average": [load_before, load_after], "pings": a.pings, "warmup": a.warmup,
            "results": [dataclasses.asdict(r) for r in results], "ratios": rows,
            "images": codec_ms, "codec_in_process": codec, "codec_sizes": sizes,
            "robot_state_path_points": len(state.path),
        }, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
