"""Test-wide settings and fixtures."""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest
import zenoh

# MuJoCo picks its GL backend on first import: render offscreen through EGL everywhere.
os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture
def peer_link() -> Iterator[tuple[zenoh.Session, zenoh.Session]]:
    """Two real zenoh sessions on loopback, (listening, connected): a center and a robot."""
    from shared.transport import TransportConfig, open_session
    from tests.support import procs

    port = procs.free_port()
    center = open_session(TransportConfig(mode="peer", listen=(f"tcp/127.0.0.1:{port}",)))
    robot = open_session(TransportConfig(mode="peer", connect=(f"tcp/127.0.0.1:{port}",)))
    yield center, robot
    robot.close()
    center.close()
