"""A circuit breaker: stop asking a model that keeps failing.

``CircuitBreaker(client, threshold=10)`` passes queries through and counts failed calls
in a row. A failed call is one the transport or the account failed (any error kind but
the model's own unusable answers, :data:`~agc_agents.vlm.types.ANSWER_KINDS`: a model
that answers badly is a result, not an outage). A usable reply or an answer resets the
count. After ``threshold`` failures in a row the circuit is open:
:attr:`CircuitBreaker.is_open` is true and every later :meth:`CircuitBreaker.query`
raises :class:`CircuitOpen` (the inner client is not asked again) with the last error's
scrubbed text, until :meth:`CircuitBreaker.reset`. No half-open
state, no timers: a batch that sees it open stops and says why.

The count lives in the process: with worker processes each worker has its own.
"""

from __future__ import annotations

import threading
from typing import Any

import numpy as np

from agc_agents.vlm.redact import scrub
from agc_agents.vlm.types import VLMClient, VLMReply, inner_cache_params

DEFAULT_THRESHOLD = 10


class CircuitOpen(RuntimeError):
    """Raised by :meth:`CircuitBreaker.query` once the circuit is open. ``failures`` is
    the run of failed calls, ``last_error`` the last failure as ``"kind: message"``
    (scrubbed)."""

    def __init__(self, failures: int, last_error: str):
        super().__init__(failures, last_error)
        self.failures = failures
        self.last_error = last_error

    def __str__(self) -> str:
        return f"circuit open: {self.failures} VLM calls in a row failed; last: {self.last_error}"


class CircuitBreaker:
    """A :class:`~agc_agents.vlm.types.VLMClient` wrapper that opens after ``threshold``
    failed calls in a row (thread-safe; see the module docstring for the policy).

    Attributes:
        consecutive_failures: failed calls since the last answer.
        last_error: ``"kind: message"`` of the last failure (scrubbed), or ``None``.
        is_open: whether :meth:`query` now raises :class:`CircuitOpen`.
    """

    def __init__(self, inner: VLMClient, threshold: int = DEFAULT_THRESHOLD):
        if threshold < 1:
            raise ValueError(f"threshold must be >= 1, got {threshold}")
        self.inner = inner
        self.model = inner.model
        self.threshold = int(threshold)
        self.consecutive_failures = 0
        self.last_error: str | None = None
        self._lock = threading.Lock()

    @property
    def is_open(self) -> bool:
        return self.consecutive_failures >= self.threshold

    def check(self) -> None:
        """Raise :class:`CircuitOpen` if the circuit is open."""
        with self._lock:
            if self.is_open:
                raise CircuitOpen(self.consecutive_failures, self.last_error or "?")

    def record(self, reply: VLMReply) -> None:
        """Count one reply (``query`` does this; for replies obtained elsewhere)."""
        with self._lock:
            if reply.answered:
                self.consecutive_failures = 0
                return
            self.consecutive_failures += 1
            err = reply.error
            text = f"{reply.error_kind}: {err}" if err is not None else str(reply.error_kind)
            self.last_error = scrub(text)[:500]

    def reset(self) -> None:
        """Close the circuit again (count from zero)."""
        with self._lock:
            self.consecutive_failures = 0
            self.last_error = None

    def cache_params(self) -> dict[str, Any]:
        """The inner client's cache parameters (so a cache around this one keys alike)."""
        return inner_cache_params(self.inner)

    def query(
        self, task: str, prompt: str, images: list[np.ndarray], seed: int | None = None
    ) -> VLMReply:
        """The inner client's reply, counted; :class:`CircuitOpen` once open."""
        self.check()
        reply = self.inner.query(task, prompt, images, seed=seed)
        self.record(reply)
        return reply
