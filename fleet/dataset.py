"""`python -m fleet.dataset KIND`: labelled data sets rendered from the simulated plant.

The robot's learners train and are scored on these (the format is `shared.datasets`). Each
sample places a robot at a pose (`Locomotion.place`) aiming its head camera at a hazard, a
person or a hard negative, sets the hazards to a moment in time and renders what the robot
would receive on the wire, labelled from the simulator's ground truth:

  detection  RGB (the wire's JPEG, decoded), depth (mm) and fire/smoke/person masks: fires at
             machines and on the floor in every stage (incipient: heat only, a correct RGB
             negative) with their smoke, workers and intruders walking; ~65 % of the views aim
             at a hazard or a person, the rest at machines, pipes, walls and another robot.
  reid       person crops (ground-truth box padded to 2:1, resized to CROP_H x CROP_W) from
             1.5-7 m, all round, mid-stride, across the plant's lighting: many random
             identities, or with --roster the eight workers (the enrolment photos).
  thermal    (baseline, current) radiometric pairs from one pose before and after a valve
             sticks; positives look at a stuck valve whose true hot spot rose above 15 degC.

Every random choice comes from a generator seeded with the seed, so a command repeats exactly.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; must precede importing mujoco

import argparse
import math
import shlex
import sys
from collections.abc import Iterator, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import cv2
import mujoco
import numpy as np
import numpy.typing as npt
from tqdm import tqdm

from fleet.hazards.fire import STAGE_NAMES
from fleet.hazards.groundtruth import GroundTruth, Instance
from fleet.hazards.manager import Hazards
from fleet.hazards.people import Appearance, FloorGrid, PersonSpec
from fleet.scenarios import ROSTER, intruder_appearance
from fleet.sensors import CameraConfig
from fleet.sim import SimConfig, Simulator
from shared.datasets import KINDS, MASK_BITS, DatasetWriter, person_crop
from shared.facility import Facility, load_facility
from shared.messages import CameraIntrinsics

ROBOT_CLEARANCE = 0.45
"""Metres from any obstacle a placed robot's base axis keeps (its body fits)."""
MIN_LABEL_PIXELS = 20
"""Instances seen by fewer pixels keep their mask bits but get no label."""
SMOKE_VISIBLE_DELTA = 8
"""A smoke pixel is labelled smoke where the smoke changes some colour channel of the image
by at least this much (0..255, a few JPEG quantisation steps): thin smoke, or dark smoke
against the black ceiling, is in the plume but not in the picture."""
HOT_SPOT_TAU_C = 15.0
"""Kelvin of true rise above which a valve's hot spot is an anomaly."""


# ---------------------------------------------------------------- shared pieces


def parse_seeds(text: str) -> list[int]:
    """Seeds from "A-B" (inclusive), "A" or a comma list of those; ValueError if malformed."""
    seeds: list[int] = []
    for part in text.split(","):
        lo, sep, hi = part.strip().partition("-")
        try:
            a = int(lo)
            b = int(hi) if sep else a
        except ValueError:
            raise ValueError(f"seeds {text!r}: expected A-B, A or a comma list, e.g. 100-139") from None
        if a < 0 or b < a:
            raise ValueError(f"seeds {text!r}: need 0 <= A <= B")
        seeds += range(a, b + 1)
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds {text!r} repeat a seed")
    return seeds


def format_seeds(seeds: list[int]) -> str:
    """The shortest text `parse_seeds` reads back as these seeds: runs as A-B, e.g. "1,3-4"."""
    runs: list[list[int]] = []
    for s in seeds:
        if runs and s == runs[-1][1] + 1:
            runs[-1][1] = s
        else:
            runs.append([s, s])
    return ",".join(f"{a}-{b}" if b > a else f"{a}" for a, b in runs)


def split_samples(samples: int, seeds: Sequence[int]) -> list[int]:
    """Samples per seed: as even as possible, the first seeds taking the remainder."""
    q, r = divmod(samples, len(seeds))
    return [q + (i < r) for i in range(len(seeds))]


