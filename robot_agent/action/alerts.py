"""L6 alerts: raise an alert and keep sending it until the control center has stored it.

`AlertSender.raise_alert(...)` gives the alert the id `{robot_id}-{seq}`, where `seq` comes
from a small file (`{state_dir}/next_seq`) written before the id is used, so ids never repeat
across restarts. The alert goes into an on-disk outbox (`{state_dir}/outbox/{alert_id}.msgpack`,
the wire encoding) and out on `alert/{alert_id}`; `pump(now)` re-publishes every alert still
in the outbox, 1 s after the first send and then with the interval doubling up to 5 s, until
its `AlertReceipt` arrives, when the file is deleted. An agent restarted with alerts in its
outbox sends them again at once. Acknowledgements of this robot's alerts (`alert/{id}/ack`)
are logged and handed to a callback.

Zenoh callbacks only enqueue; `pump` (called each agent step) does the work. Nothing is
written to disk until the first alert is raised.
"""

from __future__ import annotations

import logging
import os
import queue
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import zenoh

from shared.codec import WireError, decode, encode
from shared.keys import Keys
from shared.messages import Alert, AlertAck, AlertReceipt
from shared.transport import BLOCK, DropCounter, typed_handler

log = logging.getLogger(__name__)

FIRST_RETRY = 1.0
"""Seconds after the first send before the first re-send."""
MAX_RETRY = 5.0
"""Longest interval between re-sends."""


def default_state_dir(robot_id: str) -> Path:
    """~/.cache/safeguard/{robot_id}."""
    return Path.home() / ".cache" / "safeguard" / robot_id


def _write_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


@dataclass
class _Pending:
    alert: Alert
    payload: bytes
    due: float
    interval: float
    sends: int = 0


