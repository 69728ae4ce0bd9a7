"""AclAudit on zenoh 1.10's access-control TRACE lines (copied from a real router's log)."""

from __future__ import annotations

import logging

import pytest

from shared.acl_audit import AclAudit, Refusal, identity

ZID = "398f3e7f190e4ad6f004cc7c0cb36a53"
SUBJECT = f"Interface(lo)+CertCommonName(g1_0)+Transport(Tls)+{ZID}"
HEAD = "2026-12-13T17:10:08.023824Z TRACE rx-1 ThreadId(09) zenoh::net::routing::interceptor::access_control: "
KEY = "safeguard/default/robot/g1_1/state"


def line(text: str, thread: str = "09") -> str:
    return HEAD.replace("ThreadId(09)", f"ThreadId({thread})") + text


def denied(what: str, key: str = KEY, flow: str = "ingress", thread: str = "09") -> str:
    return line(f"{ZID} on {SUBJECT} is unauthorized to {what} ({flow}) on {key}", thread)


def cached(what: str = "Put", key: str = KEY) -> str:
    return line(f"Using cached result: {ZID} is unauthorized to {what} (ingress) on {key}", "08")


class Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_identity_names_the_certificate_and_user() -> None:
    assert identity(SUBJECT, ZID) == "cn=g1_0"
    assert identity(f"Interface(lo)+CertCommonName(g1_0)+Username(g1_0)+{ZID}", ZID) == "cn=g1_0, user=g1_0"
    assert identity(f"Interface(lo)+{ZID}", ZID) == ZID


def test_a_refused_put_is_logged_once_and_its_repeats_counted(caplog: pytest.LogCaptureFixture) -> None:
    clock = Clock()
    audit = AclAudit(summary_every=10.0, clock=clock)
    with caplog.at_level(logging.WARNING, logger="shared.acl"):
        for _ in range(3):
            audit.feed(denied("Put", "safeguard/default/robot/g1_1/odom"))
        clock.now = 11.0
        audit.feed(denied("Put", "safeguard/default/robot/g1_1/odom"))
    refusal = Refusal("cn=g1_0", "Put", "ingress", "safeguard/default/robot/g1_1/odom")
    assert audit.refused == {refusal: 4}
    assert [r.getMessage() for r in caplog.records] == [
        "refused Put on safeguard/default/robot/g1_1/odom from cn=g1_0",
        "refused Put on safeguard/default/robot/g1_1/odom from cn=g1_0 3 more times (4 in all)",
    ]


def test_permissions_computed_for_a_declared_key_are_not_refusals() -> None:
    audit = AclAudit()
    audit.feed(line(f"ACL (ingress): caching permissions for `{KEY}` ..."))
    for what in ("Query", "Reply", "Put", "Delete", "Declare/Undeclare Queryable"):
        audit.feed(denied(what))
    assert audit.refused == {}
    # The puts themselves then come as cached results, named by the zid seen above.
    audit.feed(cached())
    audit.feed(cached())
    assert audit.refused == {Refusal("cn=g1_0", "Put", "ingress", KEY): 2}


def test_a_second_line_of_the_same_kind_after_caching_is_a_real_refusal() -> None:
    audit = AclAudit()
    audit.feed(line(f"ACL (ingress): caching permissions for `{KEY}` ..."))
    audit.feed(denied("Put"))
    audit.feed(denied("Put"))
    # ... and a line on another thread never belongs to that burst.
    audit.feed(denied("Query", thread="10"))
    assert audit.refused == {Refusal("cn=g1_0", "Put", "ingress", KEY): 1,
                             Refusal("cn=g1_0", "Query", "ingress", KEY): 1}


def test_egress_refusals_and_allowed_lines(caplog: pytest.LogCaptureFixture) -> None:
    audit = AclAudit()
    with caplog.at_level(logging.WARNING, logger="shared.acl"):
        audit.feed(line(f"{ZID} on {SUBJECT} is authorized to Put (ingress) on safeguard/default/robot/g1_0/state"))
        audit.feed(denied("Put", "safeguard/default/robot/g1_1/sensor/rgbd", flow="egress"))
        audit.feed("\x1b[2m" + line(f"{ZID} did not match any configured ACL subject. Default permission `Deny`"))
    assert audit.refused == {Refusal("cn=g1_0", "Put", "egress", "safeguard/default/robot/g1_1/sensor/rgbd"): 1}
    assert caplog.records[0].getMessage() == "refused Put on safeguard/default/robot/g1_1/sensor/rgbd to cn=g1_0"
    assert "matches no access-control subject" in caplog.records[1].getMessage()
