"""An OpenAI-compatible HTTP server around the offline responder (``agc-vln serve``).

Endpoints: ``POST /v1/chat/completions`` (messages with text parts and ``image_url``
parts holding ``data:`` URLs; the task is read from the prompt, see
:func:`agc_agents.vlm.prompts.infer_task`), ``GET /v1/models``, ``GET /health``.
Replies carry ``choices[0].message.content`` = the JSON text and estimated ``usage``.
Malformed requests get JSON errors: 400 (bad JSON, JSON nested too deeply, bad messages,
invalid base64, undecodable or unsupported images), 404 unknown path, 411 no length,
413 a body over ``max_body_mb`` or an image over ``max_image_pixels`` (read from the
image header, before decoding), 415 a Content-Type other than ``application/json``,
500 (with the exception's type) for anything unforeseen; the connection stays usable.

Bounded resources: at most ``max_connections`` connections are served at once (more
wait in the listen backlog of :data:`LISTEN_BACKLOG`), each by a thread of a fixed
pool; at most ``workers`` requests decode images and run the responder at once; a
client that stalls for ``timeout_s`` (between requests or in the middle of one) is
dropped. The request's ``temperature`` and ``seed`` reach the responder (it samples
among its candidate answers at ``temperature > 0``, from ``seed``); a malformed one is
a 400. Loopback by default. With it running::

    LiteLLMClient("openai/agc-offline", api_base="http://127.0.0.1:8765/v1")

runs the whole litellm path for real (any API key value works; set
``OPENAI_API_KEY=none`` if the environment has none).
"""

from __future__ import annotations

import argparse
import base64
import binascii
import collections
import contextlib
import itertools
import json
import os
import socket
import struct
import sys
import threading
import time
from http.server import BaseHTTPRequestHandler, HTTPServer
from typing import Any

import numpy as np

from agc_agents.vlm.offline import OfflineVLM
from agc_agents.vlm.prompts import infer_task
from agc_agents.vlm.stats import estimate_prompt_tokens, estimate_text_tokens

MODEL_ID = "agc-offline"
DEFAULT_MAX_BODY_MB = 32.0
DEFAULT_MAX_IMAGE_PIXELS = 4096 * 4096
"""Largest image accepted, in pixels (16.8 MP: 50 MB decoded; the cameras send 1.2 MP)."""
DEFAULT_MAX_CONNECTIONS = 64
DEFAULT_TIMEOUT_S = 30.0
LISTEN_BACKLOG = 256
"""The listen queue: connections beyond ``max_connections`` wait here, not reset."""
MAX_IMAGES = 16


class RequestError(Exception):
    """A client error: HTTP ``status`` and a message for the JSON error body."""

    def __init__(self, status: int, message: str, code: str = "invalid_request_error"):
        super().__init__(message)
        self.status = status
        self.code = code


def image_size(data: bytes) -> tuple[str, int, int] | None:
    """``(format, width, height)`` from an encoded image's header (JPEG, PNG, WebP, BMP),
    without decoding it; ``None`` for another or a truncated format."""
    try:
        if data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR":
            w, h = struct.unpack(">II", data[16:24])
            return "png", w, h
        if data[:2] == b"\xff\xd8":
            return _jpeg_size(data)
        if data[:4] == b"RIFF" and data[8:12] == b"WEBP":
            chunk = data[12:16]
            if chunk == b"VP8 ":
                w, h = struct.unpack("<HH", data[26:30])
                return "webp", w & 0x3FFF, h & 0x3FFF
            if chunk == b"VP8L":
                bits = int.from_bytes(data[21:25], "little")
                return "webp", (bits & 0x3FFF) + 1, ((bits >> 14) & 0x3FFF) + 1
            if chunk == b"VP8X":
                w = int.from_bytes(data[24:27], "little") + 1
                h = int.from_bytes(data[27:30], "little") + 1
                return "webp", w, h
            return None
        if data[:2] == b"BM":
            w, h = struct.unpack("<ii", data[18:26])
            return "bmp", abs(w), abs(h)
    except struct.error:
        return None
    return None


_JPEG_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}  # start-of-frame markers