class AlertSender:
    """Raises this robot's alerts and delivers them at least once.

    Args:
        session: the agent's zenoh session.
        keys: the site's keys.
        robot_id: this robot.
        state_dir: where the sequence number and the outbox live; default
            ~/.cache/safeguard/{robot_id}.
        on_ack: called with each `AlertAck` for one of this robot's alerts (from `pump`).

    Attributes:
        acks: alert id -> its acknowledgement, as received.
        receipts: alert id -> its receipt, for alerts receipted since start.
    """

    def __init__(self, session: zenoh.Session, keys: Keys, robot_id: str, *,
                 state_dir: str | Path | None = None,
                 on_ack: Callable[[AlertAck], None] | None = None) -> None:
        self.session, self.keys, self.robot_id = session, keys, robot_id
        self.state_dir = Path(state_dir) if state_dir else default_state_dir(robot_id)
        self.outbox = self.state_dir / "outbox"
        self.on_ack = on_ack
        self.acks: dict[str, AlertAck] = {}
        self.receipts: dict[str, AlertReceipt] = {}
        self.drops = DropCounter()
        # The subscriptions take "{robot_id}-" and anything; this keeps exactly its own ids.
        self._own = re.compile(rf"^{re.escape(robot_id)}-\d+$")
        self._inbox: queue.SimpleQueue[AlertReceipt | AlertAck] = queue.SimpleQueue()
        self._pending: dict[str, _Pending] = {}
        self._next_seq: int | None = None
        self._load_outbox()
        self._subs = [
            session.declare_subscriber(keys.alert_receipt(of_robot=robot_id),
                                       typed_handler(AlertReceipt, self._on_msg, self.drops)),
            session.declare_subscriber(keys.alert_ack(of_robot=robot_id),
                                       typed_handler(AlertAck, self._on_msg, self.drops)),
        ]

    # ------------------------------------------------------------- state on disk

    def _load_outbox(self) -> None:
        if not self.outbox.is_dir():
            return
        for path in sorted(self.outbox.glob("*.msgpack")):
            try:
                alert = decode(path.read_bytes(), Alert)
            except (OSError, WireError) as exc:
                log.error("outbox file %s unreadable, kept aside: %s", path, exc)
                path.rename(path.with_suffix(".bad"))
                continue
            self._pending[alert.alert_id] = _Pending(alert, encode(alert), due=-float("inf"), interval=FIRST_RETRY)
        if self._pending:
            log.info("%d unreceipted alerts in the outbox: sending them again", len(self._pending))

    def _take_seq(self) -> int:
        seq_file = self.state_dir / "next_seq"
        if self._next_seq is None:
            try:
                self._next_seq = int(seq_file.read_text(encoding="ascii").strip())
            except FileNotFoundError:
                self._next_seq = 1
            except (OSError, ValueError) as exc:
                # Never reuse an id the control center may already hold: jump past any count
                # this robot can have reached.
                self._next_seq = max([int(time.time()), *(self._seq_of(a) + 1 for a in self._pending)])
                log.error("%s unreadable (%s); alert numbers continue from %d", seq_file, exc, self._next_seq)
            self._next_seq = max([self._next_seq, *(self._seq_of(a) + 1 for a in self._pending)])
        seq = self._next_seq
        self.state_dir.mkdir(parents=True, exist_ok=True)
        _write_atomic(seq_file, f"{seq + 1}\n".encode("ascii"))  # before the id is used
        self._next_seq = seq + 1
        return seq

    @staticmethod
    def _seq_of(alert_id: str) -> int:
        return int(alert_id.rsplit("-", 1)[1])

    # ------------------------------------------------------------- raising

    def raise_alert(self, hazard: str, position: Sequence[float], *, stamp: float, severity: float = 0.0,
                    stage: int = 0, summary: str = "", rgb_jpeg: bytes = b"", thermal_jpeg: bytes = b"",
                    trace: Sequence[str] = ()) -> str:
        """Raise an alert at fleet time `stamp`; it is on disk and on the wire when this returns."""
        alert_id = f"{self.robot_id}-{self._take_seq()}"
        alert = Alert(alert_id=alert_id, robot_id=self.robot_id, stamp=stamp, hazard=hazard, severity=severity,
                      stage=stage, position=tuple(float(v) for v in position), summary=summary,  # type: ignore[arg-type]
                      rgb_jpeg=rgb_jpeg, thermal_jpeg=thermal_jpeg, trace=list(trace))
        payload = encode(alert)
        self.outbox.mkdir(parents=True, exist_ok=True)
        _write_atomic(self.outbox / f"{alert_id}.msgpack", payload)
        pending = self._pending[alert_id] = _Pending(alert, payload, due=stamp, interval=FIRST_RETRY)
        self._send(pending, stamp)
        log.info("alert %s raised: %s, severity %.2f at (%.1f, %.1f)", alert_id, hazard, severity,
                 alert.position[0], alert.position[1])
        return alert_id

    @property
    def unreceipted(self) -> list[str]:
        """Alert ids still waiting for a receipt."""
        return sorted(self._pending)

    # ------------------------------------------------------------- the loop

    def pump(self, now: float) -> None:
        """Take in receipts and acks, then re-send what is due (call every step)."""
        while True:
            try:
                msg = self._inbox.get_nowait()
            except queue.Empty:
                break
            if isinstance(msg, AlertReceipt):
                self._receipted(msg)
            else:
                self._acknowledged(msg)
        for pending in list(self._pending.values()):
            if now >= pending.due:
                self._send(pending, now)

    def _send(self, pending: _Pending, now: float) -> None:
        try:
            self.session.put(self.keys.alert(pending.alert.alert_id), pending.payload, congestion_control=BLOCK)
        except zenoh.ZError as exc:
            log.warning("alert %s not sent: %s", pending.alert.alert_id, exc)
        if pending.sends:
            pending.interval = min(MAX_RETRY, pending.interval * 2)
        pending.sends += 1
        pending.due = now + pending.interval

    def _on_msg(self, _key: str, msg: AlertReceipt | AlertAck) -> None:
        if self._own.match(msg.alert_id):
            self._inbox.put(msg)

    def _receipted(self, receipt: AlertReceipt) -> None:
        self.receipts.setdefault(receipt.alert_id, receipt)
        if self._pending.pop(receipt.alert_id, None) is None:
            return
        try:
            (self.outbox / f"{receipt.alert_id}.msgpack").unlink()
        except FileNotFoundError:
            pass
        log.info("alert %s stored by the control center as part of %s", receipt.alert_id, receipt.incident_id)

    def _acknowledged(self, ack: AlertAck) -> None:
        if ack.alert_id in self.acks:
            return
        self.acks[ack.alert_id] = ack
        log.info("alert %s acknowledged by %s%s", ack.alert_id, ack.operator, f": {ack.note}" if ack.note else "")
        if self.on_ack is not None:
            self.on_ack(ack)

    def close(self) -> None:
        """Undeclare the subscribers; the outbox stays on disk for the next start."""
        for sub in self._subs:
            sub.undeclare()
        self._subs.clear()
