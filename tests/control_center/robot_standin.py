"""A stand-in robot agent as its own process, for tests that must kill a robot (SIGKILL).

    python -m tests.control_center.robot_standin --connect tcp/127.0.0.1:PORT --id g1_0 --xy 3 3

It opens its own zenoh session, holds the liveliness token keys.alive(id), publishes a
RobotState at 10 Hz reporting the task id of the latest PatrolTask it received (as a robot
agent does), and prints "ready" once declared. It runs until killed.
"""

from __future__ import annotations

import argparse
import signal
import threading
import time

from shared.keys import Keys
from shared.messages import PatrolTask, Pose2D, RobotState, Twist2D
from shared.transport import (
    DropCounter,
    TransportConfig,
    open_session,
    put,
    typed_handler,
)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connect", required=True)
    ap.add_argument("--id", required=True)
    ap.add_argument("--xy", type=float, nargs=2, required=True)
    ap.add_argument("--rate", type=float, default=10.0)
    args = ap.parse_args(argv)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    keys = Keys()
    tasks: list[PatrolTask] = []
    with open_session(TransportConfig(mode="peer", connect=(args.connect,))) as session:
        sub = session.declare_subscriber(keys.task(args.id),
                                         typed_handler(PatrolTask, lambda _k, t: tasks.append(t), DropCounter()))
        token = session.liveliness().declare_token(keys.alive(args.id))
        print("ready", flush=True)
        while not stop.is_set():
            task = tasks[-1] if tasks else None
            put(session, keys.state(args.id), RobotState(
                robot_id=args.id, stamp=time.time(), pose=Pose2D(x=args.xy[0], y=args.xy[1], yaw=0.0),
                twist=Twist2D(), mode="patrol", task_id=task.task_id if task else "",
                goal_checkpoint=task.checkpoints[0] if task and task.checkpoints else "",
                battery=0.9))
            stop.wait(1.0 / args.rate)
        token.undeclare()
        sub.undeclare()


if __name__ == "__main__":
    main()
