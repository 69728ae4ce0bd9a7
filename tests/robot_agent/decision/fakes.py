"""A small in-memory plant for driving responses in tests and the reasoning bench.

`FakePlant` implements what the decision tools reach where the real thing is a process
elsewhere: the legs (routes on the real facility's occupancy grid, walking at 1 m/s), the
BMS (valves, suppression, circuits, with faults), the radio and loudspeaker (logged). It
also plays the hazards the way the perception layers would report them: a fire whose S
grows, stops growing once its circuit is cut and dies out once suppressed (its stage from
the real four-stage estimator), a pipe hot spot seen by a synthetic thermal camera against
a real baseline store, and a walking person. Everything is a function of its inputs: no
randomness, no wall clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from robot_agent.decision.context import Identity, Incident, MobilityStatus, Percepts, ToolContext
from robot_agent.decision.orchestra import ToolOrchestra, default_orchestra
from robot_agent.decision.react import Budget, Response
from robot_agent.decision.reasoners.base import Reasoner
from robot_agent.decision.thermal_watch import ThermalWatch
from robot_agent.decision.tools_knowledge import project
from robot_agent.decision.tools_perception import DEPTH_RANGE_M, in_view
from robot_agent.memory.baselines import BaselineStore
from robot_agent.memory.personnel import Match
from robot_agent.perception.detection import Detection
from robot_agent.perception.pipeline import Sighting
from robot_agent.planning.occupancy import OccupancyGrid
from robot_agent.understanding.fire_stage import FireStageEstimator
from robot_agent.understanding.tracks import Track
from shared.facility import Facility, Pipe
from shared.messages import (
    BmsReply, BmsState, CameraIntrinsics, CircuitState, SuppressionState, ThermalFrame, ValveState,
)

TRACK_AGE_S = 10.0
WALK_MPS = 1.0
LIDAR_RANGE_M = 15.0
XY = tuple[float, float]


# ---------------------------------------------------------------- routes on the real floor plan


class Routes:
    """Walking distances on the facility's inflated occupancy grid (Dijkstra, 8-connected)."""

    def __init__(self, facility: Facility, resolution: float = 0.25, inflation: float = 0.45) -> None:
        grid = OccupancyGrid.from_polygons(*facility.bounds, facility.obstacle_footprints(), resolution)
        self.grid = grid.inflated(inflation)
        rows, cols = self.grid.shape
        free = ~self.grid.data
        index = np.arange(rows * cols).reshape(rows, cols)
        src, dst, cost = [], [], []
        rr0, cc0 = np.nonzero(free)
        for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):  # each undirected edge once
            ok = (rr0 + dr < rows) & (cc0 + dc >= 0) & (cc0 + dc < cols)
            rr, cc = rr0[ok], cc0[ok]
            ok = free[rr + dr, cc + dc]
            if dr and dc:  # no corner cutting
                ok &= free[rr + dr, cc] & free[rr, cc + dc]
            rr, cc = rr[ok], cc[ok]
            src.append(index[rr, cc])
            dst.append(index[rr + dr, cc + dc])
            cost.append(np.full(len(rr), math.hypot(dr, dc) * resolution))
        n = rows * cols
        self.graph = coo_matrix((np.concatenate(cost), (np.concatenate(src), np.concatenate(dst))), shape=(n, n)).tocsr()
        self.cols = cols

    def _cell(self, xy: XY) -> int | None:
        r, c = self.grid.world_to_cell(*xy)
        if not self.grid.in_bounds(r, c) or self.grid.data[r, c]:
            return None
        return r * self.cols + c

    def lengths(self, start: XY, goals: list[XY]) -> list[float | None]:
        s = self._cell(start)
        if s is None:  # standing in the inflation band: from the nearest free cell
            free = np.argwhere(~self.grid.data)
            r, c = self.grid.world_to_cell(*start)
            r, c = free[int(np.argmin(np.hypot(free[:, 0] - r, free[:, 1] - c)))]
            s = int(r * self.cols + c)
        dist = dijkstra(self.graph, directed=False, indices=s)
        out: list[float | None] = []
        for g in goals:
            cell = self._cell(g)
            out.append(None if cell is None or not math.isfinite(dist[cell]) else float(dist[cell]))
        return out