def _jpeg_size(data: bytes) -> tuple[str, int, int] | None:
    i, n = 2, len(data)
    while i + 4 <= n:
        if data[i] != 0xFF:
            return None
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        if marker in (0x01, 0xD8) or 0xD0 <= marker <= 0xD7:  # no length
            i += 2
            continue
        if marker in (0xD9, 0xDA):  # end of image / start of scan before any frame
            return None
        (length,) = struct.unpack(">H", data[i + 2 : i + 4])
        if marker in _JPEG_SOF:
            if i + 9 > n:
                return None
            h, w = struct.unpack(">HH", data[i + 5 : i + 9])
            return "jpeg", w, h
        i += 2 + length
    return None


def decode_data_url(url: str, max_pixels: int = DEFAULT_MAX_IMAGE_PIXELS) -> np.ndarray:
    """An RGB uint8 image from a ``data:image/...;base64,`` URL (RequestError if not).

    The size is read from the image header first: more than ``max_pixels`` is a 413
    before any pixel is decoded.
    """
    import cv2

    if not isinstance(url, str) or not url.startswith("data:"):
        raise RequestError(400, "only data: image URLs are accepted (this server fetches none)")
    head, sep, payload = url.partition(",")
    if not sep or ";base64" not in head:
        raise RequestError(400, "image data URL must be base64 encoded")
    try:
        data = base64.b64decode(payload, validate=True)
    except (binascii.Error, ValueError):
        try:  # line-wrapped base64 is still base64
            data = base64.b64decode("".join(payload.split()), validate=True)
        except (binascii.Error, ValueError) as e:
            raise RequestError(400, f"image data URL is not valid base64: {e}") from None
    if not data:
        raise RequestError(400, "image data URL holds no data")
    size = image_size(data)
    if size is None:
        raise RequestError(
            400, "image data URL does not hold a decodable image (JPEG, PNG, WebP or BMP)"
        )
    fmt, w, h = size
    if w * h > max_pixels:
        raise RequestError(
            413,
            f"{fmt} image of {w} x {h} pixels exceeds the limit of {max_pixels} pixels "
            "(--max-image-mp)",
            "image_too_large",
        )
    rgb = getattr(cv2, "IMREAD_COLOR_RGB", None)  # OpenCV >= 4.10: no BGR pass, 20 % faster
    try:
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR if rgb is None else rgb)
    except cv2.error:
        img = None
    if img is None or img.shape[0] * img.shape[1] > max_pixels:
        raise RequestError(400, "image data URL does not hold a decodable image")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB) if rgb is None else img


def read_messages(
    body: Any, max_pixels: int = DEFAULT_MAX_IMAGE_PIXELS
) -> tuple[str, list[np.ndarray]]:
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
                if len(images) >= MAX_IMAGES:
                    raise RequestError(400, f"at most {MAX_IMAGES} images per request")
                images.append(decode_data_url(url, max_pixels))
            else:
                raise RequestError(400, f"unsupported content part type {kind!r}")
    return "\n".join(texts), images


