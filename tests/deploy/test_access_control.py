"""The access control deploy/make_site.py writes, on a real router with real certificates.

One `python -m shared.router` process runs the generated router.json5 (mutual TLS and
access control) on a loopback port; clients connect with the site's certificates, each
identity its own. A forbidden put must not arrive (see tests/deploy/site.py's
`sent_through`) and the router must log it; the allowed one must arrive.
"""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
import zenoh

from tests.deploy.site import (
    Inbox,
    S,
    client,
    make_certs,
    make_site,
    replies,
    sent_through,
    site_router,
    wait_log,
)
from tests.support.procs import free_port, wait_port

pytestmark = pytest.mark.skipif(shutil.which("openssl") is None, reason="openssl not installed")


@dataclass
class Site:
    dir: Path
    endpoint: str
    log: Path

    def session(self, who: str, **auth: str) -> zenoh.Session:
        return client(self.dir, who, self.endpoint, **auth)

    def logged(self, text: str) -> bool:
        return wait_log(self.log, text)


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Site]:
    root = tmp_path_factory.mktemp("site")
    make_site(root, "g1_0", "g1_1", args=("--operator", "op_ada"))
    make_certs(root / "certs", "visitor")  # signed by the site CA, unknown to its access control
    port = free_port()
    with site_router(root, f"tls/127.0.0.1:{port}", root / "router.log"):
        wait_port(port)
        yield Site(root, f"tls/localhost:{port}", root / "router.log")


@pytest.fixture(scope="module")
def center(site: Site) -> Iterator[zenoh.Session]:
    with site.session("control_center") as session:
        yield session


@pytest.fixture(scope="module")
def g1_0(site: Site) -> Iterator[zenoh.Session]:
    with site.session("g1_0") as session:
        yield session


def test_a_robot_publishes_its_own_keys_alerts_and_notifications(g1_0: zenoh.Session, center: zenoh.Session) -> None:
    inbox = Inbox(center, f"{S}/**")
    marker = f"{S}/robot/g1_0/state"
    assert sent_through(g1_0, f"{S}/robot/g1_0/checkpoint", inbox, marker)
    assert sent_through(g1_0, f"{S}/alert/g1_0-1", inbox, marker)
    assert sent_through(g1_0, f"{S}/notify/maintenance", inbox, marker)


@pytest.mark.parametrize("key", ["robot/g1_1/state", "robot/g1_0/task", "robot/g1_1/goal", "alert/g1_1-3/ack",
                                 "alert/g1_1-3/receipt", "incident/inc-00001", "sim/clock", "bms/state",
                                 "robot/g1_1/sensor/odom"])
def test_a_robot_cannot_publish_for_others(site: Site, g1_0: zenoh.Session, center: zenoh.Session, key: str) -> None:
    inbox = Inbox(center, f"{S}/**")
    assert not sent_through(g1_0, f"{S}/{key}", inbox, f"{S}/robot/g1_0/state")
    assert site.logged(f"refused Put on {S}/{key} from cn=g1_0")


def test_only_the_control_center_tasks_and_acknowledges(site: Site, g1_0: zenoh.Session,
                                                        center: zenoh.Session) -> None:
    inbox = Inbox(g1_0, f"{S}/**")
    marker = f"{S}/robot/g1_0/task"
    assert sent_through(center, f"{S}/alert/g1_0-1/ack", inbox, marker)
    assert sent_through(center, f"{S}/alert/g1_0-1/receipt", inbox, marker)
    assert not sent_through(center, f"{S}/robot/g1_0/state", inbox, marker)  # no posing as a robot
    assert site.logged(f"refused Put on {S}/robot/g1_0/state from cn=control_center")


def test_only_authorized_identities_reach_the_bms(site: Site, g1_0: zenoh.Session) -> None:
    with site.session("plant") as plant, \
            plant.declare_queryable(f"{S}/bms/request", lambda q: q.reply(q.key_expr, b"plant")), \
            site.session("g1_1") as g1_1, \
            g1_1.declare_queryable(f"{S}/bms/request", lambda q: q.reply(q.key_expr, b"fake BMS")), \
            site.session("op_ada") as operator, site.session("control_center") as cc:
        assert site.logged(f"refused Declare Queryable on {S}/bms/request from cn=g1_1")
        assert replies(g1_0, f"{S}/bms/request", timeout=10.0) == [b"plant"]
        assert replies(operator, f"{S}/bms/request") == [b"plant"]
        assert replies(cc, f"{S}/bms/request") == []
        assert site.logged(f"refused Query on {S}/bms/request from cn=control_center")


def test_a_robot_never_receives_another_robots_cameras(site: Site, g1_0: zenoh.Session) -> None:
    with site.session("plant") as plant, site.session("g1_1") as g1_1:
        spy, own = Inbox(g1_0, f"{S}/robot/*/sensor/**"), Inbox(g1_1, f"{S}/robot/g1_1/sensor/**")
        own.await_put(plant, f"{S}/robot/g1_1/sensor/rgbd")
        spy.await_put(plant, f"{S}/robot/g1_0/sensor/rgbd")  # its own, after g1_1's
        assert not any(key.endswith("g1_1/sensor/rgbd") for key, _ in spy.seen)
        assert site.logged(f"refused Put on {S}/robot/g1_1/sensor/rgbd to cn=g1_0")


def test_an_identity_the_site_does_not_know_sends_nothing(site: Site, center: zenoh.Session) -> None:
    # Signed by the site's CA, so TLS lets it in, but it is in no access-control subject.
    with site.session("visitor") as visitor:
        inbox = Inbox(center, f"{S}/**")
        with pytest.raises(TimeoutError):
            inbox.await_put(visitor, f"{S}/robot/visitor/state", timeout=3.0)
    assert site.logged("matches no access-control subject")


def test_passwords_on_top_of_certificates(tmp_path: Path) -> None:
    root = make_site(tmp_path, "g1_0", "g1_1", args=("--passwords",))
    port = free_port()
    with site_router(root, f"tls/127.0.0.1:{port}", tmp_path / "router.log"):
        wait_port(port)
        endpoint = f"tls/localhost:{port}"

        def password(who: str) -> str:
            return (root / "passwords" / f"{who}.password").read_text().strip()

        with client(root, "control_center", endpoint, user="control_center", password=password("control_center")) as cc:
            inbox = Inbox(cc, f"{S}/**")
            with client(root, "g1_0", endpoint, user="g1_0", password=password("g1_0")) as g1_0:
                inbox.await_put(g1_0, f"{S}/robot/g1_0/state")
            for user, secret in (("g1_0", "wrong"), (None, None)):
                with pytest.raises(zenoh.ZError):
                    client(root, "g1_0", endpoint, user=user, password=secret)
            # g1_1's password with g1_0's certificate: a session, but no subject has both names.
            with client(root, "g1_0", endpoint, user="g1_1", password=password("g1_1")) as mixed, \
                    pytest.raises(TimeoutError):
                inbox.await_put(mixed, f"{S}/robot/g1_0/state", timeout=3.0)
