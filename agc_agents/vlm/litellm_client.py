"""Any vision-language model litellm reaches: Gemini, OpenAI, vLLM, Ollama, ...

litellm is imported lazily on the first query (it takes seconds to import), with the
remote cost-map fetch off and its own retries off. One budget bounds a whole query: at
most ``retries + 1`` attempts of at most ``timeout`` seconds each, all within
``deadline_s`` seconds including the waits between them (exponential backoff, or the
provider's ``Retry-After``). Only transient failures are retried (``timeout``,
``rate_limit``, ``server``, ``connection``, ``unreachable``); wrappers such as the
bench's ``LimitedClient`` add no retries of their own. The deadline holds even when a
server trickles its reply (each read within its timeout): the attempt is abandoned.

Every failure is classified into a stable ``kind`` on ``reply.error`` (see
:data:`~agc_agents.vlm.types.ERROR_KINDS`): ``auth`` (bad or missing key), ``unreachable``
(refused, DNS), ``connection`` (dropped), ``timeout``, ``rate_limit`` (429), ``server``
(5xx), ``not_found`` (unknown model), ``bad_request`` (other 4xx), ``too_large`` (413,
context window, or a reply over the cap), ``malformed`` (the response is not a chat
completion), ``missing_dependency`` (no litellm), ``refusal``, and the parser's kinds.
API keys come only from the environment variables litellm reads (``GEMINI_API_KEY``,
``OPENAI_API_KEY``, ...); this module never logs or stores them, and scrubs every reply
text and error message it returns (:func:`~agc_agents.vlm.redact.scrub`).
"""

from __future__ import annotations

import base64
import contextlib
import contextvars
import copy
import os
import socket
import threading
import time
from typing import Any

import numpy as np

from agc_agents.vlm.parsing import MAX_REPLY_CHARS, parse_reply
from agc_agents.vlm.prompts import parse_prompt
from agc_agents.vlm.redact import is_secret_param, scrub
from agc_agents.vlm.types import (
    TASKS,
    TRANSIENT_KINDS,
    AuthError,
    BadRequest,
    ConnectionFailed,
    Malformed,
    MissingDependency,
    ModelNotFound,
    RateLimited,
    Refusal,
    ServerError,
    Timeout,
    TooLarge,
    Unreachable,
    VLMError,
    VLMReply,
)

__all__ = ["LiteLLMClient", "classify_exception", "encode_image", "is_secret_param"]

INSTALL_HINT = 'pip install "agc-vln[vlm]"'
_import_lock = threading.Lock()
_litellm: Any = None


def _import_litellm() -> Any:
    global _litellm
    with _import_lock:
        if _litellm is None:
            os.environ.setdefault("LITELLM_LOCAL_MODEL_COST_MAP", "True")
            import litellm

            litellm.suppress_debug_info = True
            _litellm = litellm
    return _litellm


def encode_image(image: np.ndarray, quality: int = 85) -> str:
    """A ``data:image/jpeg;base64,...`` URL of an RGB uint8 image."""
    import cv2

    img = np.asarray(image)
    if img.dtype != np.uint8 or img.ndim not in (2, 3):
        raise ValueError(f"expected a uint8 (H, W) or (H, W, 3) image, got {img.dtype} {img.shape}")
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise ValueError("JPEG encoding failed")
    return "data:image/jpeg;base64," + base64.b64encode(buf.tobytes()).decode("ascii")


def _chain(exc: BaseException) -> list[BaseException]:
    """The exception and its causes (litellm wraps openai wraps httpx wraps the socket)."""
    out: list[BaseException] = []
    e: BaseException | None = exc
    while e is not None and len(out) < 12 and e not in out:
        out.append(e)
        e = e.__cause__ or e.__context__
    return out


def _named(chain: list[BaseException], *names: str) -> bool:
    return any(type(e).__name__ in names for e in chain)


