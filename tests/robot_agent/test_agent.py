"""The agent's reasoner flags: --reasoner picks it, the llm one needs a validated endpoint."""

from __future__ import annotations

from pathlib import Path

import pytest

from robot_agent.agent import Agent, parse_args
from shared.facility import load_facility
from shared.transport import TransportConfig, open_session


def _error(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    with pytest.raises(SystemExit):
        parse_args(["--id", "g1_0", *argv])
    return capsys.readouterr().err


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
        config, _ = parse_args(["--id", "g1_0", "--no-perception", "--state-dir", str(tmp_path), *argv])
        with open_session(TransportConfig()) as session:
            agent = Agent(config, load_facility(config.facility), session)
            try:
                assert agent.responder.reasoner.name == name
                assert agent.responder.budget.calls_per_tick == calls  # a model call may block: one per tick
                assert agent.bms is None and not agent.responder.context.bms.request("status").ok  # no key: NoBms
            finally:
                agent.close()
