"""Alert-path benchmark: alert-to-browser latency, an alert storm, and the map's update rate.

(a) Latency: a control center with its web map (`python -m control_center run --mode peer
    --listen tcp/127.0.0.1:PORT --ui-port P --db TMP`), a headless system Chromium page on
    the map (playwright, never `playwright install`), and N Alerts published one at a time
    from this process, each with a unique summary; each is timed from just before the put
    (time.time()) until the summary enters the page's DOM (Date.now() in a MutationObserver:
    the same machine's clock), and the bench waits until `document.body.innerText` shows it
    before it sends the next; with --gap S each waits S seconds after the one before is shown
    (a browser done drawing, as between alerts at human rates; 0: back to back, the browser
    still drawing the previous alert's hazard marker). One warm-up alert is not counted. The server's share: until the
    viser websocket frame carrying the summary reaches the page (playwright's framereceived,
    zstd-decoded; an upper bound: playwright hands events over while it waits).
(b) Storm: a headless control center with a temp DB, and --sender-procs subprocesses (this
    script with --storm-sender; default 4) sharing 20 robot `AlertSender`s, each process one
    zenoh session, raising RATE alerts/s in all (never faster; what they reach is reported)
    for D seconds (outboxes in a temp dir on disk, fsynced as on a robot), then pumping until
    every outbox is empty (or a drain timeout). Alerts stored = rows in the DB's `alerts` table
    after the center stops; lost = sent - stored. The center's peak RSS is its VmHWM.
(c) Map update rate: a control center with its web map, a subprocess (--state-publisher)
    playing 20 robots (liveliness token + 10 Hz RobotStates at staggered phases, walking), and a Chromium page
    on the map counting the viser websocket frames it receives per second (what the browser
    actually gets: each frame carries scene/GUI updates). Measured with no robots too.

    python bench/bench_alerts.py [--alerts 30] [--gap 0] [--rate 1000] [--duration 10] [--json PATH]
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import platform
import queue
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))  # run as a script from anywhere

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-background-networking", "--disable-component-update",
                 "--no-first-run", "--disable-gpu"]
MIB = 1024 * 1024


# ----------------------------------------------------------------------------- processes


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Center:
    """`python -m control_center run ...` as a child, its output read line by line."""

    def __init__(self, *args: str) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "control_center", "run", *args], cwd=REPO, text=True,
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env={**os.environ, "PYTHONUNBUFFERED": "1"})
        self.lines: queue.Queue[str] = queue.Queue()
        self.output: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.output.append(line)
            self.lines.put(line)

    def wait_for(self, needle: str, timeout: float = 60.0) -> str:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.2)
            except queue.Empty:
                if self.proc.poll() is not None:
                    break
                continue
            if needle in line:
                return line
        raise RuntimeError(f"control center never printed {needle!r}:\n{''.join(self.output[-30:])}")

    def peak_rss(self) -> int:
        """VmHWM in bytes (0 if gone)."""
        try:
            for line in Path(f"/proc/{self.proc.pid}/status").read_text().splitlines():
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
        except OSError:
            pass
        return 0

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        return self.proc.returncode


def _session(port: int):
    from shared.transport import TransportConfig, open_session

    return open_session(TransportConfig(mode="peer", connect=(f"tcp/127.0.0.1:{port}",)))


def _browser(pw):
    return pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)


def _pct(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, max(0, math.ceil(q * len(s)) - 1))]


# ----------------------------------------------------------------------------- (a) latency


def _viser_frame(payload: bytes) -> bytes:
    """The msgpack part of one of viser's websocket frames: [8 B size][8 B compressed size][zstd]."""
    import zstandard

    if len(payload) < 16:
        return b""
    size, packed = int.from_bytes(payload[:8], "little"), int.from_bytes(payload[8:16], "little")
    try:
        return zstandard.ZstdDecompressor().decompress(payload[16:16 + packed], max_output_size=size)
    except zstandard.ZstdError:
        return b""


# When each bench alert's text entered the page (the browser's wall clock, ms), taken by a
# MutationObserver as the DOM changes; `wait_for_function` polls on animation frames, which
# software WebGL makes rare, and would add up to a frame to every sample.
DOM_WATCH = """
window.__shown = {};
document.addEventListener("DOMContentLoaded", () => new MutationObserver(() => {
  for (const m of document.body.textContent.matchAll(/bench alert \\d+ [0-9a-f]{8}/g))
    if (!(m[0] in window.__shown)) window.__shown[m[0]] = Date.now();
}).observe(document.body, {subtree: true, childList: true, characterData: true}));
"""


