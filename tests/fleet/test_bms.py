"""The plant's BMS: real hazards acted on through signed requests, and fleet.sim serving it on Zenoh."""

from __future__ import annotations

import dataclasses
import json
import queue
import re
import threading
from collections.abc import Iterator
from pathlib import Path

import msgpack
import mujoco
import numpy as np
import pytest

from fleet.bms import INVALID_ID, MAX_ERROR, Actuators, AuditLog, Bms
from fleet.hazards import fire as F
from fleet.hazards.manager import Hazards
from fleet.scenarios import ActuatorFaults, make_scenario
from fleet.world import build_world
from shared.codec import decode, encode
from shared.facility import load_facility
from shared.keys import Keys
from shared.messages import BmsReply, BmsRequest, BmsState, ClockTick, TickDone
from shared.signing import sign, write_keys
from shared.transport import DropCounter, TransportConfig, open_session, typed_handler
from tests.support.procs import endpoint, free_port, process, wait_port

REPO = Path(__file__).resolve().parents[2]
KEY = bytes(range(32))
OTHER_KEY = bytes(range(1, 33))
VALVE = "valve_oil_01"
"""A thermal-oil valve, setpoint 0.65, on pipe_thermal_oil."""
TIMEOUT = 60.0
"""Generous wall-clock bound on any single wait; never asserted as a duration."""


class Plant:
    """Real hazards of the default plant behind a BMS, on a clock the test moves."""

    def __init__(self, tmp_path: Path, keys: dict[str, bytes] | None, faults: ActuatorFaults | None = None):
        self.world = build_world(load_facility("default"), ["g1_0"])
        self.data = mujoco.MjData(self.world.model)
        self.hazards = Hazards(self.world)
        self.actuators = Actuators(self.hazards, faults)
        self.audit_path = tmp_path / "audit" / "bms_audit.jsonl"
        self.bms = Bms(self.actuators, lambda: self.hazards.t, threading.RLock(), keys, AuditLog(self.audit_path))
        self._seq = 0
        self.hazards.update(self.data, 0.0)

    def run_to(self, t: float, dt: float = 0.5) -> None:
        for now in np.arange(self.hazards.t + dt, t + 1e-9, dt):
            self.hazards.update(self.data, float(now))

    def request(self, action: str, target: str = "", value: float = 0.0, *, sender: str = "g1_0",
                key: bytes | None = KEY, stamp: float | None = None, request_id: str | None = None) -> bytes:
        """A signed request payload (unsigned with key None), stamped now by default."""
        self._seq += 1
        req = BmsRequest(request_id=request_id or f"{sender}-{self._seq}", sender=sender, action=action,
                         target=target, value=value, stamp=self.hazards.t if stamp is None else stamp)
        return encode(sign(req, key) if key is not None else req)

    def ask(self, *args: object, **kwargs: object) -> BmsReply:
        return self.bms.handle(self.request(*args, **kwargs))  # type: ignore[arg-type]

    def audit(self) -> list[dict]:
        return [json.loads(line) for line in self.audit_path.read_text().splitlines()]


@pytest.fixture
def plant(tmp_path: Path) -> Iterator[Plant]:
    p = Plant(tmp_path, {"g1_0": KEY, "op_ada": OTHER_KEY})
    yield p
    p.bms.close()


def _valve(state: BmsState, valve_id: str = VALVE):
    return next(v for v in state.valves if v.valve_id == valve_id)


# ---------------------------------------------------------------- acting on the plant


def test_a_signed_valve_reset_relaxes_the_hot_spot(plant: Plant) -> None:
    plant.hazards.stick_valve(VALVE, stuck_at=0.15, at=0.0)
    plant.run_to(300.0)
    hot = plant.hazards.pipes.valve_temperature(VALVE, 300.0)
    assert hot > 120.0
    before = plant.ask("status")
    assert before.ok and _valve(before.state).opening == 0.15 and _valve(before.state).setpoint == 0.65
    reply = plant.ask("valve_reset", VALVE)
    assert reply.ok and reply.error == "" and reply.stamp == 300.0
    assert _valve(reply.state).opening == 0.65
    plant.run_to(600.0)
    assert plant.hazards.pipes.valve_temperature(VALVE, 600.0) < 66.0  # five minutes: back to ~65


