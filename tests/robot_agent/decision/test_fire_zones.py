"""FireZones: a fire alert claims its zone for its robot; the others keep out until its response ends."""

from __future__ import annotations

from robot_agent.decision.fire_zones import KEEP_OUT_S, FireZones
from shared.facility import load_facility
from shared.messages import Alert, TraceStep

FACILITY = load_facility("default")
FLOOR = (27.0, 12.5)  # production_floor, flooded by sprinklers_production
DOCK = (50.0, 20.0)  # dock_bay: no suppression system there


def _alert(robot: str, n: int, stamp: float, xy: tuple[float, float] = FLOOR, hazard: str = "fire") -> Alert:
    return Alert(alert_id=f"{robot}-{n}", robot_id=robot, stamp=stamp, hazard=hazard, position=(*xy, 0.5))


def _done(robot: str, response: str, stamp: float, outcome: str = "resolved") -> TraceStep:
    return TraceStep(robot_id=robot, response_id=response, step=9, stamp=stamp, reasoner="planner",
                     observation=outcome, done=True)


def _zones(robot: str = "g1_0", lockstep: bool = True) -> FireZones:
    return FireZones(FACILITY, robot, lockstep=lockstep)


def test_the_earliest_claim_owns_the_zone_and_closes_it_to_the_others() -> None:
    me, other = _zones("g1_0"), _zones("g1_1")
    for z in (me, other):
        z.hear(_alert("g1_1", 1, 10.0))
        z.hear(_alert("g1_0", 1, 12.0))
        z.take_in(12.05)
    assert me.owner("production_floor").robot_id == "g1_1"
    assert [z.id for z in me.closed()] == ["production_floor"]
    assert other.closed() == []  # its own claim: it responds there


def test_same_tick_claims_go_to_the_lower_robot_id() -> None:
    z = _zones("g1_2")
    z.hear(_alert("g1_2", 1, 5.0))
    z.hear(_alert("g1_1", 1, 5.0))
    z.take_in(5.05)
    assert z.owner("production_floor").alert_id == "g1_1-1"


def test_lockstep_takes_in_only_what_was_stamped_before_the_tick() -> None:
    z = _zones()
    z.hear(_alert("g1_1", 1, 5.0))
    z.take_in(5.0)  # stamped at this very tick: a race under --sync, so it waits
    assert z.closed() == []
    z.take_in(5.05)
    assert [c.id for c in z.closed()] == ["production_floor"]
    realtime = _zones(lockstep=False)
    realtime.hear(_alert("g1_1", 1, 5.0))
    realtime.take_in(5.0)
    assert [c.id for c in realtime.closed()] == ["production_floor"]


def test_the_response_ending_reopens_the_zone_and_passes_it_on() -> None:
    z = _zones("g1_2")
    z.hear(_alert("g1_0", 1, 1.0))
    z.hear(_alert("g1_0", 2, 3.0))  # a stage update of the same fire: ended with its response
    z.hear(_alert("g1_1", 1, 2.0))
    z.take_in(4.0)
    assert z.owner("production_floor").robot_id == "g1_0"
    z.hear(_done("g1_0", "g1_0-1", 30.0, "false_alarm"))
    z.take_in(31.0)
    assert z.owner("production_floor").robot_id == "g1_1"  # the next in line
    assert not z.resolved_since("production_floor", 0.0)
    z.hear(_done("g1_1", "g1_1-1", 60.0))
    z.take_in(61.0)
    assert z.owner("production_floor") is None and z.closed() == []
    assert z.resolved_since("production_floor", 2.0) and not z.resolved_since("production_floor", 61.0)


def test_a_claim_lapses_after_keep_out_s_and_other_alerts_claim_nothing() -> None:
    z = _zones()
    z.hear(_alert("g1_1", 1, 10.0))
    z.hear(_alert("g1_1", 2, 10.0, xy=DOCK))  # no suppression over the dock bay: nothing floods it
    z.hear(_alert("g1_2", 1, 10.0, hazard="intruder"))
    z.hear(_done("g1_1", "g1_1-7", 11.0))  # a response this robot never heard the alert of
    z.take_in(10.0 + KEEP_OUT_S)
    assert [c.id for c in z.closed()] == ["production_floor"]
    z.take_in(10.1 + KEEP_OUT_S)
    assert z.closed() == []


def test_a_resent_alert_is_one_claim() -> None:
    z = _zones()
    a = _alert("g1_1", 1, 10.0)
    z.hear(a)
    z.hear(a)
    z.take_in(11.0)
    z.hear(_done("g1_1", "g1_1-1", 12.0))
    z.hear(a)  # re-sent until receipted: it claims nothing after its response ended
    z.take_in(13.0)
    assert z.closed() == []
