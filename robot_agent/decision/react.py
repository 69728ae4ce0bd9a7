"""The ReAct loop (the paper's L4): Thought -> Action (a tool call) -> Observation, resumable.

A response takes minutes of sim time (walk to a safe distance, wait for a fire to go out,
watch a pipe cool) while the agent's control loop must never block, so `Response.step(now)`
runs steps until the reasoner waits (for some seconds, or until the walk's goal is reached)
or finishes, then returns; the agent calls it again every tick and it resumes when its wait
is over. At most `Budget.calls_per_tick` tool calls run per call. A response that runs past
its step or time budget ends with a clear final step; the alert it was opened for stands.

Every step is recorded (`Step`) and converts to the wire's `TraceStep` (`trace_step`) for
`robot/{id}/trace` and the incident. The alert itself goes out at detection, before the
response opens (hybrid safety): nothing here is a precondition for it.
"""

from __future__ import annotations

import json
import logging
import math
import time
from dataclasses import dataclass, replace
from typing import Any

from robot_agent.decision.context import Incident, ToolContext
from robot_agent.decision.orchestra import ToolOrchestra
from robot_agent.decision.reasoners.base import WAIT, Call, Decision, Finish, Reasoner, Step, Wait
from shared.messages import MAX_TEXT, TraceStep

log = logging.getLogger(__name__)

OUTCOMES = ("resolved", "handed_over", "false_alarm", "unresolved", "budget_exhausted", "error")


@dataclass(frozen=True)
class Budget:
    """Limits of one response.

    Attributes:
        max_steps: steps (tool calls, waits and the final step) before it is cut off.
        max_duration_s: sim seconds from detection before it is cut off.
        calls_per_tick: tool calls one `Response.step` may run before it yields to the loop.
    """

    max_steps: int = 200
    max_duration_s: float = 900.0
    calls_per_tick: int = 8

    def __post_init__(self) -> None:
        if self.max_steps < 2 or self.calls_per_tick < 1 or not (
                math.isfinite(self.max_duration_s) and self.max_duration_s > 0):
            raise ValueError(f"budget {self} needs max_steps >= 2, calls_per_tick >= 1 and a positive duration")


class Response:
    """One incident's ReAct loop: a reasoner choosing tools until the incident is dealt with."""

    def __init__(self, incident: Incident, reasoner: Reasoner, orchestra: ToolOrchestra, context: ToolContext,
                 budget: Budget | None = None) -> None:
        self.incident = incident
        self.reasoner = reasoner
        self.orchestra = orchestra
        self.context = replace(context, incident=incident)
        self.budget = budget or Budget()
        self.steps: list[Step] = []
        self.outcome: str | None = None
        """One of OUTCOMES once done."""
        self._wake_at = -math.inf
        self._wake_on_arrival = False

    @property
    def done(self) -> bool:
        return self.outcome is not None

    def step(self, now: float) -> list[Step]:
        """Run the steps due at fleet time `now`; the new ones (none while waiting or done)."""
        if self.done:
            return []
        new: list[Step] = []
        if now < self._wake_at and not (self._wake_on_arrival and self._walk_over()):
            over = self._over_budget(now)
            return [self._end(now, "budget_exhausted", over)] if over else []
        for _ in range(self.budget.calls_per_tick):
            over = self._over_budget(now)
            if over:
                new.append(self._end(now, "budget_exhausted", over))
                break
            t0 = time.perf_counter()
            try:
                decision = self.reasoner.decide(self.incident, tuple(self.steps), now)
            except Exception as exc:  # a reasoner's bug ends its response, not the robot
                log.exception("reasoner %s failed", self.reasoner.name)
                new.append(self._end(now, "error", f"the {self.reasoner.name} reasoner failed: "
                                                   f"{type(exc).__name__}: {exc}"))
                break
            new.append(self._record(decision, now, (time.perf_counter() - t0) * 1000.0))
            if not isinstance(decision, Call):
                break
        return new

    def _record(self, decision: Decision, now: float, elapsed_ms: float) -> Step:
        who = decision.reasoner or self.reasoner.name
        common = {"index": len(self.steps), "stamp": now, "reasoner": who, "thought": decision.thought,
                  "elapsed_ms": elapsed_ms}
        if isinstance(decision, Call):
            result = self.orchestra.call(decision.tool, decision.arguments, self.context)
            step = Step(**common, tool=decision.tool, arguments=dict(decision.arguments), observation=result.text,
                        ok=result.ok, data=result.data if result.ok else {})
        elif isinstance(decision, Wait):
            self._wake_at, self._wake_on_arrival = now + decision.seconds, decision.until_arrived
            until = " or until the walk ends" if decision.until_arrived else ""
            step = Step(**common, tool=WAIT, arguments={"seconds": decision.seconds,
                                                        "until_arrived": decision.until_arrived},
                        observation=f"waiting until t={now + decision.seconds:.1f} s{until}")
        elif isinstance(decision, Finish):
            self.outcome = decision.outcome
            step = Step(**common, tool="", arguments={}, observation=decision.outcome, done=True)
        else:
            raise TypeError(f"reasoner {self.reasoner.name} decided {decision!r}, not a Call, Wait or Finish")
        self.steps.append(step)
        return step

    def _walk_over(self) -> bool:
        status = self.context.mobility.status()
        return status.arrived or status.blocked

    def _over_budget(self, now: float) -> str:
        if len(self.steps) >= self.budget.max_steps - 1:  # keep one step for the final record
            return f"{len(self.steps)} steps"
        if now - self.incident.opened_at > self.budget.max_duration_s:
            return f"{now - self.incident.opened_at:.0f} s since detection"
        return ""

    def _end(self, now: float, outcome: str, why: str) -> Step:
        self.outcome = outcome
        thought = (f"budget exhausted ({why}): the alert stands and the operators take over"
                   if outcome == "budget_exhausted" else why)
        step = Step(index=len(self.steps), stamp=now, reasoner=self.reasoner.name, thought=thought, tool="",
                    arguments={}, observation=outcome, ok=outcome != "error", done=True)
        self.steps.append(step)
        return step


def _clip(text: str) -> str:
    return text if len(text) <= MAX_TEXT else text[:MAX_TEXT - 3] + "..."


def trace_step(step: Step, robot_id: str, response_id: str) -> TraceStep:
    """The wire form of a step (texts cut to the message's limits)."""
    return TraceStep(robot_id=robot_id, response_id=response_id, step=step.index, stamp=step.stamp,
                     reasoner=step.reasoner[:16], thought=_clip(step.thought), tool=step.tool,
                     arguments=_clip(json.dumps(step.arguments, separators=(",", ":"), default=_jsonable)),
                     observation=_clip(step.observation), elapsed_ms=max(step.elapsed_ms, 0.0), done=step.done)


def _jsonable(value: Any) -> Any:
    return repr(value)  # an LLM's odd argument must not stop the trace
