"""Fires found by the thermal camera and placed on the facility map, on simulator frames.

A fire burns on cnc_07 (the default plant's production floor, (20, 17), 2.2 m tall); one robot
stands at chosen distances and bearings from it and faces it, and sim time jumps to a moment
of the fire (`Scene.set_time`: no thousands of ticks).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot_agent.perception.detection import Detection
from robot_agent.perception.map_rays import MapSolids, floor_hit
from robot_agent.perception.pipeline import COLD_FIRE_C, Perception, Sighting, drop_cold_fires, with_thermal_fires
from robot_agent.perception.score import rgbd_frame
from robot_agent.perception.thermal import decode_frame
from robot_agent.perception.thermal_fire import ThermalFireConfig, ThermalFireFinder
from shared.facility import load_facility
from shared.messages import CameraIntrinsics, ThermalFrame
from tests.fleet.test_sensors import NO_OFFSCREEN_GL

MACHINE, MACHINE_XY = "cnc_07", (20.0, 17.0)


# ---------------------------------------------------------------- rays against boxes, by hand


def _solids(*equipment: str) -> MapSolids:
    """A MapSolids holding the default plant's equipment named, and nothing else."""
    fac = load_facility("default")
    from dataclasses import replace
    return MapSolids(replace(fac, walls=(), pipes=(), equipment=tuple(e for e in fac.equipment if e.id in equipment)))


def test_a_ray_enters_a_box_where_its_near_face_is() -> None:
    solids = _solids(MACHINE)  # 3 x 2 x 2.2 m, centred (20, 17), yaw 0
    origin = np.array([10.0, 17.0, 1.0])
    t = solids.entry(origin, np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.2]]))
    assert t[0, 0] == pytest.approx(8.5)  # the face at x = 18.5
    assert t[1, 0] == math.inf  # looking along the row, never at it
    assert t[2, 0] == math.inf  # rising 0.2 per metre: 2.7 m up at the face, over the 2.2 m top
    raised = solids.entry(origin, np.array([[1.0, 0.0, 0.2]]), rise=1.0)
    assert raised[0, 0] == pytest.approx(8.5)  # the flame column over it


def test_a_yawed_box_turns_its_faces() -> None:
    fac = load_facility("default")
    from dataclasses import replace
    turned = replace(next(e for e in fac.equipment if e.id == MACHINE), yaw=math.pi / 2)
    solids = MapSolids(replace(fac, walls=(), pipes=(), equipment=(turned,)))
    t = solids.entry(np.array([10.0, 17.0, 1.0]), np.array([[1.0, 0.0, 0.0]]))
    assert t[0, 0] == pytest.approx(9.0)  # 2 m wide across x now: the face at x = 19


def test_a_ray_from_inside_a_box_enters_it_at_once_and_the_first_hit_is_the_nearest() -> None:
    solids = _solids("cnc_06", MACHINE)  # (13, 17) and (20, 17)
    assert solids.entry(np.array([20.0, 17.0, 1.0]), np.array([[1.0, 0.0, 0.0]]))[0].min() == 0.0
    which, t = solids.first_hit(np.array([5.0, 17.0, 1.0]), np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]]))
    assert solids.equipment[which[0]] == "cnc_06" and t[0] == pytest.approx(6.5)
    assert which[1] == -1 and t[1] == math.inf


def test_rays_meet_the_floor_only_going_down() -> None:
    t = floor_hit(np.array([0.0, 0.0, 1.25]), np.array([[1.0, 0.0, -0.25], [1.0, 0.0, 0.0], [1.0, 0.0, 0.1]]))
    assert t[0] == pytest.approx(5.0) and t[1] == math.inf and t[2] == math.inf


def test_bad_settings_are_refused() -> None:
    with pytest.raises(ValueError, match="positive"):
        ThermalFireConfig(flame_c=0.0)
    with pytest.raises(ValueError, match="at least 1"):
        ThermalFireConfig(min_pixels=0)


