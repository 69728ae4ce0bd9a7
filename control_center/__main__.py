"""`python -m control_center [run] ...`: the control center and its web map.

`run` is the default subcommand; operator subcommands (alerts, ack, resolve) join it as
further subparsers.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import zenoh

from control_center import memtrace
from control_center.alerts import (
    ESCALATE_AFTER, GROUP_DISTANCE, GROUP_WINDOW, AckResult, AlertService, check_ack_request,
    check_resolve_request, request_ack, request_resolve,
)
from control_center.center import CenterConfig, ControlCenter, with_default_listen
from control_center.dispatch import DISPATCH_HOLD
from control_center.docking import DOCK_BELOW, DOCK_CRITICAL, UNDOCK_ABOVE, check_thresholds
from control_center.intruders import LOST_AFTER
from control_center.store import DEFAULT_DB, AlertStore, StoreError
from shared.facility import FacilityError
from shared.keys import DEFAULT_SITE, Keys
from shared.messages import NOTIFY_CHANNELS
from shared.transport import DropCounter, add_transport_args, open_session, transport_from_args

DEFAULT_CENTER = "tcp/127.0.0.1:7447"
"""Where `ack` and `resolve` look for a running control center when given no --connect."""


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
    run.add_argument("--db", default=DEFAULT_DB, metavar="PATH", help="SQLite file of alerts and incidents")
    run.add_argument("--escalate-after", type=float, default=ESCALATE_AFTER, metavar="S",
                     help="seconds an incident may stay unacknowledged before it is escalated")
    run.add_argument("--group-distance", type=float, default=GROUP_DISTANCE, metavar="M",
                     help="alerts of one hazard this close to an open incident join it")
    run.add_argument("--group-window", type=float, default=GROUP_WINDOW, metavar="S",
                     help="... if within this many seconds of its latest alert")
    run.add_argument("--webhook-url", default=None, metavar="URL", help="POST escalations here")
    run.add_argument("--webhook-secret-file", default=None, metavar="FILE",
                     help="file holding the webhooks' HMAC secret (required with --webhook-url or --notify-url)")
    run.add_argument("--notify-url", action="append", default=[], metavar="CHANNEL=URL",
                     help=f"POST notifications of CHANNEL ({', '.join(NOTIFY_CHANNELS)}) here (repeatable); "
                          "channels without one go to --webhook-url")
    run.add_argument("--intruder-lost-after", type=float, default=LOST_AFTER, metavar="S",
                     help="release an intruder perimeter after this many seconds without a sighting")
    run.add_argument("--dispatch-hold", type=float, default=DISPATCH_HOLD, metavar="S",
                     help="most seconds a dispatched backup robot holds its post")
    run.add_argument("--dock-below", type=float, default=DOCK_BELOW, metavar="LEVEL",
                     help="send a robot whose battery is below LEVEL (0..1) to the nearest free dock")
    run.add_argument("--undock-above", type=float, default=UNDOCK_ABOVE, metavar="LEVEL",
                     help="release a docked robot back into the patrol once its battery reaches LEVEL")
    run.add_argument("--dock-critical", type=float, default=DOCK_CRITICAL, metavar="LEVEL",
                     help="a perimeter guard or dispatched backup leaves its post to dock only below LEVEL")
    add_transport_args(run, default_mode="router")
    run.set_defaults(func=cmd_run)

    alerts = sub.add_parser("alerts", help="list the alerts in the database")
    alerts.add_argument("--db", default=DEFAULT_DB, metavar="PATH")
    alerts.add_argument("--json", action="store_true", help="one JSON array instead of a table")
    alerts.set_defaults(func=cmd_alerts)

    for name, target, help_text, func in (("ack", "alert_id", "acknowledge an alert", cmd_ack),
                                          ("resolve", "incident_id", "resolve an incident", cmd_resolve)):
        op = sub.add_parser(name, help=help_text)
        op.add_argument(target)
        op.add_argument("--operator", required=True, help="who does it")
        op.add_argument("--note", default="", help="what to record with it")
        op.add_argument("--db", default=DEFAULT_DB, metavar="PATH",
                        help="written directly when no control center answers")
        op.add_argument("--site", default=DEFAULT_SITE)
        op.add_argument("--timeout", type=float, default=2.0, help="seconds to wait for a control center")
        add_transport_args(op, default_mode="peer")
        op.set_defaults(func=func)
    return parser, frozenset(sub.choices)


def parse_notify_urls(values: Sequence[str]) -> dict[str, str]:
    """channel -> URL from `--notify-url CHANNEL=URL` values; ValueError names a bad one."""
    urls = {}
    for value in values:
        channel, sep, url = value.partition("=")
        if not sep or channel not in NOTIFY_CHANNELS:
            raise ValueError(f"--notify-url {value!r}: expected CHANNEL=URL with CHANNEL one of "
                             f"{', '.join(NOTIFY_CHANNELS)}")
        if not url.startswith(("http://", "https://")):
            raise ValueError(f"--notify-url {value!r}: the URL must be http:// or https://")
        if channel in urls:
            raise ValueError(f"--notify-url: channel {channel} given twice")
        urls[channel] = url
    return urls


def cmd_alerts(args: argparse.Namespace) -> int:
    """Print the alerts, oldest first."""
    if not Path(args.db).exists():
        print(f"alerts: no database at {args.db}", file=sys.stderr)
        return 2
    try:
        with AlertStore(args.db) as store:
            rows, incidents = store.alerts(), {i.incident_id: i for i in store.incidents()}
    except StoreError as exc:
        print(f"alerts: {exc}", file=sys.stderr)
        return 2
    records = []
    for a in rows:
        inc = incidents.get(a.incident_id)
        status = "acknowledged" if a.acknowledged_by else (inc.status if inc else "open")
        records.append({"alert_id": a.alert_id, "stamp": a.stamp, "hazard": a.hazard, "severity": a.severity,
                        "stage": a.stage, "robot_id": a.robot_id, "incident_id": a.incident_id,
                        "status": status, "acknowledged_by": a.acknowledged_by, "summary": a.summary})
    if args.json:
        print(json.dumps(records, indent=1))
        return 0
    if not records:
        print("no alerts")
        return 0
    print(f"{'alert':<20} {'time':<19} {'hazard':<8} {'sev':>4} {'robot':<10} {'incident':<10} "
          f"{'status':<12} acknowledged by")
    for r in records:
        print(f"{r['alert_id']:<20} {_when(r['stamp']):<19} {r['hazard']:<8} {r['severity']:>4.2f} "
              f"{r['robot_id']:<10} {r['incident_id']:<10} {r['status']:<12} {r['acknowledged_by'] or '-'}")
    return 0


def _when(stamp: float) -> str:
    # Real-time stamps are Unix time; sync runs stamp simulation seconds.
    if stamp > 1e8:
        return time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(stamp))
    return f"{stamp:.1f} s (sim)"


def cmd_ack(args: argparse.Namespace) -> int:
    """Acknowledge through a running control center, else straight into the database."""
    return _operator_command(args, "ack", args.alert_id, check_ack_request, request_ack,
                             lambda svc: svc.acknowledge(args.alert_id, args.operator, args.note,
                                                         source="cli-offline"))


def cmd_resolve(args: argparse.Namespace) -> int:
    """Resolve an incident through a running control center, else straight into the database."""
    return _operator_command(args, "resolve", args.incident_id, check_resolve_request, request_resolve,
                             lambda svc: svc.resolve(args.incident_id, args.operator, args.note,
                                                     source="cli-offline"))


def _operator_command(args: argparse.Namespace, name: str, target: str, check: Callable[[str, str, str], str | None],
                      request: Callable[..., dict[str, object] | None],
                      offline: Callable[[AlertService], AckResult]) -> int:
    """Ask a running control center to act for an operator; with none, act on the database."""
    problem = check(target, args.operator, args.note)
    if problem:
        print(f"{name}: {problem}", file=sys.stderr)
        return 2
    try:
        keys = Keys(args.site)
        transport = transport_from_args(args)
    except (ValueError, OSError) as exc:
        print(f"{name}: {exc}", file=sys.stderr)
        return 2
    if not transport.connect and not transport.config_file:
        transport = dataclasses.replace(transport, connect=(DEFAULT_CENTER,))
    answer = None
    try:
        with open_session(transport) as session:
            answer = request(session, keys, target, args.operator, args.note, timeout=args.timeout)
    except zenoh.ZError as exc:
        print(f"{name}: no zenoh network ({exc})", file=sys.stderr)
    if answer is not None:
        print(f"{name}: control center: {answer.get('message', '')}")
        return 0 if answer.get("ok") else 1
    if not Path(args.db).exists():
        print(f"{name}: no control center answered and there is no database at {args.db}", file=sys.stderr)
        return 1
    try:
        with AlertStore(args.db) as store:
            result = offline(AlertService(store, keys, session=None))
    except StoreError as exc:
        print(f"{name}: {exc}", file=sys.stderr)
        return 2
    if not result.ok:
        print(f"{name}: {result.message}", file=sys.stderr)
        return 1
    print(f"{name}: no control center answered; wrote to {args.db} directly (robots learn of it only "
          f"from a running control center): {result.message}")
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    """Run until SIGINT or SIGTERM."""
    logging.basicConfig(level=args.log_level, format="%(asctime)s %(name)s %(levelname)s: %(message)s")
    logging.getLogger("websockets").setLevel(logging.WARNING)  # one line per browser tab otherwise
    secret = b""
    try:
        notify_urls = parse_notify_urls(args.notify_url)
    except ValueError as exc:
        print(f"control center: {exc}", file=sys.stderr)
        return 2
    if args.webhook_url or notify_urls:
        if not args.webhook_secret_file:
            print("control center: --webhook-url and --notify-url need --webhook-secret-file", file=sys.stderr)
            return 2
        try:
            secret = Path(args.webhook_secret_file).read_bytes().strip()
        except OSError as exc:
            print(f"control center: cannot read the webhook secret: {exc}", file=sys.stderr)
            return 2
        if not secret:
            print("control center: the webhook secret file is empty", file=sys.stderr)
            return 2
    if min(args.escalate_after, args.group_distance, args.group_window, args.intruder_lost_after,
           args.dispatch_hold) <= 0:
        print("control center: --escalate-after, --group-distance, --group-window, --intruder-lost-after and "
              "--dispatch-hold must be positive", file=sys.stderr)
        return 2
    try:
        check_thresholds(args.dock_below, args.undock_above, args.dock_critical)
    except ValueError as exc:
        print(f"control center: --dock-critical, --dock-below, --undock-above: {exc}", file=sys.stderr)
        return 2
    config = CenterConfig(
        facility=args.facility, site=args.site,
        transport=with_default_listen(transport_from_args(args)),
        sync=args.sync, seed=args.seed, headless=args.headless,
        ui_host=args.ui_host, ui_port=args.ui_port, db=args.db, escalate_after=args.escalate_after,
        group_distance=args.group_distance, group_window=args.group_window,
        webhook_url=args.webhook_url, webhook_secret=secret, notify_urls=notify_urls,
        intruder_lost_after=args.intruder_lost_after, dispatch_hold=args.dispatch_hold,
        dock_below=args.dock_below, undock_above=args.undock_above, dock_critical=args.dock_critical,
    )
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        memtrace.start_from_env(stop)
        center = ControlCenter(config)
    except (FacilityError, zenoh.ZError, OSError, StoreError, ValueError) as exc:
        print(f"control center: cannot start: {exc}", file=sys.stderr)
        return 2
    with center:
        if center.webmap is not None:
            print(f"control center map: {center.webmap.url}", flush=True)
        endpoints = ", ".join(config.transport.listen + config.transport.connect) or "scouting"
        print(f"control center ready: zenoh {config.transport.mode} on {endpoints}, "
              f"{'sync' if config.sync else 'real-time'} clock", flush=True)
        center.run(stop)
    print(f"control center stopped; bad messages dropped: {DropCounter.total}", flush=True)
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
