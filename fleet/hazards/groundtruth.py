"""Ground truth per robot camera frame, for training and scoring only (never on the wire).

`ground_truth(...)` renders two segmentation images from a robot's head camera (one without
smoke: fire, people, temperatures; one with smoke: smoke masks) and returns each visible
fire, smoke plume and person as a mask and a box, with the true surface-temperature map.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np
import numpy.typing as npt

from fleet.hazards.manager import Hazards
from fleet.sensors import camera_pose_cv
from fleet.thermal import SegmentationCamera
from fleet.world import RobotIndex
from shared.messages import CameraIntrinsics


@dataclass
class Instance:
    """One visible hazard in one image.

    kind: "fire", "smoke" or "person"; hazard_id: the fire's or person's id; box: (u0, v0,
    u1, v1) pixel bounds, inclusive; mask: (H, W) bool; attributes: stage, hrr_kw and smoke
    density for fires and smoke; name, role and authorized for people.
    """

    kind: str
    hazard_id: str
    box: tuple[int, int, int, int]
    mask: npt.NDArray[np.bool_]
    attributes: dict = field(default_factory=dict)

    @property
    def pixels(self) -> int:
        return int(self.mask.sum())


@dataclass
class GroundTruth:
    robot_id: str
    stamp: float
    camera: str
    """"rgb" (the head RGB-D camera's intrinsics) or "thermal"."""
    intrinsics: CameraIntrinsics
    camera_position: tuple[float, float, float]
    camera_rotation: npt.NDArray[np.float64]
    instances: list[Instance]
    temperature: npt.NDArray[np.float32]
    """(H, W) true surface temperature, degC (no emissivity, no noise, no smoke)."""
    geom_ids: npt.NDArray[np.int32]
    """(H, W) geom seen by each pixel (-1 none), smoke excluded."""


def ground_truth(hazards: Hazards, seg: SegmentationCamera, data: mujoco.MjData, robot: RobotIndex,
                 intrinsics: CameraIntrinsics, camera: str, stamp: float) -> GroundTruth:
    camera_id = robot.thermal_camera_id if camera == "thermal" else robot.camera_id
    ids = seg.render(data, camera_id, intrinsics, smoke=False)
    ids_smoke = seg.render(data, camera_id, intrinsics, smoke=True)
    temps = hazards.geom_temperatures(data)
    temperature = np.append(temps, hazards.ambient)[ids].astype(np.float32)
    owner = hazards.geom_owner
    instances: list[Instance] = []
    groups: dict[tuple[str, str], list[int]] = {}
    for g in np.unique(np.concatenate([ids.ravel(), ids_smoke.ravel()])):
        if g < 0 or owner[g] is None or owner[g][0] not in ("fire", "smoke", "person"):
            continue
        groups.setdefault(owner[g], []).append(int(g))
    state = hazards.state()
    for (kind, slot), gids in sorted(groups.items()):
        hid = hazards.slot_of(kind, slot)
        if hid is None:
            continue
        img = ids_smoke if kind == "smoke" else ids
        mask = np.isin(img, gids)
        if not mask.any():
            continue
        vs, us = np.nonzero(mask)
        if kind == "person":
            attrs = dict(state["people"][hid])
        else:
            f = state["fires"][hid]
            attrs = {"stage": f["stage"], "hrr_kw": f["hrr_kw"], "smoke": f["smoke"]}
        instances.append(Instance(kind, hid, (int(us.min()), int(vs.min()), int(us.max()), int(vs.max())),
                                  mask, attrs))
    pos, rot = camera_pose_cv(data, camera_id)
    return GroundTruth(robot.robot_id, stamp, camera, intrinsics, pos, rot, instances, temperature, ids)
