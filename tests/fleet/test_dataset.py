"""`fleet.dataset`: real renders of small data sets, labels against masks, determinism, flags."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from fleet.dataset import (
    SMOKE_VISIBLE_DELTA,
    Scene,
    _patrol_pose,
    _visible_smoke,
    format_seeds,
    main,
    parse_seeds,
    render_detection,
    render_reid,
    render_thermal,
    split_samples,
    workwear_pair,
)
from fleet.hazards.groundtruth import Instance
from fleet.locomotion import make_locomotion
from fleet.world import build_world
from shared.datasets import CROP_H, CROP_W, MASK_BITS, Dataset
from shared.facility import load_facility


@pytest.fixture(scope="module")
def detection(tmp_path_factory: pytest.TempPathFactory) -> Dataset:
    out = tmp_path_factory.mktemp("det") / "set"
    render_detection([3, 4], 12, out, progress=False)
    return Dataset(out, "detection")


def test_detection_arrays_and_labels_agree_with_masks(detection: Dataset) -> None:
    _assert_labels_agree_with_masks(detection)
    assert "python -m fleet.dataset detection" in detection.manifest["command"]


def test_patrol_views_come_from_free_poses_all_round(tmp_path: Path) -> None:
    scene = Scene(3, robots=2, width=160, height=120, thermal=False, facility=load_facility("default"))
    try:
        poses = [_patrol_pose(scene) for _ in range(60)]
        assert all(p is not None and scene.robot_floor.is_free(p[0], p[1]) for p in poses)
        headings = np.sort([p[2] for p in poses])
        gaps = np.diff(np.concatenate([headings, headings[:1] + 2 * math.pi]))
        assert gaps.max() < math.pi / 2  # headings all round, not aimed
    finally:
        scene.close()
    render_detection([3, 4], 12, tmp_path / "patrol", progress=False, patrol_views=True)
    patrol = Dataset(tmp_path / "patrol", "detection")
    _assert_labels_agree_with_masks(patrol)
    render_detection([3, 4], 12, tmp_path / "aimed", progress=False)
    aimed = Dataset(tmp_path / "aimed", "detection")
    moved = [a["camera_position"] != b["camera_position"] for a, b in zip(patrol.labels, aimed.labels)]
    assert 0 < sum(moved) < 12  # some views, not all, taken from random poses


def _assert_labels_agree_with_masks(detection: Dataset) -> None:
    rgb, depth, masks = (detection.arrays[k] for k in ("rgb", "depth", "masks"))
    assert rgb.shape == (12, 120, 160, 3) and rgb.dtype == np.uint8
    assert depth.dtype == np.uint16 and masks.dtype == np.uint8
    kinds = set()
    for label, mask in zip(detection.labels, masks):
        assert 0.0 <= label["hour"] < 24.0 and label["intrinsics"]["width"] == 160
        assert len(label["camera_rotation"]) == 9
        for inst in label["instances"]:
            kinds.add(inst["kind"])
            u0, v0, u1, v1 = inst["box"]
            assert 0 <= u0 <= u1 < 160 and 0 <= v0 <= v1 < 120
            bits = (mask[v0:v1 + 1, u0:u1 + 1] & MASK_BITS[inst["kind"]]) != 0
            # Same-kind instances may overlap in the box; never fewer bits than pixels.
            assert bits.sum() >= inst["pixels"]
            if inst["kind"] == "smoke":  # its visible pixels lie in its plume's extent
                e0, f0, e1, f1 = inst["extent"]
                assert e0 <= u0 and f0 <= v0 and u1 <= e1 and v1 <= f1
            else:
                assert inst["pixels"] >= 20
            assert len(inst["world"]) == 3
            if inst["kind"] == "person":
                assert {"identity", "role", "authorized", "zone"} <= inst.keys()
            else:
                assert 2 <= inst["stage"] <= 4 and inst["hrr_kw"] > 0 and inst["smoke"] in ("light", "medium", "dense")
        labelled = {i["kind"] for i in label["instances"]}
        for kind, bit in MASK_BITS.items():
            if kind in labelled:
                assert (mask & bit).any()
    assert kinds, "no instance labelled in 12 samples"


def test_smoke_is_labelled_where_it_changes_the_picture() -> None:
    mask = np.zeros((4, 6), dtype=bool)
    mask[1:3, 1:5] = True
    plume = Instance("smoke", "fire_0", (1, 1, 4, 2), mask)
    contrast = np.zeros((4, 6), dtype=np.int16)
    contrast[2, 3:5] = SMOKE_VISIBLE_DELTA      # the plume's lower right shows
    contrast[0, 0] = 200                         # a change outside the plume is not smoke
    seen = _visible_smoke(plume, contrast)
    assert seen.pixels == 2 and seen.box == (3, 2, 4, 2)
    hidden = _visible_smoke(plume, np.zeros((4, 6), dtype=np.int16))
    assert hidden.pixels == 0 and hidden.box == plume.box


def test_same_command_gives_identical_arrays(detection: Dataset, tmp_path: Path) -> None:
    render_detection([3, 4], 12, tmp_path / "again", progress=False)
    again = Dataset(tmp_path / "again")
    for name, a in detection.arrays.items():
        np.testing.assert_array_equal(a, again.arrays[name])
    assert again.labels == detection.labels


def test_reid_crops_cover_identities_and_roster(tmp_path: Path) -> None:
    render_reid([5], 10, tmp_path / "r", views=4, intruders=1, progress=False)
    d = Dataset(tmp_path / "r", "reid")
    assert d.arrays["crops"].shape == (10, CROP_H, CROP_W, 3)
    ids = [label["identity"] for label in d.labels]
    assert ids.count("intruder_5_0") >= 1 and any(i.startswith("rid_5_") for i in ids)
    assert all(label["authorized"] is False and label["role"] is None for label in d.labels)
    assert d.arrays["crops"].std() > 10  # a person on a background, not a blank image
    render_reid([6], 0, tmp_path / "roster", roster=True, views=1, progress=False)  # each worker once
    roster = Dataset(tmp_path / "roster")
    assert {label["identity"] for label in roster.labels} == {f"emp_{k:03d}" for k in range(1, 9)}
    assert len(roster) == 8 and all(label["authorized"] and label["role"] for label in roster.labels)


def test_workwear_pairs_differ_only_in_ppe() -> None:
    rng = np.random.default_rng(3)
    kinds = set()
    for _ in range(200):
        worker, twin = workwear_pair(rng)
        assert worker.helmet is not None and worker.vest is not None
        assert (twin.shirt, twin.trousers, twin.skin, twin.height) == (worker.shirt, worker.trousers,
                                                                      worker.skin, worker.height)
        assert (twin.helmet, twin.vest) != (worker.helmet, worker.vest)
        kinds.add("street" if twin.helmet is None and twin.vest is None else
                  "helmet" if twin.helmet != worker.helmet else "vest")
    assert kinds == {"street", "helmet", "vest"}


def test_thermal_pairs_label_the_hot_spot(tmp_path: Path) -> None:
    render_thermal([7], 8, tmp_path / "t", progress=False)
    d = Dataset(tmp_path / "t", "thermal")
    base, cur = d.arrays["baseline"], d.arrays["current"]
    assert base.shape == cur.shape == (8, 120, 160) and base.dtype == np.float32
    for label, b, c in zip(d.labels, base, cur):
        assert label["checkpoint"].startswith("cp_")
        if label["anomaly"]:
            assert label["true_delta_c"] > 15 and label["valve_visible"] and label["valve_id"]
            u0, v0, u1, v1 = label["box"]
            # The sensor sees the rise too (emissivity reads it a little low).
            assert (c - b)[v0:v1 + 1, u0:u1 + 1].max() > 10
        if label["case"] != "fault":
            assert label["true_delta_c"] < 1e-6 and label["valve_id"] is None and not label["anomaly"]


def test_place_puts_the_base_at_the_pose() -> None:
    world = build_world(load_facility(), ["g1_0"])
    data = mujoco.MjData(world.model)
    loco = make_locomotion("kinematic", world, data)
    loco.place("g1_0", 20.0, 22.0, 1.0)
    s = loco.state("g1_0")
    assert (s.x, s.y, s.yaw, s.vx) == pytest.approx((20.0, 22.0, 1.0, 0.0))
    root = world.index.robot("g1_0").free_qpos
    assert data.qpos[root:root + 2] == pytest.approx([20.0, 22.0])
    mujoco.mj_camlight(world.model, data)
    # MuJoCo cameras look along -z: the head camera 15 deg down, the thermal one 10 deg up.
    robot = world.index.robot("g1_0")
    head, thermal = (-data.cam_xmat[c].reshape(3, 3)[:, 2] for c in (robot.camera_id, robot.thermal_camera_id))
    assert math.degrees(math.asin(head[2])) == pytest.approx(-15.0, abs=0.5)
    assert math.degrees(math.asin(thermal[2])) == pytest.approx(10.0, abs=0.5)
    assert head[:2] / np.linalg.norm(head[:2]) == pytest.approx([math.cos(1.0), math.sin(1.0)], abs=1e-3)


def test_parse_seeds_and_split() -> None:
    assert parse_seeds("100-103") == [100, 101, 102, 103]
    assert parse_seeds("5") == [5] and parse_seeds("1-2,7") == [1, 2, 7]
    for bad in ("", "a-b", "5-3", "-1", "1-2,2"):
        with pytest.raises(ValueError):
            parse_seeds(bad)
    assert split_samples(7, [1, 2, 3]) == [3, 2, 2]
    for seeds in ([1, 3, 4], [5], [1, 2, 3, 7, 9, 10], [4, 2, 3]):
        assert parse_seeds(format_seeds(seeds)) == seeds
    assert format_seeds([1, 3, 4]) == "1,3-4"


@pytest.mark.parametrize("argv, message", [
    (["detection", "--seeds", "9-1", "--samples", "3", "--out", "x"], "--seeds"),
    (["detection", "--seeds", "1", "--samples", "0", "--out", "x"], "--samples"),
    (["thermal", "--seeds", "1", "--samples", "2", "--out", "x", "--roster"], "reid only"),
    (["reid", "--seeds", "1", "--samples", "2", "--out", "x", "--patrol-views"], "detection only"),
    (["smell", "--seeds", "1", "--samples", "2", "--out", "x"], "invalid choice"),
    (["detection", "--seeds", "1", "--samples", "2", "--out", "x", "--width", "5"], "--width"),
])
def test_bad_flags_exit_2(argv: list[str], message: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2 and message in capsys.readouterr().err


def test_command_line_writes_the_command_and_refuses_an_existing_set(tmp_path: Path) -> None:
    out = tmp_path / "cli"
    args = ["reid", "--seeds", "8", "--samples", "2", "--views", "2", "--out", str(out), "--quiet"]
    run = subprocess.run([sys.executable, "-m", "fleet.dataset", *args], check=False, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert Dataset(out).manifest["command"] == "python -m fleet.dataset " + " ".join(args)
    again = subprocess.run([sys.executable, "-m", "fleet.dataset", *args], check=False, capture_output=True, text=True)
    assert again.returncode == 2 and "already holds a data set" in again.stderr