class _Handler(BaseHTTPRequestHandler):
    disable_nagle_algorithm = True
    protocol_version = "HTTP/1.1"
    server: OfflineVLMServer

    def setup(self) -> None:
        self.timeout = self.server.timeout_s  # per read / write: a stalled client is dropped
        super().setup()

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
        try:
            self._post()
        except RequestError as e:
            self._error(e.status, str(e), e.code)
        except (TimeoutError, ConnectionError):
            self.close_connection = True  # the client stalled or left: drop it
        except Exception as e:  # never a dropped connection for a request we can answer
            self.close_connection = True
            self.log_error("internal error: %r", e)
            self._error(500, f"internal server error ({type(e).__name__})", "server_error")

    def _post(self) -> None:
        path = self.path.split("?", 1)[0].rstrip("/")
        length_h = self.headers.get("Content-Length")
        if length_h is None:
            self.close_connection = True
            raise RequestError(411, "Content-Length is required")
        try:
            length = int(length_h)
            if length < 0:
                raise ValueError
        except ValueError:
            self.close_connection = True
            raise RequestError(400, "bad Content-Length") from None
        if length > self.server.max_body_bytes:
            self._drain(length)
            self.close_connection = True
            raise RequestError(
                413,
                f"request body of {length} bytes exceeds the limit of "
                f"{self.server.max_body_bytes} bytes (--max-body-mb)",
                "request_too_large",
            )
        raw = self._read_body(length)
        if path not in ("/v1/chat/completions", "/chat/completions"):
            raise RequestError(404, f"no such endpoint: POST {path}", "not_found")
        ctype = (self.headers.get("Content-Type") or "").split(";", 1)[0].strip().lower()
        if ctype != "application/json":
            raise RequestError(
                415,
                f"Content-Type must be application/json, got {ctype or 'none'!r}",
                "unsupported_media_type",
            )
        self._send(200, self.server.handle_chat(raw))

    def _read_body(self, length: int) -> bytes:
        # in chunks, within one deadline: a client trickling bytes is dropped too
        deadline = time.monotonic() + self.server.timeout_s
        chunks, left = [], length
        while left > 0:
            chunk = self.rfile.read(min(left, 1 << 20))
            if not chunk:
                raise ConnectionError("the client closed the connection mid-body")
            chunks.append(chunk)
            left -= len(chunk)
            if left and time.monotonic() > deadline:
                raise TimeoutError("request body not received in time")
        return b"".join(chunks)

    def _drain(self, length: int) -> None:
        # Read (and drop) a too-large body so the client sees the 413, within a bound.
        left = min(length, self.server.max_body_bytes + (64 << 20))
        deadline = time.monotonic() + self.server.timeout_s
        while left > 0 and time.monotonic() < deadline:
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


