"""Any vision-language model litellm reaches: Gemini, OpenAI, vLLM, Ollama, ...

litellm is imported lazily on the first query (it takes seconds to import), with the
remote cost-map fetch off and its own retries off: this client retries rate limits,
timeouts, 5xx and connection failures itself, a bounded number of times with
exponential backoff, so ``timeout`` is the limit of one attempt and the worst case of a
query is ``(retries + 1) * timeout + sum(backoffs)``. API keys come only from the
environment variables litellm reads (``GEMINI_API_KEY``, ``OPENAI_API_KEY``, ...); this
module never logs or stores them.
"""

from __future__ import annotations

import base64
import os
import threading
import time
from typing import Any

import numpy as np

from agc_agents.vlm.parsing import parse_reply
from agc_agents.vlm.prompts import parse_prompt
from agc_agents.vlm.types import (
    TASKS,
    BadRequest,
    ConnectionFailed,
    RateLimited,
    ServerError,
    Timeout,
    VLMError,
    VLMReply,
)

_SECRET_WORDS = ("key", "token", "secret", "auth", "password", "credential", "header")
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


def is_secret_param(name: str) -> bool:
    """Whether a parameter name looks like a credential (never cached, never logged)."""
    n = name.lower()
    if n.endswith("_tokens"):  # max_tokens, max_completion_tokens: sampling limits
        return False
    return any(w in n for w in _SECRET_WORDS) or n in ("api_base", "base_url")


def classify_exception(exc: BaseException) -> VLMError:
    """Map a litellm/openai exception to this package's error types."""
    lit = _import_litellm()
    ex = lit.exceptions
    msg = f"{type(exc).__name__}: {exc}"[:500]
    if isinstance(exc, ex.Timeout):
        return Timeout(msg)
    if isinstance(exc, ex.RateLimitError):
        return RateLimited(msg)
    if isinstance(exc, ex.APIConnectionError) or "connection error" in str(exc).lower():
        return ConnectionFailed(msg)
    status = getattr(exc, "status_code", None)
    low = str(exc).lower()
    if "missing credentials" in low or "api_key" in low and "environment variable" in low:
        return BadRequest(msg)  # no key configured: retrying cannot help
    if isinstance(exc, (ex.InternalServerError, ex.ServiceUnavailableError)) or (
        isinstance(status, int) and status >= 500
    ):
        return ServerError(msg)
    if isinstance(status, int) and 400 <= status < 500:
        return BadRequest(msg)
    if isinstance(exc, (ex.BadRequestError, ex.AuthenticationError, ex.NotFoundError)):
        return BadRequest(msg)
    return ServerError(msg)


def _needs_placeholder_key(model: str, api_base: str) -> bool:
    from urllib.parse import urlparse

    host = (urlparse(api_base).hostname or "").lower()
    local = host in ("127.0.0.1", "localhost", "::1") or host.startswith("127.")
    return local and model.startswith("openai/") and not os.environ.get("OPENAI_API_KEY")


_RETRYABLE = (Timeout, RateLimited, ConnectionFailed, ServerError)


