"""An intruder on the site's network, for the multi-host test: tries each attack, reports what happened.

    python -m tests.deploy.intruder --router tls/10.77.0.1:7447 --site-dir SITE \\
        --other-ca DIR --out FILE.json

1. open a session over plain TCP, over TLS without a certificate, and with a certificate
   from another CA: each `connected` true or false;
2. with robot g1_0's stolen certificate (but not its BMS key): publish a state for g1_1
   (`task_id` "intruder"), a task for g1_1 ("intruder-task"), an acknowledgement of
   g1_1's alert 1, serve a fake BMS, and ask the BMS to isolate a circuit with a request
   signed by a key it made up: the BMS's replies go into the report.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import zenoh

from shared.codec import decode, encode
from shared.keys import Keys
from shared.messages import (
    AlertAck,
    BmsReply,
    BmsRequest,
    PatrolTask,
    Pose2D,
    RobotState,
    Twist2D,
)
from shared.signing import sign
from shared.transport import TransportConfig
from tests.deploy.site import CLIENT_JSON5

ATTACK_SECONDS = 3.0


def connects(config: TransportConfig) -> bool:
    try:
        session = zenoh.open(config.to_zenoh())
    except zenoh.ZError:
        return False
    session.close()
    return True


def stolen_certificate(config: TransportConfig, keys: Keys) -> dict[str, Any]:
    """Publish as g1_1 and as the control center, pose as the BMS, and ask it with a made-up key."""
    report: dict[str, Any] = {}
    with zenoh.open(config.to_zenoh()) as session, \
            session.declare_queryable(keys.bms_request, lambda q: q.reply(q.key_expr, b"fake")):
        deadline = time.monotonic() + ATTACK_SECONDS
        while time.monotonic() < deadline:
            session.put(keys.state("g1_1"), encode(RobotState(
                robot_id="g1_1", stamp=time.time(), pose=Pose2D(x=1.0, y=1.0), twist=Twist2D(),
                mode="patrol", task_id="intruder")))
            session.put(keys.task("g1_1"), encode(PatrolTask(
                robot_id="g1_1", task_id="intruder-task", checkpoints=[], stamp=time.time())))
            session.put(keys.alert_ack("g1_1-1"), encode(AlertAck(
                alert_id="g1_1-1", incident_id="inc-00001", operator="intruder", stamp=time.time())))
            time.sleep(0.2)
        request = sign(BmsRequest(request_id="g1_0-intruder-1", sender="g1_0", action="isolate_power",
                                  target="circuit_cnc_a", stamp=time.time()), b"\x00" * 32)
        answers = []
        for reply in session.get(keys.bms_request, payload=encode(request), timeout=10.0):
            if reply.ok is not None:
                raw = reply.ok.payload.to_bytes()
                answers.append("fake" if raw == b"fake" else decode(raw, BmsReply).error or "ok")
        report["bms_replies"] = answers
    return report


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m tests.deploy.intruder")
    parser.add_argument("--router", required=True)
    parser.add_argument("--site-dir", required=True, type=Path)
    parser.add_argument("--other-ca", required=True, type=Path)
    parser.add_argument("--out", required=True, type=Path)
    args = parser.parse_args()
    certs = args.site_dir / "certs"
    host = args.router.split("/", 1)[1]
    tls: dict[str, Any] = {"mode": "client", "connect": (args.router,), "config_file": str(CLIENT_JSON5),
                           "tls_root_ca": str(certs / "ca.pem")}
    no_cert = {"transport/link/tls/enable_mtls": False, "transport/link/tls/connect_certificate": None,
               "transport/link/tls/connect_private_key": None}
    report = {
        "plain_tcp": connects(TransportConfig(mode="client", connect=(f"tcp/{host}",))),
        "tls_without_certificate": connects(TransportConfig(**tls, extra=no_cert)),
        "certificate_of_another_ca": connects(TransportConfig(
            **tls, tls_cert=str(args.other_ca / "g1_0.pem"), tls_key=str(args.other_ca / "g1_0.key"))),
        **stolen_certificate(TransportConfig(**tls, tls_cert=str(certs / "g1_0.pem"),
                                             tls_key=str(certs / "g1_0.key")), Keys()),
    }
    args.out.write_text(json.dumps(report), encoding="utf-8")


if __name__ == "__main__":
    main()
