"""A Zenoh router in a process of its own: `python -m shared.router --listen tcp/0.0.0.0:7447`.

The fleet's processes connect to it as clients or peers. It takes the same flags and config
files as every other process (TLS, user-password authentication and access control live in
the config file; see deploy/). When the config turns `access_control` on, every message it
refuses is logged (`shared/acl_audit.py`).
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import threading

import zenoh

from shared.acl_audit import AclAudit, capture_zenoh_log
from shared.transport import add_transport_args, transport_from_args

log = logging.getLogger("shared.router")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m shared.router", description=__doc__)
    add_transport_args(parser, default_mode="router")
    args = parser.parse_args(argv)
    if not args.listen and not args.zenoh_config:
        parser.error("give --listen ENDPOINT or --zenoh-config FILE")
    logging.basicConfig(level=logging.INFO, format="%(asctime)s router %(levelname)s %(message)s")
    try:
        config = transport_from_args(args)
        zenoh_config = config.to_zenoh()
    except (ValueError, OSError, zenoh.ZError) as exc:
        parser.error(str(exc))
    audit = None
    if json.loads(str(zenoh_config)).get("access_control", {}).get("enabled"):
        audit = AclAudit()
        capture_zenoh_log(audit)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    with zenoh.open(zenoh_config) as session:
        log.info("zenoh router %s listening on %s", session.zid(), ", ".join(config.listen) or "config")
        print(f"zenoh router listening on {', '.join(config.listen) or args.zenoh_config}", flush=True)
        while not stop.wait(audit.summary_every if audit else None):
            audit.flush()
        if audit:
            audit.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
