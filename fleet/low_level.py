"""The plant's motor bus on the wire, for `--locomotion policy`: LowState out, LowCmd in, at 50 Hz.

At every control step of `fleet.dynamics.DynamicsLocomotion` (its `controller`), `LowLevelLink`
publishes each robot's `LowState` on `robot/{id}/sensor/lowstate`, stamped with the fleet
time of that step, then waits for the `LowCmd`s that answer it (the same stamp, on
`robot/{id}/cmd/low`) and hands each new one to the motor drivers:

- under `--sync`, from every robot whose agent takes part in the ticks, for up to
  `sync_timeout` wall seconds (a late command keeps the previous one and the run is no longer
  a function of the seed, so the wait is long, as the simulator's wait for velocity commands);
- in real time, for up to one control period of wall time, and only from robots that sent a
  command within the last `live_window` fleet seconds (a robot without an agent never holds
  the plant up).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

import numpy as np
import zenoh

from fleet.dynamics import DynamicsLocomotion, MotorCommand
from shared import locomotion_policy as lp
from shared.codec import encode
from shared.keys import Keys
from shared.messages import LOW_MAX_Q, LOW_MAX_QD, LowCmd, LowState
from shared.transport import DropCounter, declare_publisher, typed_handler, wait_matched

log = logging.getLogger(__name__)


class LowLevelLink:
    """Publishes LowStates and applies the LowCmds answering them; one per simulator.

    Args:
        session: the simulator's zenoh session.
        keys: the site's keys.
        locomotion: the dynamics backend; the link becomes its `controller`.
        stamp: fleet time of a physics time (s since start).
        participants: under --sync, the participants of the ticks now (robot ids among them
            are waited for); None in real time.
        drops: counts bad commands.
        sync_timeout: wall seconds to wait for a participant's command under --sync.
        live_window: real time: fleet seconds since its last command for which a robot is waited for.
    """

    def __init__(self, session: zenoh.Session, keys: Keys, locomotion: DynamicsLocomotion,
                 stamp: Callable[[float], float], participants: Callable[[], set[str]] | None,
                 drops: DropCounter, *, sync_timeout: float = 30.0, live_window: float = 0.5) -> None:
        self._loco = locomotion
        self._keys = keys
        self._stamp = stamp
        self._participants = participants
        self._sync_timeout = sync_timeout
        self._live_window = live_window
        self._drops = drops
        self._robots = locomotion.robot_ids
        self._pubs = {rid: declare_publisher(session, keys.sensor(rid, "lowstate")) for rid in self._robots}
        self._cond = threading.Condition()
        self._latest: dict[str, LowCmd] = {}
        self._applied: dict[str, float] = {}
        self.late = 0
        """Exchanges in which some robot's command did not come in time."""
        self._sub = session.declare_subscriber(keys.cmd_low("*"), typed_handler(LowCmd, self._on_cmd, drops))
        locomotion.controller = self.exchange

    def wait_subscribers(self, timeout: float) -> bool:
        """Wait until every robot's LowState has a subscriber (see shared.transport.wait_matched)."""
        return wait_matched(list(self._pubs.values()), timeout)

    def _on_cmd(self, key: str, cmd: LowCmd) -> None:
        if self._keys.robot_of(key) != cmd.robot_id or cmd.robot_id not in self._pubs:
            log.warning("dropped LowCmd for %s on %s", cmd.robot_id, key)
            self._drops.count += 1
            return
        with self._cond:
            held = self._latest.get(cmd.robot_id)
            if held is None or cmd.stamp >= held.stamp:
                self._latest[cmd.robot_id] = cmd
                self._cond.notify_all()

    def exchange(self, t: float) -> None:
        """One control step: every robot's LowState out, the answering LowCmds in and applied."""
        stamp = self._stamp(t)
        for rid in self._robots:
            q, qd, quat, gyro = self._loco.low_state(rid)
            # Sensors saturate as real encoders and gyros do: a violent crash never makes a bad message.
            self._pubs[rid].put(encode(LowState(
                robot_id=rid, stamp=stamp, q=_saturate(q, LOW_MAX_Q), qd=_saturate(qd, LOW_MAX_QD),
                imu_quat=tuple(quat.tolist()), imu_gyro=_saturate(gyro, LOW_MAX_QD))))
        with self._cond:
            if self._participants is not None:
                waited = self._participants() & set(self._robots)
                timeout = self._sync_timeout
            else:
                waited = {r for r, c in self._latest.items() if stamp - c.stamp <= self._live_window}
                timeout = lp.CONTROL_DT

            def missing() -> set[str]:
                return {r for r in waited if r not in self._latest or self._latest[r].stamp < stamp}

            start = time.monotonic()
            self._cond.wait_for(lambda: not missing(), timeout)
            late = missing()
            latest = dict(self._latest)
        if late:
            self.late += 1
            if self._participants is not None:
                log.warning("t=%.2f: no LowCmd from %s after %.1f s; keeping their previous one", t,
                            ", ".join(sorted(late)), time.monotonic() - start)
        for rid, cmd in latest.items():
            if cmd.stamp > self._applied.get(rid, -np.inf):
                self._applied[rid] = cmd.stamp
                self._loco.apply(rid, MotorCommand(np.asarray(cmd.q), np.asarray(cmd.kp), np.asarray(cmd.kd)))

    def close(self) -> None:
        self._loco.controller = None
        self._sub.undeclare()
        for pub in self._pubs.values():
            pub.undeclare()


def _saturate(values: np.ndarray, limit: float) -> tuple[float, ...]:
    return tuple(np.clip(np.nan_to_num(values), -limit, limit).tolist())
