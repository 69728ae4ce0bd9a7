"""The robot's L1 on one RGB-D frame: detect, measure severity, localise, re-identify.

`Perception.rgbd(frame)` decodes the frame once and returns a `Sighting` per detection:
fires and smoke with the paper's severity S = A_detection / A_frame x confidence (and the
smoke's density), people with the personnel database's best match. Each sighting is placed
in the facility frame from the depth of its own pixels (`localize_mask`), else of its box.

`Perception.with_thermal(sightings, frame)` checks an RGB-D frame's sightings against the
thermal frame taken with it. An RGB fire whose place the thermal camera sees reading under
`COLD_FIRE_C` is dropped (`drop_cold_fires`): flames read hundreds of degrees, and what the
colour net takes for one at close range, a worker's orange vest, reads 30 degC. Then the fires
the thermal camera finds itself (`perception.thermal_fire`: flames and hot machines by their
heat, placed on the facility map) join them (`with_thermal_fires`): one fire seen by both
cameras is one sighting, the RGB one.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from robot_agent.memory.personnel import Match, PersonnelDatabase
from robot_agent.perception.depth import decode_depth_mm
from robot_agent.perception.detection import DETECTION_KINDS, Detection, severity
from robot_agent.perception.fire_smoke import FireSmokeDetector
from robot_agent.perception.localize import floor_point, localize, localize_mask, mask_points, project
from robot_agent.perception.map_rays import MapSolids
from robot_agent.perception.reid import ReidEncoder
from robot_agent.perception.thermal import decode_frame
from robot_agent.perception.thermal_fire import ThermalFireFinder
from robot_agent.perception.yolo_onnx import YoloOnnxDetector
from shared.datasets import person_crop
from shared.messages import RgbdFrame, ThermalFrame

MATCH_THRESHOLD = 0.7
"""The paper's re-identification threshold on cosine similarity."""
MIN_FLAME_HEIGHT_M = 0.12
"""A flame stands up from what burns: a "fire" whose pixels all lie within this of the floor
(90th percentile of their heights) is a floor marking or a reflection, not a fire. Fires on
the validation seeds reach 0.26 m and more; the orange door marking of the default plant's
electrical room, seen at a grazing angle, 0.03 m."""
MIN_IDENTIFY_PX = 22
"""A person shorter than this in the image (beyond ~8 m at 160 x 120) is too few pixels to
re-identify: seen, tracked, but neither known nor unknown until the robot is nearer. So is a
person cut by the frame's edge (half a helmet, half a vest): until the robot sees all of them."""
HEAD_ROOM = 0.15
"""Re-id also looks at each person's box raised by this share of its height (`_with_head_room`)
and keeps the better match."""
SAME_FIRE_M = 2.5
"""A thermal fire this near an RGB fire sighting is that fire (a machine's half-diagonal and the
RGB fix's error)."""
COLD_FIRE_C = 100.0
"""An RGB fire whose place reads colder than this in the thermal frame is no flame. Flames
saturate the Lepton (382 degC) round every RGB fire of a burning machine within the depth
range; people the colour net took for fire read 30 degC (probe of 2026-12-22)."""
HEAT_WINDOW_PX = 6
"""Half-width of the thermal window read round an RGB fire's place: its fix's error and the
frames' 0.15 s apart."""


class FrameError(ValueError):
    """An RGB-D frame whose images do not decode to the size its intrinsics give."""


@dataclass(frozen=True)
class Sighting:
    """One detection, measured.

    severity: S for fire and smoke, 0 for people; density: "light", "medium" or "dense" for
    smoke, "" otherwise; world: facility-frame (x, y, z), None where the box had no depth;
    match: for people near enough to identify, the best personnel match (person_id None:
    unknown), else None; heat: a fire the thermal camera found (its box is in the thermal
    image), evidence of heat whatever the flame's size.
    """

    detection: Detection
    severity: float
    density: str
    world: tuple[float, float, float] | None
    match: Match | None
    heat: bool = False

    @property
    def kind(self) -> str:
        return self.detection.kind

    @property
    def unknown_person(self) -> bool:
        return self.match is not None and self.match.person_id is None