class Scene:
    """One seed's plant: a simulator with its own (scenario-free) hazards, the free floor for
    robots and people, and the robot whose head camera renders."""

    def __init__(self, seed: int, robots: int, width: int, height: int, thermal: bool,
                 facility: Facility) -> None:
        self.rng = np.random.default_rng(seed)
        self.sim = Simulator(SimConfig(robots=robots, seed=seed, thermal=thermal,
                                       camera=CameraConfig(width=width, height=height)), facility)
        self.facility = facility
        self.robot_id = self.sim.robot_ids[0]
        self.robot = self.sim.world.index.robot(self.robot_id)
        self.robot_floor = FloorGrid(facility, radius=ROBOT_CLEARANCE)
        self.person_floor = FloorGrid(facility)
        self.reset_hazards()

    def reset_hazards(self) -> Hazards:
        """Fresh hazards at t = 0: no fire, no fault, nobody on the floor."""
        self.sim.hazards = Hazards(self.sim.world)
        self.set_time(0.0)
        return self.sim.hazards

    @property
    def hazards(self) -> Hazards:
        return self.sim.hazards

    def set_time(self, t: float) -> None:
        self.hazards.update(self.sim.data, t)
        mujoco.mj_kinematics(self.sim.world.model, self.sim.data)

    def place(self, x: float, y: float, yaw: float, robot_id: str | None = None) -> None:
        self.sim.locomotion.place(robot_id or self.robot_id, x, y, yaw)

    def pose_towards(self, target: tuple[float, float], dmin: float, dmax: float, yaw_jitter: float,
                     bearing: float | None = None, tries: int = 100) -> tuple[float, float, float, float] | None:
        """(x, y, yaw, distance) of a free robot pose dmin..dmax from target, facing it within
        +-yaw_jitter, with a clear floor line to it; None if none was found."""
        for _ in range(tries):
            d = float(self.rng.uniform(dmin, dmax))
            b = float(self.rng.uniform(0, 2 * math.pi)) if bearing is None else bearing
            x, y = target[0] + d * math.cos(b), target[1] + d * math.sin(b)
            if not self.robot_floor.is_free(x, y) or self._near_person(x, y):
                continue
            if not self.person_floor.line_free((x, y), self._free_end(target, (x, y))):
                continue
            yaw = math.atan2(target[1] - y, target[0] - x) + float(self.rng.uniform(-yaw_jitter, yaw_jitter))
            return x, y, yaw, d
        return None

    def _free_end(self, target: tuple[float, float], start: tuple[float, float]) -> tuple[float, float]:
        """The target, or the free point nearest it on the way from start (a machine's face)."""
        if self.person_floor.is_free(*target):
            return target
        d = math.dist(start, target)
        for u in np.linspace(1.0, 0.0, 40):
            p = (start[0] + u * (target[0] - start[0]), start[1] + u * (target[1] - start[1]))
            if self.person_floor.is_free(*p):
                return p if u * d > 0.3 else start
        return start

    def _near_person(self, x: float, y: float, clearance: float = 0.8) -> bool:
        return any(p.active and math.hypot(p.x - x, p.y - y) < clearance for p in self.hazards.people.values())

    def rgbd(self) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.uint16]]:
        """The head camera's frame as the wire carries it, decoded: RGB uint8, depth mm."""
        frame = self.sim.camera.capture(self.sim.data, self.robot, self.sim.stamp)
        bgr = cv2.imdecode(np.frombuffer(frame.rgb_jpeg, np.uint8), cv2.IMREAD_COLOR)
        depth = cv2.imdecode(np.frombuffer(frame.depth_png, np.uint8), cv2.IMREAD_UNCHANGED)
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), depth.astype(np.uint16)

    def ground_truth(self, camera: str = "rgb") -> GroundTruth:
        return self.sim.ground_truth(self.robot_id, camera)

    def smoke_contrast(self) -> npt.NDArray[np.int16]:
        """(H, W) largest change of any colour channel that the smoke makes to the head
        camera's image (0..255): smoke against a black ceiling, or too thin, changes nothing."""
        cam, data = self.sim.camera, self.sim.data
        with_smoke = cam.render(data, self.robot.camera_id, smoke=True)[0].astype(np.int16)
        without = cam.render(data, self.robot.camera_id, smoke=False)[0].astype(np.int16)
        return np.abs(with_smoke - without).max(axis=2)

    def close(self) -> None:
        self.sim.close()


def camera_fields(gt: GroundTruth) -> dict[str, Any]:
    k = gt.intrinsics
    return {"intrinsics": intrinsics_dict(k), "camera_position": [round(v, 4) for v in gt.camera_position],
            "camera_rotation": [round(float(v), 6) for v in np.asarray(gt.camera_rotation).ravel()]}


def intrinsics_dict(k: CameraIntrinsics) -> dict[str, float]:
    return {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "width": k.width, "height": k.height}


def _scenes(seeds: Sequence[int], counts: Sequence[int], **kwargs: Any) -> Iterator[tuple[int, int, Scene]]:
    """(seed, samples, scene) for each seed with samples to render; closes each scene."""
    facility = load_facility(kwargs.pop("facility", "default"))
    for seed, n in zip(seeds, counts):
        if n == 0:
            continue
        scene = Scene(seed, facility=facility, **kwargs)
        try:
            yield seed, n, scene
        finally:
            scene.close()


