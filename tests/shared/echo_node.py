"""A separate process for the transport test: echoes VelocityCommands back as Odometry."""

from __future__ import annotations

import sys
import threading

from shared.keys import Keys
from shared.messages import Odometry, Pose2D, VelocityCommand
from shared.transport import DropCounter, TransportConfig, open_session, put, typed_handler


def main() -> None:
    keys = Keys()
    done = threading.Event()
    with open_session(TransportConfig(mode="client", connect=(sys.argv[1],))) as session:
        def echo(_key: str, cmd: VelocityCommand) -> None:
            put(session, keys.sensor(cmd.robot_id, "odom"),
                Odometry(robot_id=cmd.robot_id, stamp=cmd.stamp, pose=Pose2D(x=cmd.twist.vx),
                         twist=cmd.twist))
            if cmd.stamp <= 0.1:  # the test's last command
                done.set()

        drops = DropCounter()
        with session.declare_subscriber(keys.cmd_vel("*"), typed_handler(VelocityCommand, echo, drops)):
            print("ready", flush=True)
            done.wait(60)


if __name__ == "__main__":
    main()
