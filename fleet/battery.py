"""The simulated battery of a G1: drains with distance walked and time, charges on a dock.

A G1 carries a ~9000 mAh pack and walks for about two hours on it. We model the state of
charge as a fraction of the capacity and the draw as a current:

    drain per second = idle_ma / 3600 / capacity_mah                 (standing, computers on)
    drain per metre  = (walk_ma - idle_ma) / 3600 / walk_speed / capacity_mah

so that walking at `walk_speed` draws `walk_ma` in all: with the defaults, 4500 mA, empty in
9000 / 4500 = 2 h. A robot whose base stands within `dock_radius` of a dock is on the charger:
the charger powers it and charges the pack at `charge_ma`, and nothing drains. The level is
clamped to 0..1; a flat robot stands still (the simulator ignores its velocity commands).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

SECONDS_PER_HOUR = 3600.0


@dataclass(frozen=True)
class BatteryConfig:
    """One robot's battery and charger."""

    capacity_mah: float = 9000.0
    """Pack capacity, mAh (the G1's 9000 mAh)."""
    idle_ma: float = 1500.0
    """Current drawn standing (balance control and computers), mA."""
    walk_ma: float = 4500.0
    """Current drawn walking at `walk_speed`, idle draw included, mA: two hours on a full pack."""
    walk_speed: float = 1.0
    """Speed, m/s, at which `walk_ma` is drawn; the extra draw over idle goes by distance."""
    charge_ma: float = 4500.0
    """Charging current on a dock, mA: empty to full in two hours."""
    dock_radius: float = 0.75
    """Metres from a dock's position within which the robot is on its charger (more than the
    0.5 m within which a robot stops at a goal)."""
    drain_scale: float = 1.0
    """Multiplies both drain rates: > 1 empties the battery faster (tests, short scenarios)."""
    charge_scale: float = 1.0
    """Multiplies the charging rate."""
    initial: float = 1.0
    """State of charge at the start, 0..1."""

    def __post_init__(self) -> None:
        positive = {"capacity_mah": self.capacity_mah, "walk_speed": self.walk_speed,
                    "dock_radius": self.dock_radius}
        for name, value in positive.items():
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"battery {name} must be > 0, got {value}")
        rates = {"idle_ma": self.idle_ma, "walk_ma": self.walk_ma, "charge_ma": self.charge_ma,
                 "drain_scale": self.drain_scale, "charge_scale": self.charge_scale}
        for name, value in rates.items():
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"battery {name} must be >= 0, got {value}")
        if self.walk_ma < self.idle_ma:
            raise ValueError(f"battery walk_ma ({self.walk_ma}) must be at least idle_ma ({self.idle_ma})")
        if not 0.0 <= self.initial <= 1.0:
            raise ValueError(f"battery initial must be 0..1, got {self.initial}")

    @property
    def drain_per_second(self) -> float:
        """Fraction of a full pack drawn per second standing."""
        return self.drain_scale * self.idle_ma / SECONDS_PER_HOUR / self.capacity_mah

    @property
    def drain_per_metre(self) -> float:
        """Fraction of a full pack drawn per metre walked, over the idle draw."""
        return (self.drain_scale * (self.walk_ma - self.idle_ma) / SECONDS_PER_HOUR / self.walk_speed
                / self.capacity_mah)

    @property
    def charge_per_second(self) -> float:
        """Fraction of a full pack charged per second on a dock."""
        return self.charge_scale * self.charge_ma / SECONDS_PER_HOUR / self.capacity_mah


class Battery:
    """One robot's state of charge, advanced once per control tick.

    Args:
        config: capacity, rates and the charger's reach.
        docks: (x, y) of every dock of the facility, metres.
        odometer: the robot's distance walked so far, metres (what `update` gets is cumulative).
    """

    def __init__(self, config: BatteryConfig, docks: Sequence[tuple[float, float]], odometer: float = 0.0) -> None:
        self.config = config
        self.docks = tuple((float(x), float(y)) for x, y in docks)
        self.level = config.initial
        """State of charge, 0..1."""
        self.charging = False
        """True while the robot stood on a dock during the latest update."""
        self._odometer = odometer

    @property
    def empty(self) -> bool:
        """True when the battery is flat."""
        return self.level <= 0.0

    def on_dock(self, position: Sequence[float]) -> bool:
        """True if a base at (x, y) is within reach of a dock's charger."""
        return any(math.dist(position, d) <= self.config.dock_radius for d in self.docks)

    def update(self, dt: float, odometer: float, position: Sequence[float]) -> float:
        """Advance by `dt` seconds in which the odometer reached `odometer` and the base ended
        at (x, y) `position`; returns the new level."""
        walked = max(0.0, odometer - self._odometer)
        self._odometer = odometer
        self.charging = self.on_dock(position)
        c = self.config
        if self.charging:
            delta = c.charge_per_second * dt
        else:
            delta = -(c.drain_per_second * dt + c.drain_per_metre * walked)
        self.level = min(1.0, max(0.0, self.level + delta))
        return self.level
