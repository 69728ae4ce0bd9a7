#!/usr/bin/env python3
"""Make a site: its certificates and a router config whose access control fits its fleet.

    python deploy/make_site.py --out site --site default -n safeguard-server -n 10.20.0.1 \\
        [--operator op_ada]... [--passwords] [--etc /etc/safeguard] g1_0 g1_1 g1_2

Writes, under --out:

- `certs/`: the site CA and one certificate per identity (deploy/certs/make_certs.sh, which
  reuses a CA and certificates already there, so adding a robot re-runs this with one more id);
- `zenoh/router.json5`: the router's config, mutual TLS plus `access_control`, with paths
  under --etc (where the files will be installed);
- `zenoh/client.json5`: a copy of deploy/zenoh/client.json5, for every client;
- with --passwords, `zenoh/users.txt` (the router's user-password dictionary) and
  `passwords/ID.password` for each identity (kept if already there): every identity must
  then present its certificate AND its password.

Access control (default deny; an identity is its certificate's common name, and its user
name with --passwords):

- everyone in the site may subscribe to anything under `safeguard/SITE/`, and the router
  delivers it, except that a robot never receives another robot's `sensor/**` (camera frames);
- a robot `ID` publishes only under `robot/ID/**` (but never `robot/*/task` or `goal`),
  `alert/*` (its alerts, not their receipts or acknowledgements), `notify/*`, its sync tick,
  and holds only its own liveliness tokens; it may query the BMS (`bms/request`);
- the control center alone publishes tasks, goals, alert receipts and acknowledgements and
  incidents, and serves and queries the acknowledgement and resolution queryables;
- the plant (`plant`: the BMS gateway; in simulation fleet.sim, which also stands in for the
  robots' bodies) publishes the robots' sensors, the clock, the simulator's status and the
  BMS state, and alone serves `bms/request`;
- an operator (`--operator NAME`) may query the BMS and the acknowledgement and resolution
  queryables.

The shipped deploy/zenoh/router.json5 is this script's output for
`--site default g1_0 g1_1 g1_2` (tests/deploy/test_make_site.py keeps it so).
"""

from __future__ import annotations

import argparse
import json
import secrets
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from control_center.alerts import ack_key, resolve_key
from shared.keys import CONTROL_CENTER, Keys
from shared.messages import check_id

DEPLOY = Path(__file__).resolve().parent
MAKE_CERTS = DEPLOY / "certs" / "make_certs.sh"
CLIENT_TEMPLATE = DEPLOY / "zenoh" / "client.json5"
PLANT = "plant"
RESERVED = ("router", CONTROL_CENTER, PLANT, "ca")
DEFAULT_ETC = "/etc/safeguard"
DEFAULT_LISTEN = "tls/0.0.0.0:7447"

READS = ("declare_subscriber", "declare_liveliness_subscriber", "liveliness_query")
"""What a client sends to read: allowed to every identity on the site's keys."""
EVERYTHING = ("put", "delete", "query", "reply", "liveliness_token", "declare_subscriber",
              "declare_queryable", "declare_liveliness_subscriber", "liveliness_query")


@dataclass(frozen=True)
class Rule:
    """One access-control rule of the router.

    Attributes:
        id: unique name; also says what the rule is for.
        messages: zenoh message kinds (`put`, `query`, `reply`, `liveliness_token`, ...).
        keys: key expressions; a message matches when its key lies within one of them.
        flows: "ingress" (from the client to the router) and/or "egress" (to the client).
        permission: "allow" or "deny"; a deny wins over any allow.
    """

    id: str
    messages: tuple[str, ...]
    keys: tuple[str, ...]
    flows: tuple[str, ...] = ("ingress",)
    permission: str = "allow"

    def to_json(self) -> dict[str, Any]:
        return {"id": self.id, "permission": self.permission, "flows": list(self.flows),
                "messages": list(self.messages), "key_exprs": list(self.keys)}


def robot_rules(keys: Keys, robot_id: str, robots: list[str]) -> list[Rule]:
    """What robot `robot_id` alone may do: its own keys, and not the other robots' cameras."""
    rules = [
        Rule(f"{robot_id} publishes its own", ("put",), (keys.robot(robot_id, "**"), keys.tick_done(robot_id))),
        Rule(f"{robot_id} holds its own tokens", ("liveliness_token",),
             (keys.alive(robot_id), keys.sync_participant(robot_id))),
    ]
    others = [f"{keys.prefix}/robot/{other}/sensor/**" for other in robots if other != robot_id]
    if others:
        rules.append(Rule(f"{robot_id} never receives another robot's sensors", ("put",), tuple(others),
                          flows=("egress",), permission="deny"))
    return rules


