"""L6 actuation: signed requests to the plant's building-management system (BMS).

`BmsClient.request(action, target, value)` signs a `BmsRequest` with this robot's key
(`shared.signing`), sends it as a query on `bms/request` and returns the BMS's `BmsReply`.
When no reply comes it sends the same request once more: the BMS answers a repeat with its
first reply and never acts twice. A timeout, a missing or a malformed reply comes back as a
`BmsReply` with `ok` False and the reason, never as an exception: the reasoner reads it as an
observation. `state()` is the newest `BmsState` heard, on `bms/state` or in a reply; in
lockstep (--sync) only states published before the current tick count, since whether the
simulator's state of this very tick has arrived yet is a race.

Request ids are `{sender}-{n}`; `n` comes from `{state_dir}/bms_seq`, written before the id is
used, so a restarted robot never reuses one. docs/PROTOCOL.md ("The building-management
system") is the contract.
"""

from __future__ import annotations

import logging
import math
import os
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path

import zenoh

from robot_agent.action.alerts import default_state_dir
from shared.codec import WireError, decode, encode
from shared.keys import Keys
from shared.messages import BmsReply, BmsRequest, BmsState
from shared.signing import sign
from shared.transport import DropCounter, typed_handler

log = logging.getLogger(__name__)

SEQ_FILE = "bms_seq"


class RequestIds:
    """`{sender}-{n}` with n persisted in a file before each id is handed out."""

    def __init__(self, sender: str, path: Path) -> None:
        self.sender, self.path = sender, path
        self._next: int | None = None

    def take(self) -> str:
        """The next id; its successor is on disk (fsync'd) before it is returned."""
        if self._next is None:
            try:
                self._next = int(self.path.read_text(encoding="ascii").strip())
            except FileNotFoundError:
                self._next = 1
            except (OSError, ValueError) as exc:  # jump past any count a robot can have reached
                self._next = int(time.time())
                log.error("%s unreadable (%s); BMS request ids continue from %d", self.path, exc, self._next)
        n, self._next = self._next, self._next + 1
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            tmp = self.path.with_name(f".{self.path.name}.tmp")
            with open(tmp, "w", encoding="ascii") as f:
                f.write(f"{self._next}\n")
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.path)
        except OSError as exc:  # acting on the plant matters more; ids stay unique in this run
            log.error("BMS request sequence not saved to %s: %s", self.path, exc)
        return f"{self.sender}-{n}"


class BmsClient:
    """This robot's signed line to the plant's BMS.

    Args:
        session: the agent's zenoh session.
        keys: the site's keys.
        sender: this robot's id, as in the BMS's key file.
        key: this robot's secret key.
        clock: fleet time now (the agent's tick stamp), the requests' stamp.
        timeout_s: wall seconds to wait for a reply, per attempt.
        state_dir: where the request sequence lives; default ~/.cache/safeguard/{sender}.
        attempts: sends of the same request before giving up (2: one retry).
        lockstep: the agent runs under --sync (see `state`).
    """

    def __init__(self, session: zenoh.Session, keys: Keys, sender: str, key: bytes,
                 clock: Callable[[], float], timeout_s: float = 2.0, *,
                 state_dir: str | Path | None = None, attempts: int = 2, lockstep: bool = False) -> None:
        if not (math.isfinite(timeout_s) and timeout_s > 0) or attempts < 1:
            raise ValueError(f"timeout_s must be > 0 and attempts >= 1, got {timeout_s}, {attempts}")
        self.session, self.keys, self.sender = session, keys, sender
        self._key, self.clock, self.timeout_s, self.attempts = key, clock, timeout_s, attempts
        self.lockstep = lockstep
        self.ids = RequestIds(sender, Path(state_dir or default_state_dir(sender)) / SEQ_FILE)
        self.drops = DropCounter()
        self._lock = threading.Lock()
        self._replied: BmsState | None = None
        self._published: deque[BmsState] = deque(maxlen=4)  # one a second: a tick sees at most two
        self._sub = session.declare_subscriber(keys.bms_state, typed_handler(
            BmsState, lambda _k, s: self._heard(s), self.drops))

    def request(self, action: str, target: str = "", value: float = 0.0) -> BmsReply:
        """Ask the BMS for one action (shared.messages.BMS_ACTIONS) and return its reply.

        Never raises for a bad argument, a lost or a malformed reply: those come back with
        `ok` False and `error` saying what went wrong.
        """
        request_id = self.ids.take()
        try:
            if not 0.0 <= value <= 1.0:  # NaN fails too
                raise ValueError(f"value {value} outside 0..1")
            request = sign(BmsRequest(request_id=request_id, sender=self.sender, action=action, target=target,
                                      value=float(value), stamp=self.clock()), self._key)
        except (ValueError, TypeError) as exc:
            return self._failed(request_id, f"request not sent: {exc}")
        payload = encode(request)
        error = ""
        for _ in range(self.attempts):
            reply, error = self._send(payload, request_id)
            if reply is not None:
                with self._lock:
                    if self._replied is None or reply.state.stamp >= self._replied.stamp:
                        self._replied = reply.state
                (log.info if reply.ok else log.warning)("BMS %s %s %s: %s", request_id, action, target,
                                                        "done" if reply.ok else reply.error)
                return reply
            if not error.startswith("no reply"):
                break  # the BMS answered, badly: asking again gets the same answer
        log.warning("BMS %s %s %s: %s", request_id, action, target, error)
        return self._failed(request_id, error)

    def _send(self, payload: bytes, request_id: str) -> tuple[BmsReply | None, str]:
        """(the reply, "") or (None, what went wrong) for one query."""
        problems = []
        try:
            for answer in self.session.get(self.keys.bms_request, payload=payload, timeout=self.timeout_s):
                if answer.ok is None:
                    problems.append(f"the BMS failed: {answer.err.payload.to_string()[:200]}")
                    continue
                try:
                    reply = decode(answer.ok.payload.to_bytes(), BmsReply)
                except WireError as exc:
                    problems.append(f"malformed reply from the BMS: {exc}")
                    continue
                if reply.request_id != request_id:
                    problems.append(f"the BMS answered {reply.request_id} instead of {request_id}")
                    continue
                return reply, ""
        except zenoh.ZError as exc:
            return None, f"no reply from the BMS: the request was not sent ({exc})"
        return None, problems[0] if problems else f"no reply from the BMS within {self.timeout_s:g} s"

    def _failed(self, request_id: str, error: str) -> BmsReply:
        return BmsReply(request_id=request_id, ok=False, error=error[:256], stamp=max(self.clock(), 0.0))

    def _heard(self, state: BmsState) -> None:
        with self._lock:
            self._published.append(state)

    def state(self) -> BmsState | None:
        """The newest BmsState heard (on bms/state or in a reply), None before any."""
        now = self.clock()
        with self._lock:
            heard = [s for s in self._published if not self.lockstep or s.stamp < now]
            known = [s for s in (self._replied, *heard) if s is not None]
        return max(known, key=lambda s: s.stamp, default=None)

    def close(self) -> None:
        """Undeclare the state subscriber."""
        self._sub.undeclare()