def bench_latency(n: int, tmp: Path, gap: float = 0.0) -> dict[str, Any]:
    from playwright.sync_api import sync_playwright

    from shared.keys import Keys
    from shared.messages import Alert
    from shared.transport import put

    zport, uport = free_port(), free_port()
    center = Center("--mode", "peer", "--listen", f"tcp/127.0.0.1:{zport}", "--ui-port", str(uport),
                    "--db", str(tmp / "latency.db"))
    try:
        url = center.wait_for("control center map:").split(": ", 1)[1].strip()
        center.wait_for("control center ready")
        keys, samples, wire = Keys(), [], []
        with _session(zport) as session, sync_playwright() as pw:
            browser = _browser(pw)
            page = browser.new_context(viewport={"width": 1200, "height": 900}).new_page()
            frames: list[tuple[float, bytes]] = []  # (perf_counter when playwright hands it over, payload)
            page.on("websocket", lambda ws: ws.on("framereceived", lambda payload: frames.append(
                (time.perf_counter(), payload if isinstance(payload, bytes) else payload.encode()))))
            page.add_init_script(DOM_WATCH)
            page.goto(url, wait_until="load", timeout=60_000)
            for k in range(n + 1):
                summary = f"bench alert {k} {os.urandom(4).hex()}"
                alert = Alert(alert_id=f"g1_9-{k + 1}", robot_id="g1_9", stamp=time.time(), hazard="fire",
                              severity=0.5, stage=1, position=(5.0 + k, 20.0, 0.5), summary=summary)
                time.sleep(gap)
                t0, wall0 = time.perf_counter(), time.time()
                put(session, keys.alert(alert.alert_id), alert)
                page.wait_for_function(f"() => document.body.innerText.includes({json.dumps(summary)})",
                                       timeout=30_000)
                shown_ms = page.evaluate("s => window.__shown[s]", summary) - wall0 * 1000
                needle = summary.encode()
                arrived = next((t for t, payload in frames if needle in _viser_frame(payload)), None)
                if k:  # the first one warms up the panel
                    samples.append(shown_ms)
                    if arrived is not None:
                        wire.append((arrived - t0) * 1000)
            browser.close()
    finally:
        center.stop()
    return {"n": len(samples), "gap_s": gap, "median_ms": statistics.median(samples), "p95_ms": _pct(samples, 0.95),
            "min_ms": min(samples), "max_ms": max(samples),
            "to_websocket_n": len(wire), "to_websocket_median_ms": statistics.median(wire) if wire else None,
            "to_websocket_p95_ms": _pct(wire, 0.95) if wire else None,
            "samples_ms": [round(x, 1) for x in samples], "to_websocket_ms": [round(x, 1) for x in wire]}


# ----------------------------------------------------------------------------- (b) storm


def storm_sender(port: int, robots: int, first: int, rate: float, duration: float, state_dir: Path,
                 drain: float) -> None:
    """Subprocess side of the storm: `robots` AlertSenders on one session; prints one JSON line.

    It raises alerts round-robin at `rate` in all, never faster, and stops raising after
    `duration` even if behind (the achieved rate is reported), then pumps until drained.
    """
    from robot_agent.action.alerts import AlertSender
    from shared.keys import Keys

    keys = Keys()
    with _session(port) as session:
        senders = [AlertSender(session, keys, f"g1_{i}", state_dir=state_dir / f"g1_{i}")
                   for i in range(first, first + robots)]
        time.sleep(1.0)  # let the subscribers meet
        sent = 0
        start = time.monotonic()
        while (now := time.monotonic()) - start < duration:
            due = int(rate * (now - start))
            while sent < due and time.monotonic() - start < duration:
                s = senders[sent % robots]
                i = int(s.robot_id.split("_")[1])
                s.raise_alert("fire", (2.0 + 2.5 * i, 5.0 + (sent % 7), 0.5), stamp=time.time(), severity=0.4,
                              stage=1, summary=f"storm {sent}")
                sent += 1
            for s in senders:
                s.pump(time.time())
            time.sleep(0.005)
        raised_for = time.monotonic() - start
        drain_start = time.monotonic()
        while time.monotonic() - drain_start < drain:
            for s in senders:
                s.pump(time.time())
            if not any(s.unreceipted for s in senders):
                break
            time.sleep(0.05)
        left = sum(len(s.unreceipted) for s in senders)
        print(json.dumps({"sent": sent, "raise_seconds": raised_for, "drain_seconds": time.monotonic() - drain_start,
                          "unreceipted": left, "cpu_s": time.process_time()}), flush=True)
        for s in senders:
            s.close()


