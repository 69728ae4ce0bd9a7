"""The `llm` reasoner: any OpenAI-compatible /v1/chat/completions endpoint with tool calls
(Ollama, vLLM, llama.cpp's server), set by URL and model name (and an optional API key).

Each decision is one chat completion: a system prompt with the protocols, the incident, and
the response's steps so far as assistant tool calls and tool results; the 23 tools plus two
loop controls (`wait`, `finish`) as `tools`. The answer is validated like any input from
outside: an HTTP error, a timeout, a body that is not JSON, no tool call, an unknown tool,
arguments that are not JSON or do not fit the tool's schema all make that one decision fall
back to the planner, and the step's thought says so ("[llm fallback: ...]").

The HTTP call blocks the caller for up to `timeout_s` per socket operation; stdlib only.
"""

from __future__ import annotations

import ipaddress
import json
import math
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from typing import Any

from robot_agent.decision.context import Incident
from robot_agent.decision.orchestra import ToolOrchestra
from robot_agent.decision.reasoners.base import (
    FINISH_OUTCOMES, MAX_WAIT_S, WAIT, Call, Decision, Finish, Reasoner, Step, Wait,
)
from robot_agent.decision.tools import ArgumentError, Param, Range, Tool
from shared.messages import MAX_TEXT

MAX_REPLY_BYTES = 1 << 20
FINISH = "finish"
SYSTEM = (
    "You are the reasoning module of a Unitree G1 security robot guarding an unmanned factory. An alert about "
    "a hazard has already gone to the control center; you run the response, one tool call per turn: think in "
    "one or two sentences in your message, then call exactly one tool. A tool's error comes back as its result: "
    "then find another way (another suppression system, isolating the circuit, another valve or standoff point, "
    "calling people) rather than stopping. Call wait to let time pass (10 s while watching a fire, until_arrived "
    "after actuation_locomotion go_to) and finish once the hazard is dealt with, handed over, or a false alarm.\n"
    "Fire or smoke: perception_fire_smoke, perception_depth_localize, knowledge_facility_map, "
    "reasoning_spill_hazard, reasoning_fire_severity. Chemicals near: the hazmat protocol (emergency services at "
    "once, foam or CO2 only, the wider standoff). Electrical equipment near: actuation_power_isolation first. "
    "Stage 1-2: update the control center, isolate power, prepare suppression (status). Stage 3-4: emergency "
    "services, retreat to a standoff point, then discharge. Watch until two looks find it out.\n"
    "Pipe hot spot: hold, perception_thermal_scan, perception_thermal_mapping, perception_thermal_trend, "
    "reasoning_time_to_critical, reasoning_thermal_hazard (root cause), actuation_remote_valve reset, watch "
    "every 30 s until normal.\n"
    "Intruder: perception_person_detect, perception_person_reid, knowledge_access_rules, "
    "reasoning_intruder_threat, approach to 3 m, actuation_speaker challenge, actuation_alert perimeter, "
    "actuation_alert security, keep tracking.")


def _control(name: str, description: str, params: tuple[Param, ...]) -> Tool:
    def run(ctx: Any, **_: Any) -> Mapping[str, Any]:
        raise ArgumentError(f"{name} controls the loop; it is not run as a tool")
    return Tool(name, "control", description, "nothing; the loop acts on it", params, run)


CONTROLS = {t.name: t for t in (
    _control(WAIT, "Let time pass before the next step.", (
        Param("seconds", "number", "how long to wait", bounds=Range(0.5, MAX_WAIT_S)),
        Param("until_arrived", "boolean", "resume earlier once the walk's goal is reached or blocked", False))),
    _control(FINISH, "End the response.", (
        Param("outcome", "string", "how it ended", enum=FINISH_OUTCOMES),)),
)}


class LlmError(Exception):
    """The endpoint gave no usable decision."""


@dataclass(frozen=True)
class LlmConfig:
    """Where the model is and how to ask it.

    Attributes:
        url: the server's base URL (http://127.0.0.1:11434/v1 for Ollama) or its full
            .../chat/completions URL.
        model: the model name the server knows (e.g. "qwen2.5:7b-instruct").
        api_key: sent as a Bearer token when given.
        timeout_s: per connect and per read, seconds.
        temperature: sampling temperature; 0 for repeatable runs.
        seed: sent for servers that seed their sampling.
        max_tokens: longest answer.
        history_steps: the most recent steps sent with each request.
    """

    url: str
    model: str
    api_key: str | None = None
    timeout_s: float = 10.0
    temperature: float = 0.0
    seed: int = 0
    max_tokens: int = 512
    history_steps: int = 40

    def __post_init__(self) -> None:
        parts = urllib.parse.urlsplit(self.url)
        if parts.scheme not in ("http", "https") or not parts.hostname:
            raise ValueError(f"LLM url {self.url!r} must be an http(s) URL with a host")
        if not self.model.strip() or len(self.model) > 200:
            raise ValueError("LLM model must be a name of at most 200 characters")
        if not (math.isfinite(self.timeout_s) and 0 < self.timeout_s <= 300):
            raise ValueError(f"LLM timeout {self.timeout_s} s outside (0, 300]")
        if not 0.0 <= self.temperature <= 2.0 or not 1 <= self.max_tokens <= 32768 or self.history_steps < 1:
            raise ValueError("LLM temperature must be in [0, 2], max_tokens in 1..32768, history_steps >= 1")

    @property
    def endpoint(self) -> str:
        base = self.url.rstrip("/")
        if base.endswith("/chat/completions"):
            return base
        return f"{base}/chat/completions" if base.endswith("/v1") else f"{base}/v1/chat/completions"


