"""The VLM layer: any model through litellm, the offline responder, a replay cache.

``from agc_agents.vlm import LiteLLMClient, OfflineVLM, CachedClient, prompts, parse_reply``.
Every client's ``query(task, prompt, images)`` returns a :class:`VLMReply`; failures are
in ``reply.error``, never raised. See docs/vlm.md.
"""

from agc_agents.vlm import prompts
from agc_agents.vlm.cache import CachedClient, cache_key
from agc_agents.vlm.litellm_client import LiteLLMClient, encode_image
from agc_agents.vlm.offline import OfflineConfig, OfflineVLM
from agc_agents.vlm.parsing import extract_json_values, parse_reply
from agc_agents.vlm.stats import CallStats, RecordingClient, StatsByAgent
from agc_agents.vlm.types import (
    DRIVE_ACTIONS,
    TASKS,
    BadRequest,
    BadSchema,
    ConnectionFailed,
    EmptyReply,
    NoJSON,
    OutOfImage,
    RateLimited,
    ReplayMiss,
    ServerError,
    Timeout,
    VLMClient,
    VLMError,
    VLMReply,
    WrongCount,
)

__all__ = [
    "DRIVE_ACTIONS",
    "TASKS",
    "BadRequest",
    "BadSchema",
    "CachedClient",
    "CallStats",
    "ConnectionFailed",
    "EmptyReply",
    "LiteLLMClient",
    "NoJSON",
    "OfflineConfig",
    "OfflineVLM",
    "OutOfImage",
    "RateLimited",
    "RecordingClient",
    "ReplayMiss",
    "ServerError",
    "StatsByAgent",
    "Timeout",
    "VLMClient",
    "VLMError",
    "VLMReply",
    "WrongCount",
    "cache_key",
    "encode_image",
    "extract_json_values",
    "parse_reply",
    "prompts",
]
