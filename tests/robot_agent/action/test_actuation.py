"""BmsClient against a real fleet.sim BMS process, and against BMS stand-ins that misbehave."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import zenoh

from robot_agent.action.actuation import BmsClient
from shared.codec import decode, encode
from shared.facility import load_facility
from shared.keys import Keys
from shared.messages import BmsReply, BmsRequest, BmsState
from shared.signing import verify, write_keys
from shared.transport import TransportConfig, open_session
from tests.support.procs import endpoint, free_port, process, wait_port

KEY = bytes(range(32))
TIMEOUT = 60.0
"""Generous wall-clock bound on any single wait; never asserted as a duration."""


def _wait(condition: Callable[[], bool], what: str) -> None:
    deadline = time.monotonic() + TIMEOUT
    while not condition():
        assert time.monotonic() < deadline, what
        time.sleep(0.05)


@pytest.fixture(scope="module")
def plant(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[zenoh.Session, Path]]:
    """fleet.sim in real time with its BMS trusting g1_0; a session connected to it, and the audit log."""
    tmp = tmp_path_factory.mktemp("bms")
    write_keys(tmp / "keys.yaml", {"g1_0": KEY})
    port = free_port()
    args = ("-m", "fleet.sim", "--robots", "1", "--no-cameras", "--mode", "peer", "--listen", endpoint(port),
            "--bms-keys", str(tmp / "keys.yaml"), "--bms-audit", str(tmp / "audit.jsonl"),
            "--actuator-fault", "co2_electrical", "--actuator-fault", "valve_chem_01")
    with process(*args) as sim:
        wait_port(port, timeout=TIMEOUT)
        with open_session(TransportConfig(mode="peer", connect=(endpoint(port),))) as session:
            yield session, tmp / "audit.jsonl"
        assert sim.poll() is None, sim.stdout.read()  # it ran through every request


def _client(session: zenoh.Session, state_dir: Path, key: bytes = KEY, **kwargs: object) -> BmsClient:
    return BmsClient(session, Keys(), "g1_0", key, time.time, timeout_s=5.0, state_dir=state_dir, **kwargs)


@pytest.mark.slow
def test_signed_requests_act_on_the_simulated_plant(plant: tuple[zenoh.Session, Path], tmp_path: Path) -> None:
    session, audit = plant
    client = _client(session, tmp_path)
    try:
        _wait(lambda: client.state() is not None, "no BmsState on bms/state")
        assert client.state().stamp > 1e9  # real time: Unix time
        status = client.request("status")
        assert status.ok and status.request_id == "g1_0-1"
        reply = client.request("valve_setpoint", "valve_steam_01", 0.3)
        assert reply.ok and reply.request_id == "g1_0-2"
        steam = next(v for v in reply.state.valves if v.valve_id == "valve_steam_01")
        assert (steam.setpoint, steam.opening) == (0.3, 0.3)
        isolated = client.request("isolate_power", "circuit_conveyor")
        assert not next(c for c in isolated.state.circuits if c.circuit_id == "circuit_conveyor").energized
        assert client.request("restore_power", "circuit_conveyor").ok
        offline = client.request("suppress", "co2_electrical")
        assert not offline.ok and offline.error == "suppression system co2_electrical offline"
        stuck = client.request("valve_reset", "valve_chem_01")
        assert not stuck.ok and stuck.error == "valve valve_chem_01 not responding"
        assert client.state() is not None and client.state().stamp >= offline.stamp - 1.0
        _wait(lambda: len(audit.read_text().splitlines()) >= 6, "the audit log lacks the requests")
    finally:
        client.close()


@pytest.mark.slow
def test_the_bms_refuses_a_robot_with_the_wrong_key(plant: tuple[zenoh.Session, Path], tmp_path: Path) -> None:
    client = _client(plant[0], tmp_path, key=bytes(32))
    try:
        reply = client.request("valve_reset", "valve_oil_01")
        assert not reply.ok and reply.error == "bad signature for sender g1_0"
    finally:
        client.close()


def test_request_ids_survive_a_restart(tmp_path: Path) -> None:
    with open_session(TransportConfig()) as session:
        first = BmsClient(session, Keys("ids_test"), "g1_3", KEY, lambda: 1.0, timeout_s=0.2, state_dir=tmp_path)
        ids = [first.request("status").request_id for _ in range(3)]
        first.close()
        again = BmsClient(session, Keys("ids_test"), "g1_3", KEY, lambda: 1.0, timeout_s=0.2, state_dir=tmp_path)
        later = again.request("status").request_id
        again.close()
    assert ids == ["g1_3-1", "g1_3-2", "g1_3-3"] and later == "g1_3-4"
    (tmp_path / "bms_seq").write_text("garbage")
    with open_session(TransportConfig()) as session:
        third = BmsClient(session, Keys("ids_test"), "g1_3", KEY, lambda: 1.0, timeout_s=0.2, state_dir=tmp_path)
        jumped = int(third.request("status").request_id.rsplit("-", 1)[1])
        third.close()
    assert jumped > 1_000_000_000  # past any count, rather than back to 1


class StandIn:
    """A queryable on bms/request that answers with `respond(query_number, request)`."""

    def __init__(self, session: zenoh.Session, keys: Keys,
                 respond: Callable[[int, BmsRequest, zenoh.Query], None]) -> None:
        self.requests: list[BmsRequest] = []

        def on_query(query: zenoh.Query) -> None:
            request = decode(query.payload.to_bytes(), BmsRequest)
            self.requests.append(request)
            respond(len(self.requests), request, query)

        self._queryable = session.declare_queryable(keys.bms_request, on_query)

    def close(self) -> None:
        self._queryable.undeclare()


def _with_stand_in(respond: Callable[[int, BmsRequest, zenoh.Query], None], tmp_path: Path,
                   action: str = "valve_reset") -> tuple[BmsReply, list[BmsRequest]]:
    keys = Keys("standin")
    with open_session(TransportConfig()) as session:
        stand_in = StandIn(session, keys, respond)
        client = BmsClient(session, keys, "g1_0", KEY, lambda: 42.0, timeout_s=2.0, state_dir=tmp_path)
        try:
            return client.request(action, "valve_oil_01"), stand_in.requests
        finally:
            client.close()
            stand_in.close()


def test_a_lost_reply_is_asked_again_with_the_same_request(tmp_path: Path) -> None:
    def second_time_lucky(n: int, request: BmsRequest, query: zenoh.Query) -> None:
        if n == 2:  # the first query goes unanswered
            query.reply(query.key_expr, encode(BmsReply(request_id=request.request_id, ok=True, stamp=42.0)))

    reply, requests = _with_stand_in(second_time_lucky, tmp_path)
    assert reply.ok and reply.request_id == "g1_0-1"
    assert len(requests) == 2 and requests[0] == requests[1]
    assert verify(requests[0], KEY) and requests[0].stamp == 42.0


@pytest.mark.parametrize(("respond", "error"), [
    (lambda n, r, q: None, "no reply from the BMS within 2 s"),
    (lambda n, r, q: q.reply(q.key_expr, b"\xc1 garbage"), "malformed reply from the BMS: "),
    (lambda n, r, q: q.reply(q.key_expr, encode(BmsReply(request_id="g1_0-99", ok=True))),
     "the BMS answered g1_0-99 instead of g1_0-1"),
    (lambda n, r, q: q.reply_err(b"out of order"), "the BMS failed: out of order"),
])
def test_a_bad_or_missing_reply_comes_back_as_a_readable_error(respond: Callable, error: str,
                                                               tmp_path: Path) -> None:
    reply, requests = _with_stand_in(respond, tmp_path)
    assert not reply.ok and reply.error.startswith(error) and reply.request_id == "g1_0-1"
    assert len(requests) == (2 if error.startswith("no reply") else 1)  # only silence is asked again


def test_in_lockstep_only_states_from_before_the_tick_count(tmp_path: Path) -> None:
    keys = Keys("lockstep")
    now = [2.0]
    with open_session(TransportConfig()) as session:
        stand_in = StandIn(session, keys, lambda n, r, q: q.reply(q.key_expr, encode(BmsReply(
            request_id=r.request_id, ok=True, stamp=now[0], state=BmsState(stamp=now[0])))))
        lockstep = BmsClient(session, keys, "g1_0", KEY, lambda: now[0], state_dir=tmp_path, lockstep=True)
        free = BmsClient(session, keys, "g1_1", KEY, lambda: now[0], state_dir=tmp_path)
        try:
            assert lockstep.state() is None
            for stamp in (1.0, 2.0):  # the simulator's state of this very tick is the last
                session.put(keys.bms_state, encode(BmsState(stamp=stamp)))
            _wait(lambda: free.state() is not None and free.state().stamp == 2.0, "no BmsState heard")
            assert lockstep.state().stamp == 1.0
            assert lockstep.request("status").ok and lockstep.state().stamp == 2.0  # its own reply counts
            now[0] = 2.05
            session.put(keys.bms_state, b"not a state")  # dropped, counted
            _wait(lambda: free.drops.count == 1, "the bad state was not dropped")
            assert lockstep.state().stamp == 2.0
        finally:
            lockstep.close()
            free.close()
            stand_in.close()


def test_bad_arguments_are_refused_before_sending(tmp_path: Path) -> None:
    with open_session(TransportConfig()) as session:
        client = BmsClient(session, Keys("args"), "g1_0", KEY, lambda: 1.0, state_dir=tmp_path)
        try:
            fly = client.request("fly", "valve_oil_01")
            wide = client.request("valve_setpoint", "valve_oil_01", 1.5)
            odd = client.request("valve_reset", "valve/oil")
        finally:
            client.close()
    assert not fly.ok and fly.error.startswith("request not sent: action 'fly' not one of")
    assert wide.error == "request not sent: value 1.5 outside 0..1"
    assert odd.error.startswith("request not sent: target")
    with pytest.raises(ValueError, match="timeout_s"):
        BmsClient(None, Keys(), "g1_0", KEY, lambda: 0.0, timeout_s=0.0)  # type: ignore[arg-type]


def test_the_agent_builds_its_client_from_its_own_key(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from robot_agent.agent import Agent, parse_args

    write_keys(tmp_path / "mine.yaml", {"g1_0": KEY})
    config, _ = parse_args(["--id", "g1_0", "--no-perception", "--state-dir", str(tmp_path / "g1_0"),
                            "--bms-keys", str(tmp_path / "mine.yaml")])
    assert config.bms_keys == str(tmp_path / "mine.yaml")
    with pytest.raises(SystemExit):
        parse_args(["--id", "g1_1", "--bms-keys", str(tmp_path / "mine.yaml")])
    assert "no key for 'g1_1'" in capsys.readouterr().err
    with open_session(TransportConfig()) as session:
        agent = Agent(config, load_facility(config.facility), session)
        try:
            assert agent.bms is not None and agent.bms.sender == "g1_0"
            agent.now = 12.5
            reply = agent.bms.request("status")  # nobody answers in this lone session
            assert reply.request_id == "g1_0-1" and reply.stamp == 12.5 and not reply.ok
            assert (tmp_path / "g1_0" / "bms_seq").read_text() == "2\n"
        finally:
            agent.close()
