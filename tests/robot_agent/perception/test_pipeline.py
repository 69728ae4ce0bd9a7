"""The whole L1 on rendered frames: fires found and placed within 0.5 m, workers known, intruders not;
people placed behind a wall of the plan moved in front of it."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from robot_agent.memory.personnel import PersonnelDatabase, enroll_dataset
from robot_agent.perception.fire_smoke import FireSmokeDetector
from robot_agent.perception.map_rays import MapSolids
from robot_agent.perception.pipeline import BEHIND_SOLID_M, FrameError, Perception, in_front_of_solids
from robot_agent.perception.reid import ReidEncoder
from robot_agent.perception.score import rgbd_frame
from shared.datasets import Dataset, box_iou
from shared.facility import load_facility
from tests.support.procs import REPO
from tests.support.reid_data import ENROL, render_reid


@pytest.fixture(scope="module")
def frames(tmp_path_factory) -> Dataset:
    out = tmp_path_factory.mktemp("det") / "set"
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    subprocess.run([sys.executable, "-m", "fleet.dataset", "detection", "--seeds", "950-951", "--samples", "40",
                    "--out", str(out), "--quiet"], check=True, cwd=REPO, env=env, timeout=300)
    return Dataset(out, "detection")


@pytest.fixture(scope="module")
def perception(tmp_path_factory):
    enrol = render_reid(tmp_path_factory.getbasetemp(), ENROL)
    encoder = ReidEncoder()
    db = PersonnelDatabase(tmp_path_factory.mktemp("db") / "personnel.db", encoder)
    enroll_dataset(db, Dataset(enrol, "reid"))
    yield Perception(FireSmokeDetector(), encoder, db)
    db.close()


def sightings_of(perception: Perception, frames: Dataset, i: int):
    return perception.rgbd(rgbd_frame(frames.labels[i], frames.arrays["rgb"][i], frames.arrays["depth"][i]))


def matched(sightings, instance: dict):
    hits = [s for s in sightings if s.kind == instance["kind"] and box_iou(s.detection.box, tuple(instance["box"])) > 0.3]
    return max(hits, key=lambda s: s.detection.confidence, default=None)


def test_visible_fires_are_detected_and_localised_within_half_a_metre(perception, frames) -> None:
    errors = []
    for i, label in enumerate(frames.labels):
        fires = [f for f in label["instances"] if f["kind"] == "fire" and f["pixels"] >= 150]
        if not fires:
            continue
        sightings = sightings_of(perception, frames, i)
        for f in fires:
            s = matched(sightings, f)
            assert s is not None, f"sample {i}: fire {f['box']} not detected"
            assert s.severity > 0
            if s.world is not None:
                errors.append(np.hypot(s.world[0] - f["world"][0], s.world[1] - f["world"][1]))
    assert len(errors) >= 3, "the seeds must show a few large fires"
    assert np.median(errors) < 0.5, errors


def test_workers_are_recognised_and_intruders_are_not(perception, frames) -> None:
    seen = {"worker": 0, "intruder": 0}
    for i, label in enumerate(frames.labels):
        people = [p for p in label["instances"] if p["kind"] == "person" and p["pixels"] >= 400]
        if not people:
            continue
        sightings = sightings_of(perception, frames, i)
        for p in people:
            s = matched(sightings, p)
            if s is None or s.match is None:  # missed, or seen too small or cut by the edge to identify
                continue
            if p["authorized"]:
                seen["worker"] += 1
                assert s.match.person_id == p["identity"], (i, p["identity"], s.match)
            else:
                seen["intruder"] += 1
                assert s.unknown_person, (i, s.match)
    assert seen["worker"] and seen["intruder"], seen


def test_frames_that_do_not_decode_are_refused(perception, frames) -> None:
    good = rgbd_frame(frames.labels[0], frames.arrays["rgb"][0], frames.arrays["depth"][0])
    from dataclasses import replace
    with pytest.raises(FrameError, match="JPEG"):
        perception.rgbd(replace(good, rgb_jpeg=b"not a jpeg"))
    with pytest.raises(FrameError, match="16-bit PNG"):
        perception.rgbd(replace(good, depth_png=b""))


def test_only_people_tall_enough_and_whole_in_view_are_identified() -> None:
    from robot_agent.perception.pipeline import identifiable
    assert identifiable((50, 20, 65, 60), 160, 120)
    assert identifiable((50, 20, 65, 41), 160, 120)       # 22 px: a few px short of the scorer's 24 is box jitter
    assert not identifiable((50, 20, 65, 40), 160, 120)   # 21 px tall: too far
    assert not identifiable((0, 20, 15, 60), 160, 120)    # cut by the left edge
    assert not identifiable((50, 0, 65, 60), 160, 120)    # head out of the frame


def test_re_id_also_looks_above_the_box_for_a_helmet() -> None:
    from robot_agent.perception.pipeline import _with_head_room
    assert _with_head_room((50, 40, 65, 79)) == (50, 34, 65, 79)   # 40 px tall: 6 px more head room
    assert _with_head_room((50, 2, 65, 79)) == (50, 0, 65, 79)     # never above the frame


def test_a_users_yolo_detector_drops_in(frames, tmp_path) -> None:
    from robot_agent.perception.yolo_onnx import YoloOnnxDetector
    from tests.robot_agent.perception.test_yolo_onnx import FIRE, _candidates, _save_model

    i, fire = next((i, f) for i, lab in enumerate(frames.labels) for f in lab["instances"]
                   if f["kind"] == "fire" and f["pixels"] >= 150)
    u0, v0, u1, v1 = fire["box"]  # 160 x 120 letterboxed into 320 x 320: scale 2, 40 px bars
    model = _save_model(tmp_path, _candidates([((u0 + u1) + 0.0, (v0 + v1) + 40.0, 2.0 * (u1 - u0), 2.0 * (v1 - v0),
                                                FIRE, 0.9)]), names="{0: 'smoke', 1: 'fire'}")
    sightings = Perception(YoloOnnxDetector(model)).rgbd(
        rgbd_frame(frames.labels[i], frames.arrays["rgb"][i], frames.arrays["depth"][i]))
    [s] = sightings
    assert s.kind == "fire" and box_iou(s.detection.box, tuple(fire["box"])) > 0.8
    assert s.severity > 0 and s.density == "" and s.match is None
    assert s.world is not None and np.hypot(s.world[0] - fire["world"][0], s.world[1] - fire["world"][1]) < 1.5


def test_a_fire_lying_flat_on_the_floor_is_a_marking_not_a_fire(perception, frames) -> None:
    """The same rendered flame, once as it is and once with its depth moved onto the floor
    plane (what an orange floor marking gives): only the first is a fire."""
    i, fire = next((i, f) for i, lab in enumerate(frames.labels) for f in lab["instances"]
                   if f["kind"] == "fire" and f["pixels"] >= 150)
    label, rgb, depth = frames.labels[i], frames.arrays["rgb"][i], frames.arrays["depth"][i].copy()
    assert any(s.kind == "fire" for s in perception.rgbd(rgbd_frame(label, rgb, depth)))
    k = label["intrinsics"]
    rot = np.asarray(label["camera_rotation"]).reshape(3, 3)
    cam_z = label["camera_position"][2]
    u0, v0, u1, v1 = fire["box"]
    v, u = np.mgrid[v0:v1 + 1, u0:u1 + 1]
    rays = np.stack([(u - k["cx"]) / k["fx"], (v - k["cy"]) / k["fy"], np.ones(u.shape)], axis=-1) @ rot.T
    down = rays[..., 2] < -1e-3
    depth[v0:v1 + 1, u0:u1 + 1] = np.where(down, np.clip(cam_z / -np.where(down, rays[..., 2], -1) * 1000, 0, 65535), 0)
    flat = perception.rgbd(rgbd_frame(label, rgb, depth.astype(np.uint16)))
    assert not any(s.kind == "fire" and box_iou(s.detection.box, tuple(fire["box"])) > 0.3 for s in flat)


def test_a_person_beyond_the_depth_range_is_placed_from_their_feet() -> None:
    """A worker 9 m ahead, where the D455 returns no depth: placed on the floor under the box."""
    from fleet.dataset import Scene
    from fleet.scenarios import ROSTER
    from shared.facility import load_facility

    scene = Scene(3, robots=1, width=160, height=120, thermal=False, facility=load_facility("default"))
    try:
        scene.hazards.add_standing_person(ROSTER[0], 20.0, 21.0, 0.0)
        scene.place(11.0, 21.0, 0.0)
        scene.set_time(0.0)
        frame = scene.sim.camera.capture(scene.sim.data, scene.robot, 0.0)
    finally:
        scene.close()
    people = [s for s in Perception(FireSmokeDetector()).rgbd(frame) if s.kind == "person"]
    assert len(people) == 1 and people[0].world is not None
    assert np.hypot(people[0].world[0] - 20.0, people[0].world[1] - 21.0) < 1.0


def test_a_person_placed_behind_a_wall_is_moved_in_front_of_it() -> None:
    solids = MapSolids(load_facility("default"))
    camera = (36.0, 35.0, 1.2)  # in the quality lab, whose east wall stands at x = 42
    x, y, z = in_front_of_solids(solids, camera, (45.2, 38.6, 0.9))  # in the chemical storage, beyond it
    assert 41.0 < x < 42.0 - BEHIND_SOLID_M + 0.05 and z == 0.9
    assert (y - 35.0) / (x - 36.0) == pytest.approx((38.6 - 35.0) / (45.2 - 36.0))  # on the same bearing
    assert in_front_of_solids(solids, camera, (39.0, 37.0, 0.9)) == (39.0, 37.0, 0.9)  # in the room: kept
