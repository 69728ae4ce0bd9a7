"""ToolOrchestra: the paper's 23 tools in four categories, their schemas, and docs/TOOLS.md."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from robot_agent.decision.orchestra import PAPER_COUNTS, ToolOrchestra, default_orchestra
from robot_agent.decision.tools import CATEGORIES
from robot_agent.decision.tools_actuation import ALERT_TARGETS
from shared.facility import load_facility
from shared.messages import NOTIFY_CHANNELS
from tests.robot_agent.decision.fakes import FakePlant

REPO = Path(__file__).resolve().parents[3]
PAPER_NAMES = ("perception_fire_smoke", "perception_thermal_scan", "perception_thermal_mapping",
               "perception_thermal_trend", "perception_depth_localize", "reasoning_fire_severity",
               "reasoning_thermal_hazard", "reasoning_spill_hazard", "knowledge_facility_map",
               "knowledge_thermal_baselines", "knowledge_personnel_db", "actuation_remote_valve",
               "actuation_fire_suppression", "actuation_locomotion")


def test_twenty_three_tools_in_the_papers_categories_with_the_papers_names() -> None:
    tools = default_orchestra()
    assert len(tools.names) == 23 == len(set(tools.names))
    assert {c: len(tools.by_category(c)) for c in CATEGORIES} == PAPER_COUNTS
    assert set(PAPER_NAMES) <= set(tools.names)
    for name in tools.names:
        assert name.startswith(f"{tools.get(name).category}_")


def test_every_schema_is_a_function_a_chat_endpoint_accepts() -> None:
    for schema in default_orchestra().schemas():
        assert schema["type"] == "function"
        fn = schema["function"]
        assert fn["name"] and len(fn["description"]) > 20 and "Returns: " in fn["description"]
        params = fn["parameters"]
        assert params["type"] == "object" and params["additionalProperties"] is False
        assert set(params["required"]) <= set(params["properties"])
        for name, prop in params["properties"].items():
            assert prop["description"], f"{fn['name']}.{name} is not described"
        json.dumps(schema, allow_nan=False)


def test_the_alert_tool_reaches_every_notification_channel() -> None:
    assert set(NOTIFY_CHANNELS) <= set(ALERT_TARGETS)


def test_an_unknown_tool_is_an_observation() -> None:
    plant = FakePlant(load_facility("default"), (10.0, 5.0, 0.0))
    result = default_orchestra().call("perception_xray", {}, plant.context())
    assert not result.ok and "no tool 'perception_xray'" in result.error and "perception_fire_smoke" in result.error


def test_a_tool_registered_twice_is_refused() -> None:
    tool = default_orchestra().get("actuation_speaker")
    try:
        ToolOrchestra([tool, tool])
    except ValueError as exc:
        assert "twice" in str(exc)
    else:
        raise AssertionError("a duplicate tool was accepted")


def test_docs_tools_md_is_current() -> None:
    out = subprocess.run([sys.executable, "-m", "robot_agent.decision.orchestra", "--markdown"], cwd=REPO,
                         capture_output=True, text=True, check=True).stdout
    assert out == default_orchestra().markdown()
    assert (REPO / "docs" / "TOOLS.md").read_text(encoding="utf-8") == out, \
        "docs/TOOLS.md is stale: python -m robot_agent.decision.orchestra --markdown > docs/TOOLS.md"
    for name in default_orchestra().names:
        assert f"### `{name}`" in out
