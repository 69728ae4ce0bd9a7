"""deploy/: the zenoh configs load, make_certs.sh issues working certificates, mutual TLS holds.

The TLS tests open a real router session from deploy/zenoh/router.json5 and client sessions
from deploy/zenoh/client.json5, with only the certificate paths and endpoints rewritten
(through Config.insert_json5) to a temporary directory and a free loopback port.
"""

from __future__ import annotations

import contextlib
import json
import queue
import shutil
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from tests.support.procs import REPO, free_port

DEPLOY = REPO / "deploy"
ROUTER_JSON5 = DEPLOY / "zenoh" / "router.json5"
CLIENT_JSON5 = DEPLOY / "zenoh" / "client.json5"
MAKE_CERTS = DEPLOY / "certs" / "make_certs.sh"
TLS = "transport/link/tls/"
KEY = "safeguard/default/robot/g1_0/hello"
"""A key the access control lets robot g1_0 publish on."""

needs_openssl = pytest.mark.skipif(shutil.which("openssl") is None, reason="openssl not installed")


def as_dict(config: zenoh.Config) -> dict:
    """The config as zenoh understood it (str() renders the whole tree as JSON)."""
    return json.loads(str(config))


def make_certs(out: Path, *robots: str) -> Path:
    subprocess.run(["bash", str(MAKE_CERTS), "-o", str(out), *robots], check=True,
                   capture_output=True, text=True, timeout=60)
    return out


def set_json(config: zenoh.Config, key: str, value: object) -> None:
    config.insert_json5(key, json.dumps(value))


def router_config(certs: Path, port: int) -> zenoh.Config:
    config = zenoh.Config.from_file(str(ROUTER_JSON5))
    set_json(config, "listen/endpoints", [f"tls/127.0.0.1:{port}"])
    set_json(config, TLS + "root_ca_certificate", str(certs / "ca.pem"))
    set_json(config, TLS + "listen_certificate", str(certs / "router.pem"))
    set_json(config, TLS + "listen_private_key", str(certs / "router.key"))
    return config


def client_config(ca: Path, port: int, cert: Path | None) -> zenoh.Config:
    """client.json5 aimed at the test router; `cert` None drops the client certificate."""
    config = zenoh.Config.from_file(str(CLIENT_JSON5))
    # localhost is in the router certificate's subjectAltName, so name verification stays on.
    set_json(config, "connect/endpoints", [f"tls/localhost:{port}"])
    set_json(config, TLS + "root_ca_certificate", str(ca))
    if cert is None:
        set_json(config, TLS + "enable_mtls", False)
        set_json(config, TLS + "connect_certificate", None)
        set_json(config, TLS + "connect_private_key", None)
    else:
        set_json(config, TLS + "connect_certificate", str(cert))
        set_json(config, TLS + "connect_private_key", str(cert.with_suffix(".key")))
    return config


@contextlib.contextmanager
def open_router(config: zenoh.Config) -> Iterator[queue.Queue[bytes]]:
    """A router session subscribed to KEY; yields what it receives."""
    got: queue.Queue[bytes] = queue.Queue()
    with zenoh.open(config) as router, \
            router.declare_subscriber(KEY, lambda s: got.put(s.payload.to_bytes())):
        yield got


@pytest.fixture
def tls_router(tmp_path: Path) -> Iterator[tuple[Path, int, queue.Queue[bytes]]]:
    """A TLS router session from router.json5; yields (certs dir, port, what it receives)."""
    certs = make_certs(tmp_path / "certs", "g1_0")
    port = free_port()
    with open_router(router_config(certs, port)) as got:
        yield certs, port, got


def exchange(config: zenoh.Config, got: queue.Queue[bytes], seconds: float) -> bytes | None:
    """Open a client session and publish until the router receives it; None if it never does.

    Publishing repeatedly covers the time the router's subscription takes to reach a new client.
    """
    try:
        session = zenoh.open(config)
    except zenoh.ZError:
        return None  # the TLS handshake was refused: no session at all
    with session:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            session.put(KEY, b"hello from g1_0")
            try:
                return got.get(timeout=0.1)
            except queue.Empty:
                continue
    return None


def test_configs_load_with_tls_and_no_multicast() -> None:
    router = as_dict(zenoh.Config.from_file(str(ROUTER_JSON5)))
    client = as_dict(zenoh.Config.from_file(str(CLIENT_JSON5)))
    assert router["mode"] == "router"
    assert router["listen"]["endpoints"] == ["tls/0.0.0.0:7447"]
    assert client["mode"] == "client"
    assert all(e.startswith("tls/") for e in client["connect"]["endpoints"])
    for cfg in (router, client):
        tls = cfg["transport"]["link"]["tls"]
        assert cfg["scouting"]["multicast"]["enabled"] is False
        assert cfg["transport"]["link"]["protocols"] == ["tls"]
        assert tls["enable_mtls"] is True
        assert tls["root_ca_certificate"] == "/etc/safeguard/certs/ca.pem"
    assert router["transport"]["link"]["tls"]["listen_private_key"].startswith("/etc/safeguard/certs/")
    assert client["transport"]["link"]["tls"]["connect_private_key"].startswith("/etc/safeguard/certs/")
    assert client["transport"]["link"]["tls"]["verify_name_on_connect"] is True


