"""The circuit breaker: opens after N failed calls in a row, on a real failing server."""

import pickle
import threading

import numpy as np
import pytest

from agc_agents.vlm import CircuitBreaker, CircuitOpen, LiteLLMClient, VLMReply, prompts
from agc_agents.vlm.testing import FaultServer
from agc_agents.vlm.types import NoJSON, ServerError

IMG = np.full((48, 64, 3), 90, np.uint8)
PROMPT = prompts.locate_planar(None, (64, 48))


def test_opens_after_n_failures_with_the_last_error(monkeypatch):
    monkeypatch.setenv("OPENAI_API_KEY", "sk-live-secret-0123456789")
    with FaultServer("server_error") as srv:
        breaker = CircuitBreaker(LiteLLMClient("openai/m", api_base=srv.url, retries=0), 3)
        for _ in range(3):
            assert breaker.query("locate_planar", PROMPT, [IMG]).error_kind == "server"
        assert breaker.is_open and srv.calls == 3
        with pytest.raises(CircuitOpen, match="3 VLM calls in a row failed; last: server") as e:
            breaker.query("locate_planar", PROMPT, [IMG])
        assert srv.calls == 3  # the open circuit asks nobody
    assert e.value.failures == 3 and "sk-live" not in str(e.value)


class Scripted:
    """Replies from a list (a client double for counting policy; the HTTP path is above)."""

    model = "scripted"

    def __init__(self, replies):
        self.replies = list(replies)

    def query(self, task, prompt, images, seed=None):
        return self.replies.pop(0)


OK = VLMReply("locate_planar", parsed={"point": [1, 2]})
JUNK = VLMReply("locate_planar", raw="??", error=NoJSON("no JSON", "??"))
DOWN = VLMReply("locate_planar", error=ServerError("500 Bearer sk-abcdefghijklmnop"))


def test_answers_reset_the_count_and_bad_answers_are_not_outages():
    breaker = CircuitBreaker(Scripted([DOWN, DOWN, OK, DOWN, JUNK, DOWN, DOWN]), threshold=3)
    for _ in range(7):
        breaker.query("locate_planar", PROMPT, [IMG])
    assert not breaker.is_open and breaker.consecutive_failures == 2
    assert "sk-abc" not in breaker.last_error and breaker.last_error.startswith("server:")


def test_reset_closes_it_again():
    breaker = CircuitBreaker(Scripted([DOWN, OK]), threshold=1)
    breaker.query("locate_planar", PROMPT, [IMG])
    with pytest.raises(CircuitOpen):
        breaker.check()
    breaker.reset()
    assert breaker.query("locate_planar", PROMPT, [IMG]).ok


def test_threads_share_one_count():
    breaker = CircuitBreaker(Scripted([DOWN] * 40), threshold=40)
    threads = [
        threading.Thread(target=lambda: [breaker.query("t", "p", []) for _ in range(10)])
        for _ in range(4)
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert breaker.consecutive_failures == 40 and breaker.is_open


def test_circuit_open_crosses_processes():
    e = pickle.loads(pickle.dumps(CircuitOpen(5, "auth: bad key")))
    assert e.failures == 5 and "auth: bad key" in str(e)
    with pytest.raises(ValueError):
        CircuitBreaker(Scripted([]), threshold=0)
