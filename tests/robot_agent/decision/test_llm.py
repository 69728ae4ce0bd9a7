"""The llm reasoner against a real local HTTP server that plays scripted chat completions,
good, malformed and slow; whatever the model gets wrong, the planner decides that step."""

from __future__ import annotations

import json
import math
import threading
import time
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from robot_agent.decision.orchestra import default_orchestra
from robot_agent.decision.react import Response
from robot_agent.decision.reasoners import REASONERS, make_reasoner
from robot_agent.decision.reasoners.base import Call, Finish, Wait
from robot_agent.decision.reasoners.llm import LlmConfig, LlmReasoner
from robot_agent.decision.reasoners.planner import PlannerReasoner
from shared.facility import load_facility
from tests.robot_agent.decision.fakes import fire_scene


class ModelServer:
    """An OpenAI-compatible endpoint on 127.0.0.1 that answers from a script of (status, body, delay)."""

    def __init__(self) -> None:
        self.script: list[tuple[int, bytes, float]] = []
        self.requests: list[tuple[str, dict[str, str], dict]] = []
        server = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self) -> None:
                body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
                server.requests.append((self.path, dict(self.headers), body))
                status, reply, delay = server.script.pop(0) if server.script else (500, b"{}", 0.0)
                time.sleep(delay)
                try:
                    self.send_response(status)
                    self.send_header("Content-Type", "application/json")
                    self.send_header("Content-Length", str(len(reply)))
                    self.end_headers()
                    self.wfile.write(reply)
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the client gave up waiting: what the slow case tests

            def log_message(self, *args: object) -> None:
                pass

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/v1"
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self.thread.start()

    def says(self, *replies: tuple[int, bytes, float]) -> None:
        self.script, self.requests = list(replies), []

    def close(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()


def completion(name: str | None = None, arguments: object = None, content: str | None = "thinking") -> bytes:
    message: dict = {"role": "assistant", "content": content}
    if name is not None:
        args = arguments if isinstance(arguments, str) else json.dumps(arguments or {})
        message["tool_calls"] = [{"id": "c1", "type": "function", "function": {"name": name, "arguments": args}}]
    return json.dumps({"id": "x", "object": "chat.completion", "choices": [{"index": 0, "message": message}]}).encode()


def ok(body: bytes) -> tuple[int, bytes, float]:
    return 200, body, 0.0


@pytest.fixture(scope="module")
def server() -> Iterator[ModelServer]:
    s = ModelServer()
    yield s
    s.close()


@pytest.fixture()
def scene():
    return fire_scene(load_facility("default"), (13.0, 10.2), "production_floor", "circuit_cnc_a",
                      (16.0, 10.5, math.pi))


def llm(server: ModelServer, **kw: object) -> LlmReasoner:
    return LlmReasoner(LlmConfig(url=server.url, model="qwen2.5:7b-instruct", **kw), default_orchestra(),
                       PlannerReasoner())


def test_a_tool_call_is_the_decision_and_the_request_carries_the_tools(server: ModelServer, scene) -> None:
    _, inc = scene
    server.says(ok(completion("perception_fire_smoke", {"x": 13.0, "y": 10.2}, "Look at it first.")))
    d = llm(server, api_key="sk-test").decide(inc, (), inc.opened_at)
    assert d == Call("Look at it first.", "perception_fire_smoke", {"x": 13.0, "y": 10.2}, reasoner="llm")
    path, headers, body = server.requests[0]
    assert path == "/v1/chat/completions" and headers["Authorization"] == "Bearer sk-test"
    assert body["model"] == "qwen2.5:7b-instruct" and body["temperature"] == 0.0 and body["stream"] is False
    names = [t["function"]["name"] for t in body["tools"]]
    assert len(names) == 25 and {"wait", "finish", "reasoning_fire_severity"} <= set(names)
    assert body["messages"][0]["role"] == "system" and "hazmat" in body["messages"][0]["content"]
    assert '"response_id": "g1_0-1"' in body["messages"][1]["content"]


def test_wait_and_finish_control_the_loop(server: ModelServer, scene) -> None:
    _, inc = scene
    server.says(ok(completion("wait", {"seconds": 10, "until_arrived": True})), ok(completion("finish", {"outcome": "resolved"})))
    reasoner = llm(server)
    assert reasoner.decide(inc, (), 0.0) == Wait("thinking", 10.0, True, reasoner="llm")
    assert reasoner.decide(inc, (), 0.0) == Finish("thinking", "resolved", reasoner="llm")


@pytest.mark.parametrize("reply, reason", [
    ((500, b'{"error": "overloaded"}', 0.0), "HTTP 500"),
    ((200, b"<html>not json</html>", 0.0), "not JSON"),
    ((200, b'{"choices": []}', 0.0), "holds no message"),
    ((200, completion(content="I would isolate the power."), 0.0), "called no tool: 'I would isolate the power.'"),
    ((200, completion("actuation_teleport", {}), 0.0), "unknown tool 'actuation_teleport'"),
    ((200, completion("perception_fire_smoke", "{x: 13"), 0.0), "arguments of perception_fire_smoke are not JSON"),
    ((200, completion("actuation_power_isolation", {"circuit_id": 7}), 0.0), "'circuit_id' must be string"),
    ((200, completion("wait", {"seconds": 1e9}), 0.0), "'seconds' must lie in"),
    ((200, completion("finish", {"outcome": "great"}), 0.0), "'outcome' must be one of"),
    ((200, completion("perception_fire_smoke", {}), 1.5), "no answer from the model server"),
])
def test_a_bad_or_late_answer_falls_back_to_the_planner_for_that_step(server: ModelServer, scene, reply,
                                                                      reason: str) -> None:
    _, inc = scene
    server.says(reply)
    d = llm(server, timeout_s=0.5).decide(inc, (), inc.opened_at)
    planned = PlannerReasoner().decide(inc, (), inc.opened_at)
    assert d.reasoner == "planner" and d.thought.startswith("[llm fallback: ") and reason in d.thought
    assert (d.tool, d.arguments) == (planned.tool, planned.arguments)


def test_a_response_driven_by_the_model_keeps_going_through_its_mistakes(server: ModelServer, scene) -> None:
    plant, inc = scene
    server.says(ok(completion("perception_fire_smoke", {"x": 13.0, "y": 10.2}, "Look.")),
                ok(completion("actuation_power_isolation", {"circuit_id": "circuit_nowhere"}, "Cut it.")),
                ok(b"garbage"),
                ok(completion("actuation_power_isolation", {"circuit_id": "circuit_cnc_a"}, "Cut the right one.")),
                ok(completion("finish", {"outcome": "unresolved"}, "Enough for a test.")))
    r = Response(inc, llm(server), default_orchestra(), plant.context())
    steps = r.step(inc.opened_at)
    assert [s.reasoner for s in steps] == ["llm", "llm", "planner", "llm", "llm"]
    assert steps[1].observation.startswith("error: no circuit 'circuit_nowhere'")
    assert steps[2].tool == "perception_depth_localize"  # the planner's next step, from the same history
    assert plant.circuits["circuit_cnc_a"].energized is False and r.outcome == "unresolved"
    history = server.requests[2][2]["messages"]
    tool_turns = [m for m in history if m["role"] == "tool"]
    assert len(tool_turns) == 2 and "no circuit 'circuit_nowhere'" in tool_turns[1]["content"]
    assert history[2]["tool_calls"][0]["function"] == {"name": "perception_fire_smoke",
                                                       "arguments": '{"x": 13.0, "y": 10.2}'}


def test_the_config_is_validated_and_the_endpoint_derived() -> None:
    assert LlmConfig(url="http://h:11434/v1", model="m").endpoint == "http://h:11434/v1/chat/completions"
    assert LlmConfig(url="http://h:8000", model="m").endpoint == "http://h:8000/v1/chat/completions"
    assert LlmConfig(url="https://h/v1/chat/completions/", model="m").endpoint == "https://h/v1/chat/completions"
    for bad in ({"url": "ftp://h", "model": "m"}, {"url": "http://", "model": "m"}, {"url": "http://h", "model": " "},
                {"url": "http://h", "model": "m", "timeout_s": 0}, {"url": "http://h", "model": "m", "temperature": 3}):
        with pytest.raises(ValueError):
            LlmConfig(**bad)


def test_the_factory_builds_each_reasoner_by_name(server: ModelServer) -> None:
    assert REASONERS == ("planner", "rule", "llm")
    assert make_reasoner("planner").name == "planner" and make_reasoner("rule").name == "rule"
    model = make_reasoner("llm", llm=LlmConfig(url=server.url, model="m"))
    assert model.name == "llm" and model.fallback.name == "planner"
    with pytest.raises(ValueError, match="needs an LlmConfig"):
        make_reasoner("llm")
    with pytest.raises(ValueError, match="unknown reasoner 'oracle'"):
        make_reasoner("oracle")
