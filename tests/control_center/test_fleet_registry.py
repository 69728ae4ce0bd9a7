"""The fleet registry: presence rules, deterministic draining, visits, paths, bad messages."""

from __future__ import annotations

import time

from control_center.registry import FleetRegistry
from shared.codec import encode
from shared.keys import Keys
from shared.messages import CheckpointVisit, Pose2D, RobotPath, RobotState, Twist2D
from shared.transport import TransportConfig, open_session, put
from tests.support import procs

KEYS = Keys()


def state(robot_id: str, stamp: float = 1.0, visited: tuple[CheckpointVisit, ...] = ()) -> RobotState:
    return RobotState(robot_id=robot_id, stamp=stamp, pose=Pose2D(x=1.0, y=2.0), twist=Twist2D(),
                      visited=list(visited))


def test_live_needs_token_and_a_state():
    reg = FleetRegistry(KEYS)
    reg.on_token("g1_0", True)
    assert reg.update(0.0).joined == () and reg.live == []
    reg.on_state(KEYS.state("g1_0"), state("g1_0"))
    assert reg.update(0.1).joined == ("g1_0",)
    # A state without a token is remembered but not live.
    reg.on_state(KEYS.state("g1_1"), state("g1_1"))
    assert reg.update(0.2).joined == () and reg.live == ["g1_0"]
    reg.on_token("g1_1", True)
    assert reg.update(0.3).joined == ("g1_1",)
    reg.on_token("g1_0", False)
    update = reg.update(0.4)
    assert update.left == ("g1_0",) and update.membership_changed
    assert reg.live == ["g1_1"]


def test_realtime_timeout_and_return():
    reg = FleetRegistry(KEYS, state_timeout=5.0)
    reg.on_token("g1_0", True)
    reg.on_state(KEYS.state("g1_0"), state("g1_0"))
    reg.update(100.0)
    assert reg.update(105.0).left == ()
    assert reg.update(105.1).left == ("g1_0",)
    reg.on_state(KEYS.state("g1_0"), state("g1_0", 106.0))
    assert reg.update(106.0).joined == ("g1_0",)


def test_sync_mode_keeps_a_quiet_robot_while_its_token_lives():
    reg = FleetRegistry(KEYS, state_timeout=None)
    reg.on_token("g1_0", True)
    reg.on_state(KEYS.state("g1_0"), state("g1_0"))
    reg.update(0.0)
    assert reg.update(1e6).left == () and reg.live == ["g1_0"]


def test_sync_mode_joins_a_robot_on_its_state_whenever_its_token_arrives():
    reg = FleetRegistry(KEYS, state_timeout=None, lockstep=True)
    reg.on_state(KEYS.state("g1_0"), state("g1_0", stamp=0.0))
    assert reg.update(0.0).joined == ()  # held to the tick after its stamp
    assert reg.update(0.05).joined == ("g1_0",)  # no token heard of yet: it joins all the same
    reg.on_token("g1_0", True)
    assert reg.update(0.1).joined == () and reg.live == ["g1_0"]
    reg.on_token("g1_0", False)
    assert reg.update(0.15).left == ("g1_0",)
    reg.on_state(KEYS.state("g1_0"), state("g1_0", stamp=0.15))
    assert reg.update(0.2).joined == ()  # a withdrawn token keeps it out


def _path(robot_id: str, stamp: float, x: float) -> RobotPath:
    return RobotPath(robot_id=robot_id, stamp=stamp, points=[(1.0, 2.0), (x, 2.0)])


def test_a_robots_newest_path_is_kept_and_one_for_another_robot_dropped():
    reg = FleetRegistry(KEYS)
    reg.on_token("g1_0", True)
    reg.on_state(KEYS.state("g1_0"), state("g1_0"))
    for i in range(100):  # the loop held up: only the newest waits
        reg.on_path(KEYS.path("g1_0"), _path("g1_0", 1.0 + i, float(i)))
    reg.on_path(KEYS.path("g1_0"), _path("g1_1", 200.0, 9.0))  # speaks for another robot
    reg.update(300.0)
    assert reg.record("g1_0").path == ((1.0, 2.0), (99.0, 2.0))
    assert reg.drops.count == 1 and len(reg._newest) == 0