def test_a_setpoint_moves_a_healthy_valve_and_waits_on_a_stuck_one(plant: Plant) -> None:
    reply = plant.ask("valve_setpoint", "valve_steam_01", 0.3)
    assert reply.ok and _valve(reply.state, "valve_steam_01").opening == 0.3
    plant.hazards.stick_valve(VALVE, stuck_at=0.15, at=0.0)
    plant.run_to(10.0)
    stuck = _valve(plant.ask("valve_setpoint", VALVE, 0.9).state)
    assert (stuck.setpoint, stuck.opening) == (0.9, 0.15)
    assert _valve(plant.ask("valve_reset", VALVE).state).opening == 0.9


def test_suppressing_a_zone_puts_its_fire_out(plant: Plant) -> None:
    fire = plant.hazards.ignite("cnc_01", fire_id="f", incipient_s=5.0)
    plant.run_to(30.0)
    assert fire.stage == F.GROWTH
    reply = plant.ask("suppress", "sprinklers_production")
    assert reply.ok
    system = next(s for s in reply.state.suppression if s.system_id == "sprinklers_production")
    assert system.discharged and system.online and system.zone == "production_floor"
    plant.run_to(120.0)
    assert fire.out


def test_an_offline_system_refuses_and_the_fire_burns_on(tmp_path: Path) -> None:
    plant = Plant(tmp_path, {"g1_0": KEY}, ActuatorFaults(suppression_offline=("sprinklers_production",)))
    fire = plant.hazards.ignite("cnc_01", fire_id="f", incipient_s=5.0)
    plant.run_to(30.0)
    reply = plant.ask("suppress", "sprinklers_production")
    assert not reply.ok and reply.error == "suppression system sprinklers_production offline"
    system = next(s for s in reply.state.suppression if s.system_id == "sprinklers_production")
    assert not system.online and not system.discharged
    plant.run_to(60.0)
    assert fire.suppressed_at is None and fire.stage >= F.GROWTH
    plant.bms.close()


def test_a_zone_given_for_a_system_is_answered_with_its_systems(plant: Plant) -> None:
    reply = plant.ask("suppress", "production_floor")
    assert not reply.ok and "covered by sprinklers_production" in reply.error
    assert "has no suppression system" in plant.ask("suppress", "server_room").error
    assert plant.ask("suppress", "sprinklers_nowhere").error == "unknown suppression system 'sprinklers_nowhere'"


def test_isolating_power_stops_an_electrical_fire_and_restoring_waits_until_it_is_out(plant: Plant) -> None:
    fire = plant.hazards.ignite("cnc_01", fire_id="f", incipient_s=5.0)  # fed by circuit_cnc_a
    plant.run_to(25.0)
    assert plant.ask("isolate_power", "circuit_cnc_a").ok
    q_isolated = fire.hrr
    plant.run_to(60.0)
    assert fire.stage == F.DECAY and fire.hrr < q_isolated
    refused = plant.ask("restore_power", "circuit_cnc_a")
    assert not refused.ok and "feeds a fire still burning (f)" in refused.error
    assert not next(c for c in refused.state.circuits if c.circuit_id == "circuit_cnc_a").energized
    plant.run_to(900.0)
    assert fire.out
    restored = plant.ask("restore_power", "circuit_cnc_a")
    assert restored.ok and next(c for c in restored.state.circuits if c.circuit_id == "circuit_cnc_a").energized


def test_a_fire_on_an_isolated_circuit_never_grows(plant: Plant) -> None:
    assert plant.ask("isolate_power", "circuit_cnc_a").ok
    fire = plant.hazards.ignite("cnc_02", fire_id="late", incipient_s=5.0)
    plant.run_to(60.0)
    assert fire.isolated_at == 0.0 and fire.hrr < fire.incipient_kw


