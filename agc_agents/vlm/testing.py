"""A fault-injecting loopback model server, for tests and the soak benchmark.

:class:`FaultServer` speaks the OpenAI chat-completions API like ``agc-vln serve`` (it
is that server, answering with the offline responder when the fault is ``"ok"``) and
misbehaves on request, the way real providers and self-hosted servers do::

    with FaultServer("rate_limit") as srv:
        client = LiteLLMClient("openai/agc-offline", api_base=srv.url)
        client.query(...)          # -> reply.error.kind == "rate_limit"
    closed_port_url()              # an api_base where nothing listens ("unreachable")

Faults (:data:`FAULTS`) and what a client should report:

=================  =================================================  ================
fault              the server                                         error kind
=================  =================================================  ================
``ok``             answers with the offline responder                 (none)
``garbage``        answers prose with stray brackets, no JSON         ``no_json``
``empty``          answers an empty content                           ``empty``
``refusal``        answers an OpenAI-style ``refusal``, no content    ``refusal``
``out_of_range``   answers points far outside the image               ``out_of_image``
``rate_limit``     429 with ``Retry-After: 1``                        ``rate_limit``
``server_error``   500                                                ``server``
``hang``           reads the request, never answers                   ``timeout``
``trickle``        sends the headers, then a byte a second, forever   ``timeout``
``drop``           reads the request, closes the connection           ``connection``
``huge``           answers a 5 MB content                             ``too_large``
``auth``           401 (as for a wrong or missing key)                ``auth``
``not_found``      404 model not found                                ``not_found``
``bad_request``    400 invalid request                                ``bad_request``
``malformed``      200 with a body that is not JSON                   ``malformed``
``echo``           answers the request's Authorization header         ``no_json``
=================  =================================================  ================

``FaultServer(api_key="k")`` answers 401 to any request whose ``Authorization`` is not
``Bearer k`` (whatever the fault). ``script`` gives one fault per request in turn (the
last repeats), e.g. ``["server_error", "ok"]``; ``calls`` counts the chat requests.
"""

from __future__ import annotations

import json
import socket
import threading
from collections.abc import Sequence
from typing import Any

from agc_agents.vlm.server import OfflineVLMServer, _Handler

FAULTS = (
    "ok",
    "garbage",
    "empty",
    "refusal",
    "out_of_range",
    "rate_limit",
    "server_error",
    "hang",
    "trickle",
    "drop",
    "huge",
    "auth",
    "not_found",
    "bad_request",
    "malformed",
    "echo",
)

EXPECTED_KIND: dict[str, str | None] = {
    "ok": None,
    "garbage": "no_json",
    "empty": "empty",
    "refusal": "refusal",
    "out_of_range": "out_of_image",
    "rate_limit": "rate_limit",
    "server_error": "server",
    "hang": "timeout",
    "trickle": "timeout",
    "drop": "connection",
    "huge": "too_large",
    "auth": "auth",
    "not_found": "not_found",
    "bad_request": "bad_request",
    "malformed": "malformed",
    "echo": "no_json",
}
"""The error kind a client should report for each fault (``None``: a usable reply)."""

GARBAGE = "Well... ]] the truck {is} maybe there [[ or } not, who knows {{ ] ok"
HUGE_BYTES = 5 << 20


class _FaultHandler(_Handler):
    server: FaultServer

    def do_POST(self) -> None:
        srv = self.server
        fault = srv.next_fault()
        if srv.api_key is not None and self.headers.get("Authorization") != (
            f"Bearer {srv.api_key}"
        ):
            fault = "auth"
        if fault == "ok":
            super().do_POST()
            return
        length = int(self.headers.get("Content-Length") or 0)
        self.rfile.read(length)
        if fault == "hang":
            srv.stopping.wait(srv.hang_s)
            self.close_connection = True
            return
        if fault == "trickle":  # every read gets a byte: only a whole-query budget ends it
            self.close_connection = True
            self.send_response(200)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(1 << 20))
            self.end_headers()
            self.wfile.write(b'{"id": "chatcmpl-trickle", "choices": [')
            while not srv.stopping.wait(srv.trickle_s):
                self.wfile.write(b" ")
            return
        if fault == "drop":
            self.close_connection = True
            self.connection.shutdown(socket.SHUT_RDWR)
            return
        if fault in _STATUS:
            status, text, code = _STATUS[fault]
            self.send_response(status)
            if fault == "rate_limit":
                self.send_header("Retry-After", "1")
            data = json.dumps({"error": {"message": text, "type": code, "code": code}}).encode()
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(data)))
            self.end_headers()
            self.wfile.write(data)
            return
        if fault == "malformed":
            data = b"<html><body>502 proxy says hello</body></html>"
            self.send_response(200)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(data)))
            self.end_headers()
            self.wfile.write(data)
            return
        if fault == "refusal":
            message = {"role": "assistant", "content": None, "refusal": "I can't help with that."}
        else:
            message = {"role": "assistant", "content": _content(fault, self)}
        self._send(
            200,
            {
                "id": "chatcmpl-fault",
                "object": "chat.completion",
                "created": 0,
                "model": "fault",
                "choices": [{"index": 0, "message": message, "finish_reason": "stop"}],
                "usage": {"prompt_tokens": 10, "completion_tokens": 10, "total_tokens": 20},
            },
        )


