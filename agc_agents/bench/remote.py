"""Guarding a batch against a remote model that fails.

- :func:`preflight`: one small query before the first episode; bad credentials, an
  unreachable server, a missing ``litellm`` or an unreadable cache are a
  :class:`PreflightError` (``agc-vln bench`` exits 2 with its message).
- :class:`LimitedClient`: one client shared by the threads of a batch, bounding requests
  in flight and per minute. It does not retry: the retry budget of a query is the inner
  client's alone (``vlm.retries``), so attempts never multiply across layers. A
  rate-limited reply makes every thread wait out the server's ``retry_after``.
- :class:`CircuitBreaker`: after ``threshold`` consecutive calls failed in transport,
  every query raises :class:`~agc_agents.bench.errors.CircuitOpen` with the last error,
  which ends the episode and stops the batch.
- :class:`FailureTally`: one episode's calls that got no answer, so that an episode whose calls
  mostly failed is recorded as ``vlm_unavailable`` instead of as the method's failure.

Only calls that got no answer count here (:func:`transport_failure`): a reply the model
got wrong (no JSON, a point off the image) is the method's result and is scored as such.
"""

from __future__ import annotations

import importlib.util
import inspect
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from agc_agents.bench.errors import CircuitOpen
from agc_agents.vlm.types import VLMClient, VLMReply

TRANSPORT_KINDS = frozenset(
    {
        "timeout",
        "rate_limited",
        "rate_limit",
        "connection",
        "unreachable",
        "server",
        "bad_request",
        "auth",
        "not_found",
        "malformed",
        "too_large",
        "missing_dependency",
    }
)
"""Error kinds of a call that got no answer from the model: no reply in time, refused or
dropped, 5xx, 4xx (bad key, unknown model), a response that is no chat completion, no
backend installed. Used where a reply does not say itself (``reply.answered``)."""

DEFAULT_BREAKER_THRESHOLD = 10
PREFLIGHT_TIMEOUT_S = 30.0


def failure_kind(reply: VLMReply) -> str | None:
    """The reply's error kind, or None for a usable reply."""
    if reply.error is None:
        return None if reply.parsed is not None else "no_parse"
    return str(getattr(reply.error, "kind", "error"))


def transport_failure(reply: VLMReply) -> str | None:
    """The error kind of a call that got no answer from the model (see
    :data:`TRANSPORT_KINDS`), or None: a usable reply, or one the model got wrong (no JSON,
    a point off the image), which is the method's result. A replay-cache miss counts as
    no answer (the request was not recorded)."""
    kind = failure_kind(reply)
    if kind is None:
        return None
    answered = getattr(reply, "answered", None)  # the VLM layer's own verdict, if it gives one
    if isinstance(answered, bool):
        return None if answered else kind
    return kind if kind in TRANSPORT_KINDS or kind == "replay_miss" else None


def error_text(reply: VLMReply, limit: int = 300) -> str:
    """``kind: message`` of a failed reply, scrubbed of credentials and cut to ``limit``."""
    from agc_agents.bench.executors import scrub

    kind = failure_kind(reply) or "ok"
    text = scrub(str(reply.error) if reply.error is not None else "no usable reply")
    text = " ".join(text.split())
    return f"{kind}: {text[:limit]}"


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

    def query(self, task: str, prompt: str, images: list[np.ndarray]) -> VLMReply:
        self._pace()
        with self._sem:
            with self._lock:
                self.in_flight += 1
                self.peak_in_flight = max(self.peak_in_flight, self.in_flight)
            try:
                reply = self.inner.query(task, prompt, images)
            finally:
                with self._lock:
                    self.in_flight -= 1
        if failure_kind(reply) in ("rate_limited", "rate_limit"):
            self._cool_down(reply)
        return reply


