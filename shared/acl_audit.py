"""The router's record of what its access control refused.

zenoh 1.10 enforces `access_control` inside the router and reports each decision only as a
TRACE line of its own logger (`zenoh::net::routing::interceptor::access_control`), among
one line per message it allows. `AclAudit` reads those lines and logs, through Python's
logging, each refused message: the first refusal of one identity, message kind, direction
and key at once, repeats as a count every `summary_every` seconds, so a client that floods
forbidden puts is counted without flooding the log. `capture_zenoh_log` turns zenoh's log
on and routes it (zenoh writes to the process's stdout) through an `AclAudit`.

Two kinds of TRACE lines are not refusals and are skipped: the permissions zenoh computes in
advance for a key a client declares (a burst of one line per message kind right after
"caching permissions for `KEY`", on the same thread), and every "is authorized" line.
"""

from __future__ import annotations

import logging
import os
import re
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import BinaryIO

import zenoh

log = logging.getLogger("shared.acl")

ZENOH_LOG_FILTER = "warn,zenoh::net::routing::interceptor::access_control=trace"
"""zenoh's log filter while auditing: warnings, plus every access-control decision."""

_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_THREAD = re.compile(r"ThreadId\((\d+)\)")
_CACHING = re.compile(r"ACL \((ingress|egress)\): caching permissions for `([^`]*)`")
_SUBJECT_DENIED = re.compile(
    r"(?P<zid>[0-9a-f]+) on (?P<subject>\S+) is unauthorized to (?P<what>.+?) \((?P<flow>ingress|egress)\) on (?P<key>\S*)")
_CACHED_DENIED = re.compile(
    r"Using cached result: (?P<zid>[0-9a-f]+) is unauthorized to (?P<what>.+?) \((?P<flow>ingress|egress)\) on (?P<key>\S*)")
_NO_SUBJECT = re.compile(r"(?P<zid>[0-9a-f]+) did not match any configured ACL subject")
_CN = re.compile(r"CertCommonName\(([^)]*)\)")
_USER = re.compile(r"Username\(([^)]*)\)")


@dataclass(frozen=True)
class Refusal:
    """One kind of refused message.

    Attributes:
        who: the identity, "cn=CN" and/or "user=NAME" (the zenoh id when it has neither).
        what: zenoh's name of the message kind, e.g. "Put", "Query", "Declare Subscriber".
        flow: "ingress" (the client sent it) or "egress" (the router would have sent it to
            the client).
        key: the key expression.
    """

    who: str
    what: str
    flow: str
    key: str

    def describe(self) -> str:
        direction = "from" if self.flow == "ingress" else "to"
        return f"{self.what} on {self.key or '(empty key)'} {direction} {self.who}"


def identity(subject: str, zid: str) -> str:
    """"cn=..., user=..." from zenoh's subject text, or the zenoh id when it names neither."""
    parts = [f"cn={m}" for m in _CN.findall(subject)] + [f"user={m}" for m in _USER.findall(subject)]
    return ", ".join(parts) or zid


@dataclass
class _Burst:
    """The permissions zenoh is computing in advance for one declared key on one thread."""

    flow: str
    key: str
    seen: set[str] = field(default_factory=set)


class AclAudit:
    """Logs the refusals in zenoh's access-control TRACE lines, once each, repeats counted.

    Args:
        summary_every: seconds between the log lines that count repeated refusals.
        clock: time source (monotonic seconds).

    Attributes:
        refused: every refusal seen, with its count.
    """

    def __init__(self, summary_every: float = 10.0, clock: Callable[[], float] = time.monotonic) -> None:
        self.summary_every = summary_every
        self.clock = clock
        self.refused: Counter[Refusal] = Counter()
        self._names: dict[str, str] = {}
        self._bursts: dict[str, _Burst] = {}
        self._repeats: Counter[Refusal] = Counter()
        self._next_summary = clock() + summary_every
        self._lock = threading.Lock()

    def feed(self, line: str) -> None:
        """Take one line of zenoh's log."""
        if "unauthorized" not in line and "caching permissions" not in line and "did not match" not in line:
            return  # the common case: an allowed message
        line = _ANSI.sub("", line)
        thread = _THREAD.search(line)
        tid = thread.group(1) if thread else ""
        with self._lock:
            self._feed(line, tid)

    def _feed(self, line: str, tid: str) -> None:
        if m := _CACHING.search(line):
            self._bursts[tid] = _Burst(m.group(1), m.group(2))
        elif m := _NO_SUBJECT.search(line):
            log.warning("zenoh session %s matches no access-control subject: everything it sends is refused",
                        m.group("zid"))
        elif m := _SUBJECT_DENIED.search(line):
            who = self._names.setdefault(m.group("zid"), identity(m.group("subject"), m.group("zid")))
            burst = self._bursts.get(tid)
            if burst and (burst.flow, burst.key) == (m.group("flow"), m.group("key")) \
                    and m.group("what") not in burst.seen:
                burst.seen.add(m.group("what"))  # computed in advance, not sent
                return
            self._record(Refusal(who, m.group("what"), m.group("flow"), m.group("key")))
        elif m := _CACHED_DENIED.search(line):
            who = self._names.get(m.group("zid"), m.group("zid"))
            self._record(Refusal(who, m.group("what"), m.group("flow"), m.group("key")))

    def _record(self, refusal: Refusal) -> None:
        first = refusal not in self.refused
        self.refused[refusal] += 1
        if first:
            log.warning("refused %s", refusal.describe())
        else:
            self._repeats[refusal] += 1
        self.flush(force=False)

    def flush(self, force: bool = True) -> None:
        """Log the counts of repeated refusals (when due, or now with `force`)."""
        now = self.clock()
        if not force and now < self._next_summary:
            return
        self._next_summary = now + self.summary_every
        for refusal, n in sorted(self._repeats.items(), key=lambda kv: -kv[1]):
            log.warning("refused %s %d more times (%d in all)", refusal.describe(), n, self.refused[refusal])
        self._repeats.clear()


def _pump(source: BinaryIO, audit: AclAudit, passthrough: BinaryIO) -> None:
    for raw in source:
        line = raw.decode("utf-8", "replace")
        if "access_control" in line:
            audit.feed(line)
        else:
            passthrough.write(raw)
            passthrough.flush()


def capture_zenoh_log(audit: AclAudit) -> None:
    """Turn zenoh's log on with `ZENOH_LOG_FILTER` and feed it to `audit`.

    zenoh writes its log to file descriptor 1, so fd 1 becomes a pipe that a daemon thread
    reads: access-control lines go to `audit`, everything else (zenoh's warnings, this
    process's own prints) to the original stdout. Call once, before opening a session.
    """
    read_fd, write_fd = os.pipe()
    stdout = os.fdopen(os.dup(1), "wb")
    os.dup2(write_fd, 1)
    os.close(write_fd)
    threading.Thread(target=_pump, args=(os.fdopen(read_fd, "rb"), audit, stdout),
                     name="acl-audit", daemon=True).start()
    zenoh.init_log_from_env_or(ZENOH_LOG_FILTER)
