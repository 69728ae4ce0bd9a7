"""Zenoh sessions: one factory for every process, from command-line flags or a config file."""

from __future__ import annotations

import argparse
import json
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TypeVar

import zenoh

from shared.codec import WireError, decode, encode

log = logging.getLogger(__name__)
M = TypeVar("M")

MODES = ("peer", "client", "router")


@dataclass(frozen=True)
class TransportConfig:
    """How a process joins the Zenoh network.

    Attributes:
        mode: "peer", "client" or "router".
        connect: endpoints to connect to, e.g. "tcp/127.0.0.1:7447" or "tls/host:7447".
        listen: endpoints to listen on.
        config_file: a zenoh JSON5 config file; the flags above override what it sets.
        tls_root_ca: CA certificate (PEM) that peers' certificates must chain to.
        tls_cert: this process's certificate (PEM), for mutual TLS.
        tls_key: this process's private key (PEM).
        user: user name for zenoh's user-password authentication.
        password: password for it.
        multicast_scouting: discover peers by UDP multicast; off by default so that a
            process only talks to the endpoints it was given.
        shared_memory: let zenoh hand payloads over 3 KiB to processes on the same machine
            through shared memory. Off by default: every receiver (the router, the control
            center) maps and locks each sender's 16 MiB pool for as long as it runs, and keeps it
            after that sender exits (eclipse-zenoh/zenoh#2787), which put 280 MiB of every
            process's resident memory under 20 agents on one machine; payloads handed over that
            way also skip the link's TLS. Across machines it never applies.
    """

    mode: str = "peer"
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    config_file: str | None = None
    tls_root_ca: str | None = None
    tls_cert: str | None = None
    tls_key: str | None = None
    user: str | None = None
    password: str | None = None
    multicast_scouting: bool = False
    shared_memory: bool = False
    extra: dict[str, Any] = field(default_factory=dict)
    """Further zenoh config entries, key path to JSON value."""

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"zenoh mode {self.mode!r} not one of {MODES}")
        for endpoint in (*self.connect, *self.listen):
            if "/" not in endpoint:
                raise ValueError(f"zenoh endpoint {endpoint!r} must look like tcp/HOST:PORT")

    def to_zenoh(self) -> zenoh.Config:
        """The zenoh.Config this describes."""
        cfg = zenoh.Config.from_file(self.config_file) if self.config_file else zenoh.Config()
        entries: dict[str, Any] = {"mode": self.mode}
        if not self.multicast_scouting:
            entries["scouting/multicast/enabled"] = False
        entries["transport/shared_memory/enabled"] = self.shared_memory
        if self.connect:
            entries["connect/endpoints"] = list(self.connect)
        if self.listen:
            entries["listen/endpoints"] = list(self.listen)
        if self.tls_root_ca:
            entries["transport/link/tls/root_ca_certificate"] = self.tls_root_ca
        if self.tls_cert and self.tls_key:
            entries["transport/link/tls/connect_certificate"] = self.tls_cert
            entries["transport/link/tls/connect_private_key"] = self.tls_key
            entries["transport/link/tls/listen_certificate"] = self.tls_cert
            entries["transport/link/tls/listen_private_key"] = self.tls_key
            entries["transport/link/tls/enable_mtls"] = True
        if self.user and self.password:
            entries["transport/auth/usrpwd/user"] = self.user
            entries["transport/auth/usrpwd/password"] = self.password
        entries.update(self.extra)
        for key, value in entries.items():
            cfg.insert_json5(key, json.dumps(value))
        return cfg


def add_transport_args(parser: argparse.ArgumentParser, default_mode: str = "peer") -> None:
    """Add the Zenoh flags every process takes."""
    g = parser.add_argument_group("zenoh")
    g.add_argument("--mode", choices=MODES, default=default_mode, help="zenoh session mode")
    g.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="endpoint to connect to (repeatable), e.g. tcp/127.0.0.1:7447")
    g.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="endpoint to listen on (repeatable)")
    g.add_argument("--zenoh-config", default=None, metavar="FILE", help="zenoh JSON5 config file")
    g.add_argument("--tls-root-ca", default=None, metavar="PEM")
    g.add_argument("--tls-cert", default=None, metavar="PEM")
    g.add_argument("--tls-key", default=None, metavar="PEM")
    g.add_argument("--zenoh-user", default=None)
    g.add_argument("--zenoh-password-file", default=None, metavar="FILE",
                   help="file holding the zenoh password (kept off the command line)")
    g.add_argument("--zenoh-shm", action="store_true",
                   help="hand large payloads to processes on this machine through shared memory "
                        "(off: each receiver would keep every sender's 16 MiB pool resident)")


