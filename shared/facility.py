"""The facility model: one YAML file describes a plant for the simulator, agents and control center.

`load_facility(name_or_path)` parses and validates it; every error names the file, the line
and the field (`FacilityError`). `docs/FACILITY.md` documents the format.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import yaml

from shared.messages import ID_PATTERN

FACILITIES_DIR = Path(__file__).parent / "facilities"
ZONE_KINDS = ("production", "chemical_storage", "electrical", "restricted", "dock", "office")
EQUIPMENT_SHAPES = ("box", "cylinder")
PIPE_MEDIA = ("thermal_oil", "steam", "compressed_air", "water", "chemical")
ROBOT_CLEARANCE_HEIGHT = 1.4
"""Anything whose underside is higher than this (metres) does not block a walking G1."""


class FacilityError(ValueError):
    """A facility file that does not describe a valid plant."""


# ---------------------------------------------------------------- the model


@dataclass(frozen=True)
class Wall:
    id: str
    start: tuple[float, float]
    end: tuple[float, float]
    thickness: float
    height: float


@dataclass(frozen=True)
class Equipment:
    """A machine, tank, cabinet or structure on the floor.

    `size` is (length along yaw, width, height) for boxes and (diameter, diameter, height)
    for cylinders; `elevation` lifts it off the floor (a pipe-rack beam, say).
    """

    id: str
    kind: str
    shape: str
    center: tuple[float, float]
    size: tuple[float, float, float]
    yaw: float
    elevation: float
    zone: str | None
    circuit: str | None
    nominal_temp: float

    @property
    def blocks_robot(self) -> bool:
        return self.elevation < ROBOT_CLEARANCE_HEIGHT

    def footprint(self) -> npt.NDArray[np.float64]:
        """Floor outline, (K, 2) world xy, counter-clockwise."""
        cx, cy = self.center
        if self.shape == "cylinder":
            r = self.size[0] / 2
            a = np.linspace(0, 2 * math.pi, 16, endpoint=False)
            return np.stack([cx + r * np.cos(a), cy + r * np.sin(a)], axis=1)
        hl, hw = self.size[0] / 2, self.size[1] / 2
        corners = np.array([[-hl, -hw], [hl, -hw], [hl, hw], [-hl, hw]])
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return corners @ np.array([[c, s], [-s, c]]) + np.array([cx, cy])


@dataclass(frozen=True)
class AccessRule:
    """Who may be in a zone: roles allowed, and the hours [start, end) they may be there."""

    roles: tuple[str, ...]
    hours: tuple[float, float]


@dataclass(frozen=True)
class Zone:
    id: str
    kind: str
    polygon: tuple[tuple[float, float], ...]
    access: AccessRule | None

    def contains(self, x: float, y: float) -> bool:
        """Even-odd point-in-polygon test."""
        inside = False
        pts = self.polygon
        for (x1, y1), (x2, y2) in zip(pts, pts[1:] + pts[:1]):
            if (y1 > y) != (y2 > y) and x < x1 + (y - y1) * (x2 - x1) / (y2 - y1):
                inside = not inside
        return inside

    def distance(self, x: float, y: float) -> float:
        """Metres from (x, y) to the zone: 0 inside, else to its nearest edge."""
        return 0.0 if self.contains(x, y) else _distance_to_polyline((x, y), self.polygon + self.polygon[:1])


@dataclass(frozen=True)
class Valve:
    id: str
    position: tuple[float, float]
    setpoint: float
    """Opening fraction 0..1 the BMS holds it at."""


@dataclass(frozen=True)
class Pipe:
    id: str
    medium: str
    points: tuple[tuple[float, float], ...]
    height: float
    diameter: float
    nominal_temp: float
    valves: tuple[Valve, ...]

    def axis_samples(self, step: float) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """Points every `step` metres along the pipe's axis: arc lengths (N,) and facility-frame
        positions (N, 3) at the pipe's height."""
        pts = np.asarray(self.points, dtype=float)
        cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        s = np.arange(0.0, cum[-1] + 1e-9, step)
        x, y = np.interp(s, cum, pts[:, 0]), np.interp(s, cum, pts[:, 1])
        return s, np.stack([x, y, np.full_like(x, self.height)], axis=1)


@dataclass(frozen=True)
class Checkpoint:
    id: str
    position: tuple[float, float]
    radius: float
    """Reached when the robot's base is within this distance, metres."""


@dataclass(frozen=True)
class Dock:
    id: str
    position: tuple[float, float]