@lru_cache(maxsize=4)
def routes_for(facility: Facility) -> Routes:
    return Routes(facility)


# ---------------------------------------------------------------- hazards


@dataclass
class FakeFire:
    """S_fire of one fire over time: grows to `peak`, decays once isolated (slowly) or suppressed (fast)."""

    xy: XY
    zone: str
    circuit: str | None
    s: float = 0.01
    growth_per_s: float = 0.002
    peak: float = 0.08
    isolated: bool = False
    suppressed: bool = False
    kind: str = "fire"
    """"smoke": its flame stays hidden, the camera sees only its smoke."""
    plume: XY | None = None
    """Where the camera also places its smoke (drifted off the flame), if anywhere."""
    plume_z: float = 2.5
    """The height depth places the smoke at (a machine's top, where the machine hides the plume)."""

    @property
    def out(self) -> bool:
        return self.s < 1e-4

    def step(self, dt: float) -> None:
        if self.out:
            self.s = 0.0
        elif self.suppressed:
            self.s *= math.exp(-dt / 8.0)
        elif self.isolated:
            self.s *= math.exp(-dt / 30.0)
        else:
            self.s = min(self.peak, self.s + self.growth_per_s * dt)


@dataclass
class FakeHotSpot:
    """A stuck valve's hot spot: `amplitude` degC over the pipe at the valve, relaxing after a fix."""

    pipe: Pipe
    valve_id: str
    amplitude: float = 60.0
    fixed: bool = False

    def step(self, dt: float) -> None:
        if self.fixed:
            self.amplitude *= math.exp(-dt / 60.0)


@dataclass
class FakePerson:
    """A person walking a loop of waypoints at `speed`; `identity` once near enough to identify."""

    waypoints: list[XY]
    speed: float = 0.5
    identity: Identity = field(default_factory=lambda: Identity(None, None, False, 5, 0.3))
    xy: XY = (0.0, 0.0)
    velocity: XY = (0.0, 0.0)
    _leg: int = 0

    def __post_init__(self) -> None:
        self.xy = self.waypoints[0]

    def step(self, dt: float) -> None:
        target = self.waypoints[(self._leg + 1) % len(self.waypoints)]
        d = math.dist(self.xy, target)
        if d < 1e-6:
            self._leg += 1
            return
        k = min(1.0, self.speed * dt / d)
        self.velocity = ((target[0] - self.xy[0]) / d * self.speed, (target[1] - self.xy[1]) / d * self.speed)
        self.xy = (self.xy[0] + (target[0] - self.xy[0]) * k, self.xy[1] + (target[1] - self.xy[1]) * k)


def track(track_id: str, kind: str, xy: XY, t: float, first: float, velocity: XY = (0.0, 0.0),
          **attributes: float | str) -> Track:
    return Track(track_id, kind, t, xy, velocity, (0.04, 0.0, 0.0, 0.04), True, 10, first, t, ("g1_0",), attributes)


# ---------------------------------------------------------------- the synthetic thermal camera


def looking_at(camera: tuple[float, float, float], target: tuple[float, float, float]) -> tuple[float, ...]:
    """Row-major camera-to-facility rotation (OpenCV axes) of a camera at `camera` aimed at `target`."""
    f = np.subtract(target, camera)
    f /= np.linalg.norm(f)
    right = np.cross(f, (0.0, 0.0, 1.0))
    right /= np.linalg.norm(right)
    down = np.cross(f, right)
    return tuple(np.stack([right, down, f], axis=1).ravel())


THERMAL_K = CameraIntrinsics(width=160, height=120, fx=150.0, fy=150.0, cx=80.0, cy=60.0)