def transport_from_args(args: argparse.Namespace) -> TransportConfig:
    """The TransportConfig that add_transport_args' flags describe."""
    password = None
    if args.zenoh_password_file:
        with open(args.zenoh_password_file, encoding="utf-8") as f:
            password = f.read().strip()
    return TransportConfig(
        mode=args.mode,
        connect=tuple(args.connect),
        listen=tuple(args.listen),
        config_file=args.zenoh_config,
        tls_root_ca=args.tls_root_ca,
        tls_cert=args.tls_cert,
        tls_key=args.tls_key,
        user=args.zenoh_user,
        password=password,
        shared_memory=args.zenoh_shm,
    )


def open_session(config: TransportConfig) -> zenoh.Session:
    """Open a zenoh session; close it (or use it as a context manager) when done."""
    return zenoh.open(config.to_zenoh())


class DropCounter:
    """Counts messages dropped for failing validation, by key prefix.

    `DropCounter.total` counts the drops of every counter in the process: what a process
    reports when it stops.
    """

    total = 0

    def __init__(self) -> None:
        self.count = 0

    def drop(self, key: str, error: WireError) -> None:
        self.count += 1
        DropCounter.total += 1
        log.warning("dropped bad message on %s: %s", key, error)


def typed_handler(
    cls: type[M], handler: Callable[[str, M], None], drops: DropCounter
) -> zenoh.handlers.Callback:
    """Wrap `handler(key, message)` as a zenoh callback that decodes and validates `cls`.

    A payload that fails validation is counted in `drops`, logged and dropped; it never
    reaches the handler and never raises into zenoh.

    The callback runs on zenoh's receiving thread, not on a Python thread of its own (zenoh's
    default), so the messages of every such subscriber reach their handlers in the order they
    arrived, across keys: a sync run relies on it (whatever a participant sent before its
    TickDone is in before the next ClockTick). Handlers must therefore be quick and never
    block: they decode, check and enqueue.
    """

    def on_sample(sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        try:
            msg = decode(sample.payload.to_bytes(), cls)
        except WireError as exc:
            drops.drop(key, exc)
            return
        handler(key, msg)

    return zenoh.handlers.Callback(on_sample, indirect=False)


BLOCK = zenoh.CongestionControl.BLOCK
SENSOR_PRIORITY = zenoh.Priority.DATA_LOW
"""Camera and odometry frames go below every other message, so a frame queued behind a slow
link never holds up a command, an alert or a tick (each priority has its own queue)."""


def put(session: zenoh.Session, key: str, msg: Any) -> None:
    """Encode and publish a message; under congestion it waits, it is never dropped.

    zenoh drops a message with its default congestion control when a link's queue is full,
    and a lost command, alert or TickDone changes what happens next (docs/PROTOCOL.md, QoS).
    """
    session.put(key, encode(msg), congestion_control=BLOCK)


def declare_publisher(session: zenoh.Session, key: str) -> zenoh.Publisher:
    """A publisher of events, commands or state: it waits under congestion, as `put` does."""
    return session.declare_publisher(key, congestion_control=BLOCK)


def declare_sensor_publisher(session: zenoh.Session, key: str, *, lossless: bool) -> zenoh.Publisher:
    """A sensor stream: lowest priority; dropped under congestion unless `lossless` (a sync run
    must see every frame to repeat, a real-time one would rather have the next frame)."""
    return session.declare_publisher(key, priority=SENSOR_PRIORITY,
                                     congestion_control=BLOCK if lossless else zenoh.CongestionControl.DROP)


def wait_matched(publishers: list[zenoh.Publisher], timeout: float) -> bool:
    """Wait until every publisher has a matching subscriber; False if some had none in time.

    Sync mode needs it before the first tick: a participant's liveliness token and its
    subscriptions travel separately, so seeing the token does not prove its subscriptions
    have reached us, and a tick-0 message published into the void would change the run.
    """
    deadline = time.monotonic() + timeout
    while not all(p.matching_status.matching for p in publishers):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True
