"""Helpers for the deploy tests: a site from deploy/make_site.py, its router, its clients.

`sent_through` tells whether a put got through the router without asserting anything about
time: it publishes a marker the ACL allows until the marker arrives, then the put under
test, then the marker again. Messages from one session travel one link in order, so once
the second marker is in, the put under test would be in too had the router let it through.
"""

from __future__ import annotations

import contextlib
import queue
import secrets
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import zenoh

from shared.transport import TransportConfig
from tests.support.procs import REPO, stop

DEPLOY = REPO / "deploy"
MAKE_SITE = DEPLOY / "make_site.py"
MAKE_CERTS = DEPLOY / "certs" / "make_certs.sh"
CLIENT_JSON5 = DEPLOY / "zenoh" / "client.json5"
S = "safeguard/default"


def make_site(out: Path, *ids: str, args: tuple[str, ...] = ()) -> Path:
    """deploy/make_site.py into `out`, its configs pointing at `out` itself."""
    subprocess.run([sys.executable, str(MAKE_SITE), "--out", str(out), "--etc", str(out), *args, *ids],
                   check=True, capture_output=True, text=True, timeout=120)
    return out


def make_certs(out: Path, *names: str) -> Path:
    """deploy/certs/make_certs.sh into `out` (which reuses a CA there, or makes one)."""
    subprocess.run(["bash", str(MAKE_CERTS), "-o", str(out), *names], check=True, capture_output=True, timeout=60)
    return out


@contextlib.contextmanager
def site_router(site: Path, listen: str, log: Path, prefix: tuple[str, ...] = ()) -> Iterator[subprocess.Popen]:
    """`python -m shared.router` on the site's router.json5, listening on `listen`, output to `log`.

    `prefix` goes before the command (e.g. `ip netns exec NS`).
    """
    with open(log, "wb") as out:
        proc = subprocess.Popen([*prefix, sys.executable, "-m", "shared.router", "--zenoh-config",
                                 str(site / "zenoh" / "router.json5"), "--listen", listen],
                                cwd=REPO, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        yield proc
    finally:
        stop(proc)


def identity_flags(site: Path, who: str, password: bool = False) -> list[str]:
    """The command-line flags a process of identity `who` takes (client of the site router)."""
    certs = site / "certs"
    flags = ["--mode", "client", "--zenoh-config", str(CLIENT_JSON5), "--tls-root-ca", str(certs / "ca.pem"),
             "--tls-cert", str(certs / f"{who}.pem"), "--tls-key", str(certs / f"{who}.key")]
    if password:
        flags += ["--zenoh-user", who, "--zenoh-password-file", str(site / "passwords" / f"{who}.password")]
    return flags


def client(site: Path, who: str, endpoint: str, *, user: str | None = None,
           password: str | None = None) -> zenoh.Session:
    """A client session of the site router with `who`'s certificate (and a user-password)."""
    certs = site / "certs"
    config = TransportConfig(mode="client", connect=(endpoint,), config_file=str(CLIENT_JSON5),
                             tls_root_ca=str(certs / "ca.pem"), tls_cert=str(certs / f"{who}.pem"),
                             tls_key=str(certs / f"{who}.key"), user=user, password=password)
    return zenoh.open(config.to_zenoh())


class Inbox:
    """What one session receives on a key expression: (key, payload) pairs."""

    def __init__(self, session: zenoh.Session, key: str) -> None:
        self._queue: queue.Queue[tuple[str, bytes]] = queue.Queue()
        self.seen: set[tuple[str, bytes]] = set()
        self._sub = session.declare_subscriber(key, lambda s: self._queue.put((str(s.key_expr), s.payload.to_bytes())))

    def _take(self, timeout: float) -> None:
        with contextlib.suppress(queue.Empty):
            self.seen.add(self._queue.get(timeout=timeout))

    def has(self, key: str, payload: bytes) -> bool:
        while not self._queue.empty():
            self._take(0)
        return (key, payload) in self.seen

    def await_put(self, sender: zenoh.Session, key: str, timeout: float = 15.0) -> None:
        """Publish on `key` from `sender` until it arrives; raise TimeoutError if it never does."""
        payload = secrets.token_bytes(8)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            sender.put(key, payload)
            self._take(0.1)
            if self.has(key, payload):
                return
        raise TimeoutError(f"{key} never arrived")


def sent_through(sender: zenoh.Session, key: str, inbox: Inbox, marker: str) -> bool:
    """Whether a put on `key` from `sender` reaches `inbox` (`marker`: a key it may publish on)."""
    inbox.await_put(sender, marker)
    payload = secrets.token_bytes(8)
    sender.put(key, payload)
    inbox.await_put(sender, marker)
    return inbox.has(key, payload)


def replies(session: zenoh.Session, key: str, timeout: float = 2.0) -> list[bytes]:
    """The payloads of the ok replies to one query."""
    return [r.ok.payload.to_bytes() for r in session.get(key, timeout=timeout) if r.ok is not None]


def wait_log(log: Path, text: str, timeout: float = 15.0) -> bool:
    """Whether `text` appears in the file `log` within `timeout` seconds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if text in log.read_text(encoding="utf-8", errors="replace"):
            return True
        time.sleep(0.1)
    return False