@dataclass(frozen=True)
class Suppression:
    id: str
    zone: str
    agent: str
    """Extinguishing agent, e.g. sprinkler, foam, co2."""


@dataclass(frozen=True)
class Circuit:
    id: str
    equipment: tuple[str, ...]


@dataclass(frozen=True)
class Facility:
    """A plant: geometry for the simulator and the maps, semantics for the reasoning."""

    name: str
    bounds: tuple[float, float, float, float]
    """xmin, ymin, xmax, ymax in metres."""
    walls: tuple[Wall, ...]
    equipment: tuple[Equipment, ...]
    zones: tuple[Zone, ...]
    pipes: tuple[Pipe, ...]
    checkpoints: tuple[Checkpoint, ...]
    docks: tuple[Dock, ...]
    suppression: tuple[Suppression, ...]
    circuits: tuple[Circuit, ...]

    def obstacle_footprints(self) -> list[npt.NDArray[np.float64]]:
        """Floor outlines of everything a walking robot cannot pass: walls and low equipment."""
        polys = [wall_footprint(w) for w in self.walls]
        polys += [e.footprint() for e in self.equipment if e.blocks_robot]
        for pipe in self.pipes:
            if pipe.height - pipe.diameter / 2 < ROBOT_CLEARANCE_HEIGHT:  # a pipe run at leg height
                polys += [wall_footprint(Wall(pipe.id, a, b, pipe.diameter, pipe.height))
                          for a, b in zip(pipe.points, pipe.points[1:])]
        return polys

    def checkpoint(self, checkpoint_id: str) -> Checkpoint:
        for c in self.checkpoints:
            if c.id == checkpoint_id:
                return c
        raise KeyError(checkpoint_id)

    def zone_at(self, x: float, y: float) -> Zone | None:
        """The first zone containing the point, in file order."""
        return next((z for z in self.zones if z.contains(x, y)), None)

    def doorway_distance(self, zone: Zone, x: float, y: float) -> float:
        """Metres from (x, y) to the nearest stretch of the zone's outline that no wall lines
        (a door, an open side), to `OUTLINE_STEP_M`; inf for a zone walled all round."""
        openings = self._openings[zone.id]
        return float(np.min(np.hypot(openings[:, 0] - x, openings[:, 1] - y))) if len(openings) else math.inf

    @cached_property
    def _openings(self) -> dict[str, npt.NDArray[np.float64]]:
        """Per zone, the points of its outline (every `OUTLINE_STEP_M`) that no wall covers."""
        openings = {}
        for zone in self.zones:
            outline = _sample_outline(zone.polygon, OUTLINE_STEP_M)
            openings[zone.id] = outline[~_covered_by_walls(outline, self.walls)]
        return openings


def wall_footprint(wall: Wall) -> npt.NDArray[np.float64]:
    """A wall segment's floor outline as a rectangle, (4, 2)."""
    p, q = np.array(wall.start), np.array(wall.end)
    d = q - p
    n = np.array([-d[1], d[0]]) / max(np.linalg.norm(d), 1e-9) * wall.thickness / 2
    return np.array([p - n, q - n, q + n, p + n])


# ---------------------------------------------------------------- loading


class _Node(dict):
    """A YAML mapping that remembers the line of each key (1-based)."""

    line: int = 0
    key_lines: dict[str, int]


class _LineLoader(yaml.SafeLoader):
    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> _Node:
        mapping = _Node(super().construct_mapping(node, deep=True))
        mapping.line = node.start_mark.line + 1
        mapping.key_lines = {k.value: k.start_mark.line + 1 for k, _ in node.value}
        return mapping


_LineLoader.add_constructor(
    yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _LineLoader.construct_mapping
)