def _command(kind: str, seeds: Sequence[int], samples: int, out: str | os.PathLike) -> str:
    return f"python -m fleet.dataset {kind} --seeds {','.join(map(str, seeds))} --samples {samples} --out {out}"


def _progress(total: int, kind: str, show: bool) -> tqdm:
    return tqdm(total=total, desc=kind, unit="sample", disable=not show, dynamic_ncols=True)


def _zone_id(facility: Facility, x: float, y: float) -> str | None:
    zone = facility.zone_at(x, y)
    return zone.id if zone else None


# ---------------------------------------------------------------- detection

TIMELINE_S = 900.0
"""Seconds of one detection seed: three fires, staggered, from ignition to out."""
FIRES_PER_SEED = 3
WORKERS_PER_SEED = 4
INTRUDERS_PER_SEED = 2
POSITIVE_SHARE = 0.65
PATROL_VIEW_SHARE = 0.5
"""With `patrol_views`, this share of the views is taken as a patrolling robot takes them:
from a random free pose with a random heading, aimed at nothing. Most are negatives, and
they show the plant from where the robot's detector really looks (the aimed views of the rest
frame machines and people from 1.5-8 m, and miss what a passing robot sees at its edges)."""


def render_detection(seeds: Sequence[int], samples: int, out: str | os.PathLike, width: int = 160,
                     height: int = 120, command: str | None = None, progress: bool = True,
                     patrol_views: bool = False) -> Path:
    """Render a detection data set into `out` (which must not hold one); returns its path.

    `patrol_views`: `PATROL_VIEW_SHARE` of the views from random poses (hard negatives)."""
    counts = split_samples(samples, seeds)
    with DatasetWriter(out, "detection", command or _command("detection", seeds, samples, out), seeds,
                       width=width, height=height) as writer, _progress(samples, "detection", progress) as bar:
        for seed, n, scene in _scenes(seeds, counts, robots=2, width=width, height=height, thermal=False):
            _stage_detection_hazards(scene)
            for t in np.sort(scene.rng.uniform(0.0, TIMELINE_S, n)):
                label, arrays = _detection_sample(scene, seed, float(t), patrol_views)
                writer.add(label, **arrays)
                bar.update()
    return Path(out)


def _stage_detection_hazards(scene: Scene) -> None:
    """Three fires (machines or floor, staggered over the timeline so every stage shows) and
    workers and intruders walking loops across the plant."""
    rng, hz, fac = scene.rng, scene.hazards, scene.facility
    machines = [e for e in fac.equipment if e.blocks_robot]
    for k in range(FIRES_PER_SEED):
        place: str | tuple[float, float] | None
        if rng.random() < 0.6:
            place = machines[int(rng.integers(len(machines)))].id
        else:
            place = scene.person_floor.random_free_point(rng)
        hz.ignite(place or machines[0].id, at=k * TIMELINE_S / FIRES_PER_SEED + float(rng.uniform(0, 60)),
                  fire_id=f"fire_{k}", alpha=float(rng.uniform(0.03, 0.19)),
                  peak_kw=float(rng.uniform(250, 1200)), incipient_s=float(rng.uniform(10, 40)),
                  burn_s=float(rng.uniform(60, 150)))
    workers = rng.choice(len(ROSTER), size=WORKERS_PER_SEED, replace=False)
    specs = [ROSTER[int(i)] for i in workers] + [
        PersonSpec(f"intruder_{k}", "unknown", None, intruder_appearance(rng), authorized=False)
        for k in range(INTRUDERS_PER_SEED)]
    for spec in specs:
        stops = [p for p in (scene.person_floor.random_free_point(rng) for _ in range(3)) if p is not None]
        hz.add_person(spec, stops)