# ---------------------------------------------------------------- on the simulator's thermal camera


class FireScene:
    def __init__(self) -> None:
        from fleet.dataset import Scene

        self.facility = load_facility("default")
        self.scene = Scene(2, 1, 160, 120, True, self.facility)
        self.finder = ThermalFireFinder(self.facility)

    def look(self, target: tuple[float, float], distance: float, bearing_deg: float, t: float):
        """(thermal frame, its fires, RGB image) from `distance` m at `bearing_deg` off `target`, facing it."""
        sc = self.scene
        x = target[0] + distance * math.cos(math.radians(bearing_deg))
        y = target[1] + distance * math.sin(math.radians(bearing_deg))
        sc.place(x, y, math.atan2(target[1] - y, target[0] - x))
        sc.set_time(t)
        hz, sim = sc.hazards, sc.sim
        frame = sim.thermal.capture(sim.data, sc.robot, t, hz.geom_temperatures(sim.data), hz.emissivity,
                                    hz.ambient, hz.puffs)
        fires = self.finder.find(decode_frame(frame), frame.intrinsics, frame.camera_position, frame.camera_rotation)
        return frame, fires, sc.rgbd()[0]


@pytest.fixture(scope="module")
def fire_scene():
    if NO_OFFSCREEN_GL:
        pytest.skip("mujoco was imported before MUJOCO_GL=egl was set")
    s = FireScene()
    s.scene.hazards.ignite(MACHINE, at=0.0, fire_id="fire_0", alpha=0.1876, peak_kw=800.0, incipient_s=20.0)
    yield s
    s.scene.close()


@pytest.mark.parametrize("distance, bearing", [(3.5, 60.0), (8.0, -120.0), (16.0, 135.0)])
def test_a_growing_fire_is_placed_on_its_machine(fire_scene: FireScene, distance: float, bearing: float) -> None:
    _, fires, _ = fire_scene.look(MACHINE_XY, distance, bearing, t=30.0)
    truth = fire_scene.scene.hazards.fires["fire_0"]
    assert truth.stage == 2  # growth: flames, a little smoke
    assert [f.equipment for f in fires] == [MACHINE]
    assert math.dist(fires[0].position[:2], truth.position[:2]) <= 0.5
    assert fires[0].position[2] == pytest.approx(2.2)
    assert 0.0 < fires[0].severity < 0.05


def test_the_thermal_camera_sees_a_flame_the_rgb_camera_cannot(fire_scene: FireScene) -> None:
    """3.5 m from a 2.2 m machine its flames are above the RGB camera's view (15 deg down); the
    thermal camera looks 10 deg up."""
    from robot_agent.perception.fire_smoke import FireSmokeDetector

    _, fires, rgb = fire_scene.look(MACHINE_XY, 3.5, 60.0, t=30.0)
    assert not [d for d in FireSmokeDetector().detect(rgb) if d.kind == "fire"]
    assert [f.equipment for f in fires] == [MACHINE]


def test_a_hot_machine_without_flames_is_an_incipient_fire_and_the_steam_main_is_none(fire_scene: FireScene) -> None:
    """An incipient fire (heat only: cnc_01 at ~70 degC against 38 nominal, cnc_07's flames out of
    view) is a fire on cnc_01 with no flame (severity 0); the steam main (150 degC) in view is no
    fire. (Sim time only runs forward: later than the tests above.)"""
    fire_scene.scene.hazards.ignite("cnc_01", at=35.0, fire_id="fire_1", alpha=0.1876, peak_kw=800.0,
                                    incipient_s=20.0)
    frame, fires, _ = fire_scene.look((6.0, 8.0), 5.0, -90.0, t=45.0)
    assert fire_scene.scene.hazards.fires["fire_1"].stage == 1
    temp = decode_frame(frame)
    assert 60.0 < temp.max() < ThermalFireConfig().flame_c  # hot, but no flame
    assert [(f.equipment, f.position, f.severity) for f in fires] == [("cnc_01", (6.0, 8.0, 2.2), 0.0)]
    frame, fires, _ = fire_scene.look((20.0, 28.5), 5.0, -90.0, t=45.0)  # under the pipe rack, looking at it
    assert decode_frame(frame).max() > 120.0 and fires == []


