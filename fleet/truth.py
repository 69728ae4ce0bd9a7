"""The simulator's ground truth as an event log: what each hazard did, and when (`fleet.sim --truth`).

`TruthLog.observe(t, hazards, robots)` runs after every control tick, compares the hazards with
the previous tick and writes one JSON line per change, stamped with simulation time:

  run            the header: schema, facility, scenario, seed, robot ids, and the actuators
                 failed for the whole run (suppression systems offline, valves not responding)
  injected       a hazard appeared: a fire ignited, a valve stuck, an intruder walked in
  detectable     a robot could now see it: a fire's flames show (stage 2, growth), a stuck
                 valve's hot spot exceeds the warning band, an intruder is in a restricted zone
  fire_stage     a fire changed stage (1 incipient .. 4 decay)
  suppressed     a suppression discharge hit a fire; `robots_in_zone` were inside its zone
  isolated       a fire's power circuit was isolated
  fire_out       a fire is out
  valve_reset    a stuck valve was reset remotely
  valve_normal   after its reset, the valve's temperature is back within the warning band
  zone_entered   an intruder entered a zone (`restricted`: the zone has an access rule)
  zone_left      ... left it
  intruder_at    an intruder's position, every TRACK_PERIOD_S while on the floor
  left           an intruder left the floor
  end            the run's last tick

Agents never see this file: it is for scoring only (`fleet.evaluate scenarios`).
`read_truth(path)` parses and validates a file back into a `Truth`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from fleet.hazards.fire import GROWTH
from fleet.hazards.manager import Hazards
from shared.facility import Facility

TRUTH_SCHEMA = "safeguard.truth/1"
WARNING_RISE_C = 15.0
"""Kelvin above a pipe's nominal temperature: the paper's tau_warning. A hot spot above it is an
anomaly (detectable); a reset valve below it is back to normal."""
TRACK_PERIOD_S = 1.0
"""Seconds between an intruder's logged positions."""
HAZARD_KINDS = ("fire", "thermal", "intruder")

_OPT_STR = (str, type(None))
EVENT_FIELDS: dict[str, dict[str, Any]] = {
    "run": {"schema": str, "facility": str, "scenario": str, "seed": int, "robots": list, "actuator_faults": dict},
    "injected": {"hazard": str, "id": str, "position": list, "zone": _OPT_STR},
    "detectable": {"hazard": str, "id": str, "position": list},
    "fire_stage": {"id": str, "stage": int},
    "suppressed": {"id": str, "zone": _OPT_STR, "robots_in_zone": list},
    "isolated": {"id": str, "circuit": _OPT_STR},
    "fire_out": {"id": str},
    "valve_reset": {"id": str},
    "valve_normal": {"id": str},
    "zone_entered": {"id": str, "zone": str, "restricted": bool},
    "zone_left": {"id": str, "zone": str, "restricted": bool},
    "intruder_at": {"id": str, "position": list},
    "left": {"id": str},
    "end": {},
}
"""Every event and the fields it must carry (with their JSON types); others may follow."""


class TruthError(ValueError):
    """A truth file that is not a valid log."""


def _xy(x: float, y: float) -> list[float]:
    return [round(float(x), 3), round(float(y), 3)]


@dataclass
class _FireSeen:
    stage: int = 0
    visible: bool = False
    suppressed: bool = False
    isolated: bool = False
    out: bool = False


@dataclass
class _ValveSeen:
    detectable: bool = False
    reset: bool = False
    normal: bool = False


@dataclass
class _IntruderSeen:
    active: bool = False
    gone: bool = False
    zones: frozenset[str] = frozenset()
    detectable: bool = False
    last_track: float = -math.inf


