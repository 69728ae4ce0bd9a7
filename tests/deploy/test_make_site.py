"""deploy/make_site.py: who may send what, for every key of shared.keys.Keys.

The rules are checked here against a model of zenoh's decision (a deny rule wins, then an
allow rule, then the default, deny; a rule matches a message whose key lies within one of
its key expressions); tests/deploy/test_access_control.py checks the same rules on a real
router.
"""

from __future__ import annotations

import importlib.util
import inspect
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import zenoh

from shared.keys import Keys
from tests.deploy.site import DEPLOY, MAKE_SITE

spec = importlib.util.spec_from_file_location("make_site", MAKE_SITE)
make_site = sys.modules["make_site"] = importlib.util.module_from_spec(spec)
spec.loader.exec_module(make_site)

ROBOTS = ["g1_0", "g1_1"]
OPERATORS = ["op_ada"]
EVERYONE = ["control_center", "plant", *ROBOTS, *OPERATORS]
K = Keys("default")


def allowed(acl: dict[str, Any], who: str, message: str, key: str, flow: str = "ingress") -> bool:
    subjects = {s["id"] for s in acl["subjects"] if who in s["cert_common_names"]}
    rules = {r["id"]: r for r in acl["rules"]}
    applying = [rules[r] for p in acl["policies"] if subjects & set(p["subjects"]) for r in p["rules"]]
    matching = [r for r in applying if message in r["messages"] and flow in r["flows"]
                and any(zenoh.KeyExpr(k).includes(zenoh.KeyExpr(key)) for k in r["key_exprs"])]
    if any(r["permission"] == "deny" for r in matching):
        return False
    return bool(matching) or acl["default_permission"] == "allow"


@pytest.fixture(scope="module")
def acl() -> dict[str, Any]:
    return make_site.access_control("default", ROBOTS, OPERATORS, usernames=False)


def senders(acl: dict[str, Any], message: str, key: str) -> set[str]:
    return {who for who in [*EVERYONE, "visitor"] if allowed(acl, who, message, key)}


# Every key builder of shared.keys.Keys: (message kind, key, who alone may send it).
PUBLISHERS: dict[str, list[tuple[str, str, set[str]]]] = {
    "state": [("put", K.state("g1_0"), {"g1_0"})],
    "checkpoint": [("put", K.checkpoint("g1_0"), {"g1_0"})],
    "pose": [("put", K.pose("g1_1"), {"g1_1"})],
    "path": [("put", K.path("g1_0"), {"g1_0"})],
    "trace": [("put", K.trace("g1_1"), {"g1_1"})],
    "intruder": [("put", K.intruder("g1_0"), {"g1_0"})],
    "speech": [("put", K.speech("g1_0"), {"g1_0"})],
    "cmd_vel": [("put", K.cmd_vel("g1_1"), {"g1_1"})],
    "cmd_low": [("put", K.cmd_low("g1_1"), {"g1_1"})],  # the policy backend's PD targets, the robot's own
    "sensor": [("put", K.sensor("g1_0", "rgbd"), {"g1_0", "plant"})],  # the robot's own bridge, or fleet.sim
    "robot": [("put", K.robot("g1_0", "anything", "else"), {"g1_0"})],
    "task": [("put", K.task("g1_0"), {"control_center"})],
    "goal": [("put", K.goal("g1_1"), {"control_center"})],
    "alive": [("liveliness_token", K.alive("g1_0"), {"g1_0"})],
    "alert": [("put", K.alert("g1_0-7"), set(ROBOTS))],
    "alert_receipt": [("put", K.alert_receipt("g1_0-7"), {"control_center"})],
    "alert_ack": [("put", K.alert_ack("g1_0-7"), {"control_center"})],
    "incident": [("put", K.incident("inc-00001"), {"control_center"})],
    "notify": [("put", K.notify("maintenance"), set(ROBOTS))],
    "bms_request": [("query", K.bms_request, {*ROBOTS, *OPERATORS}),
                    ("declare_queryable", K.bms_request, {"plant"}),
                    ("reply", K.bms_request, {"plant"})],
    "bms_state": [("put", K.bms_state, {"plant"})],
    "clock": [("put", K.clock, {"plant"})],
    "sim_status": [("put", K.sim_status, {"plant"})],
    "tick_done": [("put", K.tick_done("g1_0"), {"g1_0"}), ("put", K.tick_done("control_center"), {"control_center"})],
    "sync_participant": [("liveliness_token", K.sync_participant("g1_1"), {"g1_1"}),
                         ("liveliness_token", K.sync_participant("control_center"), {"control_center"})],
}


