"""Thermal baseline store: on-disk round trip, view buckets, missing baselines, atomic writes."""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest

from robot_agent.memory.baselines import BaselineStore, MissingBaseline, camera_yaw, yaw_bucket
from robot_agent.perception.thermal import ThermalFrameError, anomaly, decode_frame
from shared.messages import CameraIntrinsics, ThermalFrame
from tests.fleet.test_sensors import NO_OFFSCREEN_GL


def _frame(temp_c: np.ndarray, yaw: float, stamp: float = 1.0) -> ThermalFrame:
    h, w = temp_c.shape
    # OpenCV camera looking horizontally along yaw: z forward, x right, y down.
    z = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    x = np.array([math.sin(yaw), -math.cos(yaw), 0.0])
    y = np.cross(z, x)
    rot = np.stack([x, y, z], axis=1)
    ck = np.clip(np.rint(temp_c * 100 + 27315), 0, 65535).astype("<u2").tobytes()
    return ThermalFrame(robot_id="g1_0", stamp=stamp,
                        intrinsics=CameraIntrinsics(width=w, height=h, fx=20.0, fy=20.0, cx=w / 2, cy=h / 2),
                        camera_position=(1.0, 2.0, 1.2), camera_rotation=tuple(float(v) for v in rot.ravel()),
                        centikelvin=ck)


def test_yaw_buckets() -> None:
    assert yaw_bucket(0.0) == 0 and yaw_bucket(math.pi / 2) == 2 and yaw_bucket(-math.pi / 2) == 6
    assert yaw_bucket(0.3) == 0 and yaw_bucket(2 * math.pi - 0.3) == 0 and yaw_bucket(math.pi) == 4
    img = np.full((12, 16), 22.0)
    for yaw in (0.0, 1.0, -2.0, 3.0):
        assert camera_yaw(_frame(img, yaw).camera_rotation) == pytest.approx(yaw)


def test_round_trip_on_disk_and_missing(tmp_path) -> None:
    rng = np.random.default_rng(0)
    img = (22.0 + rng.normal(0, 0.1, (12, 16))).astype(np.float32)
    store = BaselineStore(tmp_path)
    frames = [_frame(img + 0.02 * i, math.pi / 2, stamp=float(i)) for i in range(3)]
    b = store.capture("cp_pipe_rack_w", frames)
    assert b.bucket == 2 and b.frames == 3
    # Reopen from disk: same image (to centikelvin), pose and metadata.
    again = BaselineStore(tmp_path).get("cp_pipe_rack_w", math.pi / 2 + 0.2)
    assert again.temp_c.dtype == np.float32 and again.temp_c.shape == (12, 16)
    assert np.allclose(again.temp_c, img + 0.02, atol=0.006)
    assert again.camera_position == (1.0, 2.0, 1.2) and again.stamp == 2.0 and again.frames == 3
    assert BaselineStore(tmp_path).views() == [("cp_pipe_rack_w", 2)]
    assert sorted(os.listdir(tmp_path)) == ["cp_pipe_rack_w__yaw2.npz", "index.json"]  # no temp files left
    assert json.loads((tmp_path / "index.json").read_text())["views"]["cp_pipe_rack_w__yaw2"]["frames"] == 3
    # Another view of the same checkpoint, another checkpoint: clear messages.
    with pytest.raises(MissingBaseline, match=r"checkpoint 'cp_pipe_rack_w' view yaw bucket 6.*stored views of it: \[2\]"):
        store.get("cp_pipe_rack_w", -math.pi / 2)
    with pytest.raises(KeyError, match="'cp_nowhere'.*none"):
        store.get("cp_nowhere", 0.0)
    assert not store.has("cp_nowhere", 0.0) and store.has("cp_pipe_rack_w", math.pi / 2)
    # A later capture replaces the view atomically.
    store.put("cp_pipe_rack_w", math.pi / 2, img + 5.0, stamp=9.0)
    assert store.get("cp_pipe_rack_w", math.pi / 2).temp_c.mean() == pytest.approx(img.mean() + 5.0, abs=1e-3)
    (tmp_path / "cp_pipe_rack_w__yaw2.npz").unlink()
    with pytest.raises(MissingBaseline, match="is missing"):
        store.get("cp_pipe_rack_w", math.pi / 2)


def test_patrol_capture_groups_views_and_rejects_bad_input(tmp_path) -> None:
    img = np.full((12, 16), 30.0, dtype=np.float32)
    store = BaselineStore(tmp_path, yaw_buckets=4)
    got = store.capture_patrol([("cp_a", _frame(img, 0.0)), ("cp_a", _frame(img + 1, 0.1)),
                                ("cp_a", _frame(img, math.pi)), ("cp_b", _frame(img, 0.0))])
    assert sorted((b.checkpoint_id, b.bucket, b.frames) for b in got) == [("cp_a", 0, 2), ("cp_a", 2, 1),
                                                                       ("cp_b", 0, 1)]
    assert store.get("cp_a", 0.0).temp_c.mean() == pytest.approx(30.5)
    with pytest.raises(ValueError, match="yaw buckets"):
        BaselineStore(tmp_path, yaw_buckets=8)
    with pytest.raises(ValueError, match="safe file name"):
        store.put("../evil", 0.0, img)
    bad = img.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ThermalFrameError):
        store.put("cp_a", 0.0, bad)
    assert store.get("cp_a", 0.0).temp_c.mean() == pytest.approx(30.5)  # left as it was


@pytest.mark.skipif(NO_OFFSCREEN_GL, reason="no offscreen GL")
def test_baseline_patrol_then_anomaly_on_sim_frames(tmp_path) -> None:
    from tests.robot_agent.perception.test_thermal import VALVE, ValveScene

    s = ValveScene()
    try:
        store = BaselineStore(tmp_path)
        store.capture("cp_valve_oil_01", [s.capture() for _ in range(2)])
        s.sim.hazards.stick_valve(VALVE, at=1.0)
        s.jump(200.0)
        frame = s.capture()
        base = BaselineStore(tmp_path).for_frame("cp_valve_oil_01", frame)
        a = anomaly(decode_frame(frame), base.temp_c)
        assert a.warning and a.max_delta > 15.0
    finally:
        s.close()
