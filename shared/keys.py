"""Key expressions: every topic the fleet uses, all under `safeguard/{site}/`."""

from __future__ import annotations

from dataclasses import dataclass

from shared.messages import check_id

ROOT = "safeguard"
DEFAULT_SITE = "default"
CONTROL_CENTER = "control_center"
"""Participant name of the control center in sync mode."""


@dataclass(frozen=True)
class Keys:
    """Key-expression builders for one site.

    Attributes:
        site: site id, one chunk.
    """

    site: str = DEFAULT_SITE

    def __post_init__(self) -> None:
        check_id(self.site, "site")

    @property
    def prefix(self) -> str:
        return f"{ROOT}/{self.site}"

    def robot(self, robot_id: str, *rest: str) -> str:
        check_id(robot_id, "robot_id")
        return "/".join((self.prefix, "robot", robot_id, *rest))

    def state(self, robot_id: str = "*") -> str:
        return self._robot_or_wild(robot_id, "state")

    def pose(self, robot_id: str = "*") -> str:
        """The robot's RobotPose, for the other robots."""
        return self._robot_or_wild(robot_id, "pose")

    def path(self, robot_id: str = "*") -> str:
        """The robot's RobotPath (planned path), for the map."""
        return self._robot_or_wild(robot_id, "path")

    def sensor(self, robot_id: str, kind: str) -> str:
        if kind not in ("rgbd", "thermal", "lidar", "odom", "lowstate"):
            raise ValueError(f"unknown sensor kind {kind!r}")
        return self._robot_or_wild(robot_id, "sensor", kind)

    def cmd_vel(self, robot_id: str = "*") -> str:
        return self._robot_or_wild(robot_id, "cmd", "vel")

    def cmd_low(self, robot_id: str = "*") -> str:
        """The agent's LowCmd (PD targets) for its robot's motor drivers."""
        return self._robot_or_wild(robot_id, "cmd", "low")

    def task(self, robot_id: str = "*") -> str:
        return self._robot_or_wild(robot_id, "task")

    def goal(self, robot_id: str = "*") -> str:
        """The control center's GoalTask for a robot."""
        return self._robot_or_wild(robot_id, "goal")

    def checkpoint(self, robot_id: str = "*") -> str:
        return self._robot_or_wild(robot_id, "checkpoint")

    def trace(self, robot_id: str = "*") -> str:
        """The robot's ReAct steps (TraceStep)."""
        return self._robot_or_wild(robot_id, "trace")

    def intruder(self, robot_id: str = "*") -> str:
        return self._robot_or_wild(robot_id, "intruder")

    def speech(self, robot_id: str = "*") -> str:
        return self._robot_or_wild(robot_id, "speech")

    @property
    def bms_request(self) -> str:
        """Queryable of the building-management system (BmsRequest -> BmsReply)."""
        return f"{self.prefix}/bms/request"

    @property
    def bms_state(self) -> str:
        return f"{self.prefix}/bms/state"

    def notify(self, channel: str = "*") -> str:
        if channel != "*":
            check_id(channel, "channel")
        return f"{self.prefix}/notify/{channel}"

    def alive(self, robot_id: str = "*") -> str:
        """Liveliness token of a robot agent."""
        return self._robot_or_wild(robot_id, "alive")

    def alert(self, alert_id: str = "*") -> str:
        return self._id_key("alert", alert_id)

    def alert_receipt(self, alert_id: str = "*", *, of_robot: str | None = None) -> str:
        """An alert's receipt; `of_robot=ID` instead: the receipts of every alert of that robot
        (ids "{ID}-{n}"), so that a robot decodes its own, not the whole fleet's."""
        return self._alert_key(alert_id, of_robot, "receipt")

    def alert_ack(self, alert_id: str = "*", *, of_robot: str | None = None) -> str:
        """An alert's acknowledgement; `of_robot` as for `alert_receipt`."""
        return self._alert_key(alert_id, of_robot, "ack")

    def incident(self, incident_id: str = "*") -> str:
        return self._id_key("incident", incident_id)

    @property
    def clock(self) -> str:
        return f"{self.prefix}/sim/clock"

    def tick_done(self, participant: str = "*") -> str:
        if participant != "*":
            check_id(participant, "participant")
        return f"{self.prefix}/sim/tick/{participant}"

    def sync_participant(self, participant: str = "*") -> str:
        """Liveliness token a process holds while it takes part in sync ticks."""
        if participant != "*":
            check_id(participant, "participant")
        return f"{self.prefix}/sim/participant/{participant}"

    @property
    def sim_status(self) -> str:
        return f"{self.prefix}/sim/status"

    @staticmethod
    def last_chunk(key: str, from_end: int = 1) -> str:
        """The chunk `from_end` places from the end of a key (1 = last)."""
        return str(key).split("/")[-from_end]

    def robot_of(self, key: str) -> str:
        """The robot id in a `robot/{id}/...` key, "" for a key without one.

        A subscriber compares it with the message's robot_id, so a key outside `robot/` (a
        wildcard put on `**`, say) fails that check and the message is dropped.
        """
        chunks = str(key).split("/")
        if "robot" not in chunks[1:-1]:
            return ""
        return chunks[chunks.index("robot", 1) + 1]

    def _id_key(self, kind: str, ident: str, *rest: str) -> str:
        if ident != "*":
            check_id(ident, f"{kind} id")
        return "/".join((self.prefix, kind, ident, *rest))

    def _alert_key(self, alert_id: str, of_robot: str | None, what: str) -> str:
        if of_robot is None:
            return self._id_key("alert", alert_id, what)
        check_id(of_robot, "robot id")
        return "/".join((self.prefix, "alert", f"{of_robot}-$*", what))  # $*: within the chunk

    def _robot_or_wild(self, robot_id: str, *rest: str) -> str:
        if robot_id == "*":
            return "/".join((self.prefix, "robot", "*", *rest))
        return self.robot(robot_id, *rest)
