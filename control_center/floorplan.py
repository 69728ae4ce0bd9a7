"""The static part of the web map: a facility drawn as viser scene nodes, and its palette.

Colours follow what the plant means to an operator: zones by kind (production blue,
chemical storage orange, electrical yellow, restricted red, dock teal), pipes by medium
(thermal oil amber, steam white, compressed air sky blue), equipment by kind. Equipment kinds
are free-form in the facility format, so each gets a stable colour from a muted palette by a
hash of its name rather than from a table that would name one plant's machines.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import viser

from shared.facility import Facility, Zone

Rgb = tuple[int, int, int]

FLOOR = (38, 42, 50)
WALL = (150, 156, 166)
ZONE_COLOURS: dict[str, Rgb] = {
    "production": (66, 133, 244),
    "chemical_storage": (249, 115, 22),
    "electrical": (234, 179, 8),
    "restricted": (239, 68, 68),
    "dock": (20, 184, 166),
    "office": (168, 85, 247),
}
PIPE_COLOURS: dict[str, Rgb] = {
    "thermal_oil": (217, 119, 6),
    "steam": (229, 231, 235),
    "compressed_air": (56, 189, 248),
    "water": (37, 99, 235),
    "chemical": (192, 38, 211),
}
# Muted on purpose: bright colour is kept for robots, paths and visit status.
_EQUIPMENT_PALETTE: tuple[Rgb, ...] = (
    (120, 144, 156), (141, 110, 99), (102, 137, 166), (139, 155, 110), (166, 124, 82),
    (120, 120, 170), (95, 150, 140), (176, 150, 100), (150, 110, 140), (170, 170, 170),
)
ZONE_OPACITY = 0.22
OVERHEAD_OPACITY = 0.25
CHECKPOINT_HEIGHT = 0.06


def equipment_colour(kind: str) -> Rgb:
    """A stable colour for an equipment kind."""
    return _EQUIPMENT_PALETTE[zlib.crc32(kind.encode()) % len(_EQUIPMENT_PALETTE)]


def hex_colour(rgb: Rgb) -> str:
    """'#rrggbb' for an RGB triple."""
    return "#{:02x}{:02x}{:02x}".format(*rgb)


def yaw_to_wxyz(yaw: float) -> tuple[float, float, float, float]:
    """Quaternion (w, x, y, z) of a rotation by `yaw` radians about +z."""
    return (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))


def triangulate(polygon: Sequence[tuple[float, float]]) -> npt.NDArray[np.uint32]:
    """Ear-clipping triangulation of a simple polygon, (T, 3) vertex indices, counter-clockwise."""
    pts = np.asarray(polygon, float)
    idx = list(range(len(pts)))
    signed_area = 0.5 * np.sum(pts[:, 0] * np.roll(pts[:, 1], -1) - np.roll(pts[:, 0], -1) * pts[:, 1])
    if signed_area < 0:
        idx.reverse()

    def cross(o: int, a: int, b: int) -> float:
        return float((pts[a, 0] - pts[o, 0]) * (pts[b, 1] - pts[o, 1])
                     - (pts[a, 1] - pts[o, 1]) * (pts[b, 0] - pts[o, 0]))

    tris = []
    while len(idx) > 3:
        for k in range(len(idx)):
            a, b, c = idx[k - 1], idx[k], idx[(k + 1) % len(idx)]
            # An ear: a convex corner with no other vertex inside its triangle.
            if cross(a, b, c) <= 1e-12:
                continue
            if any(cross(a, b, p) >= 0 and cross(b, c, p) >= 0 and cross(c, a, p) >= 0
                   for p in idx if p not in (a, b, c)):
                continue
            tris.append((a, b, c))
            idx.pop(k)
            break
        else:
            break  # degenerate (collinear) remainder: nothing left worth drawing
    if len(idx) == 3:
        tris.append(tuple(idx))
    return np.array(tris, dtype=np.uint32).reshape(-1, 3)


@dataclass(frozen=True)
class CheckpointMarker:
    """Scene handles of one checkpoint marker."""

    disc: viser.CylinderHandle
    label: viser.LabelHandle


def add_floor_plan(scene: viser.SceneApi, facility: Facility) -> dict[str, CheckpointMarker]:
    """Draw the facility under `/plant` and return the checkpoint markers by id."""
    xmin, ymin, xmax, ymax = facility.bounds
    w, h = xmax - xmin, ymax - ymin
    scene.add_box("/plant/floor", color=FLOOR, dimensions=(w, h, 0.02),
                  position=((xmin + xmax) / 2, (ymin + ymax) / 2, -0.011), cast_shadow=False)
    scene.add_grid("/plant/grid", width=w, height=h, cell_size=1.0, section_size=10.0,
                   cell_color=(58, 63, 73), section_color=(78, 84, 96), shadow_opacity=0.0,
                   position=((xmin + xmax) / 2, (ymin + ymax) / 2, 0.001))
    _add_zones(scene, facility)
    for wall in facility.walls:
        (x0, y0), (x1, y1) = wall.start, wall.end
        length = math.hypot(x1 - x0, y1 - y0)
        scene.add_box(f"/plant/walls/{wall.id}", color=WALL,
                      dimensions=(length + wall.thickness, wall.thickness, wall.height),
                      position=((x0 + x1) / 2, (y0 + y1) / 2, wall.height / 2),
                      wxyz=yaw_to_wxyz(math.atan2(y1 - y0, x1 - x0)), cast_shadow=False)
    for e in facility.equipment:
        colour = equipment_colour(e.kind)
        z = e.elevation + e.size[2] / 2
        # Overhead structure is see-through, so the pipes and floor under it stay visible.
        opacity = None if e.blocks_robot else OVERHEAD_OPACITY
        if e.shape == "cylinder":
            scene.add_cylinder(f"/plant/equipment/{e.id}", radius=e.size[0] / 2, height=e.size[2],
                               color=colour, opacity=opacity, position=(*e.center, z), cast_shadow=False)
        else:
            scene.add_box(f"/plant/equipment/{e.id}", color=colour, dimensions=e.size, opacity=opacity,
                          position=(*e.center, z), wxyz=yaw_to_wxyz(e.yaw), cast_shadow=False)
    for pipe in facility.pipes:
        pts = np.array([(x, y, pipe.height) for x, y in pipe.points])
        scene.add_line_segments(f"/plant/pipes/{pipe.id}", np.stack([pts[:-1], pts[1:]], axis=1),
                                PIPE_COLOURS[pipe.medium], thickness=max(pipe.diameter, 0.12))
    markers = {}
    for cp in facility.checkpoints:
        x, y = cp.position
        markers[cp.id] = CheckpointMarker(
            scene.add_cylinder(f"/plant/checkpoints/{cp.id}", radius=cp.radius,
                               height=CHECKPOINT_HEIGHT, color=(120, 126, 136), opacity=0.85,
                               position=(x, y, CHECKPOINT_HEIGHT / 2), cast_shadow=False),
            scene.add_label(f"/plant/checkpoints/{cp.id}/label", cp.id, position=(0, 0, 0.1),
                            font_screen_scale=0.7, anchor="top-center"),
        )
    return markers


def _add_zones(scene: viser.SceneApi, facility: Facility) -> None:
    for i, zone in enumerate(facility.zones):
        colour = ZONE_COLOURS[zone.kind]
        z = 0.004 + 0.001 * i  # distinct heights so overlapping zones do not z-fight
        verts = np.array([(x, y, z) for x, y in zone.polygon], np.float32)
        scene.add_mesh_simple(f"/plant/zones/{zone.id}", verts, triangulate(zone.polygon),
                              color=colour, opacity=ZONE_OPACITY, side="double",
                              cast_shadow=False, receive_shadow=False)
        ring = np.concatenate([verts, verts[:1]])
        scene.add_line_segments(f"/plant/zones/{zone.id}/outline", np.stack([ring[:-1], ring[1:]], axis=1),
                                colour, thickness=0.08)
        scene.add_label(f"/plant/zones/{zone.id}/label", zone.id.replace("_", " "),
                        position=(*_label_anchor(zone), 0.05), font_screen_scale=0.8,
                        anchor="top-left")


def _label_anchor(zone: Zone) -> tuple[float, float]:
    # Top-left corner of the zone's bounding box, nudged inside: labels stay clear of the
    # checkpoints and machines, which sit towards zone centres.
    pts = np.asarray(zone.polygon)
    return float(pts[:, 0].min() + 0.4), float(pts[:, 1].max() - 0.4)


def legend_html(facility: Facility) -> str:
    """An HTML legend of the zone kinds, pipe media and equipment kinds present."""
    def chip(rgb: Rgb, text: str, *, line: bool = False) -> str:
        shape = "width:14px;height:4px" if line else "width:12px;height:12px;border-radius:2px"
        return (f'<span style="display:inline-flex;align-items:center;margin:0 10px 4px 0;'
                f'font-size:12px"><span style="display:inline-block;{shape};'
                f'background:{hex_colour(rgb)};margin-right:5px"></span>{text}</span>')

    zone_kinds = sorted({z.kind for z in facility.zones})
    media = sorted({p.medium for p in facility.pipes})
    kinds = sorted({e.kind for e in facility.equipment})
    rows = [
        ("Zones", "".join(chip(ZONE_COLOURS[k], k.replace("_", " ")) for k in zone_kinds)),
        ("Pipes", "".join(chip(PIPE_COLOURS[m], m.replace("_", " "), line=True) for m in media)),
        ("Equipment", "".join(chip(equipment_colour(k), k.replace("_", " ")) for k in kinds)),
    ]
    return "".join(
        f'<div style="margin-bottom:6px"><div style="font-size:11px;opacity:0.65;'
        f'text-transform:uppercase;letter-spacing:0.05em">{title}</div>{body}</div>'
        for title, body in rows if body)


def hot_stretch(facility: Facility, xy: tuple[float, float], half_length: float = 1.5,
                max_offset: float = 3.0, step: float = 0.25) -> npt.NDArray[np.float64] | None:
    """The stretch of the pipe nearest `xy` that a hot spot there heats: (N, 3) points along
    the pipe, at its height, within `half_length` metres (along the pipe) of the point
    nearest `xy`; None when no pipe passes within `max_offset` metres."""
    best: tuple[float, npt.NDArray[np.float64]] | None = None
    for pipe in facility.pipes:
        s, points = pipe.axis_samples(step)
        d = np.linalg.norm(points[:, :2] - np.asarray(xy), axis=1)
        k = int(np.argmin(d))
        if d[k] <= max_offset and (best is None or d[k] < best[0]):
            best = (float(d[k]), points[np.abs(s - s[k]) <= half_length])
    return None if best is None else best[1]
