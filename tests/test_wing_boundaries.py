"""The three wings stand on shared/ alone; simulate_fleet.py starts them and imports none."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
WINGS = ("fleet", "robot_agent", "control_center")


def _imported_packages(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module.split(".")[0])
        elif isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", "")) in (
                "import_module", "__import__") and node.args and isinstance(node.args[0], ast.Constant):
            found.add(str(node.args[0].value).split(".")[0])
    return found


@pytest.mark.parametrize("wing", WINGS)
def test_wing_imports_no_other_wing(wing: str) -> None:
    files = sorted((REPO / wing).rglob("*.py"))
    assert files, f"{wing}/ has no modules"
    others = set(WINGS) - {wing}
    offenders = {str(f.relative_to(REPO)): sorted(_imported_packages(f) & others) for f in files}
    assert {f: o for f, o in offenders.items() if o} == {}


def test_shared_imports_no_wing() -> None:
    offenders = {str(f.relative_to(REPO)): sorted(_imported_packages(f) & set(WINGS))
                 for f in (REPO / "shared").rglob("*.py")}
    assert {f: o for f, o in offenders.items() if o} == {}


def test_launcher_imports_no_wing() -> None:
    assert _imported_packages(REPO / "simulate_fleet.py") & set(WINGS) == set()


def test_the_checker_sees_imports(tmp_path: Path) -> None:
    probe = tmp_path / "probe.py"
    probe.write_text("import fleet.sim\nfrom control_center import x\nimportlib.import_module('robot_agent.a')\n")
    assert _imported_packages(probe) >= set(WINGS)
