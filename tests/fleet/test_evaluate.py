"""python -m fleet.evaluate detection end to end on a few held-out frames."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from fleet.evaluate import build_parser
from fleet.scoring import HAZARD_TYPES
from tests.support.procs import REPO


@pytest.mark.slow
def test_detection_trial_writes_the_table_the_json_and_the_curves(tmp_path) -> None:
    out = tmp_path / "eval"
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    run = subprocess.run([sys.executable, "-m", "fleet.evaluate", "detection", "--seeds", "960-961", "--out", str(out),
                          "--samples", "24", "--thermal-samples", "12"], cwd=REPO, env=env, capture_output=True,
                         text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    results = json.loads((out / "results.json").read_text())
    assert set(results["hazards"]) == set(HAZARD_TYPES) == set(results["paper"])
    for h in results["hazards"].values():
        assert 0.0 <= h["precision"] <= 1.0 and 0.0 <= h["recall"] <= 1.0
    assert results["hazards"]["thermal"]["positives"] > 0 and results["pipeline_ms_per_frame"] > 0
    table = (out / "results.md").read_text()
    assert "| fire |" in table and "0.942" in table  # ours beside the paper's
    assert (out / "pr_curves.png").stat().st_size > 10_000
    assert "goal F1 >= 0.95" in run.stdout


def test_bad_flags_are_refused(capsys) -> None:
    parser = build_parser()
    for argv in (["detection", "--seeds", "5-3", "--out", "x"], ["detection", "--out", "x"], ["nope"]):
        with pytest.raises(SystemExit) as exc:
            parser.parse_args(argv)
        assert exc.value.code == 2
