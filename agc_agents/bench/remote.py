"""Guarding a batch against a remote model that fails (the bench's side; the VLM layer
gives the pieces: :func:`agc_agents.vlm.preflight`, :class:`agc_agents.vlm.CircuitBreaker`,
stable error kinds and ``reply.answered``).

- :func:`preflight`: the VLM layer's preflight query before the first episode, plus the
  run's cache files; a model that cannot be used is a :class:`PreflightError`
  (``agc-vln bench`` exits 2 with its message).
- :class:`LimitedClient`: one client shared by the threads of a batch, bounding requests
  in flight and per minute. It does not retry: the retry budget of a query is the inner
  client's alone (``vlm.retries``, ``vlm.deadline_s``), so attempts never multiply
  across layers. A rate-limited reply makes every thread wait out its ``retry_after``.
- :class:`FailureTally`: one episode's calls that got no answer, so that an episode whose
  calls mostly failed is recorded as ``vlm_unavailable`` instead of as the method's
  failure.

Only calls that got no answer count here (:func:`transport_failure`): a reply the model
got wrong (no JSON, a point off the image) is the method's result and is scored as such.
"""

from __future__ import annotations

import inspect
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from agc_agents.vlm.redact import scrub
from agc_agents.vlm.types import ANSWER_KINDS, VLMClient, VLMReply


def transport_failure(reply: VLMReply) -> str | None:
    """The error kind of a call that got no answer from the model (refused, timed out,
    5xx, bad credentials, a replay-cache miss...), or None: a usable reply, or one the
    model got wrong (no JSON, a point off the image), which is the method's result."""
    if reply.ok or reply.answered:
        return None
    return reply.error_kind


def is_transport_kind(kind: str) -> bool:
    """Whether a failure kind counted in a record's VLM stats is a call without answer."""
    return kind not in ANSWER_KINDS


def error_text(reply: VLMReply, limit: int = 300) -> str:
    """``kind: message`` of a failed reply, scrubbed of credentials and cut to ``limit``."""
    text = scrub(str(reply.error) if reply.error is not None else "no usable reply")
    return f"{reply.error_kind or 'ok'}: {' '.join(text.split())[:limit]}"


class _Wrapper:
    """Forwards every attribute but ``query`` to the wrapped client."""

    inner: Any

    def __getattr__(self, name: str) -> Any:
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)


class LimitedClient(_Wrapper):
    """A VLM client shared by threads: at most ``max_in_flight`` requests at once and at
    most ``rpm`` requests per minute (None: unlimited). After a rate-limited reply, new
    requests wait ``retry_after`` seconds (from the reply, else ``backoff_s``); the
    reply itself is returned as it is (no retry here)."""

    def __init__(
        self,
        inner: VLMClient,
        max_in_flight: int = 4,
        rpm: float | None = None,
        backoff_s: float = 2.0,
        max_backoff_s: float = 60.0,
        sleep: Callable[[float], None] = time.sleep,
    ):
        if max_in_flight < 1:
            raise ValueError("max_in_flight must be >= 1")
        if rpm is not None and not rpm > 0:
            raise ValueError("rpm must be > 0")
        self.inner = inner
        self.model = inner.model
        self.max_in_flight = max_in_flight
        self.rpm = rpm
        self.backoff_s = backoff_s
        self.max_backoff_s = max_backoff_s
        self._sleep = sleep
        self._sem = threading.BoundedSemaphore(max_in_flight)
        self._lock = threading.Lock()
        self._next_slot = 0.0
        self.in_flight = 0
        self.peak_in_flight = 0
        self.rate_limited = 0

    def _pace(self) -> None:
        with self._lock:
            now = time.monotonic()
            slot = max(now, self._next_slot)
            if self.rpm:
                self._next_slot = slot + 60.0 / self.rpm
        if slot > now:
            self._sleep(slot - now)

    def _cool_down(self, reply: VLMReply) -> None:
        wait = reply.extra.get("retry_after") if isinstance(reply.extra, dict) else None
        try:
            wait = float(wait) if wait is not None else self.backoff_s
        except (TypeError, ValueError):
            wait = self.backoff_s
        wait = min(self.max_backoff_s, max(0.0, wait))
        with self._lock:
            self.rate_limited += 1
            self._next_slot = max(self._next_slot, time.monotonic() + wait)

    def query(
        self, task: str, prompt: str, images: list[np.ndarray], seed: int | None = None
    ) -> VLMReply:
        self._pace()
        with self._sem:
            with self._lock:
                self.in_flight += 1
                self.peak_in_flight = max(self.peak_in_flight, self.in_flight)
            try:
                reply = self.inner.query(task, prompt, images, seed=seed)
            finally:
                with self._lock:
                    self.in_flight -= 1
        if reply.error_kind == "rate_limit":
            self._cool_down(reply)
        return reply