def shared_rules(keys: Keys) -> dict[str, list[Rule]]:
    """Rules by the group they apply to: "site" (everyone), "robots", CONTROL_CENTER, PLANT, "operators"."""
    site = f"{keys.prefix}/**"
    bms_query = Rule("query the BMS", ("query",), (keys.bms_request,))
    operator_query = Rule("query the acknowledgement and resolution queryables", ("query",),
                          (ack_key(keys), resolve_key(keys)))
    return {
        "site": [
            Rule("subscribe to the site", READS, (site,)),
            Rule("receive what the site publishes", EVERYTHING, (site,), flows=("egress",)),
        ],
        "robots": [
            Rule("robots raise alerts and ask for people", ("put",), (keys.alert("*"), keys.notify("*"))),
            Rule("robots never publish tasks or goals", ("put", "delete"), (keys.task("*"), keys.goal("*")),
                 permission="deny"),
            bms_query,
        ],
        CONTROL_CENTER: [
            Rule("the control center directs the fleet", ("put",),
                 (keys.task("*"), keys.goal("*"), keys.alert_receipt("*"), keys.alert_ack("*"),
                  keys.incident("*"), keys.tick_done(CONTROL_CENTER))),
            Rule("the control center takes part in sync ticks", ("liveliness_token",),
                 (keys.sync_participant(CONTROL_CENTER),)),
            Rule("the control center serves acknowledgements and resolutions", ("declare_queryable", "reply"),
                 (ack_key(keys), resolve_key(keys))),
            operator_query,
        ],
        PLANT: [
            Rule("the plant publishes sensors, clock and BMS state", ("put",),
                 (f"{keys.prefix}/robot/*/sensor/**", keys.clock, keys.sim_status, keys.bms_state)),
            Rule("the plant serves the BMS", ("declare_queryable", "reply"), (keys.bms_request,)),
        ],
        "operators": [bms_query, operator_query],
    }


def access_control(site: str, robots: list[str], operators: list[str], usernames: bool) -> dict[str, Any]:
    """The router's `access_control` section for a site's identities."""
    keys = Keys(site)
    groups = shared_rules(keys)
    identities = [CONTROL_CENTER, PLANT, *robots, *operators]
    members = {"site": identities, "robots": robots, CONTROL_CENTER: [CONTROL_CENTER], PLANT: [PLANT],
               "operators": operators}
    rules: list[Rule] = []
    policies: list[dict[str, Any]] = []
    for group, group_rules in groups.items():
        if not members[group]:
            continue
        new = [r for r in group_rules if r.id not in {x.id for x in rules}]
        rules += new
        policies.append({"id": group, "rules": [r.id for r in group_rules], "subjects": members[group]})
    for robot_id in robots:
        own = robot_rules(keys, robot_id, robots)
        rules += own
        policies.append({"id": robot_id, "rules": [r.id for r in own], "subjects": [robot_id]})
    subjects = [{"id": who, "cert_common_names": [who], **({"usernames": [who]} if usernames else {})}
                for who in identities]
    return {"enabled": True, "default_permission": "deny", "rules": [r.to_json() for r in rules],
            "subjects": subjects, "policies": policies}


def json5(value: Any, indent: str = "") -> str:
    """JSON5 text of `value`: objects one member a line, lists of plain values on one line."""
    inner = indent + "  "
    if isinstance(value, dict):
        return "{\n" + "".join(f"{inner}{k}: {json5(v, inner)},\n" for k, v in value.items()) + indent + "}"
    if isinstance(value, list) and any(isinstance(v, (dict, list)) for v in value):
        return "[\n" + "".join(f"{inner}{json5(v, inner)},\n" for v in value) + indent + "]"
    return json.dumps(value)


def _block(name: str, value: Any, comment: str) -> str:
    lines = "".join(f"  // {c}\n" for c in comment.splitlines())
    return f"{lines}  {name}: {json5(value, '  ')},\n"


