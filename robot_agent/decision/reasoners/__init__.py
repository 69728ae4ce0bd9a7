"""Reasoners behind one interface (`base.Reasoner`), built by name with `make_reasoner`.

    planner  the default: offline, no language model, the paper's protocols (planner.py)
    rule     the paper's baseline: thresholds and fixed reactions (rule.py)
    llm      an OpenAI-compatible chat endpoint with tool calls, the planner as its fallback (llm.py)
"""

from __future__ import annotations

from robot_agent.decision.orchestra import ToolOrchestra, default_orchestra
from robot_agent.decision.reasoners.base import Reasoner
from robot_agent.decision.reasoners.llm import LlmConfig, LlmReasoner
from robot_agent.decision.reasoners.planner import PlannerReasoner
from robot_agent.decision.reasoners.rule import RuleReasoner

REASONERS = ("planner", "rule", "llm")


def make_reasoner(name: str, *, llm: LlmConfig | None = None, orchestra: ToolOrchestra | None = None) -> Reasoner:
    """The reasoner called `name` (one of REASONERS).

    Args:
        llm: where the model is; required for "llm".
        orchestra: the tools the model may call (the 23 by default).

    Raises:
        ValueError: an unknown name, or "llm" without a config.
    """
    if name == "planner":
        return PlannerReasoner()
    if name == "rule":
        return RuleReasoner()
    if name == "llm":
        if llm is None:
            raise ValueError("the llm reasoner needs an LlmConfig (url and model)")
        return LlmReasoner(llm, orchestra or default_orchestra(), fallback=PlannerReasoner())
    raise ValueError(f"unknown reasoner {name!r}; choose one of {', '.join(REASONERS)}")