class FailureTally(_Wrapper):
    """Counts one episode's calls and those that got no answer from the model
    (:func:`transport_failure`), keeping the last such error's text."""

    def __init__(self, inner: VLMClient):
        self.inner = inner
        self.model = getattr(inner, "model", "")
        self.calls = 0
        self.unavailable: dict[str, int] = {}
        self.last_error = ""
        self._lock = threading.Lock()

    def query(
        self, task: str, prompt: str, images: list[np.ndarray], seed: int | None = None
    ) -> VLMReply:
        reply = self.inner.query(task, prompt, images, seed=seed)
        kind = transport_failure(reply)
        with self._lock:
            self.calls += 1
            if kind is not None:
                self.unavailable[kind] = self.unavailable.get(kind, 0) + 1
                self.last_error = error_text(reply)
        return reply

    @property
    def n_unavailable(self) -> int:
        return sum(self.unavailable.values())

    def verdict(self) -> str | None:
        """Why the episode says nothing about the method (most calls failed in transport),
        or None."""
        if not self.calls or 2 * self.n_unavailable <= self.calls:
            return None
        kinds = ", ".join(f"{k} {v}" for k, v in sorted(self.unavailable.items()))
        return (
            f"the VLM was unavailable: {self.n_unavailable} of {self.calls} calls failed "
            f"({kinds}); last error: {self.last_error}"
        )


# -- preflight ---------------------------------------------------------------------------------


class PreflightError(ValueError):
    """The model cannot be used; the message says why and what to do."""


def client_options(model: str) -> tuple[str, ...]:
    """The keyword options the client of ``model`` takes (``vlm.KEY`` settings)."""
    from agc_agents.vlm.litellm_client import LiteLLMClient
    from agc_agents.vlm.offline import OfflineVLM

    cls = OfflineVLM if model == "offline" else LiteLLMClient
    skip = {"self", "model", "api_base"}
    return tuple(p for p in inspect.signature(cls.__init__).parameters if p not in skip)


def check_options(model: str, options: dict[str, Any]) -> None:
    """Raise ``ValueError`` naming the first ``vlm.KEY`` the client does not take."""
    known = client_options(model)
    for key in options:
        if key not in known:
            client = "the offline VLM" if model == "offline" else "LiteLLMClient"
            raise ValueError(f"vlm.{key}: not an option of {client}; options: {', '.join(known)}")


def preflight(spec: Any) -> str | None:
    """Check the VLM of ``spec`` (a :class:`~agc_agents.bench.runner.VLMSpec`) before a
    batch: its ``--replay`` / ``--cache`` file must be readable, and a remote model must
    answer one test query (:func:`agc_agents.vlm.preflight`, past every cache). Returns a
    note to show (it answered, but not usably, or it is rate-limited), or None; raises
    :class:`PreflightError` when the batch could not work."""
    from agc_agents.vlm import CacheError
    from agc_agents.vlm import preflight as ask

    if spec.replay and not Path(spec.replay).is_file():
        raise PreflightError(f"--replay {spec.replay}: no such cache file")
    if not (spec.remote or spec.cache or spec.replay):
        return None  # the offline responder: nothing can be down
    try:
        if not spec.remote:  # only the cache file to check
            client = spec.build()
            len(client)
            return None
        result = ask(spec)
    except Exception as e:  # CacheError, or SQLite's own error before the VLM layer's
        if isinstance(e, CacheError) or type(e).__module__.startswith("sqlite3"):
            raise PreflightError(str(e)) from None
        raise
    if not result.ok:
        where = f" (--api-base {spec.api_base})" if spec.api_base else ""
        raise PreflightError(f"--vlm {spec.model}{where} cannot be used: {result.message}")
    reply = result.reply
    if reply is not None and (not reply.ok or reply.error_kind == "rate_limit"):
        return f"preflight: {result.message}"
    return None