def test_a_valve_not_responding_refuses_and_stays_hot(tmp_path: Path) -> None:
    plant = Plant(tmp_path, {"g1_0": KEY}, ActuatorFaults(valves_unresponsive=(VALVE,)))
    plant.hazards.stick_valve(VALVE, at=0.0)
    plant.run_to(200.0)
    for action in ("valve_reset", "valve_setpoint"):
        reply = plant.ask(action, VALVE, 0.65)
        assert not reply.ok and reply.error == f"valve {VALVE} not responding"
    assert not _valve(reply.state).responding
    plant.run_to(400.0)
    assert plant.hazards.pipes.valve_temperature(VALVE, 400.0) > 120.0
    assert plant.ask("valve_reset", "valve_nine").error == "unknown valve 'valve_nine'"
    plant.bms.close()


def test_every_actuator_is_in_the_state_in_facility_order(plant: Plant) -> None:
    facility = plant.hazards.facility
    state = plant.bms.state()
    assert [v.valve_id for v in state.valves] == [v.id for p in facility.pipes for v in p.valves]
    assert [s.system_id for s in state.suppression] == [s.id for s in facility.suppression]
    assert [c.circuit_id for c in state.circuits] == [c.id for c in facility.circuits]
    assert all(c.energized for c in state.circuits) and all(v.responding for v in state.valves)
    with pytest.raises(ValueError, match="neither"):
        plant.actuators.set_fault("circuit_cnc_a")


# ---------------------------------------------------------------- authentication and the log


def test_status_needs_no_signature_and_actuation_needs_a_key_file(tmp_path: Path) -> None:
    plant = Plant(tmp_path, keys=None)
    plant.hazards.stick_valve(VALVE, at=0.0)
    plant.run_to(10.0)
    status = plant.ask("status", key=None)
    assert status.ok and len(status.state.valves) == 5
    refused = plant.ask("valve_reset", VALVE)
    assert not refused.ok and refused.error == "actuation disabled: the BMS has no key file"
    assert plant.hazards.pipes.stuck(VALVE, 10.0)
    plant.bms.close()


@pytest.mark.parametrize(("kwargs", "error"), [
    ({"key": None}, "bad signature for sender g1_0"),
    ({"key": OTHER_KEY}, "bad signature for sender g1_0"),
    ({"sender": "g1_7"}, "unknown sender g1_7"),
    ({"stamp": 69.0}, "stale request: stamp 69.000 is -31.0 s from the BMS clock 100.000 (at most 30 s)"),
    ({"stamp": 131.0}, "stale request: stamp 131.000 is +31.0 s"),
])
def test_unauthenticated_requests_are_refused_logged_and_change_nothing(plant: Plant, kwargs: dict,
                                                                      error: str) -> None:
    plant.hazards.stick_valve(VALVE, at=0.0)
    plant.run_to(100.0)
    reply = plant.ask("valve_reset", VALVE, **kwargs)
    assert not reply.ok and reply.error.startswith(error)
    assert plant.hazards.pipes.stuck(VALVE, 100.0)
    [entry] = plant.audit()
    assert entry["ok"] is False and entry["error"] == reply.error and entry["action"] == "valve_reset"
    assert entry["authenticated"] is (kwargs.get("stamp") is not None)  # a stale request is signed well


def test_a_repeat_gets_the_first_reply_and_is_not_acted_on_again(plant: Plant) -> None:
    first_payload = plant.request("valve_setpoint", "valve_steam_01", 0.3, request_id="g1_0-1")
    first = plant.bms.handle(first_payload)
    plant.run_to(5.0)
    assert plant.ask("valve_setpoint", "valve_steam_01", 0.8, request_id="g1_0-2").ok
    again = plant.bms.handle(first_payload)  # the robot missed the reply and sends it again
    assert again == first and again.stamp == 0.0
    assert plant.hazards.pipes.setpoints["valve_steam_01"] == 0.8  # not set back to 0.3
    reused = plant.ask("valve_setpoint", "valve_steam_01", 0.1, request_id="g1_0-1")
    assert not reused.ok and reused.error == "request_id g1_0-1 already used for another request"
    assert [(e["request_id"], e["repeat"], e["ok"]) for e in plant.audit()] == [
        ("g1_0-1", False, True), ("g1_0-2", False, True), ("g1_0-1", True, True), ("g1_0-1", False, False)]


