"""The locomotion interface of the agent (L6): velocity commands in, the body walks."""

from __future__ import annotations

from typing import Protocol

import zenoh

from shared.g1 import G1_MAX_LATERAL_SPEED, G1_MAX_YAW_RATE, G1_PATROL_SPEED
from shared.codec import encode
from shared.keys import Keys
from shared.messages import Twist2D, VelocityCommand
from shared.transport import declare_publisher


class Locomotion(Protocol):
    """Takes body-frame velocity commands (vx, vy in m/s, wz in rad/s)."""

    def command(self, vx: float, vy: float, wz: float, stamp: float) -> None:
        """Ask the body to walk at this velocity until the next command."""


class VelocityLocomotion:
    """The `kinematic` backend: the body's own controller (the simulator's kinematic walker,
    or Unitree's locomotion service on hardware) tracks velocity commands sent over Zenoh."""

    def __init__(self, session: zenoh.Session, keys: Keys, robot_id: str) -> None:
        self._publisher = declare_publisher(session, keys.cmd_vel(robot_id))
        self._robot_id = robot_id
        self.last = Twist2D()

    def command(self, vx: float, vy: float, wz: float, stamp: float) -> None:
        # Clamp here too: the receiver clamps as well, but the agent should never ask for more.
        self.last = Twist2D(
            vx=max(-0.5, min(G1_PATROL_SPEED, vx)),
            vy=max(-G1_MAX_LATERAL_SPEED, min(G1_MAX_LATERAL_SPEED, vy)),
            wz=max(-G1_MAX_YAW_RATE, min(G1_MAX_YAW_RATE, wz)),
        )
        self._publisher.put(encode(VelocityCommand(robot_id=self._robot_id, stamp=stamp, twist=self.last)))


def make_locomotion(name: str, session: zenoh.Session, keys: Keys, robot_id: str) -> Locomotion:
    """The locomotion backend by name."""
    if name == "kinematic":
        return VelocityLocomotion(session, keys, robot_id)
    raise ValueError(f"unknown locomotion backend {name!r} (available: kinematic)")
