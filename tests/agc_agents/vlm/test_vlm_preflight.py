"""Preflight against real loopback servers: one clear sentence per way a setup is broken."""

import sys

import pytest

from agc_agents.vlm import (
    CachedClient,
    CircuitBreaker,
    LiteLLMClient,
    OfflineVLM,
    RecordingClient,
    preflight,
)
from agc_agents.vlm.testing import FaultServer, closed_port_url


def test_a_working_server_passes():
    with FaultServer("ok") as srv:
        result = preflight(LiteLLMClient("openai/agc-offline", api_base=srv.url))
    assert result.ok and result.kind is None and "answered" in result.message
    assert result.reply is not None and result.latency_s > 0


def test_a_missing_key_is_auth_and_names_the_variable(monkeypatch):
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    with FaultServer("ok", api_key="the-right-key-123") as srv:
        result = preflight("openai/agc-offline", api_base=srv.url)
    assert not result.ok and result.kind == "auth"
    assert "OPENAI_API_KEY" in result.message and "credentials" in result.message


def test_a_wrong_key_is_auth_and_not_echoed(monkeypatch):
    monkeypatch.setenv("OPENAI_API_KEY", "sk-wrong-key-0123456789abc")
    with FaultServer("echo", api_key="sk-right-key-0123456789abc") as srv:
        result = preflight(LiteLLMClient("openai/m", api_base=srv.url))
    assert result.kind == "auth" and "sk-wrong-key" not in result.message


def test_an_unreachable_server_says_so_quickly():
    url = closed_port_url()
    result = preflight(LiteLLMClient("openai/m", api_base=url, retries=5, deadline_s=300))
    assert not result.ok and result.kind == "unreachable"
    assert url in result.message and "running" in result.message
    assert result.reply.extra["attempts"] == 1  # one attempt, not the client's 6


def test_an_unknown_model_is_not_found():
    with FaultServer("not_found") as srv:
        result = preflight(LiteLLMClient("openai/gpt-nope", api_base=srv.url))
    assert result.kind == "not_found" and "model string" in result.message


def test_a_hanging_server_is_a_timeout_within_the_preflight_bound():
    with FaultServer("hang", hang_s=10.0) as srv:
        result = preflight(LiteLLMClient("openai/m", api_base=srv.url), timeout_s=1.0)
    assert result.kind == "timeout" and "within 1 s" in result.message
    assert result.latency_s < 1.0 + 2.0


def test_missing_litellm_gives_the_install_line(monkeypatch):
    from agc_agents.vlm import litellm_client

    monkeypatch.setattr(litellm_client, "_litellm", None)
    monkeypatch.setitem(sys.modules, "litellm", None)  # what an uninstalled package does
    result = preflight(LiteLLMClient("openai/gpt-4o", json_mode=False))
    assert result.kind == "missing_dependency"
    assert 'pip install "agc-vln[vlm]"' in result.message


def test_wrappers_are_looked_through_and_not_counted(tmp_path):
    with FaultServer("ok") as srv:
        inner = LiteLLMClient("openai/m", api_base=srv.url)
        breaker = CircuitBreaker(RecordingClient(CachedClient(inner, tmp_path / "c.sqlite")))
        result = preflight(breaker)
    assert result.ok and srv.calls == 1
    assert len(breaker.inner.inner) == 0  # the preflight answer is not cached
    assert breaker.inner.stats.calls == 0  # nor counted


def test_a_replay_cache_needs_no_model(tmp_path):
    dead = LiteLLMClient("openai/m", api_base=closed_port_url())
    replay = CachedClient(dead, tmp_path / "r.sqlite", "replay")
    result = preflight(replay)
    assert result.ok and "replay-only" in result.message


def test_a_spec_that_cannot_build_is_a_config_failure():
    class Spec:
        model = "openai/m"

        def build(self):
            return LiteLLMClient(self.model, temprature=0.2)  # a typo'd option

    result = preflight(Spec())
    assert not result.ok and result.kind == "config" and "temprature" in result.message


def test_the_offline_vlm_passes():
    assert preflight("offline").ok and preflight(OfflineVLM()).ok


@pytest.mark.parametrize("fault", ["garbage", "refusal"])
def test_an_unusable_answer_still_passes(fault):
    with FaultServer(fault) as srv:
        result = preflight(LiteLLMClient("openai/m", api_base=srv.url))
    assert result.ok and "not usable" in result.message


def test_a_rate_limit_passes_with_a_warning():
    with FaultServer("rate_limit") as srv:
        result = preflight(LiteLLMClient("openai/m", api_base=srv.url))
    assert result.ok and "rate-limited" in result.message
