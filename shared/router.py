"""A Zenoh router in a process of its own: `python -m shared.router --listen tcp/0.0.0.0:7447`.

The fleet's processes connect to it as clients or peers. It takes the same flags and config
files as every other process (TLS, user-password authentication and access control live in
the config file; see deploy/).
"""

from __future__ import annotations

import argparse
import logging
import signal
import threading

from shared.transport import add_transport_args, open_session, transport_from_args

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
    except (ValueError, OSError) as exc:
        parser.error(str(exc))
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    with open_session(config) as session:
        log.info("zenoh router %s listening on %s", session.zid(), ", ".join(config.listen) or "config")
        print(f"zenoh router listening on {', '.join(config.listen) or args.zenoh_config}", flush=True)
        stop.wait()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
