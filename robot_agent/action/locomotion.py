"""The locomotion interface of the agent (L6): velocity commands in, the body walks."""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

import zenoh

from shared.codec import encode
from shared.g1 import G1_MAX_LATERAL_SPEED, G1_MAX_YAW_RATE, G1_PATROL_SPEED
from shared.keys import Keys
from shared.messages import Twist2D, VelocityCommand
from shared.transport import declare_publisher

LOCOMOTION_BACKENDS = ("kinematic", "policy")


class Locomotion(Protocol):
    """Takes body-frame velocity commands (vx, vy in m/s, wz in rad/s)."""

    last: Twist2D
    """The last velocity commanded, as clamped."""

    def command(self, vx: float, vy: float, wz: float, stamp: float) -> None:
        """Ask the body to walk at this velocity until the next command."""

    def fallen(self, pelvis_z: float) -> bool:
        """Whether the robot is down, given the odometry's pelvis height (m)."""

    def close(self) -> None:
        """Release what the backend declared."""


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

    def fallen(self, pelvis_z: float) -> bool:
        """Never: the body's own controller keeps it up (the simulator's kinematic walker cannot fall)."""
        return False

    def close(self) -> None:
        self._publisher.undeclare()


def make_locomotion(name: str, session: zenoh.Session, keys: Keys, robot_id: str,
                    policy: str | Path | None = None) -> Locomotion:
    """The locomotion backend by name.

    Args:
        name: one of LOCOMOTION_BACKENDS.
        session, keys, robot_id: the agent's wire and robot.
        policy: `policy` backend: the exported policy file (default: the committed one).

    Raises:
        ValueError: for an unknown backend or an unusable policy file.
    """
    if name == "kinematic":
        return VelocityLocomotion(session, keys, robot_id)
    if name == "policy":
        # Imported here: it builds on VelocityLocomotion, defined above.
        from robot_agent.action.policy_locomotion import (
            DEFAULT_POLICY,
            PolicyLocomotion,
            load_policy,
        )

        return PolicyLocomotion(session, keys, robot_id, load_policy(policy or DEFAULT_POLICY))
    raise ValueError(f"unknown locomotion backend {name!r} (available: {', '.join(LOCOMOTION_BACKENDS)})")