def thermal_frame(facility: Facility, camera: tuple[float, float, float], rotation: tuple[float, ...], stamp: float,
                  spot: FakeHotSpot | None) -> ThermalFrame:
    """A 22 degC scene with every pipe painted at its temperature (and the hot spot's Gaussian)."""
    img = np.full((THERMAL_K.height, THERMAL_K.width), 22.0)
    r = np.asarray(rotation).reshape(3, 3)
    for pipe in facility.pipes:
        pts = np.asarray(pipe.points, dtype=float)
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        s = np.arange(0.0, cum[-1], 0.02)
        world = np.stack([np.interp(s, cum, pts[:, 0]), np.interp(s, cum, pts[:, 1]), np.full_like(s, pipe.height)], 1)
        temp = np.full_like(s, pipe.nominal_temp)
        if spot is not None and spot.pipe.id == pipe.id:
            valve = next(v for v in pipe.valves if v.id == spot.valve_id)
            s_v = project(pipe.points, valve.position)[1]
            temp += spot.amplitude * np.exp(-(s - s_v) ** 2 / (2 * 0.8 ** 2))
        cam = (world - np.asarray(camera)) @ r
        ok = cam[:, 2] > 0.3
        u = (THERMAL_K.fx * cam[ok, 0] / cam[ok, 2] + THERMAL_K.cx).astype(int)
        v = (THERMAL_K.fy * cam[ok, 1] / cam[ok, 2] + THERMAL_K.cy).astype(int)
        for du in (-1, 0, 1):
            for dv in (-1, 0, 1):
                inside = (u + du >= 0) & (u + du < THERMAL_K.width) & (v + dv >= 0) & (v + dv < THERMAL_K.height)
                img[v[inside] + dv, u[inside] + du] = temp[ok][inside]
    ck = np.round((img + 273.15) * 100.0).astype("<u2")
    return ThermalFrame(robot_id="g1_0", stamp=stamp, intrinsics=THERMAL_K, camera_position=camera,
                        camera_rotation=rotation, centikelvin=ck.tobytes())


# ---------------------------------------------------------------- the plant


