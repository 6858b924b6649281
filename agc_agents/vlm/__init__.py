"""The VLM layer: any model through litellm, the offline responder, a replay cache.

``from agc_agents.vlm import LiteLLMClient, OfflineVLM, CachedClient, prompts, parse_reply``.
Every client's ``query(task, prompt, images)`` returns a :class:`VLMReply`; failures are
in ``reply.error`` (a stable ``reply.error_kind``), never raised. Before a batch,
:func:`preflight` asks the model once and says clearly what is wrong; a
:class:`CircuitBreaker` stops asking a model that keeps failing. See docs/vlm.md.
"""

from agc_agents.vlm import prompts
from agc_agents.vlm.breaker import CircuitBreaker, CircuitOpen
from agc_agents.vlm.cache import CachedClient, CacheError, cache_key
from agc_agents.vlm.litellm_client import LiteLLMClient, encode_image
from agc_agents.vlm.offline import OfflineConfig, OfflineVLM
from agc_agents.vlm.parsing import MAX_REPLY_CHARS, extract_json_values, parse_reply
from agc_agents.vlm.preflight import PreflightResult, preflight
from agc_agents.vlm.redact import scrub
from agc_agents.vlm.stats import CallStats, RecordingClient, StatsByAgent
from agc_agents.vlm.types import (
    ANSWER_KINDS,
    DRIVE_ACTIONS,
    ERROR_KINDS,
    TASKS,
    TRANSIENT_KINDS,
    AnswerError,
    AuthError,
    BadRequest,
    BadSchema,
    ConnectionFailed,
    EmptyReply,
    Malformed,
    MissingDependency,
    ModelNotFound,
    NoJSON,
    OutOfImage,
    RateLimited,
    Refusal,
    ReplayMiss,
    ServerError,
    Timeout,
    TooLarge,
    Unreachable,
    VLMClient,
    VLMError,
    VLMReply,
    WrongCount,
)

__all__ = [
    "ANSWER_KINDS",
    "DRIVE_ACTIONS",
    "ERROR_KINDS",
    "MAX_REPLY_CHARS",
    "TASKS",
    "TRANSIENT_KINDS",
    "AnswerError",
    "AuthError",
    "BadRequest",
    "BadSchema",
    "CacheError",
    "CachedClient",
    "CallStats",
    "CircuitBreaker",
    "CircuitOpen",
    "ConnectionFailed",
    "EmptyReply",
    "LiteLLMClient",
    "Malformed",
    "MissingDependency",
    "ModelNotFound",
    "NoJSON",
    "OfflineConfig",
    "OfflineVLM",
    "OutOfImage",
    "PreflightResult",
    "RateLimited",
    "RecordingClient",
    "Refusal",
    "ReplayMiss",
    "ServerError",
    "StatsByAgent",
    "Timeout",
    "TooLarge",
    "Unreachable",
    "VLMClient",
    "VLMError",
    "VLMReply",
    "WrongCount",
    "cache_key",
    "encode_image",
    "extract_json_values",
    "parse_reply",
    "preflight",
    "prompts",
    "scrub",
]
