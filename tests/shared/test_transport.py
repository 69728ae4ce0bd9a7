"""Real Zenoh sessions in separate processes exchange fleet messages through a router."""

from __future__ import annotations

import queue
import time

from shared.codec import encode
from shared.keys import Keys
from shared.messages import Odometry, Twist2D, VelocityCommand
from shared.transport import DropCounter, TransportConfig, open_session, typed_handler, wait_matched
from tests.support.procs import process, router


def test_processes_exchange_messages_through_the_router() -> None:
    keys = Keys()
    got: queue.Queue[Odometry] = queue.Queue()
    drops = DropCounter()
    with router() as ep, process("-m", "tests.shared.echo_node", ep) as echo:
        lines = [echo.stdout.readline() for _ in range(1)]
        while lines[-1] and lines[-1].strip() != "ready" and len(lines) < 50:
            lines.append(echo.stdout.readline())  # zenoh may log before the node is ready
        assert lines[-1].strip() == "ready", lines
        with open_session(TransportConfig(mode="client", connect=(ep,))) as session, \
                session.declare_subscriber(keys.sensor("*", "odom"),
                                           typed_handler(Odometry, lambda _k, m: got.put(m), drops)):
            commands = session.declare_publisher(keys.cmd_vel("g1_0"))
            assert wait_matched([commands], timeout=30)  # the echo node's subscription is known
            time.sleep(0.2)  # and ours has reached the echo node's side of the router
            commands.put(b"\x93garbage")  # dropped by the echo node
            for i in range(20, 0, -1):
                commands.put(encode(VelocityCommand(robot_id="g1_0", stamp=i / 10, twist=Twist2D(vx=i / 100))))
            echoed = [got.get(timeout=30) for _ in range(20)]
            # A bad payload sent straight to our subscriber is counted and dropped too.
            session.put(keys.sensor("g1_9", "odom"), encode(VelocityCommand(
                robot_id="g1_9", stamp=0.0, twist=Twist2D())))
            deadline = time.monotonic() + 5
            while drops.count == 0 and time.monotonic() < deadline:
                time.sleep(0.05)
    assert [o.stamp for o in echoed] == [i / 10 for i in range(20, 0, -1)]
    assert echoed[0].pose.x == 0.2
    assert drops.count == 1