def _detection_sample(scene: Scene, seed: int, t: float, patrol_views: bool = False
                      ) -> tuple[dict[str, Any], dict[str, npt.NDArray[Any]]]:
    scene.set_time(t)
    rng = scene.rng
    pose = _patrol_pose(scene) if patrol_views and rng.random() < PATROL_VIEW_SHARE else None
    positive = False
    for _ in range(0 if pose else 20):
        positive = rng.random() < POSITIVE_SHARE
        target = _positive_target(scene) if positive else None
        if target is None:
            target = _negative_target(scene)
        pose = scene.pose_towards(target, 1.5, 8.0, yaw_jitter=0.6)
        if pose is not None:
            break
    if pose is None:
        raise RuntimeError(f"seed {seed}: no free robot pose near any target at t={t:.1f}")
    x, y, yaw, _ = pose
    scene.place(x, y, yaw)
    _place_other_robot(scene, (x, y, yaw), in_view=not positive and rng.random() < 0.3)
    rgb, depth = scene.rgbd()
    gt = scene.ground_truth()
    contrast = scene.smoke_contrast() if any(i.kind == "smoke" for i in gt.instances) else None
    masks = np.zeros(depth.shape, dtype=np.uint8)
    instances = []
    for inst in gt.instances:
        extent = inst.box
        if inst.kind == "smoke":
            inst = _visible_smoke(inst, contrast)
        masks[inst.mask] |= MASK_BITS[inst.kind]
        if inst.pixels >= MIN_LABEL_PIXELS or inst.kind == "smoke" and _box_pixels(extent) >= MIN_LABEL_PIXELS:
            instances.append(_instance_label(scene, inst, extent))
    label = {"seed": seed, "scenario": "dataset", "t": round(t, 3), "robot_id": scene.robot_id,
             **camera_fields(gt), "hour": round(float(rng.uniform(0.0, 24.0)), 3),
             "instances": instances}
    return label, {"rgb": rgb, "depth": depth, "masks": masks}


def _positive_target(scene: Scene) -> tuple[float, float] | None:
    """A burning fire (any stage: incipient ones are RGB negatives) or a person on the floor."""
    fires = [f.position[:2] for f in scene.hazards.fires.values() if f.burning]
    people = [(p.x, p.y) for p in scene.hazards.people.values() if p.active]
    pool = fires if fires and (not people or scene.rng.random() < 0.6) else people
    return tuple(pool[int(scene.rng.integers(len(pool)))]) if pool else None  # type: ignore[return-value]


def _patrol_pose(scene: Scene, tries: int = 100) -> tuple[float, float, float, float] | None:
    """(x, y, yaw, 0) of a random free robot pose with a random heading; None if none was found."""
    for _ in range(tries):
        p = scene.robot_floor.random_free_point(scene.rng)
        if p is not None and not scene._near_person(*p):
            return p[0], p[1], float(scene.rng.uniform(-math.pi, math.pi)), 0.0
    return None


def _negative_target(scene: Scene) -> tuple[float, float]:
    """A machine, a valve on a pipe or a random floor point (walls, aisles)."""
    fac, rng = scene.facility, scene.rng
    r = rng.random()
    if r < 0.5:
        return fac.equipment[int(rng.integers(len(fac.equipment)))].center
    if r < 0.7:
        valves = [v for p in fac.pipes for v in p.valves]
        return valves[int(rng.integers(len(valves)))].position
    return scene.person_floor.random_free_point(rng) or fac.checkpoints[0].position


def _place_other_robot(scene: Scene, pose: tuple[float, float, float], in_view: bool) -> None:
    """The second robot stands 2-5 m ahead of the camera (a hard negative) or anywhere free."""
    rng = scene.rng
    other = scene.sim.robot_ids[1]
    for _ in range(50):
        if in_view:
            d, a = rng.uniform(2.0, 5.0), pose[2] + rng.uniform(-0.5, 0.5)
            x, y = pose[0] + d * math.cos(a), pose[1] + d * math.sin(a)
        else:
            xmin, ymin, xmax, ymax = scene.facility.bounds
            x, y = rng.uniform(xmin, xmax), rng.uniform(ymin, ymax)
        if scene.robot_floor.is_free(x, y) and math.hypot(x - pose[0], y - pose[1]) > 1.2:
            scene.place(float(x), float(y), float(rng.uniform(-math.pi, math.pi)), robot_id=other)
            return


def _visible_smoke(inst: Instance, contrast: npt.NDArray[np.int16]) -> Instance:
    """The plume's pixels that the picture shows (`SMOKE_VISIBLE_DELTA`); its box is theirs,
    or the plume's where none is visible."""
    mask = inst.mask & (contrast >= SMOKE_VISIBLE_DELTA)
    vs, us = np.nonzero(mask)
    box = (int(us.min()), int(vs.min()), int(us.max()), int(vs.max())) if len(us) else inst.box
    return replace(inst, box=box, mask=mask)


def _box_pixels(box: tuple[int, int, int, int]) -> int:
    return (box[2] - box[0] + 1) * (box[3] - box[1] + 1)


