"""The VLM layer's shared types: tasks, replies, errors, and the client protocol.

Every backend (litellm, the offline responder, the cache) returns a :class:`VLMReply`;
failures are carried in ``reply.error`` (a :class:`VLMError` subclass), never raised
into an episode.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

TASKS = ("locate", "locate_planar", "plan_path", "drive_fpv")
"""``locate``: 3D-SPF, ``{"point": [u, v], "height": -1|0|1}``; ``locate_planar``: SPF,
``{"point": [u, v]}``; ``plan_path``: ``{"waypoints": [[u, v], ...]}`` (10 points);
``drive_fpv``: ``{"action": one of DRIVE_ACTIONS}``."""

DRIVE_ACTIONS = (
    "forward",
    "forward_left",
    "forward_right",
    "reverse",
    "reverse_left",
    "reverse_right",
    "stop",
)


class VLMError(Exception):
    """Base of every VLM failure. ``raw`` keeps the model's text (may be empty).

    ``kind`` is a stable short name (see :data:`ERROR_KINDS`), what statistics, records
    and circuit breakers count by.
    """

    kind = "error"

    def __init__(self, message: str, raw: str = ""):
        super().__init__(message)
        self.raw = raw

    def __reduce__(self):  # picklable across worker processes with its raw text
        return (type(self), (str(self), self.raw))


class AnswerError(VLMError):
    """The model answered, but not usably: the answer is kept (cached, replayed)."""


class EmptyReply(AnswerError):
    kind = "empty"


class NoJSON(AnswerError):
    kind = "no_json"


class BadSchema(AnswerError):
    """JSON was found but lacks the task's fields or has wrong types."""

    kind = "bad_schema"


class OutOfImage(AnswerError):
    """A point lies outside the image (beyond the tolerance the parser allows)."""

    kind = "out_of_image"


class WrongCount(AnswerError):
    """A path has too few waypoints to use."""

    kind = "wrong_count"


class Refusal(AnswerError):
    """The model declined to answer (an OpenAI-style ``refusal``, a content-policy block)."""

    kind = "refusal"


class Timeout(VLMError):
    """No reply within the attempt's timeout (or the query's budget ran out)."""

    kind = "timeout"


class RateLimited(VLMError):
    """HTTP 429: the provider asks to slow down (``extra["retry_after"]`` when it said)."""

    kind = "rate_limit"


class Unreachable(VLMError):
    """No connection at all: refused, DNS failure, no route (a wrong ``api_base``)."""

    kind = "unreachable"


class ConnectionFailed(VLMError):
    """The connection was made but broke: dropped or reset before a full reply."""

    kind = "connection"


class ServerError(VLMError):
    """HTTP 5xx."""

    kind = "server"


class AuthError(VLMError):
    """Bad or missing credentials (HTTP 401 / 403, no key in the environment)."""

    kind = "auth"


class ModelNotFound(VLMError):
    """The provider does not know the model (HTTP 404)."""

    kind = "not_found"


class BadRequest(VLMError):
    """The provider refused the request (another 4xx: invalid parameters, unencodable
    images). Not retried."""

    kind = "bad_request"


class TooLarge(VLMError):
    """The request (HTTP 413, context window) or the reply (over
    :data:`~agc_agents.vlm.parsing.MAX_REPLY_CHARS`) is too large."""

    kind = "too_large"


class Malformed(VLMError):
    """The server's response is not a chat completion (not JSON, no choices)."""

    kind = "malformed"


class MissingDependency(VLMError):
    """The backend's package is not installed (``pip install "agc-vln[vlm]"``)."""

    kind = "missing_dependency"


class ReplayMiss(VLMError):
    """Replay-only cache mode had no stored reply for this request."""

    kind = "replay_miss"


ERROR_TYPES: dict[str, type[VLMError]] = {
    cls.kind: cls
    for cls in (
        VLMError,
        EmptyReply,
        NoJSON,
        BadSchema,
        OutOfImage,
        WrongCount,
        Refusal,
        Timeout,
        RateLimited,
        Unreachable,
        ConnectionFailed,
        ServerError,
        AuthError,
        ModelNotFound,
        BadRequest,
        TooLarge,
        Malformed,
        MissingDependency,
        ReplayMiss,
    )
}
"""Error class by ``kind`` (used to rebuild errors stored in the cache)."""

ERROR_KINDS = tuple(ERROR_TYPES)
"""Every ``kind`` a reply's error can have (stable names)."""

TRANSIENT_KINDS = frozenset({"timeout", "rate_limit", "unreachable", "connection", "server"})
"""Failure kinds of the transport that may pass: retried within the query's budget."""

ANSWER_KINDS = frozenset(cls.kind for cls in ERROR_TYPES.values() if issubclass(cls, AnswerError))
"""Failure kinds of the model's answer (the raw text is kept; the cache stores them)."""

PARSE_KINDS = ANSWER_KINDS - {"refusal"}
"""Failure kinds of parsing the model's text."""


@dataclass
class VLMReply:
    """What a query returned.

    Attributes:
        task: the task asked.
        parsed: the validated JSON object (None on failure).
        raw: the model's text, as sent.
        latency_s: wall-clock seconds the call took (0 for cache hits).
        prompt_tokens, completion_tokens, cost_usd: usage as reported (0 when unknown).
        error: the failure, or None.
        model: the model string that answered.
        cached: whether it came from the cache.
    """

    task: str
    parsed: dict[str, Any] | None = None
    raw: str = ""
    latency_s: float = 0.0
    prompt_tokens: int = 0
    completion_tokens: int = 0
    cost_usd: float = 0.0
    error: VLMError | None = None
    model: str = ""
    cached: bool = False
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.error is None and self.parsed is not None

    @property
    def error_kind(self) -> str | None:
        """``None`` for a usable reply, else the error's ``kind`` (``"no_parse"`` when a
        client left ``parsed`` empty without saying why)."""
        if self.ok:
            return None
        return self.error.kind if self.error is not None else "no_parse"

    @property
    def answered(self) -> bool:
        """Whether the model answered at all (usable or not): not a transport failure."""
        return self.ok or isinstance(self.error, AnswerError)


@runtime_checkable
class VLMClient(Protocol):
    """Anything that answers a task's prompt about images.

    ``images`` are uint8 RGB arrays (H, W, 3). Implementations never raise for model
    failures: they return a reply whose ``error`` is set.

    ``seed`` is the request's sampling seed, as the OpenAI API's ``seed`` field: a
    backend that samples (temperature > 0) draws its answer from it, so the same
    request with the same seed gets the same answer where the backend honours it;
    ``None`` leaves the choice to the backend. The agents send one per call, derived
    from the episode's seed (:func:`agc_agents.latency.call_seed`).
    """

    model: str

    def query(
        self, task: str, prompt: str, images: list[np.ndarray], seed: int | None = None
    ) -> VLMReply: ...


def inner_cache_params(client: Any) -> dict[str, Any]:
    """``client.cache_params()`` as a new dict, or ``{}`` for a client without them: what a
    wrapper (cache, breaker, call counter) reports so that a cache around it keys alike."""
    fn = getattr(client, "cache_params", None)
    return dict(fn()) if callable(fn) else {}