class FakePlant:
    """The world a response acts in; `advance(dt)` moves time, the robot and the hazards on."""

    def __init__(self, facility: Facility, robot: tuple[float, float, float], now: float = 0.0,
                 hour: float = 12.0) -> None:
        self.facility = facility
        self.percepts = Percepts(now=now, hour=hour, pose=robot)
        self.routes = routes_for(facility)
        self.valves = {v.id: ValveState(valve_id=v.id, setpoint=v.setpoint, opening=v.setpoint)
                       for p in facility.pipes for v in p.valves}
        self.systems = {s.id: SuppressionState(system_id=s.id, zone=s.zone) for s in facility.suppression}
        self.circuits = {c.id: CircuitState(circuit_id=c.id) for c in facility.circuits}
        self.unresponsive: set[str] = set()
        """Valves whose actuator ignores commands."""
        self.blocked_goals: set[XY] = set()
        """go_to these points finds no route."""
        self.blocked_area: tuple[XY, float] | None = None
        """go_to a point within this circle finds no route."""
        self.blocked_midway: set[XY] = set()
        """Walks to these points become blocked after 2 s."""
        self.requests: list[tuple[float, str, str, float, XY]] = []
        """(time, action, target, value, where the robot stood)."""
        self.log: list[tuple[float, str, dict]] = []
        self.goal: XY | None = None
        self._walk: tuple[XY, XY, float, float] | None = None  # from, to, route length, started
        self._face: XY | None = None
        self._blocked = False
        self.fire: FakeFire | None = None
        self.spot: FakeHotSpot | None = None
        self.person: FakePerson | None = None
        self.lidar = False
        """The head lidar sees the person all round, within LIDAR_RANGE_M."""
        self._stage = FireStageEstimator()
        self._first_seen: dict[str, float] = {}
        self._last_seen: dict[str, float] = {}
        self.thermal_watch: ThermalWatch | None = None
        self.thermal_camera: tuple[tuple[float, float, float], tuple[float, ...]] | None = None

    # ------------------------------------------------------------ setting the scene
    def with_fire(self, fire: FakeFire) -> FakePlant:
        self.fire = fire
        self._observe()
        return self

    def with_person(self, person: FakePerson) -> FakePlant:
        self.person = person
        self._observe()
        return self

    def with_hot_spot(self, spot: FakeHotSpot, baselines: Path, checkpoint: str,
                      camera: tuple[float, float, float]) -> FakePlant:
        """A baseline of the cool pipe is stored at `checkpoint`, then the valve sticks."""
        valve = next(v for v in spot.pipe.valves if v.id == spot.valve_id)
        rotation = looking_at(camera, (*valve.position, spot.pipe.height))
        self.thermal_camera = (camera, rotation)
        self.thermal_watch = ThermalWatch(self.facility, BaselineStore(baselines))
        self.thermal_watch.baselines.capture(checkpoint, thermal_frame(self.facility, camera, rotation, 0.0, None))
        self.percepts.checkpoint = checkpoint
        self.valves[spot.valve_id] = replace(self.valves[spot.valve_id], opening=0.15)  # stuck
        self.spot = spot
        self._observe()
        return self

    def context(self) -> ToolContext:
        return ToolContext(robot_id="g1_0", facility=self.facility, percepts=self.percepts, mobility=self, bms=self,
                           comms=self, thermal_watch=self.thermal_watch)

    # ------------------------------------------------------------ time
    def advance(self, dt: float) -> None:
        p = self.percepts
        p.now += dt
        self._move(dt)
        for hazard in (self.fire, self.spot, self.person):
            if hazard is not None:
                hazard.step(dt)
        self._observe()

    def _move(self, dt: float) -> None:
        p = self.percepts
        if self._walk is not None and not self._blocked:
            start, goal, length, t0 = self._walk
            if goal in self.blocked_midway and p.now - t0 >= 2.0:
                self._blocked = True
                return
            k = min(1.0, (p.now - t0) * WALK_MPS / max(length, 1e-6))
            x, y = start[0] + (goal[0] - start[0]) * k, start[1] + (goal[1] - start[1]) * k
            yaw = math.atan2(goal[1] - start[1], goal[0] - start[0]) if k < 1.0 else p.pose[2]
            if k >= 1.0:
                self._walk = None
            p.pose = (x, y, yaw)
        if self._walk is None and self._face is not None:
            p.pose = (p.pose[0], p.pose[1], math.atan2(self._face[1] - p.pose[1], self._face[0] - p.pose[0]))
            self._face = None

    def _observe(self) -> None:
        """Refresh the percepts the way the agent's perception, tracks and stages would."""
        p = self.percepts
        p.sightings, tracks = [], []
        stages = {}
        if self.fire is not None and not self.fire.out and in_view(p, self.fire.xy):
            near = math.dist(p.pose[:2], self.fire.xy) <= DEPTH_RANGE_M
            p.sightings.append(Sighting(Detection(self.fire.kind, (60, 50, 90, 90), 0.9, 800), self.fire.s, "",
                                        (*self.fire.xy, 0.6) if near else None, None))
            if near:
                self._seen("fire-1")
        plume = self.fire.plume if self.fire is not None and not self.fire.out else None
        if plume is not None and in_view(p, plume):
            near = math.dist(p.pose[:2], plume) <= DEPTH_RANGE_M
            p.sightings.append(Sighting(Detection("smoke", (40, 10, 120, 60), 0.6, 2400), self.fire.s, "",
                                        (*plume, self.fire.plume_z) if near else None, None))
            if near:
                self._seen("smoke-1")
        if plume is not None and self._alive("smoke-1"):
            tracks.append(track("smoke-1", "smoke", plume, self._last_seen["smoke-1"], self._first_seen["smoke-1"],
                                severity=self.fire.s, z=self.fire.plume_z))
        if self.fire is not None and self._alive("fire-1"):
            tracks.append(track("fire-1", self.fire.kind, self.fire.xy, self._last_seen["fire-1"],
                                self._first_seen["fire-1"], severity=self.fire.s, z=0.6))
            seen = self._last_seen["fire-1"] == p.now
            if self.fire.kind == "fire":
                stages["fire-1"] = self._stage.observe(p.now, self.fire.s if seen else 0.0, 0.0)
        identities = {}
        if self.person is not None and in_view(p, self.person.xy):
            d = math.dist(p.pose[:2], self.person.xy)
            who = self.person.identity
            p.sightings.append(Sighting(Detection("person", (70, 20, 85, 100), 0.9, 900), 0.0, "",
                                        (*self.person.xy, 0.9) if d <= DEPTH_RANGE_M else None,
                                        Match(who.person_id, who.similarity, who.role, who.authorized) if d <= 6 else None))
            if d <= DEPTH_RANGE_M + 4:
                self._seen("person-1")
        if self.person is not None and self._alive("person-1"):
            tracks.append(track("person-1", "person", self.person.xy, self._last_seen["person-1"],
                                self._first_seen["person-1"], self.person.velocity))
            if math.dist(p.pose[:2], self.person.xy) <= 6:
                identities["person-1"] = self.person.identity
        p.lidar_people = [self.person.xy] if self.lidar and self.person is not None and \
            math.dist(p.pose[:2], self.person.xy) <= LIDAR_RANGE_M else []
        p.tracks, p.fire_stages = tracks, stages
        p.identities = {**p.identities, **identities}
        p.frame_stamp = p.now
        if self.thermal_camera is not None:
            p.thermal = thermal_frame(self.facility, *self.thermal_camera, p.now, self.spot)

    def _seen(self, track_id: str) -> None:
        self._first_seen.setdefault(track_id, self.percepts.now)
        self._last_seen[track_id] = self.percepts.now

    def _alive(self, track_id: str) -> bool:
        last = self._last_seen.get(track_id)
        return last is not None and self.percepts.now - last <= TRACK_AGE_S

    # ------------------------------------------------------------ Mobility
    def route_lengths(self, goals):
        return self.routes.lengths(self.percepts.pose[:2], list(goals))

    def go_to(self, goal, face=None):
        goal = (float(goal[0]), float(goal[1]))
        area = self.blocked_area
        refused = goal in self.blocked_goals or (area is not None and math.dist(goal, area[0]) <= area[1])
        route = None if refused else self.route_lengths([goal])[0]
        self.log.append((self.percepts.now, "go_to", {"goal": goal, "route": route}))
        if route is None:
            return None
        self.goal, self._blocked, self._face = goal, False, face
        self._walk = (self.percepts.pose[:2], goal, route, self.percepts.now)
        return route

    def face(self, point):
        self._face = (float(point[0]), float(point[1]))
        if self._walk is None:
            self._move(0.0)

    def hold(self):
        self.goal, self._walk, self._blocked = None, None, False
        self.log.append((self.percepts.now, "hold", {}))

    def status(self):
        if self.goal is None:
            return MobilityStatus(None, 0.0, True, False)
        remaining = math.dist(self.percepts.pose[:2], self.goal)
        return MobilityStatus(self.goal, remaining, self._walk is None and not self._blocked, self._blocked)

    # ------------------------------------------------------------ Bms
    def state(self):
        return BmsState(stamp=self.percepts.now, valves=list(self.valves.values()),
                        suppression=list(self.systems.values()), circuits=list(self.circuits.values()))

    def request(self, action, target="", value=0.0):
        now = self.percepts.now
        self.requests.append((now, action, target, value, self.percepts.pose[:2]))
        error = self._act(action, target, value)
        return BmsReply(request_id=f"g1_0-{len(self.requests)}", ok=not error, error=error, stamp=now,
                        state=self.state())

    def _act(self, action: str, target: str, value: float) -> str:
        if action == "suppress":
            s = self.systems[target]
            if not s.online:
                return f"suppression {target} offline"
            self.systems[target] = replace(s, discharged=True)
            if self.fire is not None and self.fire.zone == s.zone:
                self.fire.suppressed = True
        elif action in ("isolate_power", "restore_power"):
            self.circuits[target] = CircuitState(circuit_id=target, energized=action == "restore_power")
            if self.fire is not None and self.fire.circuit == target:
                self.fire.isolated = action == "isolate_power"
        elif action in ("valve_reset", "valve_setpoint"):
            if target in self.unresponsive:
                return f"valve {target} not responding"
            v = self.valves[target]
            setpoint = v.setpoint if action == "valve_reset" else value
            self.valves[target] = replace(v, setpoint=setpoint, opening=setpoint)
            if self.spot is not None and (target == self.spot.valve_id or setpoint == 0.0):
                self.spot.fixed = True  # reset at the valve, or the flow through it stopped upstream
        return ""

    # ------------------------------------------------------------ Comms
    def alert(self, hazard, position, severity, stage, summary):
        self.log.append((self.percepts.now, "alert", {"hazard": hazard, "position": position, "stage": stage,
                                                      "summary": summary}))
        return f"g1_0-{len(self.log)}"

    def notify(self, channel, alert_id, text):
        self.log.append((self.percepts.now, "notify", {"channel": channel, "alert_id": alert_id, "text": text}))

    def speak(self, text):
        self.log.append((self.percepts.now, "speak", {"text": text}))

    def report_intruder(self, alert_id, zone, position, velocity):
        self.log.append((self.percepts.now, "intruder", {"zone": zone, "position": position}))

    # ------------------------------------------------------------ reading the log
    def notified(self, channel: str) -> list[float]:
        return [t for t, kind, a in self.log if kind == "notify" and a["channel"] == channel]

    def logged(self, kind: str) -> list[dict]:
        return [a for _, kind_, a in self.log if kind_ == kind]


