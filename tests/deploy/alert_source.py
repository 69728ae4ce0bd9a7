"""Raises test alerts through a robot's real AlertSender, for the partition test.

    python -m tests.deploy.alert_source --robot g1_1 --state-dir DIR --count N --every S \\
        --status FILE [zenoh flags]

Raises one alert every S seconds until N are raised, pumps the sender (re-sends, receipts)
every 0.1 s, and appends {"t", "raised", "pending"} to FILE (a JSON line) whenever either
changes. Exits 0 once all N are raised and receipted.
"""

from __future__ import annotations

import argparse
import json
import time

from robot_agent.action.alerts import AlertSender
from shared.keys import Keys
from shared.transport import add_transport_args, open_session, transport_from_args


def main() -> int:
    parser = argparse.ArgumentParser(prog="python -m tests.deploy.alert_source")
    parser.add_argument("--robot", required=True)
    parser.add_argument("--state-dir", required=True)
    parser.add_argument("--count", type=int, required=True)
    parser.add_argument("--every", type=float, required=True)
    parser.add_argument("--status", required=True)
    parser.add_argument("--site", default="default")
    add_transport_args(parser, default_mode="client")
    args = parser.parse_args()
    with open(args.status, "a", encoding="utf-8") as status, open_session(transport_from_args(args)) as session:
        sender = AlertSender(session, Keys(args.site), args.robot, state_dir=args.state_dir)
        raised, last, next_alert = 0, None, time.monotonic()
        while raised < args.count or sender.unreceipted:
            now = time.monotonic()
            if raised < args.count and now >= next_alert:
                sender.raise_alert("smoke", (10.0 + raised, 5.0, 0.0), stamp=time.time(), severity=0.3,
                                   summary=f"partition test alert {raised}")
                raised += 1
                next_alert += args.every
            sender.pump(time.time())
            if (raised, len(sender.unreceipted)) != last:
                last = (raised, len(sender.unreceipted))
                status.write(json.dumps({"t": now, "raised": raised, "pending": last[1]}) + "\n")
                status.flush()
            time.sleep(0.1)
        sender.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
