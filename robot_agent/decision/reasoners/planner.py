"""The default reasoner: plans offline, no language model, from the observations and the
facility's knowledge, the way the paper's ToolOrchestra responds (see each protocol)."""

from __future__ import annotations

from collections.abc import Callable, Sequence

from robot_agent.decision.context import Incident
from robot_agent.decision.reasoners import planner_fire, planner_intruder, planner_pipe
from robot_agent.decision.reasoners.base import Call, Decision, Finish, Step
from robot_agent.decision.reasoners.history import History

Protocol = Callable[[History, Incident, float], Decision]
PROTOCOLS: dict[str, Protocol] = {"fire": planner_fire.respond, "smoke": planner_fire.respond,
                                  "thermal": planner_pipe.respond, "intruder": planner_intruder.respond}


class PlannerReasoner:
    """Chooses each tool from what the steps so far observed; deterministic and fast."""

    name = "planner"

    def decide(self, incident: Incident, steps: Sequence[Step], now: float) -> Decision:
        h = History(steps)
        protocol = PROTOCOLS.get(incident.hazard)
        if protocol is not None:
            return protocol(h, incident, now)
        if not h.tried("actuation_alert", to="operators"):
            return Call(f"No protocol for a {incident.hazard} hazard: hand it to the operators.", "actuation_alert",
                        {"to": "operators", "text": f"{incident.hazard}: {incident.summary}"[:512]})
        return Finish("The operators have it.", "handed_over")
