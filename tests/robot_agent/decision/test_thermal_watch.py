"""ThermalWatch on simulator thermal views: baseline patrol, then the stuck valve as root cause."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from robot_agent.decision.thermal_watch import ThermalWatch
from robot_agent.memory.baselines import BaselineStore
from robot_agent.perception.thermal import ThermalFrameError
from shared.datasets import Dataset
from shared.facility import load_facility
from shared.messages import CameraIntrinsics, ThermalFrame


@pytest.fixture(scope="module")
def views(tmp_path_factory) -> Dataset:
    out = tmp_path_factory.mktemp("thermal") / "set"
    subprocess.run([sys.executable, "-m", "fleet.dataset", "thermal", "--seeds", "5", "--samples", "12",
                    "--out", str(out), "--quiet"], check=True)
    return Dataset(out, "thermal")


def frame(label: dict, temp_c: np.ndarray, stamp: float) -> ThermalFrame:
    ck = np.round((temp_c.astype(np.float64) + 273.15) * 100.0).clip(0, 65535).astype("<u2")
    return ThermalFrame(robot_id="g1_0", stamp=stamp, intrinsics=CameraIntrinsics(**label["intrinsics"]),
                        camera_position=tuple(label["camera_position"]),
                        camera_rotation=tuple(label["camera_rotation"]), centikelvin=ck.tobytes())


def test_first_look_is_the_baseline_and_a_hot_valve_is_the_root_cause(views: Dataset, tmp_path) -> None:
    facility = load_facility("default")
    hot = [i for i, lab in enumerate(views.labels) if lab["anomaly"] and lab["true_delta_c"] > 30]
    calm = [i for i, lab in enumerate(views.labels) if lab["case"] == "none"]
    assert hot and calm, "the seed's views must hold both cases"
    for i in hot + calm:
        lab = views.labels[i]
        watch = ThermalWatch(facility, BaselineStore(tmp_path / f"b{i}"))
        assert watch.inspect(lab["checkpoint"], frame(lab, views.arrays["baseline"][i], 10.0), 10.0) == []
        alerts = watch.inspect(lab["checkpoint"], frame(lab, views.arrays["current"][i], 20.0), 20.0)
        if i in calm:
            assert alerts == [], lab
            continue
        assert [a.hazard for a in alerts] == ["thermal"], lab
        a = alerts[0]
        assert lab["valve_id"] in a.summary
        assert np.hypot(a.position[0] - lab["world"][0], a.position[1] - lab["world"][1]) < 1.0
        # The same hot spot seen again is not alerted twice; once it cooled down, it is news again.
        assert watch.inspect(lab["checkpoint"], frame(lab, views.arrays["current"][i], 21.0), 21.0) == []
        assert watch.inspect(lab["checkpoint"], frame(lab, views.arrays["baseline"][i], 22.0), 22.0) == []
        again = watch.inspect(lab["checkpoint"], frame(lab, views.arrays["current"][i], 23.0), 23.0)
        assert [x.hazard for x in again] == ["thermal"]


def test_a_dead_frame_reading_absolute_zero_is_refused(views: Dataset, tmp_path) -> None:
    lab = views.labels[0]
    bad = ThermalFrame(robot_id="g1_0", stamp=1.0, intrinsics=CameraIntrinsics(**lab["intrinsics"]),
                       camera_position=tuple(lab["camera_position"]), camera_rotation=tuple(lab["camera_rotation"]),
                       centikelvin=bytes(2 * 160 * 120))
    watch = ThermalWatch(load_facility("default"), BaselineStore(tmp_path / "b"))
    with pytest.raises(ThermalFrameError):
        watch.inspect(lab["checkpoint"], bad, 1.0)


def _look(facility, camera: tuple[float, float, float], target: tuple[float, float, float], stamp: float,
          spot=None) -> ThermalFrame:
    from tests.robot_agent.decision.fakes import looking_at, thermal_frame
    return thermal_frame(facility, camera, looking_at(camera, target), stamp, spot)


def test_a_pipe_beside_a_hotter_one_in_the_image_is_not_read_from_another_pose_than_the_baselines(tmp_path) -> None:
    """Along the rack the three pipes lie pixels apart, and from another pose the thermal-oil
    line's pixels read the steam main: 85 degC over baseline, a false alert (trials, 25 Dec)."""
    facility = load_facility("default")
    watch = ThermalWatch(facility, BaselineStore(tmp_path))
    rack = (20.0, 28.0, 3.4)
    assert watch.inspect("cp", _look(facility, (40.0, 22.0, 1.33), rack, 0.0), 0.0) == []
    assert watch.inspect("cp", _look(facility, (40.3, 22.2, 1.33), rack, 10.0), 10.0) == []


def test_a_hot_valve_seen_from_another_pose_is_still_found_and_named(tmp_path) -> None:
    from tests.robot_agent.decision.fakes import FakeHotSpot
    facility = load_facility("default")
    oil = next(p for p in facility.pipes if p.id == "pipe_thermal_oil")
    valve = (30.0, 28.0, 3.4)
    watch = ThermalWatch(facility, BaselineStore(tmp_path))
    assert watch.inspect("cp", _look(facility, (36.0, 24.0, 1.4), valve, 0.0), 0.0) == []
    alerts = watch.inspect("cp", _look(facility, (36.3, 24.3, 1.4), valve, 10.0, FakeHotSpot(oil, "valve_oil_02", 40.0)),
                           10.0)
    assert len(alerts) == 1 and "valve_oil_02" in alerts[0].summary and "dT 40.0" in alerts[0].summary
