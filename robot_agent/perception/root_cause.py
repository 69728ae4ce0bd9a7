"""Root cause of a pipe hot spot: the facility equipment nearest the thermal profile's peak.

The paper (Scenario 2, Root Cause Identification): "a localized temperature peak at a control
valve position indicates stuck/throttled valve condition". Candidates are every pipe's valves
(at the pipe's height) and the equipment of the kinds asked for (pumps by default); distance
is horizontal (a pump stands on the floor under the pipe rack it feeds), and a valve on the
profile's own pipe wins a tie.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from shared.facility import Facility

ROOT_CAUSE_RADIUS_M = 1.0
EQUIPMENT_KINDS = ("pump",)


@dataclass(frozen=True)
class RootCause:
    equipment_id: str
    kind: str
    """"valve", or the facility equipment's kind ("pump")."""
    distance: float
    """Horizontal distance from the peak, metres."""
    pipe_id: str | None
    """The pipe a valve sits on; None for other equipment."""


def candidates(facility: Facility, kinds: tuple[str, ...] = EQUIPMENT_KINDS
               ) -> list[tuple[str, str, tuple[float, float], str | None]]:
    """(id, kind, xy, pipe_id) of every valve and every equipment of `kinds`."""
    out: list[tuple[str, str, tuple[float, float], str | None]] = []
    for p in facility.pipes:
        out += [(v.id, "valve", v.position, p.id) for v in p.valves]
    out += [(e.id, e.kind, e.center, None) for e in facility.equipment if e.kind in kinds]
    return out


def root_cause(facility: Facility, peak_position: tuple[float, ...] | None, pipe_id: str | None = None,
               radius: float = ROOT_CAUSE_RADIUS_M, kinds: tuple[str, ...] = EQUIPMENT_KINDS
               ) -> RootCause | None:
    """The valve or pump nearest the peak within `radius` metres, None if there is none.

    Args:
        peak_position: (x, y[, z]) of the profile's peak in the facility frame.
        pipe_id: the profiled pipe; its own valves are preferred at equal distance (within 5 cm).
    """
    if peak_position is None:
        return None
    px, py = float(peak_position[0]), float(peak_position[1])
    best: tuple[float, int, RootCause] | None = None
    for cid, kind, (x, y), on_pipe in candidates(facility, kinds):
        d = math.hypot(x - px, y - py)
        if d > radius:
            continue
        key = (round(d / 0.05), 0 if (pipe_id is not None and on_pipe == pipe_id) else 1)
        if best is None or key < best[:2]:
            best = (*key, RootCause(cid, kind, d, on_pipe))
    return None if best is None else best[2]