def _with_head_room(box: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
    """The box raised by HEAD_ROOM of its height: the detector's person masks often stop
    below a helmet, and a crop without the helmet loses the worker's strongest cue."""
    u0, v0, u1, v1 = box
    return u0, max(0, v0 - round(HEAD_ROOM * (v1 - v0 + 1))), u1, v1


def identifiable(box: tuple[int, int, int, int], width: int, height: int) -> bool:
    """Tall enough and whole in the frame to re-identify (see MIN_IDENTIFY_PX)."""
    u0, v0, u1, v1 = box
    return v1 - v0 + 1 >= MIN_IDENTIFY_PX and u0 > 0 and v0 > 0 and u1 < width - 1 and v1 < height - 1


def _stands_up(frame: RgbdFrame, mask: npt.NDArray[np.bool_], depth: npt.NDArray[np.uint16]) -> bool:
    """False for a fire flat on the floor (MIN_FLAME_HEIGHT_M); True where depth cannot tell."""
    points = mask_points(frame, mask, depth)
    return len(points) < 3 or float(np.percentile(points[:, 2], 90)) >= MIN_FLAME_HEIGHT_M


def decode_rgb(frame: RgbdFrame) -> npt.NDArray[np.uint8]:
    """The frame's colour image as (H, W, 3) uint8 RGB; FrameError if it does not decode to size."""
    buf = np.frombuffer(frame.rgb_jpeg, dtype=np.uint8)
    bgr = cv2.imdecode(buf, cv2.IMREAD_COLOR) if buf.size else None
    k = frame.intrinsics
    if bgr is None or bgr.shape != (k.height, k.width, 3):
        raise FrameError(f"colour image of {frame.robot_id} is not a {k.width}x{k.height} JPEG")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


PERSON_HEAD_Z = 1.6
"""Metres: the height of the level ray `in_front_of_solids` casts."""
BEHIND_SOLID_M = 0.3
"""A person moved in front of a solid stands this far before it (a body's half depth)."""


def in_front_of_solids(solids: MapSolids, camera: tuple[float, float, float],
                       point: tuple[float, float, float]) -> tuple[float, float, float]:
    """A person placed behind a wall or machine of the plan, seen from `camera`, moved to
    `BEHIND_SOLID_M` in front of it (else `point` itself).

    A person beyond the depth camera's range is placed where the box's bottom meets the floor,
    and a box cut short by a table or a machine's edge puts them metres too far: in trials a
    worker inside the quality lab was placed in the chemical storage, behind the lab's wall.
    The ray runs level at `PERSON_HEAD_Z`: a person hidden up to the head is not seen at all."""
    origin = np.array([camera[0], camera[1], PERSON_HEAD_Z])
    ahead = np.array([point[0] - camera[0], point[1] - camera[1], 0.0])
    dist = float(np.linalg.norm(ahead))
    if dist <= BEHIND_SOLID_M:
        return point
    _, t = solids.first_hit(origin, (ahead / dist)[None, :])
    if t[0] >= dist:
        return point
    keep = max(float(t[0]) - BEHIND_SOLID_M, 0.0) / dist
    return camera[0] + keep * ahead[0], camera[1] + keep * ahead[1], point[2]


class Perception:
    """Detector, re-id encoder and personnel database, run together on each frame.

    The detector is the project's segmenting `FireSmokeDetector` (masks: smoke density, and
    positions from each detection's own pixels) or a box detector such as `YoloOnnxDetector`
    (positions from the box's depth; no smoke density, and no people unless it has the class).
    """

    def __init__(self, detector: FireSmokeDetector | YoloOnnxDetector, encoder: ReidEncoder | None = None,
                 personnel: PersonnelDatabase | None = None, match_threshold: float = MATCH_THRESHOLD,
                 thermal_fires: ThermalFireFinder | None = None, solids: MapSolids | None = None) -> None:
        if not 0.0 < match_threshold <= 1.0:
            raise ValueError(f"match threshold {match_threshold} outside (0, 1]")
        self.detector = detector
        self.encoder = encoder
        self.personnel = personnel
        self.match_threshold = match_threshold
        self.thermal_fires = thermal_fires
        self.solids = solids
        """The plan's walls and machines: a person placed behind one is placed in front of it."""

    def with_thermal(self, sightings: list[Sighting], frame: ThermalFrame) -> list[Sighting]:
        """An RGB-D frame's sightings less its cold fires, with the thermal frame's own fires
        (none without a fire finder) joined. ThermalFrameError for a bad frame."""
        temp_c = decode_frame(frame)
        sightings = drop_cold_fires(sightings, temp_c, frame)
        if self.thermal_fires is None:
            return sightings
        fires = self.thermal_fires.find(temp_c, frame.intrinsics, frame.camera_position, frame.camera_rotation)
        return with_thermal_fires(sightings, [Sighting(Detection("fire", f.box, 1.0, f.pixels), f.severity, "",
                                                       f.position, None, heat=True) for f in fires])

    def rgbd(self, frame: RgbdFrame) -> list[Sighting]:
        """Every detection in the frame, measured; FrameError for images that do not decode."""
        rgb = decode_rgb(frame)
        try:
            depth = decode_depth_mm(frame)
        except ValueError as exc:
            raise FrameError(str(exc)) from None
        if isinstance(self.detector, FireSmokeDetector):
            probs: npt.NDArray[np.float32] | None = self.detector.probabilities(rgb)
            detections = self.detector.detections(probs)
        else:
            probs, detections = None, self.detector.detect(rgb)
        people = [d for d in detections if d.kind == "person" and identifiable(d.box, rgb.shape[1], rgb.shape[0])]
        matches = self._identify(rgb, people)
        k = frame.intrinsics
        out = []
        for d in detections:
            # The segmenting backend's masks place a detection by its own pixels and tell how high a flame stands.
            mask = None if probs is None else self._mask(d, probs, depth.shape)
            if d.kind == "fire" and mask is not None and not _stands_up(frame, mask, depth):
                continue
            density = self.detector.smoke_density(d, probs) if d.kind == "smoke" and probs is not None else ""
            placed = self._place(frame, d, mask, depth)
            if d.kind == "person" and placed is not None and self.solids is not None:
                placed = in_front_of_solids(self.solids, frame.camera_position, placed)
            out.append(Sighting(d, 0.0 if d.kind == "person" else severity(d, k.width, k.height), density,
                                placed, matches.get(id(d))))
        return out

    @staticmethod
    def _place(frame: RgbdFrame, d: Detection, mask: npt.NDArray[np.bool_] | None,
               depth: npt.NDArray[np.uint16]) -> tuple[float, float, float] | None:
        """From the detection's own pixels where they have depth, else from its box; a person
        beyond the depth camera's range from where their feet (the box's bottom) meet the floor."""
        placed = (localize_mask(frame, mask, depth) if mask is not None else None) or localize(frame, d.box, depth)
        u0, _, u1, v1 = d.box
        if placed is None and d.kind == "person" and v1 < frame.intrinsics.height - 1:
            placed = floor_point(frame, (u0 + u1 + 1) / 2.0, v1 + 1.0)
        return placed

    def _mask(self, d: Detection, probs: npt.NDArray[np.float32], shape: tuple[int, ...]) -> npt.NDArray[np.bool_]:
        """The detection's pixels: its class map above threshold, inside its box."""
        u0, v0, u1, v1 = d.box
        mask = np.zeros(shape, dtype=bool)
        channel = DETECTION_KINDS.index(d.kind)
        mask[v0:v1 + 1, u0:u1 + 1] = probs[channel, v0:v1 + 1, u0:u1 + 1] > self.detector.config.thresholds[d.kind]
        return mask

    def _identify(self, rgb: npt.NDArray[np.uint8], people: list[Detection]) -> dict[int, Match]:
        if not people or self.encoder is None:
            return {}
        if self.personnel is None:
            return {id(d): Match(None, 0.0, None) for d in people}
        crops = [person_crop(rgb, box) for d in people for box in (d.box, _with_head_room(d.box))]
        embeddings = self.encoder.embed(crops)
        matches = [self.personnel.match(e, self.match_threshold) for e in embeddings]
        return {id(d): max(matches[2 * i: 2 * i + 2], key=lambda m: m.similarity) for i, d in enumerate(people)}


def drop_cold_fires(sightings: list[Sighting], temp_c: npt.NDArray[np.float32], frame: ThermalFrame) -> list[Sighting]:
    """The sightings less the placed RGB fires that the thermal frame (`temp_c`, degC) sees, within
    HEAT_WINDOW_PX of where they project, at under COLD_FIRE_C everywhere. A fire out of the
    thermal camera's view (it looks 25 deg higher) is kept: nothing says it is cold."""
    h, w, r = *temp_c.shape, HEAT_WINDOW_PX
    out = []
    for s in sightings:
        if s.kind == "fire" and not s.heat and s.world is not None:
            uv, z = project(frame.intrinsics, frame.camera_rotation, frame.camera_position, s.world)
            u, v = uv[0]
            if z[0] > 1e-6 and 0 <= u < w and 0 <= v < h:
                u, v = int(u), int(v)
                if float(temp_c[max(v - r, 0):v + r + 1, max(u - r, 0):u + r + 1].max()) < COLD_FIRE_C:
                    continue
        out.append(s)
    return out


def with_thermal_fires(sightings: list[Sighting], thermal: list[Sighting]) -> list[Sighting]:
    """An RGB-D frame's sightings and the thermal fires that none of its placed fires is (SAME_FIRE_M)."""
    placed = [s.world for s in sightings if s.kind == "fire" and s.world is not None]
    return sightings + [t for t in thermal if t.world is not None
                        and all(np.hypot(t.world[0] - w[0], t.world[1] - w[1]) > SAME_FIRE_M for w in placed)]
