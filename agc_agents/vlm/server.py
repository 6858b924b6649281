"""An OpenAI-compatible HTTP server around the offline responder (``agc-vln serve``).

Endpoints: ``POST /v1/chat/completions`` (messages with text parts and ``image_url``
parts holding ``data:`` URLs; the task is read from the prompt, see
:func:`agc_agents.vlm.prompts.infer_task`), ``GET /v1/models``, ``GET /health``.
Replies carry ``choices[0].message.content`` = the JSON text and estimated ``usage``.
The request's ``temperature`` and ``seed`` reach the responder (it samples among its
candidate answers at ``temperature > 0``, from ``seed``).
Malformed requests get 4xx JSON errors (400 bad JSON / messages / images, 404 unknown
path, 411 no length, 413 body too large). Loopback by default. With it running::

    LiteLLMClient("openai/agc-offline", api_base="http://127.0.0.1:8765/v1")

runs the whole litellm path for real (any API key value works; set
``OPENAI_API_KEY=none`` if the environment has none).
"""

from __future__ import annotations

import argparse
import base64
import binascii
import itertools
import json
import sys
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

import numpy as np

from agc_agents.vlm.offline import OfflineVLM
from agc_agents.vlm.prompts import infer_task
from agc_agents.vlm.stats import estimate_image_tokens, estimate_text_tokens

MODEL_ID = "agc-offline"
DEFAULT_MAX_BODY_MB = 32.0


class RequestError(Exception):
    """A client error: HTTP ``status`` and a message for the JSON error body."""

    def __init__(self, status: int, message: str, code: str = "invalid_request_error"):
        super().__init__(message)
        self.status = status
        self.code = code


def decode_data_url(url: str) -> np.ndarray:
    """An RGB uint8 image from a ``data:image/...;base64,`` URL (RequestError if not)."""
    import cv2

    if not isinstance(url, str) or not url.startswith("data:"):
        raise RequestError(400, "only data: image URLs are accepted (this server fetches none)")
    head, sep, payload = url.partition(",")
    if not sep or ";base64" not in head:
        raise RequestError(400, "image data URL must be base64 encoded")
    try:
        data = base64.b64decode(payload, validate=False)
    except (binascii.Error, ValueError) as e:
        raise RequestError(400, f"image data URL is not valid base64: {e}") from None
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise RequestError(400, "image data URL does not hold a decodable image")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def read_messages(body: Any) -> tuple[str, list[np.ndarray]]:
    """The prompt text (all text parts, joined) and the images of a chat request."""
    if not isinstance(body, dict):
        raise RequestError(400, "request body must be a JSON object")
    msgs = body.get("messages")
    if not isinstance(msgs, list) or not msgs:
        raise RequestError(400, "'messages' must be a non-empty list")
    if body.get("stream"):
        raise RequestError(400, "streaming is not supported")
    texts: list[str] = []
    images: list[np.ndarray] = []
    for i, m in enumerate(msgs):
        if not isinstance(m, dict) or "content" not in m:
            raise RequestError(400, f"message {i} must be an object with 'content'")
        content = m["content"]
        if isinstance(content, str):
            texts.append(content)
            continue
        if not isinstance(content, list):
            raise RequestError(400, f"message {i} content must be a string or a list of parts")
        for part in content:
            if not isinstance(part, dict):
                raise RequestError(400, f"message {i} has a content part that is not an object")
            kind = part.get("type")
            if kind == "text":
                texts.append(str(part.get("text", "")))
            elif kind == "image_url":
                iu = part.get("image_url")
                url = iu.get("url") if isinstance(iu, dict) else iu
                images.append(decode_data_url(url))
            else:
                raise RequestError(400, f"unsupported content part type {kind!r}")
    return "\n".join(texts), images


class _Handler(BaseHTTPRequestHandler):
    disable_nagle_algorithm = True
    protocol_version = "HTTP/1.1"
    server: OfflineVLMServer

    def log_message(self, format: str, *args: Any) -> None:
        if self.server.verbose:
            sys.stderr.write("agc-vln serve: " + (format % args) + "\n")

    def _send(self, status: int, obj: Any) -> None:
        data = json.dumps(obj).encode("utf-8")
        self.send_response(status)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(data)))
        if self.close_connection:
            self.send_header("Connection", "close")
        self.end_headers()
        self.wfile.write(data)

    def _error(self, status: int, message: str, code: str = "invalid_request_error") -> None:
        self._send(status, {"error": {"message": message, "type": code, "code": status}})

    def do_GET(self) -> None:
        path = self.path.split("?", 1)[0].rstrip("/")
        if path in ("/v1/models", "/models"):
            self._send(200, {"object": "list", "data": [self.server.model_card()]})
        elif path.startswith(("/v1/models/", "/models/")):
            self._send(200, self.server.model_card(path.rsplit("/", 1)[1]))
        elif path in ("/health", "/v1/health"):
            self._send(200, {"status": "ok"})
        else:
            self._error(404, f"no such endpoint: GET {path}", "not_found")

    def do_POST(self) -> None:
        path = self.path.split("?", 1)[0].rstrip("/")
        length_h = self.headers.get("Content-Length")
        if length_h is None:
            self.close_connection = True
            self._error(411, "Content-Length is required")
            return
        try:
            length = int(length_h)
            if length < 0:
                raise ValueError
        except ValueError:
            self.close_connection = True
            self._error(400, "bad Content-Length")
            return
        if length > self.server.max_body_bytes:
            self._drain(length)
            self.close_connection = True
            self._error(
                413,
                f"request body of {length} bytes exceeds the limit of "
                f"{self.server.max_body_bytes} bytes (--max-body-mb)",
                "request_too_large",
            )
            return
        raw = self.rfile.read(length)
        if path not in ("/v1/chat/completions", "/chat/completions"):
            self._error(404, f"no such endpoint: POST {path}", "not_found")
            return
        try:
            try:
                body = json.loads(raw)
            except (ValueError, UnicodeDecodeError) as e:
                raise RequestError(400, f"request body is not valid JSON: {e}") from None
            self._send(200, self.server.complete(body))
        except RequestError as e:
            self._error(e.status, str(e), e.code)

    def _drain(self, length: int) -> None:
        # Read (and drop) a too-large body so the client sees the 413, within a bound.
        left = min(length, self.server.max_body_bytes + (64 << 20))
        while left > 0:
            chunk = self.rfile.read(min(left, 1 << 20))
            if not chunk:
                break
            left -= len(chunk)