_STATUS = {
    "rate_limit": (429, "Rate limit reached for requests; try again in 1 s", "rate_limit"),
    "server_error": (500, "The server had an error while processing your request", "server"),
    "auth": (401, "Incorrect API key provided", "invalid_api_key"),
    "not_found": (404, "The model 'x' does not exist or you do not have access", "not_found"),
    "bad_request": (400, "Invalid 'messages': unsupported parameter", "invalid_request"),
}


def _content(fault: str, handler: _FaultHandler) -> str:
    if fault == "garbage":
        return GARBAGE
    if fault == "empty":
        return ""
    if fault == "out_of_range":
        far = [[-50000, 90000]] * 10
        return json.dumps({"point": far[0], "height": 0, "waypoints": far, "action": "warp"})
    if fault == "huge":
        return "x" * HUGE_BYTES
    if fault == "echo":
        return "you sent: " + str(handler.headers.get("Authorization"))
    raise ValueError(f"unknown fault {fault!r}; expected one of {FAULTS}")


class FaultServer(OfflineVLMServer):
    """``agc-vln serve`` with injected faults, serving in a daemon thread from start.

    Args:
        fault: one of :data:`FAULTS` for every request, or ``script``: one per request.
        api_key: if set, requests without ``Authorization: Bearer <api_key>`` get 401.
        hang_s: how long ``hang`` holds a request (it ends early on :meth:`close`).
        trickle_s: the pause between the bytes ``trickle`` sends.
        host: the address to listen on.
        port: the port (0: a free port).
        **options: :class:`~agc_agents.vlm.server.OfflineVLMServer` arguments.
    """

    def __init__(
        self,
        fault: str = "ok",
        script: Sequence[str] | None = None,
        api_key: str | None = None,
        hang_s: float = 60.0,
        trickle_s: float = 1.0,
        host: str = "127.0.0.1",
        port: int = 0,
        **options: Any,
    ):
        steps = list(script) if script is not None else [fault]
        bad = [f for f in steps if f not in FAULTS]
        if not steps or bad:
            raise ValueError(f"faults must be among {FAULTS}, got {bad or steps}")
        options.setdefault("timeout_s", hang_s + 5.0)
        super().__init__(host, port, **options)
        self.RequestHandlerClass = _FaultHandler
        self.script = steps
        self.api_key = api_key
        self.hang_s = float(hang_s)
        self.trickle_s = float(trickle_s)
        self.calls = 0
        self.stopping = threading.Event()
        self._count_lock = threading.Lock()
        self._thread = threading.Thread(target=self.serve_forever, daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        """The ``api_base`` to give a client: ``http://127.0.0.1:PORT/v1``."""
        host, port = self.server_address[:2]
        return f"http://{host}:{port}/v1"

    def next_fault(self) -> str:
        with self._count_lock:
            step = self.script[min(self.calls, len(self.script) - 1)]
            self.calls += 1
        return step

    def close(self) -> None:
        """Stop serving, release hanging requests, close the socket."""
        self.stopping.set()
        self.shutdown()
        self.server_close()
        self._thread.join(timeout=5.0)

    def __enter__(self) -> FaultServer:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def closed_port_url() -> str:
    """An ``api_base`` on 127.0.0.1 where nothing listens (connections are refused)."""
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return f"http://127.0.0.1:{port}/v1"
