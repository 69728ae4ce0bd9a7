"""Tests for the project's G1 model, its loader and the kinematic gait."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from fleet.gait import STEP_FREQ_MAX, STEP_FREQ_MIN, advance_phase, gait_joint_targets, gait_speed
from fleet.robot_model import G1_XML_PATH, attach_g1, load_g1_spec
from shared.g1 import (
    G1_DEFAULT_JOINT_POS,
    G1_FREE_JOINT_NAME,
    G1_JOINT_NAMES,
    G1_JOINT_RANGES,
    G1_JOINT_TORQUE_LIMITS,
    G1_STANDING_HEIGHT,
)

REFERENCE_DIR = (Path(__file__).resolve().parents[2] / ".." / "shared" / "reference" / "unitree_g1").resolve()
REF_29DOF = REFERENCE_DIR / "g1_29dof.xml"
REF_SCENE_12DOF = REFERENCE_DIR / "scene_12dof.xml"

needs_reference = pytest.mark.skipif(
    not REF_29DOF.is_file(), reason=f"Unitree G1 reference MJCF not found at {REF_29DOF}"
)

LEFT_LEG = slice(0, 6)
RIGHT_LEG = slice(6, 12)
HIP_PITCH, KNEE, ANKLE_PITCH = 0, 3, 4


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(G1_XML_PATH))


@pytest.fixture(scope="module")
def ref_model() -> mujoco.MjModel:
    if not REF_29DOF.is_file():
        pytest.skip(f"Unitree G1 reference MJCF not found at {REF_29DOF}")
    return mujoco.MjModel.from_xml_path(str(REF_29DOF))


def _hinge_names(m: mujoco.MjModel) -> list[str]:
    return [m.joint(i).name for i in range(m.njnt) if m.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE]


def _body_names(m: mujoco.MjModel) -> list[str]:
    return [m.body(i).name for i in range(1, m.nbody)]


def _world_with_floor(margin: float = 0.0) -> mujoco.MjSpec:
    world = mujoco.MjSpec()
    world.worldbody.add_geom(
        name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[20.0, 20.0, 0.1], margin=margin
    )
    return world


# --- our model --------------------------------------------------------------------------------


def test_model_has_free_joint_and_29_hinges_in_order(model: mujoco.MjModel) -> None:
    assert model.njnt == 30
    assert model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    assert model.joint(0).name == G1_FREE_JOINT_NAME
    assert model.body(model.jnt_bodyid[0]).name == "pelvis"
    assert model.body_parentid[model.jnt_bodyid[0]] == 0
    assert _hinge_names(model) == list(G1_JOINT_NAMES)


def test_actuators_cover_all_joints_with_torque_limits(model: mujoco.MjModel) -> None:
    assert model.nu == 29
    for i, name in enumerate(G1_JOINT_NAMES):
        joint = model.joint(name)
        assert model.actuator(i).name == name
        assert model.actuator_trnid[i, 0] == joint.id
        limit = G1_JOINT_TORQUE_LIMITS[i]
        np.testing.assert_allclose(model.jnt_actfrcrange[joint.id], [-limit, limit])
        np.testing.assert_allclose(model.actuator_ctrlrange[i], [-limit, limit])


def test_shared_constants_match_model(model: mujoco.MjModel) -> None:
    ranges = np.array([model.joint(n).range for n in G1_JOINT_NAMES])
    np.testing.assert_allclose(ranges, np.array(G1_JOINT_RANGES), atol=1e-9)
    default = np.array(G1_DEFAULT_JOINT_POS)
    assert default.shape == (29,)
    assert np.all(default >= ranges[:, 0]) and np.all(default <= ranges[:, 1])


def test_sensor_sites_camera_and_feet(model: mujoco.MjModel) -> None:
    assert model.body(model.site("imu").bodyid[0]).name == "pelvis"
    assert model.body(model.site("head_camera").bodyid[0]).name == "torso_link"
    assert model.body(model.cam_bodyid[model.camera("head_camera").id]).name == "torso_link"
    for side in ("left", "right"):
        foot = model.geom(f"{side}_foot")
        assert foot.type[0] == mujoco.mjtGeom.mjGEOM_BOX
        assert model.body(foot.bodyid[0]).name == f"{side}_ankle_roll_link"

    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    cam = model.camera("head_camera").id
    look = -data.cam_xmat[cam].reshape(3, 3)[:, 2]  # MuJoCo cameras look along -z
    assert look[0] > 0.9 and abs(look[1]) < 1e-6
    assert np.degrees(np.arcsin(-look[2])) == pytest.approx(15.0, abs=1.0)
    assert 1.2 < data.cam_xpos[cam][2] < 1.35  # head height of a 1.32 m robot
    np.testing.assert_allclose(data.site_xpos[model.site("head_camera").id], data.cam_xpos[cam])


def test_collision_bits_world_but_not_self(model: mujoco.MjModel) -> None:
    assert model.ngeom > 0
    assert np.all(model.geom_bodyid > 0), "robot file must not contain world geoms (floor)"
    assert model.nlight == 0
    assert set(model.geom_contype) == {2} and set(model.geom_conaffinity) == {1}
    # Robot-robot pairs never match; robot vs a default world geom (1/1) does.
    assert not np.any(model.geom_contype & model.geom_conaffinity)
    assert np.all((model.geom_contype & 1) | (1 & model.geom_conaffinity))


# --- against Unitree's reference ---------------------------------------------------------------


def test_joints_match_reference(model: mujoco.MjModel, ref_model: mujoco.MjModel) -> None:
    assert _hinge_names(model) == _hinge_names(ref_model)
    assert model.joint(0).name == ref_model.joint(0).name
    for name in G1_JOINT_NAMES:
        ours, ref = model.joint(name), ref_model.joint(name)
        np.testing.assert_allclose(ours.range, ref.range, atol=1e-4, err_msg=name)
        np.testing.assert_allclose(ours.axis, ref.axis, atol=1e-9, err_msg=name)
        np.testing.assert_allclose(
            model.jnt_actfrcrange[ours.id], ref_model.jnt_actfrcrange[ref.id], err_msg=name
        )


def test_bodies_match_reference(model: mujoco.MjModel, ref_model: mujoco.MjModel) -> None:
    assert _body_names(model) == _body_names(ref_model)
    for name in _body_names(ref_model):
        ours, ref = model.body(name), ref_model.body(name)
        assert model.body(ours.parentid[0]).name == ref_model.body(ref.parentid[0]).name, name
        np.testing.assert_allclose(ours.pos, ref.pos, atol=1e-6, err_msg=name)
        np.testing.assert_allclose(ours.quat, ref.quat, atol=1e-6, err_msg=name)
        np.testing.assert_allclose(ours.mass, ref.mass, rtol=1e-3, err_msg=name)
        np.testing.assert_allclose(ours.inertia, ref.inertia, rtol=1e-2, err_msg=name)
        np.testing.assert_allclose(ours.ipos, ref.ipos, atol=1e-6, err_msg=name)
    assert model.body_mass.sum() == pytest.approx(ref_model.body_mass.sum(), rel=1e-3)


# --- loader ------------------------------------------------------------------------------------

LOADABLE = [
    pytest.param(None, 29, id="ours"),
    pytest.param(REF_29DOF, 29, id="unitree_g1_29dof", marks=needs_reference),
    pytest.param(REF_SCENE_12DOF, 12, id="unitree_scene_12dof", marks=needs_reference),
]


@pytest.mark.parametrize(("path", "n_hinges"), LOADABLE)
def test_load_g1_spec_attaches_twice_into_world(path: Path | None, n_hinges: int) -> None:
    robot = load_g1_spec(path)
    assert len(robot.worldbody.geoms) == 0 and len(robot.worldbody.lights) == 0

    world = _world_with_floor()
    attach_g1(world, robot, "g1_0/", xy=(0.0, 0.0), yaw=0.0)
    attach_g1(world, robot, "g1_1/", xy=(2.0, -1.0), yaw=np.pi / 2)
    m = world.compile()

    assert m.nlight == 0 and m.ntex == 0
    assert [m.geom(i).name for i in range(m.ngeom) if m.geom_bodyid[i] == 0] == ["floor"]
    assert len(_hinge_names(m)) == 2 * n_hinges
    assert m.nq == 2 * (7 + n_hinges)
    for prefix in ("g1_0/", "g1_1/"):
        assert m.joint(prefix + G1_FREE_JOINT_NAME).type == mujoco.mjtJoint.mjJNT_FREE
        # Ranges survive attaching into a default (degree-based) world spec.
        np.testing.assert_allclose(m.joint(prefix + "left_knee_joint").range, [-0.087267, 2.8798])

    data = mujoco.MjData(m)
    mujoco.mj_forward(m, data)
    pelvis = data.xpos[m.body("g1_1/pelvis").id]
    assert pelvis[:2] == pytest.approx([2.0, -1.0])
    # Yawed by 90 deg: the robot's forward (x) axis points along world +y.
    np.testing.assert_allclose(data.xmat[m.body("g1_1/pelvis").id].reshape(3, 3)[:, 0], [0, 1, 0], atol=1e-9)


def _write(tmp_path: Path, body_xml: str) -> Path:
    path = tmp_path / "bad.xml"
    path.write_text(f"<mujoco><worldbody>{body_xml}</worldbody></mujoco>")
    return path


def test_load_g1_spec_rejects_file_without_free_joint(tmp_path: Path) -> None:
    path = _write(
        tmp_path, '<body name="pelvis"><joint name="left_hip_pitch_joint"/><geom size="0.1"/></body>'
    )
    with pytest.raises(ValueError, match="no root body with a free joint"):
        load_g1_spec(path)


def test_load_g1_spec_rejects_file_without_leg_joints(tmp_path: Path) -> None:
    path = _write(
        tmp_path,
        '<body name="pelvis"><freejoint/><geom size="0.1"/>'
        '<body><joint name="left_hip_pitch_joint"/><geom size="0.05"/></body></body>',
    )
    with pytest.raises(ValueError, match="missing leg joints") as info:
        load_g1_spec(path)
    assert "right_knee_joint" in str(info.value)
    assert "'left_hip_pitch_joint'" not in str(info.value)


def test_load_g1_spec_rejects_unparsable_file(tmp_path: Path) -> None:
    path = tmp_path / "broken.xml"
    path.write_text("<mujoco><worldbody>")
    with pytest.raises(ValueError, match="cannot load G1 model"):
        load_g1_spec(path)
    with pytest.raises(ValueError, match="cannot load G1 model"):
        load_g1_spec(tmp_path / "missing.xml")


# --- standing ----------------------------------------------------------------------------------


def test_feet_touch_ground_at_standing_height_in_default_pose() -> None:
    world = _world_with_floor(margin=0.02)  # report contacts within 2 cm of the floor
    attach_g1(world, load_g1_spec(), "g1_0/")
    m = world.compile()
    data = mujoco.MjData(m)
    free = m.joint("g1_0/" + G1_FREE_JOINT_NAME).qposadr[0]
    data.qpos[free : free + 7] = [0.0, 0.0, G1_STANDING_HEIGHT, 1.0, 0.0, 0.0, 0.0]
    for name, angle in zip(G1_JOINT_NAMES, G1_DEFAULT_JOINT_POS):
        data.qpos[m.joint("g1_0/" + name).qposadr[0]] = angle
    mujoco.mj_forward(m, data)

    floor = m.geom("floor").id
    feet = {m.geom(f"g1_0/{side}_foot").id for side in ("left", "right")}
    touching = {}
    for c in data.contact[: data.ncon]:
        assert floor in (c.geom1, c.geom2), "only floor contacts expected (no self-collision)"
        other = c.geom2 if c.geom1 == floor else c.geom1
        assert other in feet, f"{m.geom(other).name} touches the floor"
        touching.setdefault(other, []).append(c.dist)
    assert set(touching) == feet
    for dists in touching.values():
        assert np.all(np.abs(dists) <= 0.02)

    # The recorded height is exact to a millimetre: the sole bottoms sit at z=0.
    for foot in feet:
        bottom = data.geom_xpos[foot][2] - np.abs(data.geom_xmat[foot].reshape(3, 3)[2]) @ m.geom_size[foot]
        assert bottom == pytest.approx(0.0, abs=1e-3)


# --- gait --------------------------------------------------------------------------------------

RANGES = np.array(G1_JOINT_RANGES)


@pytest.mark.parametrize("phase", [0.0, 0.13, 0.5, 0.77])
def test_gait_zero_command_is_default_pose(phase: float) -> None:
    np.testing.assert_array_equal(gait_joint_targets(phase, 0.0, 0.0, 0.0), np.array(G1_DEFAULT_JOINT_POS))


def test_gait_moving_swings_legs_in_antiphase() -> None:
    default = np.array(G1_DEFAULT_JOINT_POS)
    phases = np.linspace(0.0, 1.0, 64, endpoint=False)
    q = np.array([gait_joint_targets(p, 0.8, 0.0, 0.0) for p in phases]) - default
    left, right = q[:, LEFT_LEG], q[:, RIGHT_LEG]
    for joint in (HIP_PITCH, KNEE):
        assert np.ptp(left[:, joint]) > 0.2
    # Half a stride later the right leg does what the left leg did.
    np.testing.assert_allclose(np.roll(right, 32, axis=0), left, atol=1e-9)
    # Hip pitch offsets are opposite at every instant.
    np.testing.assert_allclose(left[:, HIP_PITCH], -right[:, HIP_PITCH], atol=1e-9)
    # Arms swing opposite to their own-side leg.
    l_shoulder = G1_JOINT_NAMES.index("left_shoulder_pitch_joint")
    assert np.corrcoef(q[:, l_shoulder], left[:, HIP_PITCH])[0, 1] < -0.99


def test_gait_amplitude_scales_with_speed() -> None:
    phase = 0.75  # left hip pitch at its extreme
    hip = G1_JOINT_NAMES.index("left_hip_pitch_joint")
    default = G1_DEFAULT_JOINT_POS[hip]
    slow = abs(gait_joint_targets(phase, 0.3, 0.0, 0.0)[hip] - default)
    fast = abs(gait_joint_targets(phase, 0.9, 0.0, 0.0)[hip] - default)
    assert 0.0 < slow < fast


def test_gait_targets_within_joint_ranges() -> None:
    rng = np.random.default_rng(0)
    commands = [(2.0, 0.5, 1.5), (-1.0, -0.5, -1.5), (5.0, 3.0, 9.0), (0.0, 0.0, 1.5), (0.0, 0.5, 0.0)]
    commands += [tuple(rng.uniform([-2, -1, -3], [2, 1, 3])) for _ in range(50)]
    for vx, vy, wz in commands:
        for phase in np.linspace(0.0, 1.0, 41):
            q = gait_joint_targets(phase, vx, vy, wz)
            assert q.shape == (29,)
            assert np.all(q >= RANGES[:, 0]) and np.all(q <= RANGES[:, 1])


def test_advance_phase_frequency() -> None:
    assert advance_phase(0.3, 0.02, 0.0) == 0.3
    for speed in (0.05, 0.5, 1.0, 2.0):
        phase, steps = 0.0, 0
        for _ in range(500):  # 1 s at 500 Hz, accumulating the wrapped phase
            new = advance_phase(phase, 0.002, speed)
            steps += new < phase
            phase = new
        freq = steps + phase
        assert STEP_FREQ_MIN - 1e-6 <= freq <= STEP_FREQ_MAX + 1e-6
        assert 0.0 <= phase < 1.0
    assert advance_phase(0.9, 0.1, 1.0) == pytest.approx(0.1)


def test_gait_speed_counts_turning() -> None:
    assert gait_speed(0.0, 0.0, 0.0) == 0.0
    assert gait_speed(0.3, 0.4, 0.0) == pytest.approx(0.5)
    assert gait_speed(0.0, 0.0, 1.0) > 0.0
