"""Several hosts on one machine: network namespaces on one virtual switch (needs root).

`Lab` makes a namespace per host, each with an `eth0` (one address in 10.77.0.0/24) whose
veth peer is a port of a bridge in a switch namespace of its own, so nothing touches the
machine's own network and two runs never share a name. `cut(host)` sets the host's switch
port down (its cable pulled), `mend(host)` up again. Leaving the `with` block (or a failure)
stops every process started with `run` and deletes every namespace; namespaces left by a
run that was killed are deleted by the next one.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path
from types import TracebackType
from typing import Self

from tests.support.procs import REPO, stop

PREFIX = "sgl"
SUBNET = "10.77.0"


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True, timeout=30)


def unavailable() -> str | None:
    """Why namespaces cannot be made here, or None."""
    if os.geteuid() != 0:
        return "needs root for ip netns"
    if shutil.which("ip") is None:
        return "iproute2 (ip) not installed"
    probe = f"{PREFIX}{os.getpid()}-probe"
    try:
        _ip("netns", "add", probe)
        _ip("netns", "del", probe)
    except (subprocess.CalledProcessError, OSError) as exc:
        return f"ip netns unusable: {getattr(exc, 'stderr', '') or exc}"
    return None


def _delete_stale() -> None:
    """Namespaces of earlier runs whose process is gone."""
    out = subprocess.run(["ip", "netns", "list"], check=False, capture_output=True, text=True, timeout=30).stdout
    for name in (line.split()[0] for line in out.splitlines() if line.startswith(PREFIX)):
        pid = name[len(PREFIX):].split("-", 1)[0]
        if pid.isdigit() and not Path(f"/proc/{pid}").exists():
            with contextlib.suppress(subprocess.CalledProcessError):
                _ip("netns", "del", name)


class Lab:
    """Hosts as network namespaces on one bridge.

    Attributes:
        hosts: host name -> its address.
    """

    def __init__(self) -> None:
        self.tag = f"{PREFIX}{os.getpid()}"
        self.switch = f"{self.tag}-switch"
        self.hosts: dict[str, str] = {}
        self._namespaces: list[str] = []
        self._procs: list[subprocess.Popen] = []

    def __enter__(self) -> Self:
        _delete_stale()
        try:
            self._add_namespace(self.switch)
            _ip("-n", self.switch, "link", "add", "br0", "type", "bridge")
            _ip("-n", self.switch, "link", "set", "br0", "up")
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        self.close()

    def _add_namespace(self, name: str) -> None:
        _ip("netns", "add", name)
        self._namespaces.append(name)

    def namespace(self, host: str) -> str:
        return f"{self.tag}-{host}"

    def add_host(self, host: str, last_octet: int) -> str:
        """A host with address 10.77.0.`last_octet`; returns the address."""
        ns, address = self.namespace(host), f"{SUBNET}.{last_octet}"
        self._add_namespace(ns)
        port = self._port(host)
        _ip("link", "add", "eth0", "netns", ns, "type", "veth", "peer", "name", port, "netns", self.switch)
        _ip("-n", self.switch, "link", "set", port, "master", "br0", "up")
        _ip("-n", ns, "addr", "add", f"{address}/24", "dev", "eth0")
        _ip("-n", ns, "link", "set", "eth0", "up")
        _ip("-n", ns, "link", "set", "lo", "up")
        self.hosts[host] = address
        return address

    def _port(self, host: str) -> str:
        return f"p{list(self.hosts).index(host) if host in self.hosts else len(self.hosts)}"

    def cut(self, host: str) -> None:
        """Pull the host's cable: its switch port goes down."""
        _ip("-n", self.switch, "link", "set", self._port(host), "down")

    def mend(self, host: str) -> None:
        _ip("-n", self.switch, "link", "set", self._port(host), "up")

    def prefix(self, host: str) -> list[str]:
        """What goes before a command to run it on `host`."""
        return ["ip", "netns", "exec", self.namespace(host)]

    def run(self, host: str, log: Path, *args: str, env: dict[str, str] | None = None) -> subprocess.Popen:
        """`python *args` on `host` from the repo root, output to `log`; stopped by close()."""
        with open(log, "wb") as out:
            proc = subprocess.Popen([*self.prefix(host), sys.executable, *args], cwd=REPO,
                                    env={**os.environ, **(env or {})}, stdout=out, stderr=subprocess.STDOUT,
                                    start_new_session=True)
        self._procs.append(proc)
        return proc

    def close(self) -> None:
        for proc in self._procs:  # all at once, then wait for each
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGTERM)
        for proc in self._procs:
            stop(proc)
        self._procs.clear()
        for ns in reversed(self._namespaces):
            with contextlib.suppress(subprocess.CalledProcessError):
                _ip("netns", "del", ns)
        self._namespaces.clear()
