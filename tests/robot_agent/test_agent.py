"""The agent: its reasoner flags, the zones it keeps out of, whom it listens to, its checkpoint visits."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from robot_agent.agent import LOOK_TIMEOUT_S, PEER_RADIUS_M, REVISIT_S, Agent, _is_peer, parse_args
from robot_agent.perception.detection import Detection
from robot_agent.perception.pipeline import Sighting
from shared.facility import load_facility
from shared.keys import Keys
from shared.messages import Alert, ClockTick, Odometry, PatrolTask, Pose2D, RobotPose, TraceStep, Twist2D
from shared.transport import TransportConfig, open_session, put, wait_matched
from tests.support.procs import endpoint, free_port

KEYS = Keys()


def _error(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    with pytest.raises(SystemExit):
        parse_args(["--id", "g1_0", *argv])
    return capsys.readouterr().err


@contextmanager
def _agent(tmp_path: Path, *argv: str) -> Iterator[Agent]:
    """Agent g1_0 without perception on a session of its own, on the default plant; closed after."""
    config, _ = parse_args(["--id", "g1_0", "--no-perception", "--state-dir", str(tmp_path), *argv])
    with open_session(TransportConfig()) as session:
        agent = Agent(config, load_facility(config.facility), session)
        try:
            yield agent
        finally:
            agent.close()


def test_the_llm_reasoner_needs_a_valid_endpoint(capsys: pytest.CaptureFixture[str],
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("SAFEGUARD_LLM_URL", raising=False)
    monkeypatch.delenv("SAFEGUARD_LLM_MODEL", raising=False)
    assert "--reasoner llm needs --llm-url and --llm-model" in _error(capsys, "--reasoner", "llm")
    assert "must be an http(s) URL" in _error(capsys, "--reasoner", "llm", "--llm-url", "ftp://x", "--llm-model", "m")
    assert "timeout" in _error(capsys, "--reasoner", "llm", "--llm-url", "http://127.0.0.1:1/v1", "--llm-model", "m",
                               "--llm-timeout", "0")
    assert "not an environment variable name" in _error(capsys, "--llm-api-key-env", "MY KEY")
    assert "invalid choice" in _error(capsys, "--reasoner", "oracle")


def test_llm_settings_come_from_flags_or_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SAFEGUARD_LLM_URL", "http://127.0.0.1:11434/v1")
    monkeypatch.setenv("SAFEGUARD_LLM_MODEL", "qwen2.5:7b-instruct")
    monkeypatch.setenv("TEST_LLM_KEY", "sk-test")
    config, _ = parse_args(["--id", "g1_0", "--reasoner", "llm", "--llm-api-key-env", "TEST_LLM_KEY",
                            "--llm-timeout", "3", "--seed", "7"])
    llm = config.llm()
    assert (llm.url, llm.model, llm.api_key, llm.timeout_s, llm.seed) == (
        "http://127.0.0.1:11434/v1", "qwen2.5:7b-instruct", "sk-test", 3.0, 7)
    monkeypatch.delenv("SAFEGUARD_LLM_URL")
    planner, _ = parse_args(["--id", "g1_0"])
    assert planner.reasoner == "planner" and planner.llm() is None


def test_the_agent_builds_the_reasoner_it_was_given(tmp_path: Path) -> None:
    for argv, name, calls in ((["--reasoner", "rule"], "rule", 8),
                              (["--reasoner", "llm", "--llm-url", "http://127.0.0.1:9/v1", "--llm-model", "m"], "llm", 1)):
        with _agent(tmp_path, *argv) as agent:
            assert agent.responder.reasoner.name == name
            assert agent.responder.budget.calls_per_tick == calls  # a model call may block: one per tick
            assert agent.bms is None and not agent.responder.context.bms.request("status").ok  # no key: NoBms


def _tick(agent: Agent, t: float, xy: tuple[float, float], n: int, yaw: float = 0.0) -> None:
    """One agent step at fleet time t with the robot standing at xy (no simulator: the odometry is ours)."""
    agent._inbox.put("odom", Odometry(robot_id="g1_0", stamp=t, pose=Pose2D(x=xy[0], y=xy[1], yaw=yaw),
                                      twist=Twist2D()))
    agent.step(ClockTick(tick=n, stamp=t))


def test_a_zone_another_robot_claimed_for_a_fire_is_left_and_kept_off_the_map(tmp_path: Path) -> None:
    facility = load_facility("default")
    floor = next(z for z in facility.zones if z.id == "production_floor")
    with _agent(tmp_path, "--sync") as agent:
        agent.fire_zones.hear(Alert(alert_id="g1_1-1", robot_id="g1_1", stamp=1.0, hazard="fire",
                                    position=(27.0, 12.5, 0.5)))
        _tick(agent, 1.0, (20.0, 20.0), 20)  # stamped at this very tick: not taken in yet
        assert agent._exit is None
        _tick(agent, 1.05, (20.0, 20.0), 21)
        exit_goal = agent._exit.goal
        assert not floor.contains(*exit_goal) and agent.locomotion.last.vx > 0  # on its way out
        assert exit_goal[1] >= 25.0 + 1.0 - 0.1  # the nearest way out: into the pipe rack aisle, 1 m clear
        _tick(agent, 1.1, (20.0, 28.5), 22)  # outside: the floor is off the planners' map
        grid = agent.layer.static
        assert agent._exit is None and agent.layer.inflated[grid.world_to_cell(20.0, 20.0)]
        agent.fire_zones.hear(TraceStep(robot_id="g1_1", response_id="g1_1-1", step=9, stamp=30.0,
                                        reasoner="planner", observation="resolved", done=True))
        _tick(agent, 30.05, (20.0, 28.5), 601)
        assert not agent.layer.inflated[grid.world_to_cell(20.0, 20.0)]  # its response ended: reopened


def test_the_agent_hears_the_other_robots_poses_and_not_their_states(tmp_path: Path) -> None:
    port = free_port()
    config, _ = parse_args(["--id", "g1_0", "--no-perception", "--state-dir", str(tmp_path)])
    with open_session(TransportConfig(listen=(endpoint(port),))) as session, \
            open_session(TransportConfig(connect=(endpoint(port),))) as other:
        agent = Agent(config, load_facility(config.facility), session)
        try:
            pose_pub = other.declare_publisher(KEYS.pose("g1_1"))
            state_pub = other.declare_publisher(KEYS.state("g1_1"))
            assert wait_matched([pose_pub], timeout=30)
            # 20 robots' states at 10 Hz each were every agent's to decode; none reaches it now.
            assert not state_pub.matching_status.matching
            put(other, KEYS.pose("g1_1"), RobotPose(robot_id="g1_1", stamp=5.0, pose=Pose2D(x=7.0, y=8.0)))
            put(other, KEYS.pose("g1_1"), RobotPose(robot_id="g1_2", stamp=5.0, pose=Pose2D(x=1.0, y=1.0)))  # wrong key
            deadline = time.monotonic() + 30
            while not agent._inbox.fleet(10.0, "g1_0") and time.monotonic() < deadline:
                time.sleep(0.05)
            assert agent._inbox.fleet(10.0, "g1_0") == {"g1_1": (7.0, 8.0)}
        finally:
            agent.close()


def test_a_loop_of_one_checkpoint_is_visited_again_only_after_revisit_s(tmp_path: Path) -> None:
    facility = load_facility("default")
    with _agent(tmp_path, "--sync") as agent:
        # A checkpoint with no valve to look at: reaching it is the whole visit.
        cp = next(c for c in facility.checkpoints if not agent.patrol.looks(c, 0.0))
        agent._inbox.put_task(PatrolTask(robot_id="g1_0", task_id="patrol-1", checkpoints=[cp.id], stamp=0.0))
        for n in range(1, 201):  # 10 s standing on it
            _tick(agent, n * 0.05, cp.position, n)
        assert [v.checkpoint_id for v in agent.visits] == [cp.id]  # once, not at every tick
        first = agent.visits[0].stamp
        n0 = round((first + REVISIT_S) / 0.05) + 1
        for n in range(n0, n0 + 20):
            _tick(agent, n * 0.05, cp.position, n)
        assert [v.stamp >= first + REVISIT_S for v in agent.visits] == [False, True]


def test_a_look_at_a_checkpoint_ends_without_a_thermal_camera(tmp_path: Path) -> None:
    # --no-cameras: no thermal frame ever comes, and a valve look must not wait for one for ever.
    facility = load_facility("default")
    with _agent(tmp_path, "--sync") as agent:
        cp = facility.checkpoint("cp_rack_east")  # (38, 28.5): one valve look, valve_oil_02 at (30, 28)
        [view] = agent.patrol.looks(cp, 0.0)
        agent._inbox.put_task(PatrolTask(robot_id="g1_0", task_id="patrol-1", checkpoints=[cp.id], stamp=0.0))
        _tick(agent, 0.05, cp.position, 1)
        assert [look.face for look in agent._looks] == [view]
        facing = math.atan2(view[1] - cp.position[1], view[0] - cp.position[0])
        n = 2
        while agent._looks and n < 200:  # turned to it, standing
            _tick(agent, n * 0.05, cp.position, n, yaw=facing)
            n += 1
        assert not agent._looks and n * 0.05 == pytest.approx(LOOK_TIMEOUT_S, abs=0.3)


def test_a_person_where_another_robot_stands_is_that_robot() -> None:
    def seen(kind: str, x: float) -> Sighting:
        return Sighting(Detection(kind, (70, 20, 85, 100), 0.9, 900), 0.0, "", (x, 5.0, 0.9), None)

    peers = [(10.0, 5.0), (30.0, 20.0)]
    assert _is_peer(seen("person", 10.0 + PEER_RADIUS_M * 0.8), peers)
    assert not _is_peer(seen("person", 10.0 + PEER_RADIUS_M * 1.5), peers)
    assert not _is_peer(seen("fire", 10.0), peers)  # a fire at a robot is still a fire
    assert not _is_peer(Sighting(Detection("person", (70, 20, 85, 100), 0.9, 900), 0.0, "", None, None), peers)
