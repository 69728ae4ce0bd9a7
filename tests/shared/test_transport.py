"""Real Zenoh sessions in separate processes exchange fleet messages through a router."""

from __future__ import annotations

import queue
import time

import zenoh

from shared.codec import decode, encode
from shared.keys import Keys
from shared.messages import Odometry, Twist2D, VelocityCommand
from shared.transport import (
    DropCounter, TransportConfig, declare_sensor_publisher, open_session, put, typed_handler, wait_matched,
)
from tests.support.procs import endpoint, free_port, process, router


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



def _congest(lossless: bool) -> tuple[list[bytes], list[float]]:
    """400 camera frames and 100 alerts, one alert after every 4th frame, to a subscriber too
    slow for the frames; returns the frames and the alerts' stamps it got."""
    keys = Keys()
    frames: list[bytes] = []
    events: list[float] = []

    def slow(sample: zenoh.Sample) -> None:
        if "/alert/" in str(sample.key_expr):
            events.append(decode(sample.payload.to_bytes()).stamp)
        else:
            frames.append(b"")
        time.sleep(0.002)  # the link backs up behind this callback

    frame = bytes(300_000)
    with router() as ep, \
            open_session(TransportConfig(mode="client", connect=(ep,))) as sub_session, \
            open_session(TransportConfig(mode="client", connect=(ep,))) as pub_session:
        sub = sub_session.declare_subscriber(f"{keys.prefix}/**", slow)
        camera = declare_sensor_publisher(pub_session, keys.sensor("g1_0", "rgbd"), lossless=lossless)
        assert wait_matched([camera], timeout=30)
        for i in range(400):
            camera.put(frame)
            if i % 4 == 0:
                put(pub_session, keys.alert(f"g1_0-{i}"), VelocityCommand(robot_id="g1_0", stamp=float(i),
                                                                         twist=Twist2D()))
        deadline = time.monotonic() + 120
        while len(events) < 100 and time.monotonic() < deadline:
            time.sleep(0.1)
        while lossless and len(frames) < 400 and time.monotonic() < deadline:
            time.sleep(0.1)
        sub.undeclare()
    return frames, events


def test_a_congested_real_time_link_drops_camera_frames_never_an_event() -> None:
    frames, events = _congest(lossless=False)
    assert events == [float(i) for i in range(0, 400, 4)]  # every one, in order
    assert len(frames) < 400  # the link was congested: frames were dropped


def test_a_congested_sync_link_loses_nothing() -> None:
    frames, events = _congest(lossless=True)
    assert events == [float(i) for i in range(0, 400, 4)]
    assert len(frames) == 400


_SENDER = """
import sys, time
from shared.transport import TransportConfig, open_session
with open_session(TransportConfig(connect=(sys.argv[1],), shared_memory=sys.argv[2] == "on")) as s:
    pub = s.declare_publisher("safeguard/default/robot/g1_0/state")
    while True:  # 10 KB payloads, over zenoh's 3 KiB threshold for shared memory
        pub.put(bytes(10_000))
        time.sleep(0.01)
"""


def _locked_kib() -> int:
    """This process's locked memory (VmLck): where zenoh keeps the shared-memory pools it maps."""
    with open("/proc/self/status", encoding="ascii") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmLck:"))


def _locked_growth_receiving(shared_memory: bool) -> int:
    """KiB of locked memory this process gains receiving 50 large payloads from another process."""
    port = free_port()
    got: queue.Queue[int] = queue.Queue()
    before = _locked_kib()
    with open_session(TransportConfig(listen=(endpoint(port),), shared_memory=shared_memory)) as session, \
            session.declare_subscriber("safeguard/default/robot/*/state", lambda s: got.put(len(s.payload))), \
            process("-c", _SENDER, endpoint(port), "on" if shared_memory else "off"):
        sizes = [got.get(timeout=60) for _ in range(50)]
        grown = _locked_kib() - before
    assert sizes == [10_000] * 50
    return grown


def test_large_payloads_from_another_process_leave_no_shared_memory_pool_behind() -> None:
    # zenoh's default would map (and lock) the sender's whole 16 MiB pool here for good.
    assert _locked_growth_receiving(shared_memory=True) >= 8 * 1024  # the measure sees it when it happens
    assert _locked_growth_receiving(shared_memory=False) < 1024


def test_typed_handlers_see_messages_in_arrival_order_across_keys() -> None:
    """What a sync participant sends before its TickDone reaches a peer before the next tick.

    The data handler is slower than the tick handler, as an agent's decoding of a task is
    slower than that of a ClockTick: with zenoh's default delivery (a Python thread per
    subscriber) most ticks overtake their data; typed handlers must keep the arrival order.
    """
    keys = Keys()
    seen: list[tuple[str, float]] = []

    def on(kind: str, slow: bool):
        def handle(_key: str, msg: VelocityCommand) -> None:
            if slow:
                time.sleep(0.0005)
            seen.append((kind, msg.stamp))
        return typed_handler(VelocityCommand, handle, DropCounter())

    n = 200
    with router() as ep, \
            open_session(TransportConfig(mode="client", connect=(ep,))) as receiver, \
            open_session(TransportConfig(mode="client", connect=(ep,))) as sender:
        receiver.declare_subscriber(keys.task("g1_0"), on("data", slow=True))
        receiver.declare_subscriber(keys.clock, on("tick", slow=False))
        data, tick = sender.declare_publisher(keys.task("g1_0")), sender.declare_publisher(keys.clock)
        assert wait_matched([data, tick], timeout=30)
        for i in range(n):
            msg = encode(VelocityCommand(robot_id="g1_0", stamp=float(i), twist=Twist2D()))
            data.put(msg)
            tick.put(msg)
            time.sleep(0.001)
        deadline = time.monotonic() + 30
        while len(seen) < 2 * n and time.monotonic() < deadline:
            time.sleep(0.05)
    assert len(seen) == 2 * n
    assert seen == [(kind, float(i)) for i in range(n) for kind in ("data", "tick")]