class TruthLog:
    """Writes the ground-truth event log of one run, one JSON object per line."""

    def __init__(self, out: IO[str], facility: Facility, scenario: str, seed: int, robots: Sequence[str],
                 actuator_faults: Mapping[str, Sequence[str]] | None = None) -> None:
        """Start a log on an open text stream and write its header.

        Args:
            out: where the lines go; flushed after each, so a killed run leaves a valid prefix.
            facility: the simulated plant (zones for the zone events).
            scenario: the scenario name.
            seed: the run's seed.
            robots: the robot ids.
            actuator_faults: actuator ids failed for the whole run, by kind
                ("suppression_offline", "valves_unresponsive"); None: none.
        """
        self._out = out
        self._facility = facility
        self._fires: dict[str, _FireSeen] = {}
        self._valves: dict[str, _ValveSeen] = {}
        self._intruders: dict[str, _IntruderSeen] = {}
        self._write(0.0, "run", schema=TRUTH_SCHEMA, facility=facility.name, scenario=scenario, seed=seed,
                    robots=list(robots),
                    actuator_faults={k: sorted(v) for k, v in sorted((actuator_faults or {}).items())})

    @classmethod
    def open(cls, path: Path, facility: Facility, scenario: str, seed: int, robots: Sequence[str],
             actuator_faults: Mapping[str, Sequence[str]] | None = None) -> TruthLog:
        """A log writing to a new file at `path` (its folder must exist); arguments as the constructor's."""
        return cls(path.open("w", encoding="utf-8"), facility, scenario, seed, robots, actuator_faults)

    def _write(self, t: float, event: str, **fields: Any) -> None:
        self._out.write(json.dumps({"t": round(t, 3), "event": event, **fields}) + "\n")
        self._out.flush()

    def observe(self, t: float, hazards: Hazards, robots: Mapping[str, tuple[float, float]]) -> None:
        """Log what changed since the last call; `robots` are the robots' true (x, y) now."""
        self._observe_fires(t, hazards, robots)
        self._observe_valves(t, hazards)
        self._observe_intruders(t, hazards)

    def close(self, t: float) -> None:
        """Write the end line at simulation time t and close the stream."""
        self._write(t, "end")
        self._out.close()

    def _robots_in(self, zone_id: str | None, robots: Mapping[str, tuple[float, float]]) -> list[str]:
        zone = next((z for z in self._facility.zones if z.id == zone_id), None)
        return sorted(r for r, (x, y) in robots.items() if zone is not None and zone.contains(x, y))

    def _observe_fires(self, t: float, hazards: Hazards, robots: Mapping[str, tuple[float, float]]) -> None:
        for fid, fire in hazards.fires.items():
            if not fire.ignited:
                continue
            seen = self._fires.get(fid)
            if seen is None:
                seen = self._fires[fid] = _FireSeen()
                self._write(t, "injected", hazard="fire", id=fid, position=_xy(*fire.position[:2]),
                            zone=fire.zone, equipment=fire.equipment, circuit=fire.circuit)
            if fire.stage and fire.stage != seen.stage:
                self._write(t, "fire_stage", id=fid, stage=fire.stage)
                seen.stage = fire.stage
            if fire.stage >= GROWTH and not seen.visible:
                seen.visible = True
                self._write(t, "detectable", hazard="fire", id=fid, position=_xy(*fire.position[:2]))
            if fire.suppressed_at is not None and not seen.suppressed:
                seen.suppressed = True
                self._write(t, "suppressed", id=fid, zone=fire.zone,
                            robots_in_zone=self._robots_in(fire.zone, robots))
            if fire.isolated_at is not None and not seen.isolated:
                seen.isolated = True
                self._write(t, "isolated", id=fid, circuit=fire.circuit)
            if fire.out and not seen.out:
                seen.out = True
                self._write(t, "fire_out", id=fid)

    def _observe_valves(self, t: float, hazards: Hazards) -> None:
        pipes = hazards.pipes
        for vid, fault in pipes.faults.items():
            if t < fault.start:
                continue
            pipe, valve, _ = pipes.valves[vid]
            seen = self._valves.get(vid)
            if seen is None:
                seen = self._valves[vid] = _ValveSeen()
                zone = self._facility.zone_at(*valve.position)
                self._write(t, "injected", hazard="thermal", id=vid, position=_xy(*valve.position),
                            zone=zone.id if zone else None, pipe=pipe.id, stuck_at=fault.stuck_at,
                            setpoint=valve.setpoint)
            rise = pipes.valve_temperature(vid, t) - pipe.nominal_temp
            if rise > WARNING_RISE_C and not seen.detectable:
                seen.detectable = True
                self._write(t, "detectable", hazard="thermal", id=vid, position=_xy(*valve.position))
            if fault.reset_at is not None and t >= fault.reset_at and not seen.reset:
                seen.reset = True
                self._write(t, "valve_reset", id=vid)
            if seen.reset and not seen.normal and rise <= WARNING_RISE_C:
                seen.normal = True
                self._write(t, "valve_normal", id=vid, rise_c=round(rise, 2))

    def _observe_intruders(self, t: float, hazards: Hazards) -> None:
        restricted = {z.id for z in self._facility.zones if z.access is not None}
        for pid, person in hazards.people.items():
            if person.spec.authorized:
                continue
            seen = self._intruders.setdefault(pid, _IntruderSeen())
            if seen.gone or (not person.active and not seen.active):
                continue
            if not person.active:  # was on the floor, is gone
                seen.gone = True
                for zone in sorted(seen.zones):
                    self._write(t, "zone_left", id=pid, zone=zone, restricted=zone in restricted)
                self._write(t, "left", id=pid)
                continue
            x, y = person.x, person.y
            if not seen.active:
                seen.active = True
                zone = self._facility.zone_at(x, y)
                self._write(t, "injected", hazard="intruder", id=pid, position=_xy(x, y),
                            zone=zone.id if zone else None)
            zones = frozenset(z.id for z in self._facility.zones if z.contains(x, y))
            for zone in sorted(seen.zones - zones):
                self._write(t, "zone_left", id=pid, zone=zone, restricted=zone in restricted)
            for zone in sorted(zones - seen.zones):
                self._write(t, "zone_entered", id=pid, zone=zone, restricted=zone in restricted)
            seen.zones = zones
            if zones & restricted and not seen.detectable:
                seen.detectable = True
                self._write(t, "detectable", hazard="intruder", id=pid, position=_xy(x, y))
            if t - seen.last_track >= TRACK_PERIOD_S - 1e-9:
                seen.last_track = t
                self._write(t, "intruder_at", id=pid, position=_xy(x, y))


