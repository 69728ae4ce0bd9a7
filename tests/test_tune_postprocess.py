"""The smoke post-processing sweep on small rendered sets: the defaults are one of its settings."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fleet.dataset import render_detection
from robot_agent.perception.fire_smoke import DetectorConfig
from bench.tune_postprocess import GRID, main, smoke_setting


def test_the_sweep_ranks_settings_and_cannot_do_worse_than_the_defaults(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    render_detection([3], 6, tmp_path / "aimed", progress=False)
    render_detection([4], 6, tmp_path / "patrol", progress=False, patrol_views=True)
    assert main(["--data", str(tmp_path / "aimed"), str(tmp_path / "patrol"), "--top", "5"]) == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    defaults, best = lines[0]["defaults"], lines[1:]
    assert len(best) == 5
    f1 = [b["smoke"]["f1"] for b in best]
    assert f1 == sorted(f1, reverse=True)
    assert f1[0] >= defaults["smoke"]["f1"]  # the defaults lie in the grid
    assert all(set(b["smoke_setting"]) == set(GRID) for b in best)


def test_a_setting_changes_smoke_only_and_bad_flags_exit_2(tmp_path: Path) -> None:
    base = DetectorConfig()
    s = smoke_setting(base, 0.4, 0.5, 7, 8, 20)
    assert s.thresholds["smoke"] == 0.4 and s.top_strip_px["smoke"] == 8 and s.close_px["smoke"] == 7
    assert {k: v for k, v in s.thresholds.items() if k != "smoke"} == \
        {k: v for k, v in base.thresholds.items() if k != "smoke"}
    with pytest.raises(SystemExit) as exc:
        main(["--data", str(tmp_path / "none")])
    assert exc.value.code == 2
