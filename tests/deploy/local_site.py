"""A site of deploy/make_site.py on this machine's loopback, for the crash and load tests.

The real programs, each its own process: the router on the site's router.json5 (mutual
TLS, access control) listening on one loopback port, and as its TLS clients, each with its
own certificate and deploy/zenoh/client.json5 (which retries the router every 0.5-1 s):
the simulator (`plant`), the control center, the probe (tests/deploy/probe.py, as the
control center) and the robot agents. A test kills any of them and starts it again on the
same endpoint, database or state directory.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

from tests.deploy.fleet import ProbeLog, Processes
from tests.deploy.site import identity_flags, make_site, wait_log
from tests.support.procs import REPO, free_port


class LocalSite:
    """The site's processes on loopback; logs, database and state directories under `root`.

    Args:
        root: an empty directory.
        robots: the site's robot ids (each gets a certificate and a state directory).
    """

    def __init__(self, root: Path, robots: Sequence[str]) -> None:
        self.root, self.robots = root, tuple(robots)
        self.dir = make_site(root / "site", *self.robots)
        self.port = free_port()
        self.db = root / "center.db"
        (root / "logs").mkdir()
        self.procs = Processes(root / "logs")
        self.seen = ProbeLog(root / "logs" / "probe.jsonl")

    @property
    def connect(self) -> str:
        """The endpoint clients dial (localhost is in the router certificate's names)."""
        return f"tls/localhost:{self.port}"

    def state_dir(self, robot: str) -> Path:
        return self.root / robot

    def run(self, name: str, who: str | None, *args: str) -> subprocess.Popen:
        """`python *args` as identity `who` (a client of the router; None: the router itself)."""
        flags = ["--connect", self.connect, *identity_flags(self.dir, who)] if who else []
        with open(self.procs.log(name), "ab") as out:
            proc = subprocess.Popen([sys.executable, *args, *flags], cwd=REPO, stdout=out,
                                    stderr=subprocess.STDOUT, start_new_session=True,
                                    env={**os.environ, "PYTHONUNBUFFERED": "1"})
        return self.procs.add(name, proc)

    def start_router(self, name: str = "router") -> None:
        """The router on the site's port; returns once it listens."""
        self.run(name, None, "-m", "shared.router", "--zenoh-config", str(self.dir / "zenoh" / "router.json5"),
                 "--listen", f"tls/127.0.0.1:{self.port}")
        assert wait_log(self.procs.log(name), "zenoh router listening", timeout=60.0), \
            self.procs.log(name).read_text()

    def start_plant(self, *args: str) -> None:
        """fleet.sim with one body per robot of the site."""
        self.run("plant", "plant", "-m", "fleet.sim", "--robots", str(len(self.robots)), *args)

    def start_center(self, name: str = "center", *args: str) -> None:
        self.run(name, "control_center", "-m", "control_center", "run", "--headless", "--log-level", "INFO",
                 "--db", str(self.db), *args)

    def start_probe(self) -> None:
        self.run("probe", "control_center", "-m", "tests.deploy.probe", "--out", str(self.seen.path))

    def start_agent(self, robot: str, *args: str, name: str | None = None) -> None:
        self.run(name or robot, robot, "-m", "robot_agent", "--id", robot, "--state-dir",
                 str(self.state_dir(robot)), *args)

    def kill(self, name: str, sig: signal.Signals = signal.SIGKILL) -> int:
        """Send `sig` to a process (and its group) and wait for it; returns its exit code."""
        proc = self.procs.remove(name)
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, sig)
        return proc.wait(30)

    def close(self) -> None:
        self.procs.close()