def test_a_forged_request_does_not_use_up_the_id_and_old_ids_go_stale(plant: Plant) -> None:
    assert not plant.ask("valve_setpoint", "valve_steam_01", 0.1, key=OTHER_KEY, request_id="g1_0-9").ok
    genuine = plant.request("valve_setpoint", "valve_steam_01", 0.4, request_id="g1_0-9")
    assert plant.bms.handle(genuine).ok
    assert plant.ask("valve_setpoint", "valve_steam_01", 0.4, sender="op_ada", key=OTHER_KEY,
                     request_id="g1_0-9").ok  # ids are per sender
    plant.run_to(31.0)
    late = plant.bms.handle(genuine)
    assert not late.ok and late.error.startswith("stale request")
    assert plant.bms._answered == {}  # forgotten once outside the window


def test_malformed_payloads_get_an_error_reply_and_are_logged(plant: Plant) -> None:
    garbage = plant.bms.handle(b"\xc1 not msgpack")
    assert garbage.request_id == INVALID_ID and not garbage.ok and garbage.error.startswith("malformed request")
    bad_action = msgpack.packb({"v": 1, "t": "BmsRequest", "d": {
        "request_id": "g1_0-4", "sender": "g1_0", "action": "open_sesame"}})
    reply = plant.bms.handle(bad_action)
    assert reply.request_id == "g1_0-4" and "open_sesame" in reply.error
    huge = plant.bms.handle(msgpack.packb({"v": 1, "t": "BmsRequest", "d": {"request_id": "x" * 5000}}))
    assert huge.request_id == INVALID_ID and len(huge.error) <= MAX_ERROR
    assert plant.bms.handle(b"").request_id == INVALID_ID
    entries = plant.audit()
    assert len(entries) == 4 and not any(e["ok"] or e["authenticated"] for e in entries)
    assert all(e["sender"] == "" for e in entries)


def test_the_audit_log_has_exactly_the_documented_fields(plant: Plant) -> None:
    plant.ask("status", key=None)
    plant.ask("valve_reset", VALVE)
    text = (REPO / "docs" / "PROTOCOL.md").read_text(encoding="utf-8")
    section = text.split("### The audit log", 1)[1].split("\n### ", 1)[0]
    documented = re.findall(r"^\| `(\w+)` \|", section, re.M)
    entries = plant.audit()
    assert [set(e) for e in entries] == [set(documented)] * 2
    assert entries[0]["authenticated"] is False and entries[1]["authenticated"] is True


# ---------------------------------------------------------------- scenario faults


def test_the_fault_rate_fails_the_actuators_hazards_call_for_without_moving_the_schedule() -> None:
    facility = load_facility("default")
    for seed in range(4):
        plain = make_scenario("mixed", facility, seed)
        every = make_scenario("mixed", facility, seed, actuator_fault_rate=1.0)
        assert plain.actuator_faults == ActuatorFaults() and every.schedule() == plain.schedule()
        zones = {next(e.zone for e in facility.equipment if e.id == f.place) for f in every.fires}
        assert set(every.actuator_faults.suppression_offline) == {
            s.id for s in facility.suppression if s.zone in zones}
        assert every.actuator_faults.valves_unresponsive == tuple(v.valve_id for v in every.valve_faults)
    drawn = [make_scenario("patrol", facility, s, actuator_fault_rate=0.3).actuator_faults for s in range(20)]
    assert drawn == [make_scenario("patrol", facility, s, actuator_fault_rate=0.3).actuator_faults
                     for s in range(20)]
    assert ActuatorFaults() in drawn and any(d != ActuatorFaults() for d in drawn)
    with pytest.raises(ValueError, match="outside 0..1"):
        make_scenario("fire", facility, 0, actuator_fault_rate=1.5)