def run_response(plant: FakePlant, incident: Incident, reasoner: Reasoner, seconds: float, dt: float = 1.0,
                 budget: Budget | None = None, orchestra: ToolOrchestra | None = None) -> Response:
    """Open a response on the plant and tick it (and the plant) until it is done or `seconds` pass."""
    response = Response(incident, reasoner, orchestra or default_orchestra(), plant.context(), budget)
    end = plant.percepts.now + seconds
    while not response.done and plant.percepts.now < end:
        response.step(plant.percepts.now)
        plant.advance(dt)
    return response


# ---------------------------------------------------------------- scenes and reading a response


def fire_scene(facility: Facility, xy: tuple[float, float], zone: str, circuit: str | None,
               robot: tuple[float, float, float], s: float = 0.02) -> tuple[FakePlant, Incident]:
    plant = FakePlant(facility, robot, now=100.0).with_fire(FakeFire(xy, zone, circuit, s=s))
    for _ in range(5):
        plant.advance(1.0)
    return plant, Incident("g1_0-1", "fire", (*xy, 0.6), plant.percepts.now, s, 2, "fire", "fire-1")


def tools(r: Response) -> list[str]:
    return [s.tool for s in r.steps]


def first(r: Response, tool: str, **args: object) -> int:
    return next(s.index for s in r.steps if s.tool == tool and all(s.arguments.get(k) == v for k, v in args.items()))