def test_every_key_builder_has_its_publishers_listed() -> None:
    builders = {name for name, member in inspect.getmembers(Keys)
                if not name.startswith("_") and name not in ("prefix", "last_chunk", "robot_of", "site")
                and (inspect.isfunction(member) or isinstance(member, property))}
    assert builders == set(PUBLISHERS)


@pytest.mark.parametrize("builder", sorted(PUBLISHERS))
def test_only_the_key_owners_may_send(acl: dict[str, Any], builder: str) -> None:
    for message, key, owners in PUBLISHERS[builder]:
        assert senders(acl, message, key) == owners, (message, key)


@pytest.mark.parametrize("key", [make_site.ack_key(K), make_site.resolve_key(K)])
def test_the_acknowledgement_and_resolution_queryables(acl: dict[str, Any], key: str) -> None:
    assert senders(acl, "declare_queryable", key) == {"control_center"}
    assert senders(acl, "query", key) == {"control_center", *OPERATORS}


def test_everyone_in_the_site_reads_but_robots_see_no_other_robots_sensors(acl: dict[str, Any]) -> None:
    for who in EVERYONE:
        assert allowed(acl, who, "declare_subscriber", f"{K.prefix}/**")
        assert allowed(acl, who, "put", K.state("g1_1"), flow="egress")
    assert not allowed(acl, "visitor", "declare_subscriber", f"{K.prefix}/**")
    assert not allowed(acl, "g1_0", "declare_subscriber", "**")  # outside the site
    assert allowed(acl, "g1_0", "put", K.sensor("g1_0", "rgbd"), flow="egress")
    assert not allowed(acl, "g1_0", "put", K.sensor("g1_1", "rgbd"), flow="egress")
    assert allowed(acl, "control_center", "put", K.sensor("g1_1", "rgbd"), flow="egress")


def test_nothing_outside_the_site(acl: dict[str, Any]) -> None:
    for who in EVERYONE:
        assert not allowed(acl, who, "put", "safeguard/other_site/robot/g1_0/state")
        assert not allowed(acl, who, "query", "@/router/local")


def test_usernames_join_the_certificate_names() -> None:
    acl = make_site.access_control("default", ROBOTS, [], usernames=True)
    assert {"id": "g1_0", "cert_common_names": ["g1_0"], "usernames": ["g1_0"]} in acl["subjects"]


def test_the_shipped_router_config_is_the_scripts_output() -> None:
    text = make_site.router_json5("default", ["g1_0", "g1_1", "g1_2"], [])
    assert (DEPLOY / "zenoh" / "router.json5").read_text(encoding="utf-8") == text
    config = json.loads(str(zenoh.Config.from_file(str(DEPLOY / "zenoh" / "router.json5"))))
    assert config["access_control"]["default_permission"] == "deny"


def test_cli_writes_a_site_and_refuses_bad_names(tmp_path: Path) -> None:
    run = [sys.executable, str(MAKE_SITE), "--out", str(tmp_path / "site"), "--no-certs"]
    ok = subprocess.run([*run, "--passwords", "g1_0"], check=False, capture_output=True, text=True, timeout=60)
    assert ok.returncode == 0, ok.stderr
    users = (tmp_path / "site" / "zenoh" / "users.txt").read_text().split()
    assert [u.split(":")[0] for u in users] == ["control_center", "plant", "g1_0"]
    password = (tmp_path / "site" / "passwords" / "g1_0.password").read_text()
    subprocess.run([*run, "--passwords", "g1_0", "g1_1"], check=True, capture_output=True, timeout=60)
    assert (tmp_path / "site" / "passwords" / "g1_0.password").read_text() == password  # kept
    for bad in (["no/slash"], ["plant"], ["g1_0", "g1_0"], ["--site", "a b", "g1_0"]):
        result = subprocess.run([*run, *bad], check=False, capture_output=True, text=True, timeout=60)
        assert result.returncode == 2 and "error" in result.stderr, bad