def _instance_label(scene: Scene, inst: Instance, extent: tuple[int, int, int, int]) -> dict[str, Any]:
    """One instance's label; smoke also gets its whole plume's box (`extent`): where the plume
    is too faint to see, a detection inside it is neither right nor wrong."""
    out: dict[str, Any] = {"kind": inst.kind, "id": inst.hazard_id, "box": list(inst.box), "pixels": inst.pixels}
    if inst.kind == "smoke":
        out["extent"] = list(extent)
    if inst.kind == "person":
        p = scene.hazards.people[inst.hazard_id]
        out["world"] = [round(p.x, 3), round(p.y, 3), round(p.spec.appearance.height / 2, 3)]
        out.update(identity=p.spec.person_id, role=p.spec.role, authorized=p.spec.authorized,
                   zone=_zone_id(scene.facility, p.x, p.y), name=p.spec.name)
    else:
        f = scene.hazards.fires[inst.hazard_id]
        x, y, z = f.position
        if inst.kind == "smoke":
            z = min(z + max(f.flame_height, 0.3) + 1.0, 4.0)
        out["world"] = [round(x, 3), round(y, 3), round(z, 3)]
        out.update(stage=f.stage, stage_name=STAGE_NAMES[f.stage], hrr_kw=round(f.hrr, 2),
                   smoke=f.smoke_density, zone=f.zone)
    return out


# ---------------------------------------------------------------- reid

VIEWS = 8
REID_DISTANCE = (1.5, 7.0)
MIN_CROP_PIXELS = 60


def render_reid(seeds: Sequence[int], samples: int, out: str | os.PathLike, width: int = 160,
                height: int = 120, roster: bool = False, views: int = VIEWS, intruders: int = 0,
                command: str | None = None, progress: bool = True, workwear: bool = False) -> Path:
    """Render a re-identification data set: per seed, random identities (`views` views each)
    or, with `roster`, the ROSTER workers; `intruders` intruder identities per seed besides.
    With `workwear` the random identities come in hard-negative pairs (`workwear_pair`): a
    worker-like person (helmet, hi-vis vest) and a twin in the same clothes whose helmet or
    vest differs or is missing, so a re-id net learns that the PPE tells people apart.
    With `roster`, samples 0 means every identity `views` times per seed (an enrolment set)."""
    if samples == 0 and roster:
        samples = len(seeds) * (len(ROSTER) + intruders) * views
    if samples < 1:
        raise ValueError(f"samples must be >= 1 (0 only with roster), got {samples}")
    counts = split_samples(samples, seeds)
    identities = 0
    with DatasetWriter(out, "reid", command or _command("reid", seeds, samples, out), seeds,
                       width=width, height=height, roster=roster, views=views,
                       intruders=intruders, workwear=workwear) as writer, _progress(samples, "reid", progress) as bar:
        for seed, n, scene in _scenes(seeds, counts, robots=1, width=width, height=height, thermal=False):
            specs = _reid_identities(scene.rng, seed, n, roster, views, intruders, workwear)
            identities += len(specs)
            for spec, k in zip(specs, split_samples(n, specs)):
                for view in range(k):
                    crop, extra = _reid_view(scene, spec)
                    writer.add({"identity": spec.person_id, "role": spec.role, "authorized": spec.authorized,
                                "seed": seed, "view": view, **extra}, crops=crop)
                    bar.update()
        writer.extra["identities"] = identities
    return Path(out)


