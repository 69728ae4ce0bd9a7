"""Thermal anomaly detection on simulator frames: a stuck valve on the default plant's oil line.

One robot stands 5 m south of valve_oil_01 (pipe_thermal_oil at (12, 28), 3.4 m up), body
pitched back so the head camera sees the pipe rack; a baseline frame is taken before the
fault, the valve sticks, and sim time jumps ahead (`Hazards.update`, no thousands of ticks).
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import pytest

from robot_agent.perception.root_cause import root_cause
from robot_agent.perception.thermal import (ThermalFrameError, anomaly, decode_frame, pipe_profile,
                                            validate_image)
from tests.fleet.test_sensors import NO_OFFSCREEN_GL

VALVE = "valve_oil_01"
VALVE_XYZ = np.array([12.0, 28.0, 3.4])
PIPE = "pipe_thermal_oil"


class ValveScene:
    """A Simulator with one robot looking at valve_oil_01, hazards without a scenario."""

    def __init__(self) -> None:
        import mujoco

        from fleet.hazards.manager import Hazards
        from fleet.sim import SimConfig, Simulator
        from fleet.thermal import ThermalCamera
        from shared.facility import load_facility
        from shared.g1 import G1_DEFAULT_JOINT_POS, G1_STANDING_HEIGHT

        self.facility = load_facility("default")
        self.sim = Simulator(SimConfig(facility="default", robots=1, scenario="patrol", cameras=False),
                             self.facility)
        sim = self.sim
        sim.hazards = Hazards(sim.world)  # no scheduled workers, fires or faults
        self.robot = sim.world.index.robots[0]
        r = self.robot
        yaw, pitch = math.pi / 2, -0.5  # facing +y, nose up ~29 deg
        qz = np.array([math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)])
        qy = np.array([math.cos(pitch / 2), 0, math.sin(pitch / 2), 0])
        q = np.zeros(4)
        mujoco.mju_mulQuat(q, qz, qy)
        sim.data.qpos[r.free_qpos: r.free_qpos + 7] = (12.0, 23.0, G1_STANDING_HEIGHT, *q)
        sim.data.qpos[r.joint_qpos] = G1_DEFAULT_JOINT_POS
        self.camera = ThermalCamera(sim.world.model, sim.config.thermal_camera,
                                    rng=np.random.default_rng(7), segmentation=sim.segmentation)
        self.pipe = next(p for p in self.facility.pipes if p.id == PIPE)
        self.jump(0.0)

    def jump(self, t: float) -> None:
        import mujoco
        self.sim.hazards.update(self.sim.data, t)
        mujoco.mj_kinematics(self.sim.world.model, self.sim.data)

    def capture(self):
        hz = self.sim.hazards
        return self.camera.capture(self.sim.data, self.robot, hz.t, hz.geom_temperatures(self.sim.data),
                                   hz.emissivity, hz.ambient, hz.puffs)

    def close(self) -> None:
        self.sim.close()


@pytest.fixture(scope="module")
def scene():
    if NO_OFFSCREEN_GL:
        pytest.skip("mujoco was imported before MUJOCO_GL=egl was set")
    s = ValveScene()
    base = s.capture()
    s.sim.hazards.stick_valve(VALVE, stuck_at=0.15, at=10.0)
    s.jump(250.0)  # four rise time constants: ~98 % of the 60.8 K hot spot
    hot = s.capture()
    yield s, base, hot
    s.close()


def test_stuck_valve_shows_as_anomaly_at_the_valve(scene) -> None:
    s, base_f, hot_f = scene
    base, hot = decode_frame(base_f, expected_size=(160, 120)), decode_frame(hot_f)
    a = anomaly(hot, base)
    assert a.warning and a.max_delta > 15.0
    # The paper's case: 65 -> ~125.8 degC at the valve; apparent (emissivity) a bit less.
    assert 40.0 < a.max_delta < 65.0
    k = hot_f.intrinsics
    r = np.asarray(hot_f.camera_rotation).reshape(3, 3)
    rel = r.T @ (VALVE_XYZ - np.asarray(hot_f.camera_position))
    uv = (k.fx * rel[0] / rel[2] + k.cx, k.fy * rel[1] / rel[2] + k.cy)
    u0, v0, u1, v1 = a.bbox
    assert u0 - 2 <= uv[0] <= u1 + 2 and v0 - 2 <= uv[1] <= v1 + 2
    assert a.mask.sum() >= a.blob_pixels >= 2 and a.mask[a.max_pixel[1], a.max_pixel[0]]
    # No anomaly against itself, nor in the baseline against the baseline.
    assert not anomaly(base, base).warning


def test_profile_peak_is_at_the_valve_and_root_cause_is_the_valve(scene) -> None:
    s, base_f, hot_f = scene
    base, hot = decode_frame(base_f), decode_frame(hot_f)
    t0 = time.perf_counter()
    for _ in range(10):
        img = decode_frame(hot_f)
        a = anomaly(img, base)
        prof = pipe_profile(hot_f, s.pipe, temp_c=img, baseline_c=base)
        cause = root_cause(s.facility, prof.peak_position, pipe_id=s.pipe.id)
    per_frame_ms = (time.perf_counter() - t0) / 10 * 1e3
    assert prof.visible and len(prof.s) > 50
    err = float(np.linalg.norm(np.asarray(prof.peak_position) - VALVE_XYZ))
    print(f"max dT {a.max_delta:.1f} C, peak dT {prof.peak_value:.1f} C at s={prof.peak_s:.2f} m, "
          f"peak error {err:.3f} m, {per_frame_ms:.2f} ms/frame (decode+anomaly+profile+root cause)")
    assert err < 0.5
    assert prof.peak_value > 15.0
    assert cause is not None and cause.equipment_id == VALVE and cause.kind == "valve"
    assert cause.pipe_id == PIPE and cause.distance < 0.5
    assert per_frame_ms < 50.0
    # Away from the valve the line reads its baseline.
    far = np.abs(prof.s - prof.peak_s) > 2.2  # the hot spot sigma is 0.8 m
    assert far.sum() > 5 and np.median(np.abs(prof.delta[far])) < 4.0, (prof.s.min(), prof.s.max())
    # Without a baseline the profile peaks on absolute temperature.
    raw = pipe_profile(hot_f, s.pipe, temp_c=img)
    assert raw.delta is None and raw.peak_value > 90.0


def test_pipe_out_of_view_gives_an_empty_profile(scene) -> None:
    s, _, hot_f = scene
    down = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])  # columns x, y, z: looking at the floor
    floor_f = dataclasses.replace(hot_f, camera_rotation=tuple(down.ravel()))
    prof = pipe_profile(floor_f, s.pipe)  # the pipe is above the camera: behind it
    assert not prof.visible and prof.peak_position is None and math.isnan(prof.peak_value)
    assert len(prof.s) == 0
    assert root_cause(s.facility, prof.peak_position) is None


def test_root_cause_radius_and_pump() -> None:
    from shared.facility import load_facility
    fac = load_facility("default")
    assert root_cause(fac, (12.2, 28.0, 3.4)).equipment_id == VALVE
    assert root_cause(fac, (40.3, 28.3, 3.4)).equipment_id == "pump_oil"
    assert root_cause(fac, (40.3, 28.3, 3.4)).kind == "pump"
    assert root_cause(fac, (7.0, 28.0, 3.4)) is None  # no equipment within 1 m
    assert root_cause(fac, (7.0, 28.0), radius=6.0).equipment_id == VALVE


def test_bad_frames_are_rejected(scene) -> None:
    _, base_f, _ = scene
    with pytest.raises(ThermalFrameError, match="expected 80x60"):
        decode_frame(base_f, expected_size=(80, 60))
    small_k = dataclasses.replace(base_f.intrinsics, width=80, height=60)
    with pytest.raises((ThermalFrameError, ValueError)):
        dataclasses.replace(base_f, intrinsics=small_k)  # the message refuses the byte count
    zeros = dataclasses.replace(base_f, centikelvin=bytes(len(base_f.centikelvin)))  # 0 ck: -273 C
    with pytest.raises(ThermalFrameError, match="plausible"):
        decode_frame(zeros)
    nan_pose = dataclasses.replace(base_f, camera_position=(math.nan, 0.0, 1.0))
    with pytest.raises(ThermalFrameError, match="pose"):
        decode_frame(nan_pose)
    img = decode_frame(base_f)
    bad = img.copy()
    bad[3, 4] = np.nan
    with pytest.raises(ThermalFrameError, match="non-finite"):
        validate_image(bad)
    with pytest.raises(ThermalFrameError, match="non-finite"):
        anomaly(bad, img)
    with pytest.raises(ThermalFrameError, match="expected 160x120"):
        anomaly(img, img[:60, :80])
    with pytest.raises(ThermalFrameError, match="2D"):
        validate_image(img[0])
    with pytest.raises(ThermalFrameError, match="plausible"):
        validate_image(np.full((4, 4), 5000.0))


def test_baseline_samples_colder_than_the_reference_floor_are_no_reference() -> None:
    """A baseline view that read the wall (or a cooler neighbour) where the pipe should be
    made a false hot spot of 100+ degC; those samples are now no reference."""
    from robot_agent.perception.thermal import PipeProfile, profile_against

    s = np.arange(0.0, 2.0, 0.1)
    pts, uv = np.column_stack([s, np.zeros_like(s), np.zeros_like(s)]), np.zeros((len(s), 2))
    base_t = np.full(len(s), 140.0, np.float32)
    base_t[:10] = 22.0  # its first metre: the wall behind the pipe
    base = PipeProfile("p", s, pts, uv, base_t, None, 0)
    now = PipeProfile("p", s, pts, uv, np.full(len(s), 141.0, np.float32), None, 0)
    assert profile_against(now, base).peak_value > 100  # the false hot spot
    checked = profile_against(now, base, min_reference_c=120.0)
    assert checked.peak_value < 2 and checked.s.min() > 0.85  # only the stretch seen as pipe
    assert not profile_against(now, base, min_reference_c=150.0).visible  # no reference at all