def test_sync_mode_takes_a_path_in_at_the_tick_after_its_stamp():
    reg = FleetRegistry(KEYS, state_timeout=None, lockstep=True)
    reg.on_token("g1_0", True)
    reg.on_state(KEYS.state("g1_0"), state("g1_0", 0.0))
    reg.on_path(KEYS.path("g1_0"), _path("g1_0", 0.0, 3.0))
    reg.on_path(KEYS.path("g1_0"), _path("g1_0", 0.05, 4.0))
    reg.update(0.05)
    assert reg.record("g1_0").path == ((1.0, 2.0), (3.0, 2.0))
    reg.update(0.1)
    assert reg.record("g1_0").path == ((1.0, 2.0), (4.0, 2.0))


def test_token_flicker_within_one_tick_applies_in_arrival_order():
    reg = FleetRegistry(KEYS)
    reg.on_state(KEYS.state("g1_0"), state("g1_0"))
    reg.on_token("g1_0", True)
    reg.on_token("g1_0", False)
    assert reg.update(0.0).joined == ()
    reg.on_token("g1_0", False)
    reg.on_token("g1_0", True)
    assert reg.update(0.1).joined == ("g1_0",)


def test_drain_order_is_by_robot_id_whatever_the_arrival_order():
    def run(order: list[str]) -> list[str]:
        reg = FleetRegistry(KEYS)
        for r in order:
            reg.on_token(r, True)
            reg.on_state(KEYS.state(r), state(r))
            reg.on_visit(KEYS.checkpoint(r), CheckpointVisit(robot_id=r, checkpoint_id=f"cp_{r}", stamp=1.0))
        update = reg.update(0.0)
        return [*update.joined, *(v.robot_id for v in update.visits)]

    assert run(["g1_2", "g1_0", "g1_1"]) == run(["g1_0", "g1_1", "g1_2"]) == ["g1_0", "g1_1", "g1_2"] * 2


def test_visits_from_events_and_states_are_merged_once():
    reg = FleetRegistry(KEYS)
    v1 = CheckpointVisit(robot_id="g1_0", checkpoint_id="cp_a", stamp=5.0)
    v2 = CheckpointVisit(robot_id="g1_0", checkpoint_id="cp_b", stamp=6.0)
    reg.on_visit(KEYS.checkpoint("g1_0"), v1)
    reg.on_state(KEYS.state("g1_0"), state("g1_0", visited=(v1, v2)))  # v1 again, v2 new
    assert reg.update(6.0).visits == (v1, v2)
    reg.on_state(KEYS.state("g1_0"), state("g1_0", visited=(v1, v2)))
    assert reg.update(6.1).visits == ()
    assert reg.last_visits == {"cp_a": v1, "cp_b": v2}


def test_message_for_another_robot_is_dropped():
    reg = FleetRegistry(KEYS)
    reg.on_token("g1_0", True)
    reg.on_state(KEYS.state("g1_0"), state("g1_1"))
    assert reg.update(0.0).joined == ()
    assert reg.drops.count == 1


def test_over_real_zenoh_sessions():
    # A token declared before the registry subscribes is still seen (history), and garbage on
    # the state key is counted and dropped.
    ep = procs.endpoint(procs.free_port())
    with open_session(TransportConfig(mode="peer", listen=(ep,))) as robot, \
            open_session(TransportConfig(mode="peer", connect=(ep,))) as center:
        token = robot.liveliness().declare_token(KEYS.alive("g1_0"))
        reg = FleetRegistry(KEYS)
        reg.attach(center)
        deadline = time.monotonic() + 10
        joined: list[str] = []
        # Until the center's subscription reaches the robot's session, puts go nowhere: keep
        # sending until both bad messages and a good one have arrived (a loaded box took rounds).
        while (not joined or reg.drops.count < 2) and time.monotonic() < deadline:
            robot.put(KEYS.state("g1_0"), b"\x00garbage")
            robot.put(KEYS.state("g1_0"), encode(state("g1_1")))  # wrong robot for its key
            put(robot, KEYS.state("g1_0"), state("g1_0"))
            time.sleep(0.1)
            joined += reg.update(0.0).joined
        assert joined == ["g1_0"]
        assert reg.drops.count >= 2
        token.undeclare()
        left: tuple[str, ...] = ()
        while not left and time.monotonic() < deadline:
            time.sleep(0.05)
            left = reg.update(0.0).left
        assert left == ("g1_0",)
        reg.close()
