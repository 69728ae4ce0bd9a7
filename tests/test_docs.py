"""The docs stay true: every message, field, key, report field and facility field is documented.

docs/PROTOCOL.md and docs/FACILITY.md are checked against the code both ways (nothing missing,
nothing stale), and their examples are run against the real codec and parser. Each checker
returns a list of problems; the mutation tests at the end show that each one can fail.
"""

from __future__ import annotations

import ast
import copy
import dataclasses
import inspect
import json
import re
import textwrap
import time
from pathlib import Path
from typing import Any

import pytest
import yaml

from shared.codec import decode, encode, message_types
from shared.facility import FacilityError, load_facility, parse_facility
from shared.keys import Keys
from shared.messages import (
    CheckpointVisit,
    ClockTick,
    Odometry,
    Pose2D,
    RobotSimStats,
    RobotState,
    SimStatus,
    Twist2D,
    VelocityCommand,
)
from shared.report import RunRecorder
from shared.transport import TransportConfig, open_session, put

REPO = Path(__file__).resolve().parents[1]
PROTOCOL = REPO / "docs" / "PROTOCOL.md"
FACILITY = REPO / "docs" / "FACILITY.md"
ARCHITECTURE = REPO / "docs" / "ARCHITECTURE.md"

# Placeholders the key builders are called with, and how the docs write them.
_SITE, _ROBOT, _PARTICIPANT = "SITEXX", "ROBOTXX", "PARTICIPANTXX"
_PLACEHOLDERS = {_SITE: "{site}", _ROBOT: "{id}", _PARTICIPANT: "{participant}"}
_KEY_HELPERS = {"last_chunk", "robot_of"}
"""Public members of Keys that parse keys rather than build them."""


# ---------------------------------------------------------------- markdown helpers


def _sections(text: str, level: int) -> dict[str, str]:
    """Heading text -> body up to the next heading of the same or a higher level."""
    out: dict[str, str] = {}
    current: str | None = None
    lines: list[str] = []
    in_code = False
    for line in text.splitlines():
        if line.startswith("```"):
            in_code = not in_code
        m = None if in_code else re.match(r"^(#+) (.*)$", line)
        if m and len(m.group(1)) <= level:
            if current is not None:
                out[current] = "\n".join(lines)
            current = m.group(2).strip() if len(m.group(1)) == level else None
            lines = []
        elif current is not None:
            lines.append(line)
    if current is not None:
        out[current] = "\n".join(lines)
    return out


def _section(text: str, name: str, level: int = 3) -> str | None:
    """The body of the heading that is exactly `name` in backticks."""
    sections = _sections(text, level)
    return sections.get(f"`{name}`")


def _table_rows(body: str) -> list[list[str]]:
    """Cells of every table row whose first cell is a backticked name (header rows skipped)."""
    rows = []
    for line in body.splitlines():
        if re.match(r"^\|\s*`[^`]+`\s*\|", line):
            rows.append([c.strip() for c in line.strip().strip("|").split("|")])
    return rows


def _first_column(body: str) -> list[str]:
    return [row[0].strip("`") for row in _table_rows(body)]


def _code_blocks(text: str, lang: str) -> list[str]:
    return re.findall(rf"^```{lang}\n(.*?)^```", text, re.S | re.M)


# ---------------------------------------------------------------- messages


def _message_problems(text: str) -> list[str]:
    """Every registered message has a `### `Name`` section listing exactly its fields in order,
    with "required" in the default column exactly where the field has no default."""
    problems = []
    for name, cls in message_types().items():
        body = _section(text, name)
        if body is None:
            problems.append(f"no section ### `{name}`")
            continue
        fields = dataclasses.fields(cls)
        documented = _first_column(body)
        if documented != [f.name for f in fields]:
            problems.append(f"{name}: documents fields {documented}, has {[f.name for f in fields]}")
            continue
        for f, row in zip(fields, _table_rows(body), strict=True):
            required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
            if (row[-1] == "required") != required:
                problems.append(f"{name}.{f.name}: default column {row[-1]!r}, required={required}")
    return problems


def test_every_message_and_field_is_documented() -> None:
    assert len(message_types()) >= 13
    assert _message_problems(PROTOCOL.read_text(encoding="utf-8")) == []


