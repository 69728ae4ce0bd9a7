"""Raises test alerts through robots' real AlertSenders, for the partition, crash and load tests.

    python -m tests.deploy.alert_source --robot g1_1 [--robot g1_2 ...] --state-dir DIR \\
        --count N --every S [--first-seq K] --status FILE [zenoh flags]

Each robot (one AlertSender each, all on this process's one session, state in DIR/ROBOT)
raises one alert every S seconds until it has raised N, its ids starting at ROBOT-K (1000
by default, clear of the agent's own); the robots take turns, so that the process raises
one alert every S / robots seconds. Every sender is pumped (re-sends, receipts) every
0.05 s, and {"t", "raised", "pending"} (all robots together) is appended to FILE (a JSON
line) whenever either changes. Exits 0 once every alert is raised and receipted.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from robot_agent.action.alerts import AlertSender
from shared.keys import Keys
from shared.transport import add_transport_args, open_session, transport_from_args


def main() -> int:
    parser = argparse.ArgumentParser(prog="python -m tests.deploy.alert_source")
    parser.add_argument("--robot", action="append", required=True)
    parser.add_argument("--state-dir", required=True)
    parser.add_argument("--count", type=int, required=True, help="alerts per robot")
    parser.add_argument("--every", type=float, required=True, help="seconds between one robot's alerts")
    parser.add_argument("--first-seq", type=int, default=1000)
    parser.add_argument("--status", required=True)
    parser.add_argument("--site", default="default")
    add_transport_args(parser, default_mode="client")
    args = parser.parse_args()
    total = args.count * len(args.robot)
    with open(args.status, "a", encoding="utf-8") as status, open_session(transport_from_args(args)) as session:
        senders = []
        for robot in args.robot:
            state = Path(args.state_dir) / robot
            state.mkdir(parents=True, exist_ok=True)
            if not (state / "next_seq").exists():
                (state / "next_seq").write_text(f"{args.first_seq}\n")
            senders.append(AlertSender(session, Keys(args.site), robot, state_dir=state))
        raised, last, next_alert = 0, None, time.monotonic()
        while raised < total or any(s.unreceipted for s in senders):
            now = time.monotonic()
            while raised < total and now >= next_alert:
                senders[raised % len(senders)].raise_alert(
                    "smoke", (10.0 + raised % 50, 5.0 + raised // 50 % 20, 0.0), stamp=time.time(), severity=0.3,
                    summary=f"test alert {raised}")
                raised += 1
                next_alert += args.every / len(senders)
            for sender in senders:
                sender.pump(time.time())
            pending = sum(len(s.unreceipted) for s in senders)
            if (raised, pending) != last:
                last = (raised, pending)
                status.write(json.dumps({"t": now, "raised": raised, "pending": pending}) + "\n")
                status.flush()
            time.sleep(0.05)
        for sender in senders:
            sender.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