def classify_exception(exc: BaseException) -> VLMError:
    """Map a litellm / openai / httpx exception to this package's error types (the
    message is scrubbed of credentials and shortened)."""
    text = str(exc).split("Traceback (most recent call last)")[0].strip()  # litellm adds one
    msg = scrub(f"{type(exc).__name__}: {text}")[:500]
    if isinstance(exc, ImportError):
        return MissingDependency(f"litellm is not installed ({exc}): {INSTALL_HINT}")
    chain = _chain(exc)
    low = msg.lower()
    if any(isinstance(e, (ConnectionRefusedError, socket.gaierror)) for e in chain) or _named(
        chain, "ConnectError", "ConnectTimeout"
    ):
        return Unreachable(msg)
    status = getattr(exc, "status_code", None)
    status = status if isinstance(status, int) else None
    if _named(chain, "Timeout", "APITimeoutError", "ReadTimeout", "WriteTimeout", "PoolTimeout"):
        return Timeout(msg)
    if _named(chain, "RateLimitError") or status == 429:
        return RateLimited(msg)
    if _named(chain, "AuthenticationError", "PermissionDeniedError") or status in (401, 403):
        return AuthError(msg)
    if "missing credentials" in low or ("api_key" in low and "environment variable" in low):
        return AuthError(msg)  # no key configured
    if _named(chain, "NotFoundError") or status == 404:
        return ModelNotFound(msg)
    if _named(chain, "ContextWindowExceededError") or status == 413:
        return TooLarge(msg)
    if _named(chain, "ContentPolicyViolationError"):
        return Refusal(msg)
    if _named(chain, "JSONDecodeError", "APIResponseValidationError", "ValidationError"):
        return Malformed(msg)
    if _named(chain, "RemoteProtocolError", "ReadError", "WriteError", "APIConnectionError") or any(
        isinstance(e, (ConnectionError, EOFError)) for e in chain
    ):
        return ConnectionFailed(msg)
    if status is not None and status >= 500:
        return ServerError(msg)
    if status is not None and 400 <= status < 500:
        return BadRequest(msg)
    if _named(chain, "BadRequestError", "UnprocessableEntityError", "UnsupportedParamsError"):
        return BadRequest(msg)
    return ServerError(msg)


def _retry_after(exc: BaseException) -> float | None:
    """Seconds from a ``Retry-After`` header (delta-seconds form), if the error has one."""
    for e in _chain(exc):
        resp = getattr(e, "response", None)
        headers = getattr(resp, "headers", None)
        if headers is None:
            continue
        try:
            value = headers.get("retry-after")
            return max(0.0, float(value)) if value is not None else None
        except (TypeError, ValueError, AttributeError):
            return None
    return None


def _needs_placeholder_key(model: str, api_base: str) -> bool:
    from urllib.parse import urlparse

    host = (urlparse(api_base).hostname or "").lower()
    local = host in ("127.0.0.1", "localhost", "::1") or host.startswith("127.")
    return local and model.startswith("openai/") and not os.environ.get("OPENAI_API_KEY")


_JOIN_GRACE_S = 0.5
"""Past the budget, how long an attempt may still take to hand back its own timeout."""


class _BudgetSpent(Exception):
    """An attempt outlived the query's budget (see ``_completion_within``)."""