def _fire(world: tuple[float, float, float] | None) -> Sighting:
    return Sighting(Detection("fire", (0, 0, 3, 3), 0.9, 16), 0.01, "", world, None)


def test_a_fire_both_cameras_see_is_one_sighting() -> None:
    rgb = [_fire((20.4, 16.8, 2.3)), _fire(None)]
    thermal = [_fire((20.0, 17.0, 2.2)), _fire((27.0, 17.0, 2.2))]
    joined = with_thermal_fires(rgb, thermal)
    assert [s.world for s in joined] == [(20.4, 16.8, 2.3), None, (27.0, 17.0, 2.2)]


def test_an_rgb_fire_the_thermal_camera_sees_cold_is_dropped() -> None:
    """A camera at (0, 0, 1.2) looking along +x: (5, 0, 1.2) is the image's centre."""
    k = CameraIntrinsics(width=160, height=120, fx=150.0, fy=150.0, cx=80.0, cy=60.0)
    frame = ThermalFrame(robot_id="g1_0", stamp=1.0, intrinsics=k, camera_position=(0.0, 0.0, 1.2),
                         camera_rotation=(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0),
                         centikelvin=bytes(2 * 160 * 120))
    cold = np.full((120, 160), 30.0, dtype=np.float32)  # a worker's vest, the floor
    hot = cold.copy()
    hot[62:70, 83:90] = 382.0  # a flame a few pixels off the fix
    ahead = _fire((5.0, 0.0, 1.2))
    below, behind, unplaced = _fire((5.0, 0.0, -3.0)), _fire((-5.0, 0.0, 1.2)), _fire(None)
    heat = Sighting(Detection("fire", (0, 0, 3, 3), 1.0, 16), 0.0, "", (5.0, 0.0, 1.2), None, heat=True)
    smoke = Sighting(Detection("smoke", (0, 0, 3, 3), 0.9, 16), 0.01, "light", (5.0, 0.0, 1.2), None)
    everything = [ahead, below, behind, unplaced, heat, smoke]
    assert drop_cold_fires(everything, cold, frame) == [below, behind, unplaced, heat, smoke]
    assert drop_cold_fires(everything, hot, frame) == everything
    warm = np.full((120, 160), COLD_FIRE_C - 1.0, dtype=np.float32)
    assert ahead not in drop_cold_fires(everything, warm, frame)


def test_the_rgb_fires_of_a_burning_machine_read_hot(fire_scene: FireScene) -> None:
    """cnc_07 burning, seen from 6 m (inside the depth range): its RGB fire sightings survive the thermal check."""
    from fleet.dataset import camera_fields
    from robot_agent.perception.fire_smoke import FireSmokeDetector

    frame, _, _ = fire_scene.look(MACHINE_XY, 6.0, 135.0, t=50.0)  # after the tests above
    rgb, depth = fire_scene.scene.rgbd()
    rgbd = rgbd_frame({**camera_fields(fire_scene.scene.ground_truth()), "t": 50.0}, rgb, depth)
    perception = Perception(FireSmokeDetector(), thermal_fires=fire_scene.finder)
    fires = [s for s in perception.rgbd(rgbd) if s.kind == "fire" and s.world is not None]
    assert fires and drop_cold_fires(fires, decode_frame(frame), frame) == fires
    joined = perception.with_thermal(perception.rgbd(rgbd), frame)
    assert [s for s in joined if s.kind == "fire" and not s.heat] == fires