class CircuitBreaker(_Wrapper):
    """Wraps a client (shared by threads, or one per worker process): after
    ``threshold`` consecutive transport failures, this and every later query raises
    :class:`CircuitOpen` naming the count and the last error. A usable reply, or any
    answer the model gave, resets the count."""

    def __init__(self, inner: VLMClient, threshold: int = DEFAULT_BREAKER_THRESHOLD):
        if threshold < 1:
            raise ValueError("the circuit breaker's threshold must be >= 1")
        self.inner = inner
        self.model = inner.model
        self.threshold = threshold
        self.consecutive = 0
        self.last_error = ""
        self.open_message: str | None = None
        self._lock = threading.Lock()

    def query(self, task: str, prompt: str, images: list[np.ndarray]) -> VLMReply:
        if self.open_message is not None:
            raise CircuitOpen(self.open_message)
        reply = self.inner.query(task, prompt, images)
        kind = transport_failure(reply)
        with self._lock:
            if kind is not None and kind != "replay_miss":
                self.consecutive += 1
                self.last_error = error_text(reply)
                if self.consecutive >= self.threshold and self.open_message is None:
                    self.open_message = (
                        f"{self.consecutive} consecutive VLM calls to {self.model!r} failed; "
                        f"last error: {self.last_error}"
                    )
            else:
                self.consecutive = 0
        if self.open_message is not None:
            raise CircuitOpen(self.open_message)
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

    def query(self, task: str, prompt: str, images: list[np.ndarray]) -> VLMReply:
        reply = self.inner.query(task, prompt, images)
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


_HINTS = {
    "auth": "check the provider's API key variable (e.g. OPENAI_API_KEY, GEMINI_API_KEY)",
    "bad_request": "check the model name and the provider's API key variable "
    "(e.g. OPENAI_API_KEY, GEMINI_API_KEY)",
    "connection": "check that the server runs and that --api-base is its URL",
    "unreachable": "check that the server runs and that --api-base is its URL",
    "timeout": "the server took too long; check it, or raise --set vlm.timeout=SECONDS",
    "server": "the server answered with an error (5xx); check its logs",
}


def _probe_image() -> np.ndarray:
    img = np.full((96, 128, 3), 110, np.uint8)
    img[40:56, 56:72] = (200, 30, 30)
    return img


def preflight(spec: Any, timeout_s: float = PREFLIGHT_TIMEOUT_S) -> str | None:
    """Check that the VLM of ``spec`` (a :class:`~agc_agents.bench.runner.VLMSpec`) can
    answer before a batch starts. Returns a warning to show (the model answered, but not
    usably), or None; raises :class:`PreflightError` when it cannot be used.

    The probe is one ``locate_planar`` query about a small synthetic image, sent without
    retries and with a timeout of at most ``timeout_s``; it bypasses any cache.
    """
    from agc_agents.vlm import CachedClient, prompts

    for path, mode in ((spec.cache, "rw"), (spec.replay, "replay")):
        if not path:
            continue
        from pathlib import Path

        if mode == "replay" and not Path(path).is_file():
            raise PreflightError(f"--replay {path}: no such cache file")
        try:
            client = CachedClient(_OfflineStub(spec.model), path, mode=mode)
            len(client)
        except Exception as e:
            raise PreflightError(f"the VLM cache {path} is unreadable: {e}") from None
    if not spec.remote:
        return None
    if importlib.util.find_spec("litellm") is None:
        raise PreflightError(
            f"--vlm {spec.model} needs litellm, which is not installed: pip install 'agc-vln[vlm]'"
        )
    from agc_agents.vlm.litellm_client import LiteLLMClient

    options = dict(spec.options)
    options["retries"] = 0
    options["timeout"] = min(float(options.get("timeout", timeout_s)), timeout_s)
    try:
        client = LiteLLMClient(spec.model, api_base=spec.api_base, **options)
    except (TypeError, ValueError) as e:
        raise PreflightError(f"--vlm {spec.model}: {e}") from None
    image = _probe_image()
    reply = client.query("locate_planar", prompts.locate_planar(None, (128, 96)), [image])
    kind = transport_failure(reply)
    where = f" at {spec.api_base}" if spec.api_base else ""
    if kind is not None and kind not in ("rate_limited", "rate_limit"):
        hint = _HINTS.get(kind, "")
        raise PreflightError(
            f"--vlm {spec.model}{where} cannot be used: a test query failed "
            f"({error_text(reply)}){'; ' + hint if hint else ''}"
        )
    if failure_kind(reply) is not None:
        return (
            f"--vlm {spec.model}{where}: the test query's reply was not usable "
            f"({error_text(reply)})"
        )
    return None


class _OfflineStub:
    """Stands in for the inner client when only the cache file is being checked."""

    def __init__(self, model: str):
        self.model = model

    def query(self, task: str, prompt: str, images: list[np.ndarray]) -> VLMReply:
        raise RuntimeError("the cache check sends no query")