# ---------------------------------------------------------------- reading


@dataclass(frozen=True)
class TruthEvent:
    """One line of a truth log: simulation time, event name, the rest of its fields."""

    t: float
    event: str
    fields: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class HazardTruth:
    """One hazard of a run and everything that happened to it, in time order.

    Attributes:
        hazard: "fire", "thermal" or "intruder".
        id: the fire, valve or person id.
        injected: when it appeared, s.
        position: where it appeared, (x, y) m (an intruder moves: see `position_at`).
        zone: the zone it appeared in, None outside every zone.
        events: its events, the injection first.
    """

    hazard: str
    id: str
    injected: float
    position: tuple[float, float]
    zone: str | None
    events: tuple[TruthEvent, ...]

    def first(self, event: str) -> TruthEvent | None:
        """Its first event named `event`, None if it never happened."""
        return next((e for e in self.events if e.event == event), None)

    def time_of(self, event: str) -> float | None:
        """When its first `event` happened, None if never."""
        e = self.first(event)
        return None if e is None else e.t

    @property
    def detectable(self) -> float | None:
        return self.time_of("detectable")

    def position_at(self, t: float) -> tuple[float, float]:
        """Where it was at time t: an intruder's logged track, interpolated; else `position`."""
        track = [(e.t, e.fields["position"]) for e in self.events if e.event in ("intruder_at", "detectable")]
        track.sort(key=lambda p: p[0])
        if not track:
            return self.position
        if t <= track[0][0]:
            return tuple(track[0][1])  # type: ignore[return-value]
        for (t0, p0), (t1, p1) in zip(track, track[1:]):
            if t0 <= t <= t1:
                u = 0.0 if t1 == t0 else (t - t0) / (t1 - t0)
                return (p0[0] + u * (p1[0] - p0[0]), p0[1] + u * (p1[1] - p0[1]))
        return tuple(track[-1][1])  # type: ignore[return-value]