class LiteLLMClient:
    """A :class:`~agc_agents.vlm.types.VLMClient` over ``litellm.completion``.

    Args:
        model: a litellm model string: ``"gemini/gemini-2.0-flash"``, ``"openai/gpt-4o"``,
            ``"hosted_vllm/Qwen/Qwen2.5-VL-7B-Instruct"``, ``"ollama_chat/qwen2.5vl"``,
            ``"openai/agc-offline"`` (with the ``agc-vln serve`` api_base).
        api_base: the server URL, for self-hosted models.
        temperature, max_tokens: sampling parameters.
        timeout: seconds per attempt.
        retries: extra attempts after a transient failure (rate limit, timeout, 5xx,
            connection); 0 = one attempt only.
        backoff_s: the first wait before a retry; doubled each time, capped at
            ``max_backoff_s``.
        jpeg_quality: JPEG quality of the images sent.
        json_mode: ask for a JSON object (``response_format``); ``None`` = where litellm
            says the provider supports it.
        extra: more keyword arguments for ``litellm.completion`` (``top_p``, ``seed``,
            ...). Credentials do not belong here: set the provider's environment variable.
        mock_response: litellm's own mock (a reply text): no network; for tests.
    """

    def __init__(
        self,
        model: str,
        api_base: str | None = None,
        temperature: float = 0.1,
        max_tokens: int = 1024,
        timeout: float = 60.0,
        retries: int = 2,
        backoff_s: float = 1.0,
        max_backoff_s: float = 20.0,
        jpeg_quality: int = 85,
        json_mode: bool | None = None,
        extra: dict[str, Any] | None = None,
        mock_response: str | None = None,
    ):
        if not model:
            raise ValueError("model must be a litellm model string such as 'openai/gpt-4o'")
        if timeout <= 0 or retries < 0 or backoff_s < 0:
            raise ValueError("timeout must be > 0, retries and backoff_s >= 0")
        if not 1 <= jpeg_quality <= 100:
            raise ValueError(f"jpeg_quality must be in [1, 100], got {jpeg_quality}")
        self.model = model
        self.api_base = api_base
        self.temperature = float(temperature)
        self.max_tokens = int(max_tokens)
        self.timeout = float(timeout)
        self.retries = int(retries)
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

    def _completion(self, messages: list[dict[str, Any]], seed: int | None = None) -> Any:
        lit = _import_litellm()
        kwargs: dict[str, Any] = dict(
            model=self.model,
            messages=messages,
            temperature=self.temperature,
            max_tokens=self.max_tokens,
            timeout=self.timeout,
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

    def query(
        self, task: str, prompt: str, images: list[np.ndarray], seed: int | None = None
    ) -> VLMReply:
        """Ask the model; parse the reply. Never raises for model or network failures.

        ``seed`` is sent as the request's ``seed`` where the provider takes one (it
        overrides a ``seed`` in ``extra``)."""
        if task not in TASKS:
            raise ValueError(f"unknown task {task!r}; expected one of {TASKS}")
        reply = VLMReply(task=task, model=self.model)
        t0 = time.perf_counter()
        try:
            messages = self.messages(prompt, images)
        except ValueError as e:
            reply.error = BadRequest(f"cannot encode the images: {e}")
            return reply
        attempts, waits = 0, []
        resp = None
        while True:
            attempts += 1
            try:
                resp = self._completion(messages, seed)
                reply.error = None
                break
            except Exception as exc:  # litellm raises many types; classify them all
                err = classify_exception(exc)
                reply.error = err
                if not isinstance(err, _RETRYABLE) or attempts > self.retries:
                    break
                wait = min(self.max_backoff_s, self.backoff_s * 2 ** (attempts - 1))
                waits.append(wait)
                time.sleep(wait)
        reply.extra["attempts"] = attempts
        if resp is not None:
            self._fill(reply, resp, prompt, images)
        reply.latency_s = time.perf_counter() - t0
        return reply

    def _fill(self, reply: VLMReply, resp: Any, prompt: str, images: list[np.ndarray]) -> None:
        try:
            raw = resp.choices[0].message.content or ""
        except (AttributeError, IndexError, TypeError):
            raw = ""
        reply.raw = raw if isinstance(raw, str) else str(raw)
        usage = getattr(resp, "usage", None)
        reply.prompt_tokens = int(getattr(usage, "prompt_tokens", 0) or 0)
        reply.completion_tokens = int(getattr(usage, "completion_tokens", 0) or 0)
        try:
            reply.cost_usd = float(_import_litellm().completion_cost(completion_response=resp))
        except Exception:
            reply.cost_usd = 0.0
        size = (images[0].shape[1], images[0].shape[0]) if images else None
        try:
            reply.parsed = parse_reply(
                reply.task, reply.raw, image_size=size, n_waypoints=parse_prompt(prompt).n_waypoints
            )
        except VLMError as e:
            reply.error = e