# ---------------------------------------------------------------- keys


def _sensor_kinds() -> tuple[str, ...]:
    """The kinds Keys.sensor accepts, read from its `kind not in (...)` check."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(Keys.sensor)))
    for node in ast.walk(tree):
        if (isinstance(node, ast.Compare) and isinstance(node.ops[0], ast.NotIn)
                and isinstance(node.comparators[0], ast.Tuple)):
            return tuple(ast.literal_eval(node.comparators[0]))
    raise AssertionError("Keys.sensor no longer checks `kind not in (...)`: update this test")


def _key_patterns() -> dict[str, list[str]]:
    """Builder name -> the key patterns it builds, with {site}, {id}, {participant}."""
    keys = Keys(_SITE)
    field_names = {f.name for f in dataclasses.fields(Keys)}
    out: dict[str, list[str]] = {}
    for name, member in vars(Keys).items():
        if name.startswith("_") or name in _KEY_HELPERS or name in field_names:
            continue
        if isinstance(member, property):
            built = [getattr(keys, name)]
        elif inspect.isfunction(member):
            params = [p for p in inspect.signature(member).parameters.values()
                      if p.name != "self" and p.kind is not p.VAR_POSITIONAL]
            calls: list[dict[str, str]] = [{}]
            placeholders = dict(_PLACEHOLDERS)
            for p in params:
                if p.name == "of_robot":
                    continue  # the same key for one robot's ids, a subscription: the prose says it
                if p.name == "robot_id":
                    values = [_ROBOT]
                elif p.name == "participant":
                    values = [_PARTICIPANT]
                elif p.name == "kind":
                    values = list(_sensor_kinds())
                elif p.name.endswith("_id") or p.name == "channel":  # alert_id -> {alert_id}
                    values = [f"PH{p.name.replace('_', '').upper()}XX"]
                    placeholders[values[0]] = f"{{{p.name}}}"
                else:
                    raise AssertionError(f"Keys.{name} takes {p.name!r}: teach test_docs about it")
                calls = [{**c, p.name: v} for c in calls for v in values]
            built = [getattr(keys, name)(**c) for c in calls]
        else:
            continue
        for placeholder, written in (placeholders if inspect.isfunction(member) else _PLACEHOLDERS).items():
            built = [b.replace(placeholder, written) for b in built]
        out[name] = built
    return out


def _key_table(text: str) -> list[list[str]]:
    body = _sections(text, 2).get("Key expressions", "")
    return [row for row in _table_rows(body) if row[0].startswith("`safeguard/")]


def _key_problems(text: str) -> list[str]:
    """Every key a builder makes is documented, and the key table holds no key none makes."""
    patterns = _key_patterns()
    problems = [f"Keys.{name}: {p} not in PROTOCOL.md"
                for name, built in patterns.items() for p in built if p not in text]
    table = _key_table(text)
    tabled = {row[0].strip("`") for row in table}
    leaves = {p for name, built in patterns.items() if name not in ("prefix", "robot") for p in built}
    problems += [f"key {p} (a builder's) has no row in the key table" for p in sorted(leaves - tabled)]
    problems += [f"key table row {p} is built by no Keys method" for p in sorted(tabled - leaves)]
    messages = set(message_types())
    for row in table:
        carried = row[1].strip("`")
        if carried not in messages and carried not in ("liveliness token", "reserved"):
            problems.append(f"key table row {row[0]}: {carried!r} is no message type")
    return problems


def test_every_key_is_documented() -> None:
    patterns = _key_patterns()
    assert {"state", "sensor", "cmd_vel", "task", "checkpoint", "alive", "clock", "tick_done",
            "sync_participant", "sim_status"} <= set(patterns)
    assert "safeguard/{site}/robot/{id}/sensor/odom" in patterns["sensor"]
    assert _key_problems(PROTOCOL.read_text(encoding="utf-8")) == []


# ---------------------------------------------------------------- report


def _launcher_run_keys() -> list[str]:
    """The keys of the run dict simulate_fleet.py passes to RunRecorder.report."""
    tree = ast.parse((REPO / "simulate_fleet.py").read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                and node.func.attr == "report" and node.args and isinstance(node.args[0], ast.Dict)):
            return [ast.literal_eval(k) for k in node.args[0].keys]
    raise AssertionError("simulate_fleet.py no longer calls recorder.report({...}): update this test")


def _recorded_report(run: dict[str, Any]) -> dict[str, Any]:
    """A report from a real RunRecorder fed one visit, one tick and a final status."""
    keys = Keys("docs_test")
    with open_session(TransportConfig()) as session:
        recorder = RunRecorder(session, keys)
        try:
            put(session, keys.clock, ClockTick(tick=0, stamp=0.0, sync=True, sensors=["odom"]))
            put(session, keys.checkpoint("g1_0"),
                CheckpointVisit(robot_id="g1_0", checkpoint_id="cp_a", stamp=1.5))
            time.sleep(0.2)
            put(session, keys.sim_status, SimStatus(
                stamp=2.0, tick=40, finished=True,
                robots=[RobotSimStats(robot_id="g1_0", collisions=1, distance=3.0, pose=Pose2D(x=1.0))]))
            assert recorder.finished.wait(5.0), "the recorder never saw the final status"
            return recorder.report(run)
        finally:
            recorder.close()


@pytest.fixture(scope="module")
def report() -> dict[str, Any]:
    return _recorded_report({k: None for k in _launcher_run_keys()})


def _report_problems(text: str, report: dict[str, Any]) -> list[str]:
    body = _sections(text, 2).get("The run report (`simulate_fleet.py --report PATH.json`)")
    if body is None:
        return ["no section ## The run report (`simulate_fleet.py --report PATH.json`)"]
    robot = report["robots"][0]
    expected = set(report) | set(robot)
    documented = set(_first_column(body))
    problems = [f"report field {k!r} undocumented" for k in sorted(expected - documented)]
    problems += [f"documented report field {k!r} is not in the report" for k in sorted(documented - expected)]
    nested = set(robot["final_pose"]) | set(robot["checkpoints_visited"][0])
    problems += [f"report field {k!r} undocumented" for k in sorted(nested) if f"`{k}`" not in body]
    examples = _code_blocks(body, "json")
    if not examples:
        problems.append("the report section has no ```json example")
    else:
        example = json.loads(examples[0])
        if set(example) != set(report):
            problems.append(f"the JSON example's keys {sorted(example)} are not the report's {sorted(report)}")
        if set(example["robots"][0]) != set(robot):
            problems.append("the JSON example's robot entry has other keys than the report's")
    return problems


def test_every_report_field_is_documented(report: dict[str, Any]) -> None:
    run_keys = _launcher_run_keys()
    assert {"facility", "seed", "sync", "crashed"} <= set(run_keys)
    assert report["robots"][0]["checkpoints_visited"] == [{"checkpoint": "cp_a", "time": 1.5}]
    assert report["finished"] is True and report["collisions"] == 1
    assert _report_problems(PROTOCOL.read_text(encoding="utf-8"), report) == []


# ---------------------------------------------------------------- protocol examples


def _python_examples() -> list[str]:
    return _code_blocks(PROTOCOL.read_text(encoding="utf-8"), "python")


def _example_namespace(source: str) -> dict[str, Any]:
    namespace: dict[str, Any] = {"__name__": "protocol_example"}  # not __main__: main() stays idle
    exec(compile(source, "PROTOCOL.md example", "exec"), namespace)  # noqa: S102 - our own docs
    return namespace


def test_python_examples_compile() -> None:
    examples = _python_examples()
    assert len(examples) >= 1
    for i, source in enumerate(examples):
        compile(source, f"PROTOCOL.md python example {i}", "exec")


def test_state_example_reads_real_states() -> None:
    describe = _example_namespace(_python_examples()[0])["describe"]
    state = RobotState(robot_id="g1_7", stamp=3.25, pose=Pose2D(x=1.5, y=-2.0, yaw=0.5),
                       twist=Twist2D(), mode="patrol", task_id="patrol-0001-1-g1_7",
                       goal_checkpoint="cp_a")
    line = describe(encode(state))
    assert line is not None and "g1_7" in line and "patrol" in line and "cp_a" in line
    assert describe(encode(Odometry(robot_id="g1_7", stamp=1.0, pose=Pose2D(), twist=Twist2D()))) is None


def test_command_example_encodes_a_valid_command() -> None:
    examples = _python_examples()
    assert len(examples) >= 2, "PROTOCOL.md lost its driving example"
    velocity_command = _example_namespace(examples[1])["velocity_command"]
    cmd = decode(velocity_command("g1_0", 0.4, 0.0, 0.3, 12.0), VelocityCommand)
    assert cmd == VelocityCommand(robot_id="g1_0", stamp=12.0, twist=Twist2D(vx=0.4, wz=0.3))


# ---------------------------------------------------------------- facility


def _facility_example(text: str) -> str:
    blocks = _code_blocks(text, "yaml")
    assert blocks, "FACILITY.md has no ```yaml example"
    return blocks[0]


def _allowed_fields(data: dict[str, Any], where: list[Any]) -> list[str]:
    """The fields the parser accepts in the mapping at `where`, from its unknown-field error."""
    probe = copy.deepcopy(data)
    target = probe
    for step in where:
        target = target[step]
    target["zz_no_such_field"] = 1
    with pytest.raises(FacilityError) as err:
        parse_facility(yaml.safe_dump(probe, sort_keys=False), "probe.yaml")
    m = re.search(r"zz_no_such_field: unknown field \(allowed: (\[.*?\])\)", str(err.value))
    assert m, f"unexpected error for a field injected at {where}: {err.value}"
    return ast.literal_eval(m.group(1))


def _facility_sections(example: str) -> dict[str, set[str]]:
    """Section name (`facility`, `bounds`, `zones[]`, `zones[].access` ...) -> accepted fields,
    discovered by probing the parser with the example plant."""
    data = yaml.safe_load(example)
    sections: dict[str, set[str]] = {}

    def visit(where: list[Any], name: str) -> None:
        sections[name] = set(_allowed_fields(data, where))
        node = data
        for step in where:
            node = node[step]
        for field in sorted(sections[name]):
            child = f"{field}" if name == "facility" else f"{name}.{field}"
            value = node.get(field)
            if isinstance(value, dict) and child not in sections:
                visit([*where, field], child)
            elif isinstance(value, list) and value and isinstance(value[0], dict) and f"{child}[]" not in sections:
                visit_items([*where, field], f"{child}[]")

    def visit_items(where: list[Any], name: str) -> None:
        node = data
        for step in where:
            node = node[step]
        sections[name] = set(_allowed_fields(data, [*where, 0]))
        # Nested mappings may appear in any item (the first zone may have no access rule).
        for field in sorted(sections[name]):
            child = f"{name}.{field}"
            for i, item in enumerate(node):
                value = item.get(field)
                if isinstance(value, dict) and child not in sections:
                    visit([*where, i, field], child)
                elif (isinstance(value, list) and value and isinstance(value[0], dict)
                      and f"{child}[]" not in sections):
                    visit_items([*where, i, field], f"{child}[]")

    visit([], "facility")
    return sections


def _parser_field_names() -> set[str]:
    """Every field name in a `{...}` set literal passed to `_Reader.mapping` in shared/facility.py."""
    tree = ast.parse((REPO / "shared" / "facility.py").read_text(encoding="utf-8"))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "mapping":
            for arg in node.args:
                if isinstance(arg, ast.Set):
                    names |= {ast.literal_eval(e) for e in arg.elts}
    return names


def _facility_problems(text: str, sections: dict[str, set[str]]) -> list[str]:
    problems = []
    for name, allowed in sections.items():
        body = _section(text, name)
        if body is None:
            problems.append(f"no section ### `{name}`")
            continue
        documented = set(_first_column(body))
        problems += [f"{name}.{f} undocumented" for f in sorted(allowed - documented)]
        problems += [f"{name}.{f} documented but not accepted" for f in sorted(documented - allowed)]
    return problems


@pytest.fixture(scope="module")
def facility_sections() -> dict[str, set[str]]:
    return _facility_sections(_facility_example(FACILITY.read_text(encoding="utf-8")))


def test_facility_example_parses_and_uses_every_section() -> None:
    example = _facility_example(FACILITY.read_text(encoding="utf-8"))
    plant = parse_facility(example, "FACILITY.md")
    data = yaml.safe_load(example)
    top = set(_allowed_fields(data, []))
    assert top - set(data) == set(), "the example should show every top-level section"
    assert plant.checkpoints and plant.docks and any(z.access for z in plant.zones)
    assert any(p.valves for p in plant.pipes)


def test_every_facility_section_and_field_is_documented(facility_sections: dict[str, set[str]]) -> None:
    assert {"facility", "bounds", "walls[]", "zones[]", "zones[].access", "equipment[]", "pipes[]",
            "pipes[].valves[]", "checkpoints[]", "docks[]", "suppression[]", "circuits[]"} <= set(facility_sections)
    # The probe found every field the parser names anywhere, so no section went unexplored.
    assert set().union(*facility_sections.values()) == _parser_field_names()
    assert _facility_problems(FACILITY.read_text(encoding="utf-8"), facility_sections) == []


def test_default_plant_counts_are_current() -> None:
    body = _sections(FACILITY.read_text(encoding="utf-8"), 2)["The default plant (`--facility default`)"]
    plant = load_facility("default")
    counts = {"walls": len(plant.walls), "zones": len(plant.zones), "equipment": len(plant.equipment),
              "pipes": len(plant.pipes), "checkpoints": len(plant.checkpoints), "docks": len(plant.docks),
              "suppression": len(plant.suppression), "circuits": len(plant.circuits)}
    documented = {row[0].strip("`"): int(row[1]) for row in _table_rows(body)}
    assert documented == counts
    valves = re.search(r"^\| valves \| (\d+) \|", body, re.M)
    assert valves and int(valves.group(1)) == sum(len(p.valves) for p in plant.pipes)


def test_architecture_names_the_layers_and_sync_rules() -> None:
    text = ARCHITECTURE.read_text(encoding="utf-8")
    for module in ("perception/depth.py", "decision/patrol.py", "planning/occupancy.py",
                   "planning/obstacle_layer.py", "planning/dstar_lite.py", "planning/mppi.py",
                   "planning/navigator.py", "action/locomotion.py"):
        assert module in text and (REPO / "robot_agent" / module).is_file(), module
    for key in ("sim/participant/{name}", "sim/tick/{participant}", "ClockTick", "TickDone"):
        assert key in text, key


# ---------------------------------------------------------------- the checkers can fail


def _without_row(text: str, first_cell: str, after: str | None = None) -> str:
    """`text` with the first table row starting with `first_cell` (after `after`) removed."""
    start = text.index(after) if after else 0
    pattern = re.compile(rf"^\| {re.escape(first_cell)} \|.*\n", re.M)
    m = pattern.search(text, start)
    assert m, first_cell
    return text[:m.start()] + text[m.end():]


def test_checkers_catch_missing_and_stale_entries(report: dict[str, Any],
                                                  facility_sections: dict[str, set[str]]) -> None:
    protocol = PROTOCOL.read_text(encoding="utf-8")
    assert any("battery" in p for p in _message_problems(_without_row(protocol, "`battery`")))
    stale = protocol.replace("| `tick` | int | the tick finished |", "| `tock` | int | the tick finished |")
    assert any("TickDone" in p for p in _message_problems(stale))
    assert any("sim/status" in p for p in _key_problems(_without_row(protocol, "`safeguard/{site}/sim/status`")))
    extra_key = protocol.replace("| `safeguard/{site}/sim/status` |", "| `safeguard/{site}/sim/gone` |")
    assert any("sim/gone" in p for p in _key_problems(extra_key))
    assert any("bad_messages" in p for p in _report_problems(_without_row(protocol, "`bad_messages`"), report))
    facility = FACILITY.read_text(encoding="utf-8")
    assert any("setpoint" in p for p in _facility_problems(_without_row(facility, "`setpoint`"), facility_sections))
    stale_field = facility.replace("| `radius` | number, m | 0.8 |", "| `radius_m` | number, m | 0.8 |")
    assert any("radius" in p for p in _facility_problems(stale_field, facility_sections))