@dataclass(frozen=True)
class Truth:
    """A parsed truth log.

    Attributes:
        header: the run line's fields (facility, scenario, seed, robots, actuator_faults).
        events: every other line, in file order.
        end: simulation time of the end line, None if the run was cut short.
    """

    header: dict[str, Any]
    events: tuple[TruthEvent, ...]
    end: float | None

    def failed(self, actuator_id: str) -> bool:
        """Whether the actuator (a suppression system, a valve) was failed for the whole run."""
        return any(actuator_id in ids for ids in self.header["actuator_faults"].values())

    def hazards(self) -> list[HazardTruth]:
        """Every injected hazard with its events, in injection order."""
        out = []
        for inj in (e for e in self.events if e.event == "injected"):
            hid = inj.fields["id"]
            own = tuple(e for e in self.events if e.fields.get("id") == hid and e.t >= inj.t)
            pos = inj.fields["position"]
            out.append(HazardTruth(inj.fields["hazard"], hid, inj.t, (pos[0], pos[1]), inj.fields["zone"], own))
        return out


def _check_fields(fields: dict[str, Any], event: str, where: str) -> None:
    for name, kind in EVENT_FIELDS[event].items():
        if name not in fields:
            raise TruthError(f"{where}: {event} lacks {name!r}")
        value = fields[name]
        if not isinstance(value, kind) or (kind is not bool and isinstance(value, bool)):
            raise TruthError(f"{where}: {event}.{name} is {value!r}, not {kind}")
    if "position" in EVENT_FIELDS[event]:
        pos = fields["position"]
        if len(pos) != 2 or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in pos):
            raise TruthError(f"{where}: {event}.position must be [x, y], got {pos!r}")
    if event == "injected" and fields["hazard"] not in HAZARD_KINDS:
        raise TruthError(f"{where}: injected hazard {fields['hazard']!r} not one of {HAZARD_KINDS}")


def parse_truth(text: str, source: str = "truth") -> Truth:
    """Parse a truth log's text; TruthError names the first bad line."""
    header: dict[str, Any] | None = None
    events: list[TruthEvent] = []
    end: float | None = None
    last_t = 0.0
    for n, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        where = f"{source}:{n}"
        try:
            obj = json.loads(line)
        except json.JSONDecodeError as exc:
            raise TruthError(f"{where}: not JSON ({exc.msg})") from None
        if not isinstance(obj, dict):
            raise TruthError(f"{where}: expected a JSON object")
        t, event = obj.pop("t", None), obj.pop("event", None)
        if not isinstance(t, (int, float)) or isinstance(t, bool) or not math.isfinite(t) or t < last_t:
            raise TruthError(f"{where}: t must be a finite time, not before the previous line's; got {t!r}")
        if event not in EVENT_FIELDS:
            raise TruthError(f"{where}: unknown event {event!r}")
        _check_fields(obj, event, where)
        if (event == "run") != (header is None):
            raise TruthError(f"{where}: the run header must come first, and once")
        if end is not None:
            raise TruthError(f"{where}: a line after the end line")
        last_t = float(t)
        if event == "run":
            if obj["schema"] != TRUTH_SCHEMA:
                raise TruthError(f"{where}: schema {obj['schema']!r}, expected {TRUTH_SCHEMA!r}")
            if not all(isinstance(v, list) and all(isinstance(i, str) for i in v)
                       for v in obj["actuator_faults"].values()):
                raise TruthError(f"{where}: actuator_faults must map kinds to lists of ids")
            header = obj
        elif event == "end":
            end = float(t)
        else:
            events.append(TruthEvent(float(t), event, obj))
    if header is None:
        raise TruthError(f"{source}: empty, no run header")
    return Truth(header, tuple(events), end)


def read_truth(path: Path) -> Truth:
    """Read and validate a truth log (TruthError if malformed, OSError if unreadable)."""
    return parse_truth(path.read_text(encoding="utf-8"), str(path))
