"""The paper's intruder rule: may this person be here now?

The paper writes alert = in_restricted_zone ∧ time_not_allowed ∧ not_authorized. Read
literally, the conjunction lets anybody into a restricted zone during its hours and any
authorised worker into it at 3 a.m., so we read the last two terms as one ("not allowed"):

    alert = ruled(zone) ∧ ¬(known ∧ authorized ∧ role ∈ rule.roles ∧ hour ∈ rule.hours)

- ruled(zone): the point lies in a zone with an `AccessRule` (the facility's restricted
  zones), at least `EDGE_M` from its doorways. Outside every zone, or in a zone without a rule,
  nobody alerts.
- known: the personnel database matched the person (cosine >= threshold). An unknown person
  is never allowed in a ruled zone, whatever the hour.
- authorized: the enrolled person's flag (a revoked badge or a visitor is enrolled but not
  authorised).
- hour ∈ [start, end): hours of day 0..24; start > end wraps midnight ([22, 6] is 22:00 to
  06:00), start == end is never, [0, 24] always.

The first failing condition, in that order, is the decision's reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from robot_agent.memory.personnel import Match
from shared.facility import AccessRule, Facility


EDGE_M = 0.5
"""How far from a ruled zone's doorways a person inside it must stand to be in it (`check_access`'s margin)."""


@dataclass(frozen=True)
class AccessDecision:
    alert: bool
    zone: str | None
    """The zone the person is in (None outside every zone)."""
    reason: str


def within_hours(hour: float, hours: tuple[float, float]) -> bool:
    """hour of day in [start, end), wrapping midnight when start > end."""
    start, end = hours
    h = hour % 24.0
    if start <= end:
        return start <= h < end
    return h >= start or h < end


def check_access(facility: Facility, xy: tuple[float, float], hour: float,
                 who: Match | str | None, margin_m: float = EDGE_M) -> AccessDecision:
    """Decide whether a person at world `xy` (metres) at `hour` (0..24) raises an intruder alert.

    `who` is the personnel database's Match, or a role (a known, authorised person with that
    role: scenario ground truth), or None (nobody recognised). A person inside a ruled zone but
    less than `margin_m` from a doorway (a stretch of its outline no wall lines) is at its edge,
    not in it: a position measured to a few decimetres puts a worker walking past a restricted
    room's door inside the room. Along a wall no such doubt arises (perception moves a person
    placed behind a wall in front of it), so an intruder hugging a wall is in the room."""
    if not math.isfinite(hour):
        raise ValueError(f"hour {hour} is not finite")
    zone = facility.zone_at(float(xy[0]), float(xy[1]))
    if zone is None or zone.access is None:
        return AccessDecision(False, zone.id if zone else None, "open area" if zone is None else "open zone")
    if facility.doorway_distance(zone, float(xy[0]), float(xy[1])) < margin_m:
        return AccessDecision(False, zone.id, "at the zone's edge")
    rule: AccessRule = zone.access
    if isinstance(who, str):
        who = Match(person_id=who, similarity=1.0, role=who, authorized=True)
    if who is None or who.person_id is None:
        return AccessDecision(True, zone.id, "unknown person in a restricted zone")
    if not who.authorized:
        return AccessDecision(True, zone.id, f"{who.person_id} is not authorised")
    if who.role not in rule.roles:
        return AccessDecision(True, zone.id, f"role {who.role} not allowed in {zone.id}")
    if not within_hours(hour, rule.hours):
        return AccessDecision(True, zone.id, f"{who.role} allowed in {zone.id} only during "
                                             f"[{rule.hours[0]:g}, {rule.hours[1]:g}) h")
    return AccessDecision(False, zone.id, f"{who.role} allowed")
