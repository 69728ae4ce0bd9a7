"""The reasoner interface of the ReAct loop: what a reasoner reads (the incident and the steps
so far) and what it decides (call a tool, wait, or finish)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

from robot_agent.decision.context import Incident

WAIT = "wait"
"""The tool name a wait is recorded under: loop control, not one of the 23 tools."""
MAX_WAIT_S = 300.0
FINISH_OUTCOMES = ("resolved", "handed_over", "false_alarm", "unresolved")
"""How a reasoner may end a response; the loop adds "budget_exhausted" and "error"."""


@dataclass(frozen=True)
class Step:
    """One recorded Thought -> Action -> Observation step of a response.

    Attributes:
        index: 0, 1, ... within the response.
        stamp: fleet time of the step, seconds.
        reasoner: the reasoner that chose it ("planner", "rule", "llm").
        thought: why, in words.
        tool: the tool called, WAIT for a wait, "" on the final step.
        arguments: the arguments as the reasoner gave them.
        observation: what came back, as the reasoner reads it.
        ok: the tool succeeded (True for waits and the final step).
        data: the tool's structured result when ok, for reasoners that read structure.
        elapsed_ms: time spent choosing the action, milliseconds.
        done: the response is over.
    """

    index: int
    stamp: float
    reasoner: str
    thought: str
    tool: str
    arguments: Mapping[str, Any]
    observation: str
    ok: bool = True
    data: Mapping[str, Any] = field(default_factory=dict)
    elapsed_ms: float = 0.0
    done: bool = False


@dataclass(frozen=True)
class Call:
    """Call one tool with these arguments."""

    thought: str
    tool: str
    arguments: Mapping[str, Any] = field(default_factory=dict)
    reasoner: str = ""
    """Who chose it, when not the reasoner asked (an LLM's planner fallback); "" for that one."""


@dataclass(frozen=True)
class Wait:
    """Let sim time pass: resume after `seconds`, or earlier once the walk's goal is reached or blocked."""

    thought: str
    seconds: float
    until_arrived: bool = False
    reasoner: str = ""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.seconds) and 0.0 < self.seconds <= MAX_WAIT_S):
            raise ValueError(f"wait of {self.seconds} s outside (0, {MAX_WAIT_S:g}]")


@dataclass(frozen=True)
class Finish:
    """The response is over, with one of FINISH_OUTCOMES."""

    thought: str
    outcome: str
    reasoner: str = ""

    def __post_init__(self) -> None:
        if self.outcome not in FINISH_OUTCOMES:
            raise ValueError(f"outcome {self.outcome!r} not one of {FINISH_OUTCOMES}")


Decision = Call | Wait | Finish


class Reasoner(Protocol):
    """Chooses a response's next action from its incident and its steps so far.

    `decide` must be a pure function of its arguments for `--sync` runs to repeat, and must
    not block for long: the planner takes well under 50 ms.
    """

    name: str

    def decide(self, incident: Incident, steps: Sequence[Step], now: float) -> Decision:
        ...
