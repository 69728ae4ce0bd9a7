"""The fleet clock: real time, or the simulator's ticks in sync mode.

In sync mode (like CARLA's synchronous mode) the simulator publishes `ClockTick` n and waits
until every participant (each process holding a `sim/participant/{name}` liveliness token)
has published `TickDone` n. Each participant handles tick n with the data that arrived
before it, so a seed fixes the run.
"""

from __future__ import annotations

import queue
import threading
import time
from typing import Protocol

import zenoh

from shared.keys import Keys
from shared.messages import ClockTick, TickDone
from shared.transport import DropCounter, put, typed_handler


class Clock(Protocol):
    """The time source a process loop runs on."""

    def wait_tick(self, timeout: float) -> ClockTick | None:
        """Block until the next tick; None if none came within `timeout` seconds."""

    def tick_done(self, tick: int) -> None:
        """Report that this process has finished handling `tick`."""

    def close(self) -> None:
        """Release what the clock declared."""


class RealtimeClock:
    """Ticks every `period` seconds of wall time; stamps are Unix time."""

    def __init__(self, period: float) -> None:
        if period <= 0:
            raise ValueError("period must be positive")
        self.period = period
        self._tick = 0
        self._next = time.monotonic()

    def wait_tick(self, timeout: float) -> ClockTick | None:
        delay = self._next - time.monotonic()
        if delay > timeout:
            time.sleep(timeout)
            return None
        if delay > 0:
            time.sleep(delay)
        # Skip ticks we fell behind on rather than bursting to catch up.
        self._next = max(self._next + self.period, time.monotonic())
        tick = ClockTick(tick=self._tick, stamp=time.time(), sync=False)
        self._tick += 1
        return tick

    def tick_done(self, tick: int) -> None:
        pass

    def close(self) -> None:
        pass


class SyncClock:
    """Follows the simulator's `sim/clock` and acknowledges each tick."""

    def __init__(self, session: zenoh.Session, keys: Keys, participant: str) -> None:
        self._session = session
        self._keys = keys
        self._participant = participant
        self._ticks: queue.Queue[ClockTick] = queue.Queue()
        self._last = -1
        self.drops = DropCounter()
        self._sub = session.declare_subscriber(
            keys.clock, typed_handler(ClockTick, lambda _k, t: self._ticks.put(t), self.drops)
        )
        self._token = session.liveliness().declare_token(keys.sync_participant(participant))

    def wait_tick(self, timeout: float) -> ClockTick | None:
        deadline = time.monotonic() + timeout
        while True:
            try:
                tick = self._ticks.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                return None
            if tick.tick > self._last:  # the simulator re-sends a tick someone has not finished
                self._last = tick.tick
                return tick

    def tick_done(self, tick: int) -> None:
        put(self._session, self._keys.tick_done(self._participant),
            TickDone(participant=self._participant, tick=tick))

    def close(self) -> None:
        self._token.undeclare()
        self._sub.undeclare()


class TickBarrier:
    """The simulator's side of sync mode: who takes part, and who has finished which tick."""

    def __init__(self, session: zenoh.Session, keys: Keys) -> None:
        self._cond = threading.Condition()
        self._participants: set[str] = set()
        self._done: dict[str, int] = {}
        self.drops = DropCounter()
        prefix_len = len(keys.sync_participant("*")) - 1

        def on_token(sample: zenoh.Sample) -> None:
            name = str(sample.key_expr)[prefix_len:]
            with self._cond:
                if sample.kind == zenoh.SampleKind.PUT:
                    self._participants.add(name)
                else:
                    self._participants.discard(name)
                self._cond.notify_all()

        def on_done(_key: str, msg: TickDone) -> None:
            with self._cond:
                self._done[msg.participant] = max(msg.tick, self._done.get(msg.participant, -1))
                self._cond.notify_all()

        self._token_sub = session.liveliness().declare_subscriber(
            keys.sync_participant("*"), on_token, history=True
        )
        self._done_sub = session.declare_subscriber(
            keys.tick_done("*"), typed_handler(TickDone, on_done, drops=self.drops)
        )

    @property
    def participants(self) -> set[str]:
        with self._cond:
            return set(self._participants)

    def wait_participants(self, expected: int, timeout: float) -> bool:
        """Wait until at least `expected` participants are present."""
        with self._cond:
            return self._cond.wait_for(lambda: len(self._participants) >= expected, timeout)

    def wait_done(self, tick: int, timeout: float) -> set[str]:
        """Wait until every present participant has finished `tick`; returns the laggards.

        A participant that disappears stops being waited for, so a crashed agent cannot
        freeze the simulation.
        """
        with self._cond:
            # Only those present when the tick went out were sent it; a late joiner starts
            # with the next tick.
            expected = set(self._participants)

        def laggards() -> set[str]:
            return {p for p in expected & self._participants if self._done.get(p, -1) < tick}

        with self._cond:
            self._cond.wait_for(lambda: not laggards(), timeout)
            return laggards()

    def close(self) -> None:
        self._token_sub.undeclare()
        self._done_sub.undeclare()