class LlmReasoner:
    """Asks the model for each decision; the fallback reasoner decides whenever the model cannot."""

    name = "llm"

    def __init__(self, config: LlmConfig, orchestra: ToolOrchestra, fallback: Reasoner) -> None:
        self.config = config
        self.orchestra = orchestra
        self.fallback = fallback
        host = urllib.parse.urlsplit(config.url).hostname or ""
        # A loopback server is never reached through the environment's proxy.
        self._opener = urllib.request.build_opener(urllib.request.ProxyHandler({} if _loopback(host) else None))

    def decide(self, incident: Incident, steps: Sequence[Step], now: float) -> Decision:
        try:
            return self.parse(self._post(self.request(incident, steps, now)))
        except LlmError as exc:
            d = self.fallback.decide(incident, steps, now)
            return replace(d, thought=f"[llm fallback: {exc}] {d.thought}"[:MAX_TEXT], reasoner=self.fallback.name)

    def request(self, incident: Incident, steps: Sequence[Step], now: float) -> dict[str, Any]:
        """The chat-completion request body for the next decision."""
        messages: list[dict[str, Any]] = [
            {"role": "system", "content": SYSTEM},
            {"role": "user", "content": f"Incident: {json.dumps(asdict(incident))}. Respond to it."}]
        for s in steps[-self.config.history_steps:]:
            call_id = f"call_{s.index}"
            messages.append({"role": "assistant", "content": s.thought, "tool_calls": [{
                "id": call_id, "type": "function",
                "function": {"name": s.tool or FINISH, "arguments": json.dumps(s.arguments, default=repr)}}]})
            messages.append({"role": "tool", "tool_call_id": call_id, "name": s.tool or FINISH,
                             "content": s.observation})
        messages.append({"role": "user", "content": f"Now t = {now:.1f} s, {now - incident.opened_at:.0f} s since "
                                                    "detection. Call the next tool."})
        c = self.config
        return {"model": c.model, "messages": messages,
                "tools": self.orchestra.schemas() + [t.schema() for t in CONTROLS.values()],
                "tool_choice": "auto", "temperature": c.temperature, "seed": c.seed, "max_tokens": c.max_tokens,
                "stream": False}

    def _post(self, body: dict[str, Any]) -> Any:
        headers = {"Content-Type": "application/json"}
        if self.config.api_key:
            headers["Authorization"] = f"Bearer {self.config.api_key}"
        req = urllib.request.Request(self.config.endpoint, data=json.dumps(body).encode(), headers=headers,
                                     method="POST")
        try:
            with self._opener.open(req, timeout=self.config.timeout_s) as reply:
                raw = reply.read(MAX_REPLY_BYTES + 1)
        except urllib.error.HTTPError as exc:
            raise LlmError(f"HTTP {exc.code} from the model server") from None
        except urllib.error.URLError as exc:
            raise LlmError(f"no answer from the model server: {exc.reason}") from None
        except (TimeoutError, OSError) as exc:
            raise LlmError(f"no answer from the model server within {self.config.timeout_s:g} s: "
                           f"{type(exc).__name__}") from None
        if len(raw) > MAX_REPLY_BYTES:
            raise LlmError("the model server's reply is over 1 MiB")
        try:
            return json.loads(raw)
        except ValueError:
            raise LlmError("the model server's reply is not JSON") from None

    def parse(self, body: Any) -> Decision:
        """The decision in a chat-completion reply; LlmError for anything but one valid tool call."""
        choices = body.get("choices") if isinstance(body, dict) else None
        message = choices[0].get("message") if isinstance(choices, list) and choices and \
            isinstance(choices[0], dict) else None
        if not isinstance(message, dict):
            raise LlmError("the reply holds no message")
        content = message.get("content")
        thought = content.strip() if isinstance(content, str) else ""
        calls = message.get("tool_calls")
        if not calls:
            raise LlmError(f"the model called no tool{f': {thought[:80]!r}' if thought else ''}")
        fn = calls[0].get("function") if isinstance(calls, list) and isinstance(calls[0], dict) else None
        name = fn.get("name") if isinstance(fn, dict) else None
        if not isinstance(name, str):
            raise LlmError("the tool call names no function")
        args = fn.get("arguments") or {}
        if isinstance(args, str):
            try:
                args = json.loads(args)
            except ValueError:
                raise LlmError(f"the arguments of {name} are not JSON") from None
        tool = CONTROLS.get(name) or self.orchestra.get(name)
        if tool is None:
            raise LlmError(f"the model called an unknown tool {name[:64]!r}")
        try:
            valid = tool.validate(args)
        except ArgumentError as exc:
            raise LlmError(str(exc)) from None
        thought = (thought or f"(the model gave no reason for {name})")[:MAX_TEXT]
        if name == WAIT:
            return Wait(thought, valid["seconds"], valid["until_arrived"], reasoner=self.name)
        if name == FINISH:
            return Finish(thought, valid["outcome"], reasoner=self.name)
        return Call(thought, name, valid, reasoner=self.name)


def _loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False