class LiteLLMClient:
    """A :class:`~agc_agents.vlm.types.VLMClient` over ``litellm.completion``.

    Args:
        model: a litellm model string: ``"gemini/gemini-2.0-flash"``, ``"openai/gpt-4o"``,
            ``"hosted_vllm/Qwen/Qwen2.5-VL-7B-Instruct"``, ``"ollama_chat/qwen2.5vl"``,
            ``"openai/agc-offline"`` (with the ``agc-vln serve`` api_base).
        api_base: the server URL, for self-hosted models.
        temperature: sampling temperature.
        max_tokens: the reply's token limit.
        timeout: seconds per attempt.
        retries: extra attempts after a transient failure (rate limit, timeout, 5xx,
            dropped or refused connection); 0 = one attempt only.
        deadline_s: seconds for the whole query, every attempt and wait included: an
            attempt gets at most what remains, and no retry starts that could not
            finish in it.
        backoff_s: the first wait before a retry; doubled each time, capped at
            ``max_backoff_s`` (a provider's ``Retry-After`` is honoured within the cap).
        jpeg_quality: JPEG quality of the images sent.
        json_mode: ask for a JSON object (``response_format``); ``None`` = where litellm
            says the provider supports it.
        extra: more keyword arguments for ``litellm.completion`` (``top_p``, ``seed``,
            ...). Credentials do not belong here: set the provider's environment variable.
        mock_response: litellm's own mock (a reply text): no network; for tests.

    ``reply.extra`` holds ``attempts``, ``final=True`` (the retry budget is spent: a
    wrapper must not retry again) and, after a 429 that said, ``retry_after``.
    """

    def __init__(
        self,
        model: str,
        api_base: str | None = None,
        temperature: float = 0.1,
        max_tokens: int = 1024,
        timeout: float = 60.0,
        retries: int = 2,
        deadline_s: float = 90.0,
        backoff_s: float = 1.0,
        max_backoff_s: float = 20.0,
        jpeg_quality: int = 85,
        json_mode: bool | None = None,
        extra: dict[str, Any] | None = None,
        mock_response: str | None = None,
    ):
        if not model:
            raise ValueError("model must be a litellm model string such as 'openai/gpt-4o'")
        if not (timeout > 0 and deadline_s > 0) or retries < 0 or backoff_s < 0:
            raise ValueError("timeout and deadline_s must be > 0, retries and backoff_s >= 0")
        if not 1 <= jpeg_quality <= 100:
            raise ValueError(f"jpeg_quality must be in [1, 100], got {jpeg_quality}")
        self.model = model
        self.api_base = api_base
        self.temperature = float(temperature)
        self.max_tokens = int(max_tokens)
        self.timeout = float(timeout)
        self.retries = int(retries)
        self.deadline_s = float(deadline_s)
        self.backoff_s = float(backoff_s)
        self.max_backoff_s = float(max_backoff_s)
        self.jpeg_quality = int(jpeg_quality)
        self.json_mode = json_mode
        self.extra = dict(extra or {})
        bad = [k for k in self.extra if is_secret_param(k)]
        if bad:
            raise ValueError(
                f"pass credentials through the provider's environment variable, not {bad}"
            )
        self.mock_response = mock_response
        self._json_supported: bool | None = None
        self._seed_supported: bool | None = None

    def with_budget(
        self,
        timeout: float | None = None,
        retries: int | None = None,
        deadline_s: float | None = None,
    ) -> LiteLLMClient:
        """A copy of this client with another retry budget (e.g. a quick preflight)."""
        out = copy.copy(self)
        out.timeout = float(timeout) if timeout is not None else self.timeout
        out.retries = int(retries) if retries is not None else self.retries
        out.deadline_s = float(deadline_s) if deadline_s is not None else self.deadline_s
        out.extra = dict(self.extra)
        return out

    def cache_params(self) -> dict[str, Any]:
        """The parameters that change the answer (for cache keys): no credentials and no
        api_base (the same model behind another URL is the same model)."""
        return {
            "temperature": self.temperature,
            "max_tokens": self.max_tokens,
            "jpeg_quality": self.jpeg_quality,
            "json_mode": self._use_json_mode(),
            **{k: v for k, v in sorted(self.extra.items()) if not is_secret_param(k)},
        }

    def _supports_seed(self) -> bool:
        """Whether litellm says the provider takes a ``seed`` (it refuses unknown params)."""
        if self._seed_supported is None:
            if self.mock_response is not None:
                self._seed_supported = True
            else:
                try:
                    lit = _import_litellm()
                    prov, _, name = self.model.partition("/")
                    if not name:
                        prov, name = None, self.model
                    params = lit.get_supported_openai_params(model=name, custom_llm_provider=prov)
                    self._seed_supported = bool(params) and "seed" in params
                except Exception:
                    self._seed_supported = False
        return self._seed_supported

    def _use_json_mode(self) -> bool:
        if self.json_mode is not None:
            return bool(self.json_mode)
        if self._json_supported is None:
            self._json_supported = False
            try:
                lit = _import_litellm()
                prov = None
                name = self.model
                if "/" in self.model:
                    prov, name = self.model.split("/", 1)
                params = lit.get_supported_openai_params(model=name, custom_llm_provider=prov)
                self._json_supported = bool(params) and "response_format" in params
            except Exception:
                self._json_supported = False
        return self._json_supported

    def messages(self, prompt: str, images: list[np.ndarray]) -> list[dict[str, Any]]:
        """The chat messages sent: one user turn with the text, then each image."""
        content: list[dict[str, Any]] = [{"type": "text", "text": prompt}]
        for img in images:
            content.append(
                {"type": "image_url", "image_url": {"url": encode_image(img, self.jpeg_quality)}}
            )
        return [{"role": "user", "content": content}]

    def _completion(
        self, messages: list[dict[str, Any]], timeout: float, seed: int | None = None
    ) -> Any:
        lit = _import_litellm()
        kwargs: dict[str, Any] = dict(
            model=self.model,
            messages=messages,
            temperature=self.temperature,
            max_tokens=self.max_tokens,
            timeout=timeout,
            num_retries=0,
            max_retries=0,
            **self.extra,
        )
        if self.api_base:
            kwargs["api_base"] = self.api_base
            if _needs_placeholder_key(self.model, self.api_base):
                kwargs["api_key"] = "no-key"  # a local server needs none; openai wants one
        if self._use_json_mode():
            kwargs["response_format"] = {"type": "json_object"}
        if seed is not None and self._supports_seed():
            kwargs["seed"] = int(seed)
        if self.mock_response is not None:
            kwargs["mock_response"] = self.mock_response
        return lit.completion(**kwargs)

    def _completion_within(
        self,
        messages: list[dict[str, Any]],
        timeout: float,
        budget: float,
        seed: int | None = None,
    ) -> Any:
        # httpx's timeout bounds each read, not the whole reply: a server trickling bytes
        # would outlast it. The attempt runs in a daemon thread that is abandoned (it ends
        # at the server's next silence) once the query's budget is spent.
        if self.mock_response is not None:
            return self._completion(messages, timeout, seed)
        box: dict[str, Any] = {}
        ctx = contextvars.copy_context()

        def attempt() -> None:
            try:
                box["resp"] = ctx.run(self._completion, messages, timeout, seed)
            except BaseException as e:  # handed to the caller below
                box["exc"] = e

        worker = threading.Thread(target=attempt, name="agc-vlm-query", daemon=True)
        worker.start()
        worker.join(budget + _JOIN_GRACE_S)
        if worker.is_alive():
            raise _BudgetSpent
        if "exc" in box:
            raise box["exc"]
        return box["resp"]

    def query(
        self, task: str, prompt: str, images: list[np.ndarray], seed: int | None = None
    ) -> VLMReply:
        """Ask the model; parse the reply. Never raises for model or network failures
        (``ValueError`` only for an unknown task).

        ``seed`` is sent as the request's ``seed`` where the provider takes one (it
        overrides a ``seed`` in ``extra``)."""
        if task not in TASKS:
            raise ValueError(f"unknown task {task!r}; expected one of {TASKS}")
        reply = VLMReply(task=task, model=self.model)
        t0 = time.monotonic()
        try:
            self._ask(reply, prompt, images, t0, seed)
        except Exception as e:  # a bug or a surprise from a dependency: still a reply
            reply.error = Malformed(f"unexpected {type(e).__name__} handling the reply: {e}")
        if reply.error is not None:
            reply.error = _scrubbed(reply.error)
        reply.latency_s = time.monotonic() - t0
        return reply

    def _ask(
        self,
        reply: VLMReply,
        prompt: str,
        images: list[np.ndarray],
        t0: float,
        seed: int | None = None,
    ) -> None:
        try:
            messages = self.messages(prompt, images)
        except ValueError as e:
            reply.error = BadRequest(f"cannot encode the images: {e}")
            return
        # litellm's first import (once per process) takes seconds, tens on a loaded
        # machine: it is not the model's time, so the budget starts after it
        with contextlib.suppress(ImportError):  # reported by the attempt below
            _import_litellm()
        deadline = max(t0, time.monotonic()) + self.deadline_s
        attempts, resp = 0, None
        while True:
            attempts += 1
            left = deadline - time.monotonic()
            # the configured timeout keeps litellm's cached HTTP client (and its
            # kept-alive connections); only a last, shortened attempt differs
            timeout = self.timeout if left >= self.timeout else max(left, 0.05)
            try:
                resp = self._completion_within(messages, timeout, max(left, 0.05), seed)
                reply.error = None
                break
            except _BudgetSpent:
                reply.error = Timeout(
                    f"no complete reply within the query's budget of {self.deadline_s:g} s "
                    "(the server kept the connection busy without finishing)"
                )
                break
            except Exception as exc:  # litellm raises many types; classify them all
                err = classify_exception(exc)
                reply.error = err
                after = _retry_after(exc) if isinstance(err, RateLimited) else None
                if after is not None:
                    reply.extra["retry_after"] = after
                if err.kind not in TRANSIENT_KINDS or attempts > self.retries:
                    break
                wait = min(self.max_backoff_s, self.backoff_s * 2 ** (attempts - 1))
                if after is not None:
                    wait = min(self.max_backoff_s, max(wait, after))
                # retry only if the wait leaves time for a useful attempt
                if time.monotonic() + wait + min(1.0, self.timeout) > deadline:
                    break
                time.sleep(wait)
        reply.extra["attempts"] = attempts
        reply.extra["final"] = True  # retried within this budget: wrappers add none
        if resp is not None:
            self._fill(reply, resp, prompt, images)

    def _fill(self, reply: VLMReply, resp: Any, prompt: str, images: list[np.ndarray]) -> None:
        try:
            message = resp.choices[0].message
            raw = message.content or ""
            refusal = getattr(message, "refusal", None)
        except (AttributeError, IndexError, TypeError):
            reply.error = Malformed("the response has no choices[0].message")
            return
        raw = raw if isinstance(raw, str) else str(raw)
        usage = getattr(resp, "usage", None)
        reply.prompt_tokens = int(getattr(usage, "prompt_tokens", 0) or 0)
        reply.completion_tokens = int(getattr(usage, "completion_tokens", 0) or 0)
        reply.cost_usd = _response_cost(resp)
        if len(raw) > MAX_REPLY_CHARS:
            reply.raw = scrub(raw[:1000])
            reply.error = TooLarge(
                f"the reply has {len(raw)} characters, over the limit of {MAX_REPLY_CHARS}",
                reply.raw,
            )
            return
        reply.raw = scrub(raw)
        if not raw.strip() and isinstance(refusal, str) and refusal.strip():
            reply.raw = scrub(refusal)
            reply.error = Refusal(f"the model refused: {reply.raw[:200]}", reply.raw)
            return
        size = (images[0].shape[1], images[0].shape[0]) if images else None
        try:
            reply.parsed = parse_reply(
                reply.task, reply.raw, image_size=size, n_waypoints=parse_prompt(prompt).n_waypoints
            )
        except VLMError as e:
            reply.error = e


def _response_cost(resp: Any) -> float:
    """The cost litellm priced the call at (``_hidden_params["response_cost"]``, as its docs
    read it): computed once inside ``completion``, not again (an unpriced model's lookup
    costs milliseconds per call); 0 when litellm cannot price the model."""
    hidden = getattr(resp, "_hidden_params", None)
    cost = hidden.get("response_cost") if isinstance(hidden, dict) else None
    try:
        return max(0.0, float(cost)) if cost is not None else 0.0
    except (TypeError, ValueError):
        return 0.0


def _scrubbed(err: VLMError) -> VLMError:
    """The same error with its message and raw text scrubbed of credentials."""
    msg, raw = str(err), err.raw
    clean_msg, clean_raw = scrub(msg), scrub(raw)
    if clean_msg == msg and clean_raw == raw:
        return err
    return type(err)(clean_msg, clean_raw)