def actions(plant: FakePlant) -> list[tuple[str, str]]:
    return [(a, t) for _, a, t, _, _ in plant.requests if a != "status"]


def pipe_scene(facility: Facility, tmp_path: Path, valve: str) -> tuple[FakePlant, Incident]:
    pipe = next(p for p in facility.pipes if any(v.id == valve for v in p.valves))
    v = next(v for v in pipe.valves if v.id == valve)
    plant = FakePlant(facility, (v.position[0], 25.5, math.pi / 2), now=200.0)
    plant.with_hot_spot(FakeHotSpot(pipe, valve), tmp_path, "cp_rack_west", (v.position[0], 25.5, 1.4))
    return plant, Incident("g1_0-2", "thermal", (*v.position, pipe.height), 200.0, 1.0, 0, "hot", "hotspot-0")


def intruder_scene(facility: Facility, hour: float, who: Identity) -> tuple[FakePlant, Incident]:
    plant = FakePlant(facility, (26.0, 35.0, 0.0), now=300.0, hour=hour)
    plant.with_person(FakePerson([(33.0, 35.0), (38.0, 37.0)], speed=0.3, identity=who))
    for _ in range(3):
        plant.advance(1.0)
    return plant, Incident("g1_0-3", "intruder", (33.0, 35.0, 0.9), plant.percepts.now, 0.0, 0, "unknown", "person-1")