@needs_openssl
def test_make_certs_issues_a_chain_with_subject_alt_names(tmp_path: Path) -> None:
    certs = make_certs(tmp_path, "g1_0", "g1_1")
    names = {p.name for p in certs.iterdir()}
    for who in ("ca", "router", "control_center", "g1_0", "g1_1"):
        assert {f"{who}.pem", f"{who}.key"} <= names
    for who in ("router", "control_center", "g1_0", "g1_1"):
        subprocess.run(["openssl", "verify", "-CAfile", str(certs / "ca.pem"), str(certs / f"{who}.pem")],
                       check=True, capture_output=True)
    san = subprocess.run(["openssl", "x509", "-in", str(certs / "g1_1.pem"), "-noout", "-ext", "subjectAltName"],
                         check=True, capture_output=True, text=True).stdout
    assert "DNS:g1_1" in san
    bad = subprocess.run(["bash", str(MAKE_CERTS), "-o", str(tmp_path), "no/slash"], check=False, capture_output=True)
    assert bad.returncode != 0


@needs_openssl
def test_mutual_tls_client_exchanges_a_message(tls_router: tuple[Path, int, queue.Queue[bytes]]) -> None:
    certs, port, got = tls_router
    assert exchange(client_config(certs / "ca.pem", port, certs / "g1_0.pem"), got, 10.0) == b"hello from g1_0"


@needs_openssl
def test_client_without_a_certificate_cannot_exchange(tls_router: tuple[Path, int, queue.Queue[bytes]]) -> None:
    certs, port, got = tls_router
    assert exchange(client_config(certs / "ca.pem", port, None), got, 3.0) is None
    assert got.empty()
    # Control: the same client config does get through to a router without mutual TLS, so
    # the refusal above is the router's doing, not a broken client config.
    port2 = free_port()
    lax = router_config(certs, port2)
    set_json(lax, TLS + "enable_mtls", False)
    set_json(lax, "access_control/enabled", False)  # it would refuse a client with no name
    with open_router(lax) as got2:
        assert exchange(client_config(certs / "ca.pem", port2, None), got2, 10.0) == b"hello from g1_0"


@needs_openssl
def test_certificate_from_another_ca_cannot_exchange(tmp_path: Path,
                                                     tls_router: tuple[Path, int, queue.Queue[bytes]]) -> None:
    certs, port, got = tls_router
    other = make_certs(tmp_path / "other-site", "g1_0")
    # Trusts our router but presents a robot certificate from another site's CA.
    assert exchange(client_config(certs / "ca.pem", port, other / "g1_0.pem"), got, 3.0) is None
    assert got.empty()


@needs_openssl
def test_router_program_and_agent_flags_work_with_the_deploy_files(tmp_path: Path) -> None:
    """`python -m shared.router --zenoh-config router.json5` and a client set up the way
    robot_agent's flags do it (--zenoh-config client.json5 --tls-root-ca/--tls-cert/--tls-key)."""
    from shared.transport import TransportConfig, open_session
    from tests.support.procs import process, wait_port

    certs = make_certs(tmp_path / "certs", "g1_0")
    port = free_port()
    text = ROUTER_JSON5.read_text(encoding="utf-8")
    assert "/etc/safeguard/certs" in text and "tls/0.0.0.0:7447" in text
    config = tmp_path / "router.json5"
    config.write_text(text.replace("/etc/safeguard/certs", str(certs))
                      .replace("tls/0.0.0.0:7447", f"tls/127.0.0.1:{port}"), encoding="utf-8")
    with process("-m", "shared.router", "--zenoh-config", str(config)):
        wait_port(port)
        got: queue.Queue[bytes] = queue.Queue()
        flags = {"mode": "client", "connect": (f"tls/localhost:{port}",), "config_file": str(CLIENT_JSON5),
                 "tls_root_ca": str(certs / "ca.pem")}
        robot = TransportConfig(**flags, tls_cert=str(certs / "g1_0.pem"), tls_key=str(certs / "g1_0.key"))
        center = TransportConfig(**flags, tls_cert=str(certs / "control_center.pem"),
                                 tls_key=str(certs / "control_center.key"))
        with open_session(center) as cc, cc.declare_subscriber(KEY, lambda s: got.put(s.payload.to_bytes())):
            assert exchange(robot.to_zenoh(), got, 10.0) == b"hello from g1_0"