class _Reader:
    """Reads typed fields out of YAML mappings, raising FacilityError with file:line: field."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, node: Any, path: str, message: str, key: str | None = None) -> FacilityError:
        line = getattr(node, "line", 0)
        if key is not None and isinstance(node, _Node):
            line = node.key_lines.get(key, line)
        return FacilityError(f"{self.source}:{line}: {path}: {message}")

    def mapping(self, node: Any, path: str, allowed: set[str]) -> _Node:
        if not isinstance(node, _Node):
            raise self.fail(node, path, "expected a mapping")
        extra = set(node) - allowed
        if extra:
            key = sorted(map(str, extra))[0]
            raise self.fail(node, f"{path}.{key}", f"unknown field (allowed: {sorted(allowed)})", key)
        return node

    def get(self, node: _Node, key: str, path: str, default: Any = ...) -> Any:
        if key not in node:
            if default is ...:
                raise self.fail(node, f"{path}.{key}", "missing required field")
            return default
        return node[key]

    def number(self, node: _Node, key: str, path: str, default: Any = ..., lo: float = -math.inf,
               hi: float = math.inf) -> float:
        value = self.get(node, key, path, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self.fail(node, f"{path}.{key}", f"expected a number, got {value!r}", key)
        if not lo <= value <= hi:
            raise self.fail(node, f"{path}.{key}", f"{value} outside [{lo}, {hi}]", key)
        return float(value)

    def ident(self, node: _Node, key: str, path: str) -> str:
        value = self.get(node, key, path)
        if not isinstance(value, str) or not ID_PATTERN.match(value):
            raise self.fail(node, f"{path}.{key}", f"{value!r} is not an id ({ID_PATTERN.pattern})", key)
        return value

    def choice(self, node: _Node, key: str, path: str, options: tuple[str, ...], default: Any = ...) -> str:
        value = self.get(node, key, path, default)
        if value not in options:
            raise self.fail(node, f"{path}.{key}", f"{value!r} not one of {list(options)}", key)
        return value

    def point(self, node: _Node, key: str, path: str) -> tuple[float, float]:
        return self._point(self.get(node, key, path), node, f"{path}.{key}", key)

    def _point(self, value: Any, node: _Node, path: str, key: str) -> tuple[float, float]:
        if (not isinstance(value, list) or len(value) != 2 or any(
                isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
                for v in value)):
            raise self.fail(node, path, f"expected [x, y], got {value!r}", key)
        return float(value[0]), float(value[1])

    def points(self, node: _Node, key: str, path: str, min_count: int) -> tuple[tuple[float, float], ...]:
        value = self.get(node, key, path)
        if not isinstance(value, list) or len(value) < min_count:
            raise self.fail(node, f"{path}.{key}", f"expected a list of at least {min_count} [x, y]", key)
        return tuple(self._point(v, node, f"{path}.{key}[{i}]", key) for i, v in enumerate(value))

    def items(self, node: _Node, key: str, path: str) -> list[tuple[Any, str]]:
        value = self.get(node, key, path, [])
        if not isinstance(value, list):
            raise self.fail(node, f"{path}.{key}", "expected a list", key)
        return [(v, f"{key}[{i}]") for i, v in enumerate(value)]

    def strings(self, node: _Node, key: str, path: str) -> tuple[str, ...]:
        value = self.get(node, key, path, [])
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise self.fail(node, f"{path}.{key}", "expected a list of strings", key)
        return tuple(value)


def resolve_facility_path(name_or_path: str) -> Path:
    """A facility name (a file in shared/facilities) or a path to a YAML file."""
    candidate = Path(name_or_path)
    if candidate.suffix in (".yaml", ".yml") or candidate.exists():
        return candidate
    named = FACILITIES_DIR / f"{name_or_path}.yaml"
    if not named.exists():
        known = sorted(p.stem for p in FACILITIES_DIR.glob("*.yaml"))
        raise FacilityError(f"no facility named {name_or_path!r} (known: {known})")
    return named


def load_facility(name_or_path: str = "default") -> Facility:
    """Load and validate a facility by name or path.

    Raises:
        FacilityError: naming the file, line and field of the first problem.
    """
    path = resolve_facility_path(name_or_path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise FacilityError(f"{path}: cannot read: {exc}") from None
    return parse_facility(text, str(path))


def parse_facility(text: str, source: str = "<facility>") -> Facility:
    """Parse and validate facility YAML text."""
    try:
        root = yaml.load(text, Loader=_LineLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark else 0
        raise FacilityError(f"{source}:{line}: not valid YAML: {exc}") from None
    r = _Reader(source)
    top = r.mapping(root, "facility", {
        "name", "bounds", "wall_height", "walls", "equipment", "zones", "pipes",
        "checkpoints", "docks", "suppression", "circuits"})
    name = r.ident(top, "name", "facility")
    b = r.mapping(r.get(top, "bounds", "facility"), "bounds", {"xmin", "ymin", "xmax", "ymax"})
    bounds = tuple(r.number(b, k, "bounds", lo=-1e4, hi=1e4) for k in ("xmin", "ymin", "xmax", "ymax"))
    if bounds[2] <= bounds[0] or bounds[3] <= bounds[1]:
        raise r.fail(b, "bounds", "xmax/ymax must exceed xmin/ymin")
    wall_height = r.number(top, "wall_height", "facility", 4.0, lo=0.5, hi=50)

    def inside(node: _Node, key: str, path: str, pt: tuple[float, float]) -> None:
        if not (bounds[0] <= pt[0] <= bounds[2] and bounds[1] <= pt[1] <= bounds[3]):
            raise r.fail(node, f"{path}.{key}", f"{list(pt)} lies outside the bounds", key)

    ids: set[str] = set()

    def unique(node: _Node, path: str) -> str:
        ident = r.ident(node, "id", path)
        if ident in ids:
            raise r.fail(node, f"{path}.id", f"duplicate id {ident!r}", "id")
        ids.add(ident)
        return ident

    walls = []
    for node, path in r.items(top, "walls", "facility"):
        n = r.mapping(node, path, {"id", "from", "to", "thickness", "height"})
        start, end = r.point(n, "from", path), r.point(n, "to", path)
        inside(n, "from", path, start)
        inside(n, "to", path, end)
        walls.append(Wall(unique(n, path), start, end, r.number(n, "thickness", path, 0.3, lo=0.01, hi=5),
                          r.number(n, "height", path, wall_height, lo=0.1, hi=50)))

    zones = []
    for node, path in r.items(top, "zones", "facility"):
        n = r.mapping(node, path, {"id", "kind", "polygon", "access"})
        access = None
        if "access" in n:
            a = r.mapping(n["access"], f"{path}.access", {"roles", "hours"})
            hours = r.get(a, "hours", f"{path}.access", [0, 24])
            if not isinstance(hours, list) or len(hours) != 2 or not all(
                    isinstance(h, (int, float)) and not isinstance(h, bool) and 0 <= h <= 24 for h in hours):
                raise r.fail(a, f"{path}.access.hours", "expected [start_hour, end_hour] within 0..24", "hours")
            access = AccessRule(r.strings(a, "roles", f"{path}.access"), (float(hours[0]), float(hours[1])))
        polygon = r.points(n, "polygon", path, 3)
        zones.append(Zone(unique(n, path), r.choice(n, "kind", path, ZONE_KINDS), polygon, access))
    zone_ids = {z.id for z in zones}

    equipment = []
    for node, path in r.items(top, "equipment", "facility"):
        n = r.mapping(node, path, {"id", "kind", "shape", "center", "size", "yaw", "elevation",
                                   "zone", "circuit", "nominal_temp"})
        center = r.point(n, "center", path)
        inside(n, "center", path, center)
        size = r.get(n, "size", path)
        if not isinstance(size, list) or len(size) != 3 or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and 0 < v < 100 for v in size):
            raise r.fail(n, f"{path}.size", f"expected [length, width, height] > 0, got {size!r}", "size")
        zone = n.get("zone")
        if zone is not None and (not isinstance(zone, str) or zone not in zone_ids):
            raise r.fail(n, f"{path}.zone", f"unknown zone {zone!r}", "zone")
        kind = r.get(n, "kind", path)
        if not isinstance(kind, str) or not ID_PATTERN.match(kind):
            raise r.fail(n, f"{path}.kind", f"expected a kind name, got {kind!r}", "kind")
        equipment.append(Equipment(
            unique(n, path), kind, r.choice(n, "shape", path, EQUIPMENT_SHAPES, "box"), center,
            tuple(float(v) for v in size), math.radians(r.number(n, "yaw", path, 0.0, lo=-360, hi=360)),
            r.number(n, "elevation", path, 0.0, lo=0, hi=50), zone, n.get("circuit"),
            r.number(n, "nominal_temp", path, 22.0, lo=-100, hi=1500)))

    pipes = []
    for node, path in r.items(top, "pipes", "facility"):
        n = r.mapping(node, path, {"id", "medium", "points", "height", "diameter", "nominal_temp", "valves"})
        points = r.points(n, "points", path, 2)
        valves = []
        for vnode, vkey in r.items(n, "valves", path):
            vpath = f"{path}.{vkey}"
            v = r.mapping(vnode, vpath, {"id", "position", "setpoint"})
            pos = r.point(v, "position", vpath)
            if _distance_to_polyline(pos, points) > 0.5:
                raise r.fail(v, f"{vpath}.position", "valve is not on its pipe (more than 0.5 m off)", "position")
            valves.append(Valve(unique(v, vpath), pos, r.number(v, "setpoint", vpath, 0.65, lo=0, hi=1)))
        pipes.append(Pipe(unique(n, path), r.choice(n, "medium", path, PIPE_MEDIA), points,
                          r.number(n, "height", path, 3.0, lo=0.1, hi=50),
                          r.number(n, "diameter", path, 0.15, lo=0.01, hi=3),
                          r.number(n, "nominal_temp", path, lo=-100, hi=1000), tuple(valves)))

    checkpoints = []
    for node, path in r.items(top, "checkpoints", "facility"):
        n = r.mapping(node, path, {"id", "position", "radius"})
        pos = r.point(n, "position", path)
        inside(n, "position", path, pos)
        checkpoints.append(Checkpoint(unique(n, path), pos, r.number(n, "radius", path, 0.8, lo=0.1, hi=10)))
    if not checkpoints:
        raise r.fail(top, "facility.checkpoints", "a facility needs at least one checkpoint", "checkpoints")

    docks = []
    for node, path in r.items(top, "docks", "facility"):
        n = r.mapping(node, path, {"id", "position"})
        pos = r.point(n, "position", path)
        inside(n, "position", path, pos)
        docks.append(Dock(unique(n, path), pos))

    suppression = []
    for node, path in r.items(top, "suppression", "facility"):
        n = r.mapping(node, path, {"id", "zone", "agent"})
        zone = r.ident(n, "zone", path)
        if zone not in zone_ids:
            raise r.fail(n, f"{path}.zone", f"unknown zone {zone!r}", "zone")
        agent = r.get(n, "agent", path, "sprinkler")
        if not isinstance(agent, str):
            raise r.fail(n, f"{path}.agent", "expected a string", "agent")
        suppression.append(Suppression(unique(n, path), zone, agent))

    equipment_ids = {e.id for e in equipment}
    circuits = []
    for node, path in r.items(top, "circuits", "facility"):
        n = r.mapping(node, path, {"id", "equipment"})
        members = r.strings(n, "equipment", path)
        for m in members:
            if m not in equipment_ids:
                raise r.fail(n, f"{path}.equipment", f"unknown equipment {m!r}", "equipment")
        circuits.append(Circuit(unique(n, path), members))
    circuit_ids = {c.id for c in circuits}
    for e, (node, path) in zip(equipment, r.items(top, "equipment", "facility")):
        if e.circuit is not None and (not isinstance(e.circuit, str) or e.circuit not in circuit_ids):
            raise r.fail(node, f"{path}.circuit", f"unknown circuit {e.circuit!r}", "circuit")

    return Facility(name, bounds, tuple(walls), tuple(equipment), tuple(zones), tuple(pipes),
                    tuple(checkpoints), tuple(docks), tuple(suppression), tuple(circuits))


OUTLINE_STEP_M = 0.05
"""Spacing of the points `Facility.doorway_distance` samples a zone's outline at."""