def _reid_identities(rng: np.random.Generator, seed: int, n: int, roster: bool, views: int,
                     intruders: int, workwear: bool = False) -> list[PersonSpec]:
    if roster:
        specs = list(ROSTER)
    else:
        count = max(1, math.ceil((n - intruders * views) / views))
        if workwear:
            looks = [a for _ in range((count + 1) // 2) for a in workwear_pair(rng)][:count]
        else:
            looks = [random_appearance(rng) for _ in range(count)]
        specs = [PersonSpec(f"rid_{seed}_{k}", f"random {k}", None, look, authorized=False)
                 for k, look in enumerate(looks)]
    specs += [PersonSpec(f"intruder_{seed}_{k}", "unknown", None, intruder_appearance(rng), authorized=False)
              for k in range(intruders)]
    return specs[:n]


_SKIN = ((0.95, 0.8, 0.68), (0.85, 0.67, 0.52), (0.65, 0.47, 0.34), (0.45, 0.3, 0.2), (0.3, 0.2, 0.13))


def random_appearance(rng: np.random.Generator) -> Appearance:
    """Random clothes, skin and height; sometimes a helmet and/or a vest of random colours."""
    def colour(lo: float = 0.0, hi: float = 1.0) -> tuple[float, float, float]:
        return tuple(float(v) for v in rng.uniform(lo, hi, 3))  # type: ignore[return-value]

    return Appearance(shirt=colour(), trousers=colour(0.05, 0.8), skin=_SKIN[int(rng.integers(len(_SKIN)))],
                      helmet=colour() if rng.random() < 0.4 else None,
                      vest=colour() if rng.random() < 0.35 else None,
                      height=float(rng.uniform(1.6, 1.95)))


_HELMETS = ((0.95, 0.95, 0.95), (0.95, 0.8, 0.1), (0.1, 0.3, 0.8), (0.8, 0.1, 0.1), (0.1, 0.6, 0.2))
_HI_VIS = ((0.85, 0.95, 0.1), (1.0, 0.45, 0.05))


def workwear_pair(rng: np.random.Generator) -> tuple[Appearance, Appearance]:
    """Two different people in the same clothes, skin and height: one in work wear (a helmet
    and a hi-vis vest in the plant's colours) and a twin who differs only in the PPE: no helmet
    and no vest (street clothes, half the time), another helmet colour, or another vest (or
    none). Clothes are dark half the time, like the intruders'."""
    def colour(lo: float, hi: float) -> tuple[float, float, float]:
        return tuple(float(v) for v in rng.uniform(lo, hi, 3))  # type: ignore[return-value]

    dark = rng.random() < 0.5
    helmet = int(rng.integers(len(_HELMETS)))
    vest = int(rng.integers(len(_HI_VIS)))
    worker = Appearance(shirt=colour(0.05, 0.35) if dark else colour(0.0, 1.0),
                        trousers=colour(0.05, 0.35) if dark else colour(0.05, 0.8),
                        skin=_SKIN[int(rng.integers(len(_SKIN)))], helmet=_HELMETS[helmet],
                        vest=_HI_VIS[vest], height=float(rng.uniform(1.6, 1.95)))
    r = rng.random()
    if r < 0.5:
        twin = replace(worker, helmet=None, vest=None)
    elif r < 0.75:
        twin = replace(worker, helmet=_HELMETS[(helmet + int(rng.integers(1, len(_HELMETS)))) % len(_HELMETS)])
    else:
        twin = replace(worker, vest=_HI_VIS[1 - vest] if rng.random() < 0.5 else None)
    return worker, twin


def _reid_view(scene: Scene, spec: PersonSpec, tries: int = 60) -> tuple[npt.NDArray[np.uint8], dict[str, Any]]:
    """One crop of a person standing somewhere on the floor, seen from a random distance and
    angle; retries until the whole person is in the frame and big enough to crop."""
    rng = scene.rng
    k = scene.sim.camera.intrinsics
    for _ in range(tries):
        spot = scene.person_floor.random_free_point(rng)
        if spot is None:
            continue
        facing = float(rng.uniform(-math.pi, math.pi))
        angle = float(rng.uniform(0.0, 2 * math.pi))
        pose = scene.pose_towards(spot, *REID_DISTANCE, yaw_jitter=0.12, bearing=facing + angle, tries=3)
        if pose is None:
            continue
        person = scene.hazards.add_standing_person(spec, *spot, facing, float(rng.uniform(0, 2 * math.pi)))
        scene.set_time(scene.hazards.t)
        x, y, yaw, d = pose
        scene.place(x, y, yaw)
        rgb, _ = scene.rgbd()
        inst = next((i for i in scene.ground_truth().instances
                     if i.kind == "person" and i.hazard_id == spec.person_id), None)
        scene.hazards.remove_person(person.spec.person_id)
        if inst is None or inst.pixels < MIN_CROP_PIXELS:
            continue
        u0, v0, u1, v1 = inst.box
        if u0 == 0 or v0 == 0 or u1 == k.width - 1 or v1 == k.height - 1:
            continue  # cut off by the frame
        return person_crop(rgb, inst.box), {"distance": round(d, 3), "angle_deg": round(math.degrees(angle) % 360, 1),
                                            "box": list(inst.box)}
    raise RuntimeError(f"no clear view of {spec.person_id} in {tries} tries")


# ---------------------------------------------------------------- thermal

THERMAL_DISTANCE = (3.5, 10.0)
MAX_TRUE_DELTA = 60.0


def render_thermal(seeds: Sequence[int], samples: int, out: str | os.PathLike, command: str | None = None,
                   progress: bool = True) -> Path:
    """Render (baseline, current) thermal pairs of valve views: 60 % with a stuck valve (true
    rise 0-60 degC), 20 % with no fault, 20 % with no fault and a person or robot walking in."""
    counts = split_samples(samples, seeds)
    with DatasetWriter(out, "thermal", command or _command("thermal", seeds, samples, out), seeds,
                       tau_c=HOT_SPOT_TAU_C) as writer, _progress(samples, "thermal", progress) as bar:
        for seed, n, scene in _scenes(seeds, counts, robots=2, width=160, height=120, thermal=True):
            geoms = _pipe_valve_geoms(scene.sim.world.model)
            for _ in range(n):
                label, arrays = _thermal_sample(scene, seed, geoms)
                writer.add(label, **arrays)
                bar.update()
    return Path(out)


def _pipe_valve_geoms(model: mujoco.MjModel) -> dict[str, npt.NDArray[np.int64]]:
    """Geom ids of every pipe ("pipe") and of each valve (by valve id)."""
    out: dict[str, list[int]] = {"pipe": []}
    for g in range(model.ngeom):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        body = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, int(model.geom_bodyid[g])) or ""
        if name.startswith("pipe/"):
            out["pipe"].append(g)
        elif body.startswith("valve/"):
            out.setdefault(body.split("/", 1)[1], []).append(g)
    return {k: np.asarray(v, dtype=np.int64) for k, v in out.items()}


def _thermal_sample(scene: Scene, seed: int, geoms: dict[str, npt.NDArray[np.int64]]) -> tuple[
        dict[str, Any], dict[str, npt.NDArray[Any]]]:
    rng, fac = scene.rng, scene.facility
    hz = scene.reset_hazards()
    case = rng.choice(["fault", "none", "walker"], p=[0.6, 0.2, 0.2])
    pipe = fac.pipes[int(rng.integers(len(fac.pipes)))]
    valve = pipe.valves[int(rng.integers(len(pipe.valves)))]
    pose = None
    while pose is None:
        pose = scene.pose_towards(valve.position, *THERMAL_DISTANCE, yaw_jitter=0.35)
    x, y, yaw, d = pose
    scene.place(x, y, yaw)
    _place_other_robot(scene, (x, y, yaw), in_view=False)
    t0 = float(rng.uniform(0.0, 100.0))
    scene.set_time(t0)
    baseline, base_gt = _thermal_frame(scene), scene.ground_truth("thermal")
    t1 = t0 + float(rng.uniform(10.0, 300.0))
    if case == "fault":
        fault = hz.pipes.stick_valve(valve.id, t0, stuck_at=float(rng.uniform(0.0, 0.15)))
        target = min(float(rng.uniform(0.0, MAX_TRUE_DELTA)), 0.98 * fault.amplitude)
        t1 = t0 - fault.rise_tau_s * math.log(1.0 - target / fault.amplitude)
    elif case == "walker":
        _walk_into_view(scene, (x, y, yaw), d)
    scene.set_time(t1)
    current, cur_gt = _thermal_frame(scene), scene.ground_truth("thermal")
    hot = np.isin(cur_gt.geom_ids, np.concatenate([geoms["pipe"], *(v for k, v in geoms.items() if k != "pipe")]))
    hot &= cur_gt.geom_ids == base_gt.geom_ids
    delta = np.where(hot, cur_gt.temperature - base_gt.temperature, 0.0)
    true_delta = float(delta.max(initial=0.0))
    visible = bool(np.isin(cur_gt.geom_ids, geoms.get(valve.id, [])).any())
    vs, us = np.nonzero(delta > HOT_SPOT_TAU_C)
    box = [int(us.min()), int(vs.min()), int(us.max()), int(vs.max())] if len(us) else None
    faulted = case == "fault"
    checkpoint = min(fac.checkpoints, key=lambda c: math.dist(c.position, (x, y)))
    label = {"seed": seed, "checkpoint": checkpoint.id, "t": round(t1, 3), **camera_fields(cur_gt),
             "anomaly": bool(true_delta > HOT_SPOT_TAU_C and visible), "true_delta_c": round(true_delta, 3),
             "valve_id": valve.id if faulted else None, "box": box,
             "world": [valve.position[0], valve.position[1], pipe.height] if faulted else None,
             "case": str(case), "valve_visible": visible, "looked_at_valve": valve.id,
             "baseline_t": round(t0, 3)}
    return label, {"baseline": baseline, "current": current}


def _thermal_frame(scene: Scene) -> npt.NDArray[np.float32]:
    """What the robot's thermal camera reads now, degC (emissivity, smoke and noise included)."""
    sim, hz = scene.sim, scene.hazards
    img = sim.thermal.temperature_image(sim.data, scene.robot.thermal_camera_id, hz.geom_temperatures(sim.data),
                                        hz.emissivity, hz.ambient, hz.puffs)
    return img.astype(np.float32)


def _walk_into_view(scene: Scene, pose: tuple[float, float, float], d: float) -> None:
    """A worker, an intruder or the other robot steps between the camera and the valve."""
    rng = scene.rng
    for _ in range(50):
        u, side = rng.uniform(1.5, max(d - 0.5, 1.6)), rng.uniform(-1.0, 1.0)
        a = pose[2]
        px, py = pose[0] + u * math.cos(a) - side * math.sin(a), pose[1] + u * math.sin(a) + side * math.cos(a)
        if rng.random() < 0.3:
            if scene.robot_floor.is_free(px, py):
                scene.place(float(px), float(py), float(rng.uniform(-math.pi, math.pi)), robot_id=scene.sim.robot_ids[1])
                return
        elif scene.person_floor.is_free(px, py):
            spec = ROSTER[int(rng.integers(len(ROSTER)))] if rng.random() < 0.7 else PersonSpec(
                "intruder_0", "unknown", None, intruder_appearance(rng), authorized=False)
            scene.hazards.add_standing_person(spec, float(px), float(py), float(rng.uniform(-math.pi, math.pi)),
                                              float(rng.uniform(0, 2 * math.pi)))
            return


# ---------------------------------------------------------------- command line


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m fleet.dataset", description=__doc__.splitlines()[0])
    p.add_argument("kind", choices=KINDS, help="which data set to render")
    p.add_argument("--seeds", required=True, metavar="A-B", help="seeds, inclusive range (or A, or a comma list)")
    p.add_argument("--samples", required=True, type=int, metavar="N", help="samples in all, split over the seeds")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (must not hold a data set)")
    p.add_argument("--width", type=int, default=160, metavar="PX", help="RGB-D width (detection, reid)")
    p.add_argument("--height", type=int, default=120, metavar="PX", help="RGB-D height (detection, reid)")
    p.add_argument("--roster", action="store_true", help="reid: render only the ROSTER workers")
    p.add_argument("--views", type=int, default=VIEWS, metavar="K", help="reid: views per random identity")
    p.add_argument("--intruders", type=int, default=0, metavar="K", help="reid: intruder identities per seed")
    p.add_argument("--workwear", action="store_true",
                   help="reid: random identities in hard-negative pairs that differ only in helmet / vest")
    p.add_argument("--patrol-views", action="store_true",
                   help=f"detection: {PATROL_VIEW_SHARE * 100:.0f} %% of the views from random poses and headings "
                        "(hard negatives where the robot really looks)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """Parse and validate; exits with status 2 and a message on a bad flag."""
    p = build_parser()
    a = p.parse_args(argv)
    try:
        a.seed_list = parse_seeds(a.seeds)
    except ValueError as exc:
        p.error(f"--seeds: {exc}")
    if a.samples < 1:
        p.error(f"--samples must be >= 1, got {a.samples}")
    if not (16 <= a.width <= 1920 and 16 <= a.height <= 1200):
        p.error(f"--width/--height must be 16..1920 x 16..1200, got {a.width}x{a.height}")
    if a.kind == "thermal" and (a.width, a.height) != (160, 120):
        p.error("--width/--height do not apply to thermal (the Lepton is 160x120)")
    if a.kind != "detection" and a.patrol_views:
        p.error("--patrol-views applies to detection only")
    if a.kind != "reid" and (a.roster or a.intruders or a.workwear or a.views != VIEWS):
        p.error("--roster, --views, --intruders and --workwear apply to reid only")
    if a.roster and a.workwear:
        p.error("--workwear applies to random identities, not --roster")
    if a.views < 1:
        p.error(f"--views must be >= 1, got {a.views}")
    if a.intruders < 0:
        p.error(f"--intruders must be >= 0, got {a.intruders}")
    if (Path(a.out) / "manifest.json").exists():
        p.error(f"--out {a.out} already holds a data set")
    return a


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    a = parse_args(argv)
    command = "python -m fleet.dataset " + shlex.join(argv)
    common = {"command": command, "progress": not a.quiet}
    if a.kind == "detection":
        render_detection(a.seed_list, a.samples, a.out, a.width, a.height, patrol_views=a.patrol_views, **common)
    elif a.kind == "reid":
        render_reid(a.seed_list, a.samples, a.out, a.width, a.height, roster=a.roster, views=a.views,
                    intruders=a.intruders, workwear=a.workwear, **common)
    else:
        render_thermal(a.seed_list, a.samples, a.out, **common)
    return 0


if __name__ == "__main__":
    sys.exit(main())