def router_json5(site: str, robots: list[str], operators: list[str], *, etc: str = DEFAULT_ETC,
                 listen: str = DEFAULT_LISTEN, passwords: bool = False) -> str:
    """The text of the site router's config."""
    tls = {"root_ca_certificate": f"{etc}/certs/ca.pem",
           "listen_certificate": f"{etc}/certs/router.pem",
           "listen_private_key": f"{etc}/certs/router.key",
           "enable_mtls": True, "close_link_on_expiration": True}
    transport: dict[str, Any] = {"link": {"protocols": ["tls"], "tls": tls}}
    if passwords:
        transport["auth"] = {"usrpwd": {"dictionary_file": f"{etc}/zenoh/users.txt"}}
    argv = " ".join(["--site", site, *[f"--operator {o}" for o in operators],
                     *(["--passwords"] if passwords else []), *robots])
    return (
        "// SafeGuard Fleet: the site's Zenoh router, on the server. Written by\n"
        f"//   python deploy/make_site.py {argv}\n"
        "// Re-run it (with every robot) when the fleet changes; do not edit by hand.\n"
        "//\n"
        "//   python -m shared.router --zenoh-config /etc/safeguard/zenoh/router.json5\n"
        "//\n"
        "// A plain zenoh 1.x configuration (`zenohd -c router.json5` accepts it too). Every robot\n"
        "// agent, the control center and the plant connect to it as clients over TLS with mutual\n"
        "// authentication: without a certificate from the site CA there is no session at all.\n"
        "{\n"
        '  mode: "router",\n\n'
        + _block("listen", {"endpoints": [listen]},
                 "All interfaces; restrict to the robots' network (e.g. \"tls/10.20.0.1:7447\") where you can.")
        + "\n"
        + _block("scouting", {"multicast": {"enabled": False}},
                 "Nobody is discovered by UDP multicast: clients are given the router's address.")
        + "\n"
        + _block("transport", transport,
                 "Only TLS links (a tcp/ endpoint makes the router refuse to start). The router asks every\n"
                 "client for a certificate signed by the site CA (enable_mtls) and drops a link when that\n"
                 "certificate expires."
                 + ("\nOn top of TLS each client must give its user name and password (users.txt)." if passwords
                    else ""))
        + "\n"
        + _block("access_control", access_control(site, robots, operators, passwords),
                 "Who may send what, by certificate common name" + (" and user name" if passwords else "")
                 + " (deploy/make_site.py's docstring\n"
                 "has the rules in words). Anything not allowed is refused; python -m shared.router logs\n"
                 "each refusal.")
        + "}\n"
    )


def make_certs(out: Path, names: list[str], ids: list[str]) -> None:
    subprocess.run(["bash", str(MAKE_CERTS), "-o", str(out), *[a for n in names for a in ("-n", n)], *ids],
                   check=True)


def write_passwords(out: Path, identities: list[str]) -> None:
    """passwords/ID.password for each identity (new ones random) and the router's users.txt."""
    folder = out / "passwords"
    folder.mkdir(mode=0o750, parents=True, exist_ok=True)
    lines = []
    for who in identities:
        path = folder / f"{who}.password"
        if not path.exists():
            path.write_text(secrets.token_urlsafe(24) + "\n", encoding="utf-8")
            path.chmod(0o640)
        lines.append(f"{who}:{path.read_text(encoding='utf-8').strip()}")
    users = out / "zenoh" / "users.txt"
    users.write_text("\n".join(lines) + "\n", encoding="utf-8")
    users.chmod(0o640)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python deploy/make_site.py", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("robots", nargs="+", metavar="ROBOT_ID", help="every robot of the site")
    parser.add_argument("--out", required=True, type=Path, help="where to write")
    parser.add_argument("--site", default="default", help="site id (key prefix safeguard/SITE)")
    parser.add_argument("-n", "--server-name", action="append", default=[], dest="names",
                        help="a DNS name or IP address robots reach the router by (repeatable)")
    parser.add_argument("--operator", action="append", default=[], help="an operator tool's identity (repeatable)")
    parser.add_argument("--passwords", action="store_true", help="user-password authentication on top of TLS")
    parser.add_argument("--etc", default=DEFAULT_ETC, help="where the files will be installed")
    parser.add_argument("--listen", default=DEFAULT_LISTEN, help="the router's endpoint")
    parser.add_argument("--no-certs", action="store_true", help="write the configs only")
    args = parser.parse_args(argv)
    try:
        Keys(args.site)
        for who in (*args.robots, *args.operator):
            check_id(who, "identity")
    except ValueError as exc:
        parser.error(str(exc))
    ids = [*args.robots, *args.operator]
    if clash := sorted(set(ids) & set(RESERVED)):
        parser.error(f"reserved names: {', '.join(clash)}")
    if len(set(ids)) != len(ids):
        parser.error("a name is given twice")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    out: Path = args.out
    (out / "zenoh").mkdir(parents=True, exist_ok=True)
    if not args.no_certs:
        try:
            make_certs(out / "certs", args.names, [*args.robots, *args.operator])
        except subprocess.CalledProcessError as exc:
            print(f"make_site.py: make_certs.sh failed ({exc.returncode})", file=sys.stderr)
            return 1
    if args.passwords:
        write_passwords(out, [CONTROL_CENTER, PLANT, *args.robots, *args.operator])
    text = router_json5(args.site, args.robots, args.operator, etc=args.etc, listen=args.listen,
                        passwords=args.passwords)
    (out / "zenoh" / "router.json5").write_text(text, encoding="utf-8")
    shutil.copyfile(CLIENT_TEMPLATE, out / "zenoh" / "client.json5")
    print(f"wrote {out / 'zenoh' / 'router.json5'} ({len(args.robots)} robots, "
          f"{len(args.operator)} operators{', passwords' if args.passwords else ''})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