def _sample_outline(polygon: tuple[tuple[float, float], ...], step: float) -> npt.NDArray[np.float64]:
    """Points along a closed polygon's edges, no more than `step` apart, (K, 2)."""
    parts = []
    for a, b in zip(polygon, polygon[1:] + polygon[:1]):
        n = max(1, math.ceil(math.dist(a, b) / step))
        parts.append(np.linspace(a, b, n, endpoint=False))
    return np.concatenate(parts)


def _covered_by_walls(points: npt.NDArray[np.float64], walls: tuple[Wall, ...]) -> npt.NDArray[np.bool_]:
    """Which points (K, 2) lie on some wall's floor outline (`wall_footprint`), to 1 mm."""
    covered = np.zeros(len(points), dtype=bool)
    for wall in walls:
        start, d = np.array(wall.start), np.subtract(wall.end, wall.start)
        length = max(float(np.hypot(*d)), 1e-9)
        rel = points - start
        along = rel @ d / length
        across = np.abs(rel[:, 0] * d[1] - rel[:, 1] * d[0]) / length
        covered |= (along >= -1e-3) & (along <= length + 1e-3) & (across <= wall.thickness / 2 + 1e-3)
    return covered


def _distance_to_polyline(p: tuple[float, float], points: tuple[tuple[float, float], ...]) -> float:
    pt = np.array(p)
    best = math.inf
    for a, b in zip(points, points[1:]):
        a, b = np.array(a), np.array(b)
        d = b - a
        t = np.clip(np.dot(pt - a, d) / max(np.dot(d, d), 1e-12), 0, 1)
        best = min(best, float(np.linalg.norm(pt - (a + t * d))))
    return best
