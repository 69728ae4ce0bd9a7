"""A watcher for the multi-host tests: writes every robot state and task it sees, one JSON line each.

    python -m tests.deploy.probe --out FILE [zenoh flags]

Each line: {"t": monotonic seconds, "key", "type", "robot_id", "task_id", and for a RobotState
"mode", "x", "y" and the velocity it last commanded, "vx", "wz"}. The machine's monotonic clock is shared by every network namespace, so
the test can line these up with the moments it cut and mended a link.
"""

from __future__ import annotations

import argparse
import json
import signal
import threading
import time

import zenoh

from shared.codec import WireError, decode
from shared.keys import Keys
from shared.messages import PatrolTask, RobotState
from shared.transport import add_transport_args, open_session, transport_from_args


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m tests.deploy.probe")
    parser.add_argument("--out", required=True)
    parser.add_argument("--site", default="default")
    add_transport_args(parser, default_mode="client")
    args = parser.parse_args()
    keys = Keys(args.site)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    lock = threading.Lock()
    with open(args.out, "a", encoding="utf-8") as out, open_session(transport_from_args(args)) as session:
        def on_sample(sample: zenoh.Sample) -> None:
            try:
                msg = decode(sample.payload.to_bytes())
            except WireError:
                return
            if not isinstance(msg, (RobotState, PatrolTask)):
                return
            row = {"t": time.monotonic(), "key": str(sample.key_expr), "type": type(msg).__name__,
                   "robot_id": msg.robot_id, "task_id": msg.task_id}
            if isinstance(msg, RobotState):
                row.update(mode=msg.mode, x=msg.pose.x, y=msg.pose.y, vx=msg.twist.vx, wz=msg.twist.wz)
            with lock:
                out.write(json.dumps(row) + "\n")
                out.flush()

        with session.declare_subscriber(keys.state("*"), on_sample), \
                session.declare_subscriber(keys.task("*"), on_sample):
            print("probe ready", flush=True)
            stop.wait()


if __name__ == "__main__":
    main()