# ---------------------------------------------------------------- fleet.sim on the wire


@pytest.mark.slow
def test_fleet_sim_answers_within_the_tick_and_keeps_running(tmp_path: Path) -> None:
    keys, port, drops = Keys(), free_port(), DropCounter()
    write_keys(tmp_path / "keys.yaml", {"tester": KEY})
    audit = tmp_path / "bms_audit.jsonl"
    args = ("-m", "fleet.sim", "--sync", "--robots", "1", "--sync-participants", "1", "--duration", "2",
            "--no-cameras", "--seed", "3", "--mode", "peer", "--listen", endpoint(port),
            "--bms-keys", str(tmp_path / "keys.yaml"), "--bms-audit", str(audit),
            "--actuator-fault", "foam_chemical")
    replies: dict[int, BmsReply] = {}
    with process(*args) as sim:
        wait_port(port, timeout=TIMEOUT)
        with open_session(TransportConfig(mode="peer", connect=(endpoint(port),))) as s:
            ticks: queue.Queue[ClockTick] = queue.Queue()
            states: queue.Queue[BmsState] = queue.Queue()
            subs = [s.declare_subscriber(keys.clock, typed_handler(ClockTick, lambda _k, m: ticks.put(m), drops)),
                    s.declare_subscriber(keys.bms_state, typed_handler(BmsState, lambda _k, m: states.put(m), drops)),
                    *(s.declare_subscriber(keys.sensor("g1_0", kind), lambda _sample: None)
                      for kind in ("odom", "rgbd"))]  # the simulator waits for these before tick 0
            token = s.liveliness().declare_token(keys.sync_participant("tester"))

            def ask(payload: bytes) -> BmsReply:
                got = [r.ok for r in s.get(keys.bms_request, payload=payload, timeout=TIMEOUT) if r.ok]
                assert len(got) == 1
                return decode(got[0].payload.to_bytes(), BmsReply)

            last = -1
            while last < 39:
                tick = ticks.get(timeout=TIMEOUT)
                if tick.tick <= last:
                    continue
                last = tick.tick
                # The simulator waits for this tick's TickDone while we wait for its replies.
                request = BmsRequest(request_id=f"tester-{tick.tick}", sender="tester", action="valve_setpoint",
                                     target="valve_steam_01", value=0.25, stamp=tick.stamp)
                if tick.tick == 5:
                    replies[5] = ask(b"\x93 garbage")
                elif tick.tick == 6:
                    replies[6] = ask(encode(sign(request, KEY)))
                elif tick.tick == 7:
                    replies[7] = ask(encode(dataclasses.replace(sign(request, KEY), value=0.9)))  # tampered
                elif tick.tick == 8:
                    replies[8] = ask(encode(sign(dataclasses.replace(request, action="suppress",
                                                                     target="foam_chemical"), KEY)))
                s.put(keys.tick_done("tester"), encode(TickDone(participant="tester", tick=tick.tick)))
            assert sim.wait(timeout=TIMEOUT) == 0, sim.stdout.read()
            published = []
            while not states.empty():
                published.append(states.get_nowait())
            for sub in subs:
                sub.undeclare()
            token.undeclare()

    assert replies[5].request_id == INVALID_ID and replies[5].error.startswith("malformed request")
    assert replies[6].ok and replies[6].stamp == pytest.approx(0.3)  # tick 6's time: no tick waited
    assert _valve(replies[6].state, "valve_steam_01").opening == 0.25
    assert replies[7].error == "bad signature for sender tester"
    assert replies[8].error == "suppression system foam_chemical offline"
    assert [round(st.stamp, 3) for st in published] == [0.0, 1.0, 2.0]
    assert _valve(published[1], "valve_steam_01").setpoint == 0.25
    lines = [json.loads(line) for line in audit.read_text().splitlines()]
    assert [(e["request_id"], e["ok"]) for e in lines] == [
        (INVALID_ID, False), ("tester-6", True), ("tester-7", False), ("tester-8", False)]
    assert drops.count == 0