class OfflineVLMServer(HTTPServer):
    """The HTTP server; ``server_address`` gives the bound (host, port).

    Args:
        host: the address to listen on.
        port: the port (0: any free port).
        responder: the :class:`OfflineVLM` answering (a default one if None).
        max_body_mb: largest request body, MiB (413 beyond).
        verbose: log every request to stderr.
        max_connections: connections served at once, one pool thread each; more wait
            in the listen backlog.
        workers: requests decoding and answering at once (default: the CPU count).
        timeout_s: a client silent this long (mid-request or between requests on a
            kept-alive connection) is dropped; also the deadline of one request body.
        max_image_pixels: largest image, in pixels (413 beyond, checked in the header).
    """

    request_queue_size = LISTEN_BACKLOG
    daemon_threads = True

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 8765,
        responder: OfflineVLM | None = None,
        max_body_mb: float = DEFAULT_MAX_BODY_MB,
        verbose: bool = False,
        max_connections: int = DEFAULT_MAX_CONNECTIONS,
        workers: int | None = None,
        timeout_s: float = DEFAULT_TIMEOUT_S,
        max_image_pixels: int = DEFAULT_MAX_IMAGE_PIXELS,
    ):
        if max_connections < 1 or timeout_s <= 0 or max_image_pixels < 1:
            raise ValueError("max_connections, timeout_s and max_image_pixels must be > 0")
        workers = workers or os.cpu_count() or 1
        super().__init__((host, port), _Handler)
        self.responder = responder or OfflineVLM()
        self.max_body_bytes = int(max_body_mb * (1 << 20))
        self.verbose = verbose
        self.timeout_s = float(timeout_s)
        self.max_image_pixels = int(max_image_pixels)
        self.max_connections = int(max_connections)
        self._ids = itertools.count(1)
        self._lock = threading.Lock()
        self._slots = threading.BoundedSemaphore(max_connections)
        self._compute = threading.BoundedSemaphore(max(1, int(workers)))
        self._closing = threading.Event()
        # the connection pool: daemon threads started as needed, up to max_connections
        self._queue: collections.deque[tuple[Any, Any]] = collections.deque()
        self._wake = threading.Condition(self._lock)
        self._idle = 0
        self._active: set[Any] = set()

    # -- connections: a fixed pool, the listen backlog beyond it ---------------------------
    def process_request(self, request: Any, client_address: Any) -> None:
        while not self._slots.acquire(timeout=0.25):
            if self._closing.is_set():
                self.shutdown_request(request)
                return
        with self._lock:
            self._active.add(request)
            self._queue.append((request, client_address))
            if self._idle >= len(self._queue):
                self._wake.notify()
            else:  # every worker is busy and a slot is free: the pool grows by one
                threading.Thread(target=self._worker, name="agc-serve", daemon=True).start()

    def _worker(self) -> None:
        while True:
            with self._lock:
                while not self._queue:
                    if self._closing.is_set():
                        return
                    self._idle += 1
                    self._wake.wait()
                    self._idle -= 1
                request, client_address = self._queue.popleft()
            try:
                self.finish_request(request, client_address)
            except Exception:
                self.handle_error(request, client_address)
            finally:
                self.shutdown_request(request)
                with self._lock:
                    self._active.discard(request)
                self._slots.release()

    def handle_error(self, request: Any, client_address: Any) -> None:
        if self.verbose:
            super().handle_error(request, client_address)

    def shutdown(self) -> None:
        self._closing.set()
        super().shutdown()

    def server_close(self) -> None:
        """Close the listening socket and every open connection; stop the pool."""
        self._closing.set()
        super().server_close()
        with self._lock:
            for conn in list(self._active):
                with contextlib.suppress(OSError):
                    conn.shutdown(socket.SHUT_RDWR)  # wakes a worker blocked reading it
            self._wake.notify_all()

    # -- requests --------------------------------------------------------------------------
    def model_card(self, model_id: str = MODEL_ID) -> dict[str, Any]:
        return {"id": model_id, "object": "model", "created": 0, "owned_by": "agc-vln"}

    def handle_chat(self, raw: bytes) -> dict[str, Any]:
        """The chat.completion answering a request body's bytes (RequestError if bad);
        at most ``workers`` at once."""
        with self._compute:
            try:
                body = json.loads(raw)
            except RecursionError:
                raise RequestError(400, "request body is JSON nested too deeply") from None
            except (ValueError, UnicodeDecodeError) as e:
                raise RequestError(400, f"request body is not valid JSON: {e}") from None
            return self.complete(body)

    def complete(self, body: Any) -> dict[str, Any]:
        """The chat.completion object answering a request body (RequestError if bad)."""
        prompt, images = read_messages(body, self.max_image_pixels)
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
        pt = estimate_prompt_tokens(prompt, images)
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
    **options: Any,
) -> OfflineVLMServer:
    """A bound, not yet serving server: call ``serve_forever()`` (in a thread for tests;
    port 0 picks a free port, read it from ``server.server_address``); ``shutdown()`` and
    ``server_close()`` to stop. ``options``: the other :class:`OfflineVLMServer` arguments
    (``max_connections``, ``workers``, ``timeout_s``, ``max_image_pixels``)."""
    return OfflineVLMServer(host, port, responder, max_body_mb, verbose, **options)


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
    ap.add_argument(
        "--max-image-mp",
        type=float,
        default=DEFAULT_MAX_IMAGE_PIXELS / 1e6,
        help="largest accepted image, megapixels (checked before decoding)",
    )
    ap.add_argument(
        "--max-connections",
        type=int,
        default=DEFAULT_MAX_CONNECTIONS,
        help="connections served at once (more wait in the listen backlog)",
    )
    ap.add_argument(
        "--workers", type=int, default=None, help="requests answered at once (default: CPUs)"
    )
    ap.add_argument(
        "--timeout",
        type=float,
        default=DEFAULT_TIMEOUT_S,
        help="seconds a silent client is kept (mid-request or idle between requests)",
    )
    ap.add_argument("--verbose", action="store_true", help="log every request to stderr")
    args = ap.parse_args(argv)
    for name in ("max_body_mb", "max_image_mp", "max_connections", "timeout"):
        if not getattr(args, name) > 0:
            ap.error(f"--{name.replace('_', '-')} must be > 0")
    if args.workers is not None and args.workers < 1:
        ap.error("--workers must be >= 1")
    try:
        srv = serve(
            args.host,
            args.port,
            max_body_mb=args.max_body_mb,
            verbose=args.verbose,
            max_connections=args.max_connections,
            workers=args.workers,
            timeout_s=args.timeout,
            max_image_pixels=int(args.max_image_mp * 1e6),
        )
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
