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
    """Base of every VLM failure. ``raw`` keeps the model's text (may be empty)."""

    kind = "error"

    def __init__(self, message: str, raw: str = ""):
        super().__init__(message)
        self.raw = raw


class EmptyReply(VLMError):
    kind = "empty"


class NoJSON(VLMError):
    kind = "no_json"


class BadSchema(VLMError):
    """JSON was found but lacks the task's fields or has wrong types."""

    kind = "bad_schema"


class OutOfImage(VLMError):
    """A point lies outside the image (beyond the tolerance the parser allows)."""

    kind = "out_of_image"


class WrongCount(VLMError):
    """A path has too few waypoints to use."""

    kind = "wrong_count"


class Timeout(VLMError):
    kind = "timeout"


class RateLimited(VLMError):
    kind = "rate_limited"


class ConnectionFailed(VLMError):
    kind = "connection"


class ServerError(VLMError):
    kind = "server"


class ReplayMiss(VLMError):
    """Replay-only cache mode had no stored reply for this request."""

    kind = "replay_miss"


class BadRequest(VLMError):
    """The provider refused the request (4xx other than 429: bad key, unknown model,
    invalid parameters). Not retried."""

    kind = "bad_request"


ERROR_TYPES: dict[str, type[VLMError]] = {
    cls.kind: cls
    for cls in (
        VLMError,
        EmptyReply,
        NoJSON,
        BadSchema,
        OutOfImage,
        WrongCount,
        Timeout,
        RateLimited,
        ConnectionFailed,
        ServerError,
        ReplayMiss,
        BadRequest,
    )
}
"""Error class by ``kind`` (used to rebuild errors stored in the cache)."""

TRANSIENT_KINDS = frozenset({"timeout", "rate_limited", "connection", "server"})
"""Failure kinds of the transport, not of the model's answer: retried, and re-queried
(not served) by a read-write cache."""

PARSE_KINDS = frozenset({"empty", "no_json", "bad_schema", "out_of_image", "wrong_count"})
"""Failure kinds of the model's answer (the raw text is kept)."""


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
