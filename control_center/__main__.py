"""`python -m control_center [run] ...`: the control center and its web map.

`run` is the default subcommand; operator subcommands (alerts, ack, ...) join it as further
subparsers.
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
from collections.abc import Callable, Sequence

import zenoh

from control_center.center import CenterConfig, ControlCenter, with_default_listen
from shared.facility import FacilityError
from shared.keys import DEFAULT_SITE
from shared.transport import add_transport_args, transport_from_args


def build_parser() -> tuple[argparse.ArgumentParser, frozenset[str]]:
    """The command-line parser, one subparser per subcommand, and the subcommands' names."""
    parser = argparse.ArgumentParser(prog="python -m control_center", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    run = sub.add_parser("run", help="run the control center (default)")
    run.add_argument("--facility", default="default", metavar="NAME|PATH",
                     help="facility name in shared/facilities or a YAML path")
    run.add_argument("--site", default=DEFAULT_SITE, help="site id (key prefix safeguard/SITE)")
    run.add_argument("--ui-host", default="127.0.0.1", help="web map interface")
    run.add_argument("--ui-port", type=int, default=8080, help="web map port")
    run.add_argument("--headless", action="store_true", help="no web map")
    run.add_argument("--sync", action="store_true",
                     help="follow the simulator's ticks as sync participant control_center")
    run.add_argument("--seed", type=int, default=0, help="seed of the patrol planner")
    run.add_argument("--log-level", default="INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR"))
    add_transport_args(run, default_mode="router")
    run.set_defaults(func=cmd_run)
    return parser, frozenset(sub.choices)


def cmd_run(args: argparse.Namespace) -> int:
    """Run until SIGINT or SIGTERM."""
    logging.basicConfig(level=args.log_level, format="%(asctime)s %(name)s %(levelname)s: %(message)s")
    logging.getLogger("websockets").setLevel(logging.WARNING)  # one line per browser tab otherwise
    config = CenterConfig(
        facility=args.facility, site=args.site,
        transport=with_default_listen(transport_from_args(args)),
        sync=args.sync, seed=args.seed, headless=args.headless,
        ui_host=args.ui_host, ui_port=args.ui_port,
    )
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        center = ControlCenter(config)
    except (FacilityError, zenoh.ZError, OSError) as exc:
        print(f"control center: cannot start: {exc}", file=sys.stderr)
        return 2
    with center:
        if center.webmap is not None:
            print(f"control center map: {center.webmap.url}", flush=True)
        endpoints = ", ".join(config.transport.listen + config.transport.connect) or "scouting"
        print(f"control center ready: zenoh {config.transport.mode} on {endpoints}, "
              f"{'sync' if config.sync else 'real-time'} clock", flush=True)
        center.run(stop)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; `run` is implied when no subcommand is named."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser, commands = build_parser()
    if not argv or (argv[0] not in commands and argv[0] not in ("-h", "--help")):
        argv.insert(0, "run")
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    return func(args)


if __name__ == "__main__":
    sys.exit(main())
