"""Preflight: one tiny real query before a batch, and a clear sentence when it fails.

::

    from agc_agents.vlm import preflight

    result = preflight(LiteLLMClient("gemini/gemini-2.0-flash"))
    if not result.ok:
        print(result.message)    # e.g. "gemini/gemini-2.0-flash: bad or missing
        raise SystemExit(2)      #  credentials (auth): set GEMINI_API_KEY ..."

The query (a ``locate_planar`` prompt on a small grey image) goes to the innermost
client, past caches, limiters and breakers, with one attempt of at most ``timeout_s``
seconds. Any answer passes, usable or not (a model may well find no truck in a grey
square); a rate limit passes with a warning in the message. A replay-only cache passes
without asking anything. The failures it names (``result.kind``): ``auth`` (bad or
missing key), ``unreachable`` (refused, unknown host), ``missing_dependency`` (litellm
not installed, with the ``pip install`` line), ``not_found`` (unknown model),
``timeout``, ``config`` (the client cannot be built from the spec), and any other
error kind of :data:`~agc_agents.vlm.types.ERROR_KINDS`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from agc_agents.vlm import prompts
from agc_agents.vlm.redact import scrub
from agc_agents.vlm.types import VLMClient, VLMReply

PREFLIGHT_TIMEOUT_S = 30.0
_IMAGE = np.full((96, 128, 3), 128, np.uint8)


@dataclass(frozen=True)
class PreflightResult:
    """What the preflight query showed.

    Attributes:
        ok: the model answered (or a replay-only cache needs none): run the batch.
        kind: the failure's error kind (``"auth"``, ``"unreachable"``, ...), ``None`` if ok.
        message: one line for the user: what happened and what to do.
        model: the model string asked.
        latency_s: wall seconds the query took (0 when nothing was asked).
        reply: the reply of the query (``None`` when nothing was asked).
    """

    ok: bool
    kind: str | None
    message: str
    model: str
    latency_s: float = 0.0
    reply: VLMReply | None = None

    def __str__(self) -> str:
        return self.message


def preflight(
    client_or_spec: Any, timeout_s: float = PREFLIGHT_TIMEOUT_S, api_base: str | None = None
) -> PreflightResult:
    """Ask the model one tiny question; see the module docstring.

    Args:
        client_or_spec: a :class:`~agc_agents.vlm.types.VLMClient` (wrappers with an
            ``inner`` client are looked through), anything with a ``build()`` method that
            returns one (the bench's ``VLMSpec``), or a litellm model string
            (``"offline"`` for the offline responder).
        timeout_s: the longest the query may take.
        api_base: the server URL, with a model string.

    Never raises for a failing model or a bad spec: the result says what failed.
    """
    t0 = time.monotonic()
    try:
        client = _build(client_or_spec, api_base)
    except (TypeError, ValueError) as e:
        model = str(getattr(client_or_spec, "model", client_or_spec))
        msg = scrub(f"{model}: cannot build the VLM client: {e}")
        return PreflightResult(False, "config", msg, model)
    target, replay = _innermost(client)
    model = str(getattr(target, "model", "?"))
    if replay is not None:
        msg = f"{model}: answered from the replay-only cache {replay} (no model is asked)"
        return PreflightResult(True, None, msg, model)
    if hasattr(target, "with_budget"):  # litellm: one short attempt
        timeout = min(float(getattr(target, "timeout", timeout_s)), timeout_s)
        target = target.with_budget(timeout=timeout, retries=0, deadline_s=timeout_s)
    size = (_IMAGE.shape[1], _IMAGE.shape[0])
    try:
        reply = target.query("locate_planar", prompts.locate_planar(None, size), [_IMAGE])
    except Exception as e:  # a client that breaks its no-raise contract
        msg = scrub(f"{model}: the preflight query raised {type(e).__name__}: {e}")
        return PreflightResult(False, "error", msg[:600], model, time.monotonic() - t0)
    latency = time.monotonic() - t0
    kind = reply.error_kind
    where = getattr(target, "api_base", None)
    if reply.answered:
        note = "" if reply.ok else f" (the answer was not usable: {kind}; the batch will say)"
        msg = f"{model}: answered in {latency:.1f} s{note}"
        return PreflightResult(True, None, msg, model, latency, reply)
    if kind == "rate_limit":
        msg = (
            f"{model}: reachable but rate-limited (429): expect slow progress; "
            "lower the requests in flight or set a requests-per-minute limit"
        )
        return PreflightResult(True, None, msg, model, latency, reply)
    msg = _explain(kind or "error", model, where, timeout_s, str(reply.error or ""))
    return PreflightResult(False, kind, scrub(msg)[:600], model, latency, reply)


def _build(client_or_spec: Any, api_base: str | None) -> VLMClient:
    if isinstance(client_or_spec, str):
        if client_or_spec == "offline":
            from agc_agents.vlm.offline import OfflineVLM

            return OfflineVLM()
        from agc_agents.vlm.litellm_client import LiteLLMClient

        return LiteLLMClient(client_or_spec, api_base=api_base)
    if callable(getattr(client_or_spec, "query", None)):
        return client_or_spec
    build = getattr(client_or_spec, "build", None)
    if callable(build):
        return build()
    raise TypeError(
        f"expected a VLM client, a spec with build() or a model string, got {client_or_spec!r}"
    )


def _innermost(client: Any) -> tuple[Any, str | None]:
    """The client that really answers, or the replay-only cache that does."""
    seen = 0
    while seen < 16:
        seen += 1
        if getattr(client, "mode", None) == "replay" and hasattr(client, "path"):
            return client, str(client.path)
        inner = getattr(client, "inner", None)
        if inner is None or not callable(getattr(inner, "query", None)):
            return client, None
        client = inner
    return client, None


def _missing_keys(model: str) -> list[str]:
    try:
        from agc_agents.vlm.litellm_client import _import_litellm

        env = _import_litellm().validate_environment(model)
        return [str(k) for k in env.get("missing_keys") or []]
    except Exception:
        return []


def _explain(kind: str, model: str, where: str | None, timeout_s: float, error: str) -> str:
    server = where or "the provider"
    said = f" (said: {error[:300]})" if error else ""
    if kind == "auth":
        keys = _missing_keys(model)
        todo = f"set {' or '.join(keys)}" if keys else "check the provider's API key variable"
        return f"{model}: bad or missing credentials (auth): {todo} in the environment{said}"
    if kind == "unreachable":
        return (
            f"{model}: cannot connect to {server} (connection refused or unknown host): "
            f"check the api_base and that the server is running{said}"
        )
    if kind == "missing_dependency":
        return f'{model}: litellm is not installed: pip install "agc-vln[vlm]"'
    if kind == "not_found":
        return (
            f"{model}: {server} does not know this model (not_found): check the model "
            f"string (provider/model, e.g. openai/gpt-4o){said}"
        )
    if kind == "timeout":
        return f"{model}: no reply from {server} within {timeout_s:.0f} s (timeout){said}"
    return f"{model}: the preflight query failed ({kind}){said}"
