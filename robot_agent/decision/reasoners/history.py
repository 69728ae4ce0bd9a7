"""Reading a response's steps: what was called, what it gave, what is fresh since the last wait."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from robot_agent.decision.reasoners.base import WAIT, Step


class History:
    """Queries over the steps so far. A step is fresh when it came after the last wait, so a
    reasoner looks again after letting time pass. Argument filters match the arguments the
    reasoner gave (`h.data("actuation_alert", to="security")`)."""

    def __init__(self, steps: Sequence[Step]) -> None:
        self.steps = steps
        waits = [s.index for s in steps if s.tool == WAIT]
        self.last_wait = waits[-1] if waits else -1

    def calls(self, tool: str, fresh: bool = False, **args: Any) -> list[Step]:
        """Steps calling `tool` with these arguments, oldest first."""
        return [s for s in self.steps if s.tool == tool and (not fresh or s.index > self.last_wait)
                and all(s.arguments.get(k) == v for k, v in args.items())]

    def last(self, tool: str, fresh: bool = False, **args: Any) -> Step | None:
        calls = self.calls(tool, fresh, **args)
        return calls[-1] if calls else None

    def data(self, tool: str, fresh: bool = False, **args: Any) -> Mapping[str, Any] | None:
        """The latest successful result of `tool` (with these arguments), None if none."""
        ok = [s for s in self.calls(tool, fresh, **args) if s.ok]
        return ok[-1].data if ok else None

    def tried(self, tool: str, fresh: bool = False, **args: Any) -> bool:
        return bool(self.calls(tool, fresh, **args))

    def succeeded(self, tool: str, **args: Any) -> bool:
        return any(s.ok for s in self.calls(tool, **args))

    def after(self, step: Step) -> Sequence[Step]:
        return self.steps[step.index + 1:]