def bench_storm(robots: int, rate: float, duration: float, tmp: Path, procs: int, drain: float) -> dict[str, Any]:
    zport, db = free_port(), tmp / "storm.db"
    center = Center("--headless", "--mode", "peer", "--listen", f"tcp/127.0.0.1:{zport}", "--db", str(db),
                    "--log-level", "WARNING")
    try:
        center.wait_for("control center ready")
        per = [robots // procs + (k < robots % procs) for k in range(procs)]
        senders = [subprocess.Popen(
            [sys.executable, __file__, "--storm-sender", str(zport), "--robots", str(n), "--first", str(sum(per[:k])),
             "--rate", str(rate * n / robots), "--duration", str(duration), "--drain", str(drain),
             "--state-dir", str(tmp / "outboxes")],
            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for k, n in enumerate(per) if n]
        parts = []
        for p in senders:
            out, err = p.communicate(timeout=duration + drain + 60)
            if p.returncode:
                raise RuntimeError(f"storm sender failed:\n{out}\n{err[-3000:]}")
            parts.append(json.loads(out.strip().splitlines()[-1]))
        result = {"sender_processes": len(parts), "sent": sum(r["sent"] for r in parts),
                  "raise_seconds": max(r["raise_seconds"] for r in parts),
                  "drain_seconds": max(r["drain_seconds"] for r in parts),
                  "unreceipted": sum(r["unreceipted"] for r in parts),
                  "sender_cpu_s": sum(r["cpu_s"] for r in parts),
                  "center_peak_rss_mib": center.peak_rss() / MIB}
    finally:
        center.stop()
    with sqlite3.connect(db) as conn:
        stored = conn.execute("SELECT COUNT(*) FROM alerts").fetchone()[0]
        incidents = conn.execute("SELECT COUNT(*) FROM incidents").fetchone()[0]
    result.update(robots=robots, target_rate=rate, stored=stored, incidents=incidents,
                  lost=result["sent"] - stored, sent_rate=result["sent"] / result["raise_seconds"])
    return result


# ----------------------------------------------------------------------------- (c) map rate


def state_publisher(port: int, robots: int, rate: float, duration: float) -> None:
    """Subprocess side of (c): 20 robots' tokens and RobotStates, walking in circles."""
    from shared.keys import Keys
    from shared.messages import Pose2D, RobotState, Twist2D
    from shared.transport import put

    keys = Keys()
    with _session(port) as session:
        tokens = [session.liveliness().declare_token(keys.alive(f"g1_{i}")) for i in range(robots)]
        start = time.monotonic()
        print("publishing", flush=True)
        # Robot i sends at i / robots of each period: real robots' clocks are not in phase.
        slot = 1.0 / (rate * robots)
        for n in itertools.count():
            if (t := n * slot) >= duration:
                break
            time.sleep(max(0.0, start + t - time.monotonic()))
            i = n % robots
            a = 0.3 * t + i
            x, y = 5.0 + 2.5 * i, 10.0 + 3.0 * math.sin(a)
            put(session, keys.state(f"g1_{i}"), RobotState(
                robot_id=f"g1_{i}", stamp=time.time(), pose=Pose2D(x=x, y=y, yaw=math.remainder(a, math.tau)), twist=Twist2D(vx=0.5),
                mode="patrol", task_id="", goal_checkpoint="", battery=0.8))
        for tok in tokens:
            tok.undeclare()


def bench_map_rate(robots: int, seconds: float, tmp: Path) -> list[dict[str, Any]]:
    from playwright.sync_api import sync_playwright

    zport, uport = free_port(), free_port()
    center = Center("--mode", "peer", "--listen", f"tcp/127.0.0.1:{zport}", "--ui-port", str(uport),
                    "--db", str(tmp / "map.db"), "--log-level", "WARNING")
    rows = []
    try:
        url = center.wait_for("control center map:").split(": ", 1)[1].strip()
        with sync_playwright() as pw:
            browser = _browser(pw)
            page = browser.new_context(viewport={"width": 1200, "height": 900}).new_page()
            frames: list[tuple[float, int]] = []

            def on_ws(ws) -> None:
                ws.on("framereceived", lambda payload: frames.append((time.monotonic(), len(payload))))

            page.on("websocket", on_ws)
            page.goto(url, wait_until="load", timeout=60_000)
            page.wait_for_timeout(3000)  # the initial scene

            def window(label: str, n: int) -> None:
                t0 = time.monotonic()
                page.wait_for_timeout(seconds * 1000)
                t1 = time.monotonic()
                got = [b for t, b in frames if t0 <= t < t1]
                rows.append({"robots": n, "label": label, "seconds": t1 - t0, "frames_per_s": len(got) / (t1 - t0),
                             "kib_per_s": sum(got) / 1024 / (t1 - t0)})

            window("no robots", 0)
            pub = subprocess.Popen([sys.executable, __file__, "--state-publisher", str(zport), "--robots",
                                    str(robots), "--duration", str(seconds + 15)], cwd=REPO,
                                   stdout=subprocess.PIPE, text=True)
            try:
                assert pub.stdout is not None and pub.stdout.readline().strip() == "publishing"
                page.wait_for_timeout(4000)  # robots appear on the map
                window(f"{robots} robots at 10 Hz", robots)
            finally:
                pub.terminate()
                pub.wait(10)
            browser.close()
    finally:
        center.stop()
    return rows


# ----------------------------------------------------------------------------- report


def report(res: dict[str, Any]) -> str:
    a, s = res["latency"], res["storm"]
    lines = [
        (f"| alert published -> in the browser's DOM (n = {a['n']}) | median {a['median_ms']:.0f} ms | "
         f"p95 {a['p95_ms']:.0f} ms | min {a['min_ms']:.0f} / max {a['max_ms']:.0f} ms |"),
        "",
        ("| storm | robots (processes) | target / achieved rate (alerts/s) | sent | stored | lost "
         "| unreceipted after drain | drain (s) | incidents | center VmHWM (MiB) |"),
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        (f"| {s['raise_seconds']:.0f} s | {s['robots']} ({s['sender_processes']}) | "
         f"{s['target_rate']:.0f} / {s['sent_rate']:.0f} | {s['sent']} | {s['stored']} | {s['lost']} | "
         f"{s['unreceipted']} | {s['drain_seconds']:.1f} | {s['incidents']} | {s['center_peak_rss_mib']:.0f} |"),
        "",
        "| map (browser websocket frames) | window (s) | frames/s | KiB/s |",
        "|---|---:|---:|---:|",
    ]
    lines += [f"| {m['label']} | {m['seconds']:.1f} | {m['frames_per_s']:.1f} | {m['kib_per_s']:.1f} |"
              for m in res["map"]]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--alerts", type=int, default=30)
    ap.add_argument("--gap", type=float, default=0.0, help="latency: seconds between one alert shown and the next sent")
    ap.add_argument("--robots", type=int, default=20)
    ap.add_argument("--rate", type=float, default=1000.0, help="storm alerts/s in all (or states/s per robot)")
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--drain", type=float, default=60.0)
    ap.add_argument("--map-seconds", type=float, default=10.0)
    ap.add_argument("--only", choices=("latency", "storm", "map"), action="append")
    ap.add_argument("--json", metavar="PATH")
    ap.add_argument("--storm-sender", type=int, metavar="PORT", help=argparse.SUPPRESS)
    ap.add_argument("--state-publisher", type=int, metavar="PORT", help=argparse.SUPPRESS)
    ap.add_argument("--sender-procs", type=int, default=4, help="subprocesses the storm's senders share")
    ap.add_argument("--first", type=int, default=0, help=argparse.SUPPRESS)
    ap.add_argument("--state-dir", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.storm_sender:
        storm_sender(args.storm_sender, args.robots, args.first, args.rate, args.duration, args.state_dir,
                     args.drain)
        return
    if args.state_publisher:
        state_publisher(args.state_publisher, args.robots, 10.0, args.duration)
        return
    only = set(args.only or ("latency", "storm", "map"))
    res: dict[str, Any] = {"machine": f"{platform.node()} {platform.machine()}, {os.cpu_count()} CPUs, "
                                      f"Python {platform.python_version()}",
                           "date": time.strftime("%a %d %b %Y %H:%M:%S UTC", time.gmtime()),
                           "load_before": os.getloadavg()[0]}
    with tempfile.TemporaryDirectory(prefix="bench_alerts_") as d:
        tmp = Path(d)
        if "latency" in only:
            res["latency"] = bench_latency(args.alerts, tmp, args.gap)
            print("latency", json.dumps(res["latency"]), flush=True)
        if "storm" in only:
            res["storm"] = bench_storm(args.robots, args.rate, args.duration, tmp, args.sender_procs, args.drain)
            print("storm", json.dumps(res["storm"]), flush=True)
        if "map" in only:
            res["map"] = bench_map_rate(args.robots, args.map_seconds, tmp)
            print("map", json.dumps(res["map"]), flush=True)
    res["load_after"] = os.getloadavg()[0]
    if only == {"latency", "storm", "map"}:
        print(report(res))
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=2) + "\n")


if __name__ == "__main__":
    main()
