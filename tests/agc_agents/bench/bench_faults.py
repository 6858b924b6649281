"""A fault-injecting loopback model server for the bench's fault-mode tests.

The same API as the VLM layer's ``agc_agents.vlm.testing.FaultServer`` (being built on
another branch) for the faults these tests use: ``FaultServer(fault, script=...)``,
``.url``, ``.calls``, ``.close()``, and :func:`closed_port_url`. Once that module is
merged, import from it and delete this file.
"""

from __future__ import annotations

import socket
import threading
from collections.abc import Sequence
from typing import Any

from agc_agents.vlm.server import OfflineVLMServer, _Handler

GARBAGE = "Well... ]] the truck {is} maybe there [[ or } not, who knows {{ ] ok"
_STATUS = {
    "server_error": (500, "The server had an error while processing your request"),
    "auth": (401, "Incorrect API key provided"),
}


class _FaultHandler(_Handler):
    server: FaultServer

    def do_POST(self) -> None:
        fault = self.server.next_fault()
        if fault == "ok":
            super().do_POST()
            return
        self.rfile.read(int(self.headers.get("Content-Length") or 0))
        if fault == "hang":
            self.server.stopping.wait(self.server.hang_s)
            self.close_connection = True
            return
        if fault in _STATUS:
            status, message = _STATUS[fault]
            self._send(status, {"error": {"message": message, "type": fault, "code": fault}})
            return
        message = {"role": "assistant", "content": GARBAGE}
        self._send(
            200,
            {
                "id": "f",
                "object": "chat.completion",
                "created": 0,
                "model": "f",
                "choices": [{"index": 0, "message": message, "finish_reason": "stop"}],
                "usage": {"prompt_tokens": 1, "completion_tokens": 1},
            },
        )


class FaultServer(OfflineVLMServer):
    """``agc-vln serve`` answering with ``fault`` (``ok``, ``garbage``, ``server_error``,
    ``hang``, ``auth``), or per request from ``script`` (the last repeats)."""

    def __init__(self, fault: str = "ok", script: Sequence[str] | None = None, hang_s=60.0):
        super().__init__("127.0.0.1", 0)
        self.RequestHandlerClass = _FaultHandler
        self.script = list(script) if script is not None else [fault]
        self.hang_s = hang_s
        self.calls = 0
        self.stopping = threading.Event()
        self._count = threading.Lock()
        self._thread = threading.Thread(target=self.serve_forever, daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        host, port = self.server_address[:2]
        return f"http://{host}:{port}/v1"

    def next_fault(self) -> str:
        with self._count:
            step = self.script[min(self.calls, len(self.script) - 1)]
            self.calls += 1
        return step

    def close(self) -> None:
        self.stopping.set()
        self.shutdown()
        self.server_close()
        self._thread.join(timeout=5.0)

    def __enter__(self) -> FaultServer:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def closed_port_url() -> str:
    """An ``api_base`` on 127.0.0.1 where nothing listens."""
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return f"http://127.0.0.1:{port}/v1"
