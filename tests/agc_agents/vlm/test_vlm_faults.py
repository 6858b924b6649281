"""Every fault a remote model shows, through the real LiteLLMClient and a real loopback
server: each query ends within its budget, never raises, and names the fault."""

import time

import numpy as np
import pytest

from agc_agents.vlm import LiteLLMClient, prompts
from agc_agents.vlm.testing import EXPECTED_KIND, FAULTS, FaultServer, closed_port_url

IMG = np.full((96, 128, 3), 90, np.uint8)
PROMPT = prompts.locate("the red truck", (128, 96))
# One budget per query: 2 attempts of <= 1 s, all within 3 s (backoff included).
BUDGET = dict(timeout=1.0, retries=1, deadline_s=3.0, backoff_s=0.05)
MARGIN_S = 2.0  # scheduling on a busy 2-core machine; the bound is the budget, not speed


def _client(url):
    return LiteLLMClient("openai/agc-offline", api_base=url, json_mode=False, **BUDGET)


@pytest.fixture(scope="module", autouse=True)
def warm_litellm():
    """Import litellm and build its HTTP client once: seconds the budgets should not see."""
    with FaultServer("ok") as srv:
        assert LiteLLMClient("openai/m", api_base=srv.url).query("locate", PROMPT, [IMG]).ok


@pytest.mark.parametrize("fault", FAULTS)
def test_each_fault_is_bounded_and_classified(fault):
    with FaultServer(fault, hang_s=10.0, trickle_s=0.2) as srv:
        client = _client(srv.url)
        t0 = time.monotonic()
        reply = client.query("locate", PROMPT, [IMG])
        elapsed = time.monotonic() - t0
    assert reply.error_kind == EXPECTED_KIND[fault], (reply.error, reply.raw[:200])
    assert elapsed < BUDGET["deadline_s"] + MARGIN_S
    assert reply.extra["final"] and 1 <= reply.extra["attempts"] <= 2
    assert srv.calls == reply.extra["attempts"]  # no attempt hidden inside litellm
    transient = EXPECTED_KIND[fault] in ("timeout", "rate_limit", "server", "connection")
    # a trickling reply spends the whole budget in its first attempt
    assert reply.extra["attempts"] == (2 if transient and fault != "trickle" else 1)
    assert len(reply.raw) <= 100_000  # the 5 MB reply is not carried along


def test_unreachable_server_is_bounded_and_classified():
    client = _client(closed_port_url())
    t0 = time.monotonic()
    reply = client.query("locate", PROMPT, [IMG])
    assert reply.error_kind == "unreachable" and reply.extra["attempts"] == 2
    assert time.monotonic() - t0 < BUDGET["deadline_s"] + MARGIN_S


def test_the_deadline_cuts_retries_short():
    # 5 retries of 1 s each would take 6 s; the 2.5 s budget stops them
    with FaultServer("hang", hang_s=10.0) as srv:
        client = LiteLLMClient(
            "openai/m", api_base=srv.url, timeout=1.0, retries=5, deadline_s=2.5, backoff_s=0.05
        )
        t0 = time.monotonic()
        reply = client.query("locate", PROMPT, [IMG])
        elapsed = time.monotonic() - t0
    assert reply.error_kind == "timeout" and reply.extra["attempts"] == 2
    assert elapsed < 2.5 + MARGIN_S


def test_retry_after_is_honoured_then_success():
    with FaultServer(script=["rate_limit", "ok"]) as srv:
        client = LiteLLMClient("openai/agc-offline", api_base=srv.url, retries=2, backoff_s=0.01)
        reply = client.query("locate", PROMPT, [IMG])
    assert reply.ok and reply.extra["attempts"] == 2 and reply.extra["retry_after"] == 1.0
    assert reply.latency_s >= 1.0  # waited what the server asked, not the 0.01 s backoff


def test_rate_limit_without_retries_is_final():
    with FaultServer("rate_limit") as srv:
        reply = LiteLLMClient("openai/m", api_base=srv.url, retries=0).query(
            "locate", PROMPT, [IMG]
        )
    assert reply.error_kind == "rate_limit" and srv.calls == 1 and reply.extra["final"]


def test_5xx_and_dropped_connections_retried_4xx_not():
    with FaultServer(script=["server_error", "drop", "ok"]) as srv:
        reply = LiteLLMClient("openai/m", api_base=srv.url, retries=2, backoff_s=0.01).query(
            "locate", PROMPT, [IMG]
        )
    assert reply.ok and srv.calls == 3
    for fault in ("auth", "not_found", "bad_request"):
        with FaultServer(script=[fault, "ok"]) as srv:
            reply = LiteLLMClient("openai/m", api_base=srv.url, retries=2).query(
                "locate", PROMPT, [IMG]
            )
        assert reply.error_kind == EXPECTED_KIND[fault] and srv.calls == 1


def test_echoed_credentials_are_scrubbed(monkeypatch):
    monkeypatch.setenv("OPENAI_API_KEY", "sk-test-secret-value-0123456789")
    with FaultServer("echo", api_key="sk-test-secret-value-0123456789") as srv:
        reply = LiteLLMClient("openai/m", api_base=srv.url, retries=0).query(
            "locate", PROMPT, [IMG]
        )
    assert reply.error_kind == "no_json" and "you sent: Bearer" in reply.raw
    assert "sk-test-secret" not in reply.raw and "sk-test-secret" not in str(reply.error)
    assert "sk-test-secret" not in reply.error.raw


def test_a_wrong_key_is_auth_and_the_right_one_answers(monkeypatch):
    with FaultServer("ok", api_key="right-key-12345") as srv:
        monkeypatch.setenv("OPENAI_API_KEY", "wrong-key-12345")
        bad = _client(srv.url).query("locate", PROMPT, [IMG])
        monkeypatch.setenv("OPENAI_API_KEY", "right-key-12345")
        good = _client(srv.url).query("locate", PROMPT, [IMG])
    assert bad.error_kind == "auth" and "wrong-key" not in str(bad.error)
    assert good.ok, good.error


def test_missing_litellm_is_a_reply_with_the_install_hint(monkeypatch):
    import sys

    from agc_agents.vlm import litellm_client

    monkeypatch.setattr(litellm_client, "_litellm", None)
    monkeypatch.setitem(sys.modules, "litellm", None)  # what an uninstalled package does
    reply = LiteLLMClient("openai/m", json_mode=False).query("locate", PROMPT, [IMG])
    assert reply.error_kind == "missing_dependency"
    assert 'pip install "agc-vln[vlm]"' in str(reply.error)