def sampling_params(body: dict[str, Any]) -> tuple[float | None, int | None]:
    """The request's ``temperature`` and ``seed`` (None where absent); 400 if malformed."""
    temperature, seed = body.get("temperature"), body.get("seed")
    if temperature is not None:
        if isinstance(temperature, bool) or not isinstance(temperature, (int, float)):
            raise RequestError(400, f"temperature must be a number, got {temperature!r}")
        if not 0.0 <= temperature <= 2.0:
            raise RequestError(400, f"temperature must be in [0, 2], got {temperature}")
        temperature = float(temperature)
    if seed is not None:
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise RequestError(400, f"seed must be an integer, got {seed!r}")
        seed = int(seed)
    return temperature, seed


class OfflineVLMServer(ThreadingHTTPServer):
    """The threaded server; ``server_address`` gives the bound (host, port)."""

    daemon_threads = True

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 8765,
        responder: OfflineVLM | None = None,
        max_body_mb: float = DEFAULT_MAX_BODY_MB,
        verbose: bool = False,
    ):
        super().__init__((host, port), _Handler)
        self.responder = responder or OfflineVLM()
        self.max_body_bytes = int(max_body_mb * (1 << 20))
        self.verbose = verbose
        self._ids = itertools.count(1)
        self._lock = threading.Lock()

    def model_card(self, model_id: str = MODEL_ID) -> dict[str, Any]:
        return {"id": model_id, "object": "model", "created": 0, "owned_by": "agc-vln"}

    def complete(self, body: Any) -> dict[str, Any]:
        """The chat.completion object answering a request body (RequestError if bad)."""
        prompt, images = read_messages(body)
        task = infer_task(prompt)
        if task is None:
            raise RequestError(
                400,
                "cannot tell the task from the prompt: start it with a line "
                "'TASK: locate|locate_planar|plan_path|drive_fpv'",
            )
        if not images:
            raise RequestError(400, f"task {task!r} needs an image")
        temperature, seed = sampling_params(body)
        content = self.responder.respond(task, prompt, images, temperature=temperature, seed=seed)
        with self._lock:
            n = next(self._ids)
        pt = estimate_text_tokens(prompt) + sum(
            estimate_image_tokens(im.shape[1], im.shape[0]) for im in images
        )
        ct = estimate_text_tokens(content)
        return {
            "id": f"chatcmpl-agc-{n}",
            "object": "chat.completion",
            "created": int(time.time()),
            "model": str(body.get("model") or MODEL_ID),
            "choices": [
                {
                    "index": 0,
                    "message": {"role": "assistant", "content": content},
                    "finish_reason": "stop",
                }
            ],
            "usage": {"prompt_tokens": pt, "completion_tokens": ct, "total_tokens": pt + ct},
        }


def serve(
    host: str = "127.0.0.1",
    port: int = 8765,
    responder: OfflineVLM | None = None,
    max_body_mb: float = DEFAULT_MAX_BODY_MB,
    verbose: bool = False,
) -> OfflineVLMServer:
    """A bound, not yet serving server: call ``serve_forever()`` (in a thread for tests;
    port 0 picks a free port, read it from ``server.server_address``); ``shutdown()`` and
    ``server_close()`` to stop."""
    return OfflineVLMServer(host, port, responder, max_body_mb, verbose)


def main(argv: list[str] | None = None) -> int:
    """``agc-vln serve``: run the offline VLM server until interrupted."""
    ap = argparse.ArgumentParser(
        prog="agc-vln serve",
        description="OpenAI-compatible server around the offline VLM responder.",
    )
    ap.add_argument("--host", default="127.0.0.1", help="bind address (default: loopback)")
    ap.add_argument("--port", type=int, default=8765, help="port (0: any free port)")
    ap.add_argument(
        "--max-body-mb",
        type=float,
        default=DEFAULT_MAX_BODY_MB,
        help="largest accepted request body, MiB",
    )
    ap.add_argument("--verbose", action="store_true", help="log every request to stderr")
    args = ap.parse_args(argv)
    if args.max_body_mb <= 0:
        ap.error("--max-body-mb must be > 0")
    try:
        srv = serve(args.host, args.port, max_body_mb=args.max_body_mb, verbose=args.verbose)
    except OSError as e:
        print(f"agc-vln serve: cannot bind {args.host}:{args.port}: {e}", file=sys.stderr)
        return 1
    host, port = srv.server_address[:2]
    if args.host not in ("127.0.0.1", "localhost", "::1"):
        print("agc-vln serve: warning: listening beyond loopback", file=sys.stderr)
    print(
        f"agc-vln offline VLM on http://{host}:{port}/v1 (model {MODEL_ID!r}); Ctrl-C stops",
        flush=True,
    )
    try:
        srv.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        srv.server_close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
