"""The offline server's HTTP surface, with raw stdlib requests and sockets (no litellm)."""

import base64
import http.client
import json
import socket
import struct
import threading
import time

import cv2
import numpy as np
import pytest

from agc_agents.vlm import OfflineVLM, encode_image, prompts
from agc_agents.vlm.server import decode_data_url, image_size, main, serve


@pytest.fixture(scope="module")
def port():
    srv = serve("127.0.0.1", 0, max_body_mb=1.0)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    yield srv.server_address[1]
    srv.shutdown()
    srv.server_close()


def _req(port, method, path, body=None, raw=None, headers=None):
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
    data = raw if raw is not None else (None if body is None else json.dumps(body).encode())
    conn.request(method, path, body=data, headers=headers or {"Content-Type": "application/json"})
    resp = conn.getresponse()
    out = resp.status, json.loads(resp.read() or b"null")
    conn.close()
    return out


def _chat(prompt, images):
    parts = [{"type": "text", "text": prompt}]
    parts += [{"type": "image_url", "image_url": {"url": encode_image(im)}} for im in images]
    return {"model": "agc-offline", "messages": [{"role": "user", "content": parts}]}


IMG = np.full((120, 160, 3), (66, 68, 72), np.uint8)


def test_models_and_health(port):
    status, body = _req(port, "GET", "/v1/models")
    assert status == 200 and body["data"][0]["id"] == "agc-offline"
    assert _req(port, "GET", "/health") == (200, {"status": "ok"})
    assert _req(port, "GET", "/v1/nothing")[0] == 404


def test_completion_shape_and_usage(port):
    status, body = _req(
        port,
        "POST",
        "/v1/chat/completions",
        _chat(prompts.locate("the red truck", (160, 120)), [IMG]),
    )
    assert status == 200
    content = body["choices"][0]["message"]["content"]
    assert json.loads(content)["height"] == 1  # an empty road: nothing found, ascend
    u = body["usage"]
    assert u["prompt_tokens"] > 85 and u["completion_tokens"] > 0
    assert u["total_tokens"] == u["prompt_tokens"] + u["completion_tokens"]


def test_foreign_prompt_task_by_keywords(port):
    foreign = "Here is a map. Return a list of waypoints from the car to the goal as JSON."
    status, body = _req(port, "POST", "/v1/chat/completions", _chat(foreign, [IMG]))
    assert status == 200
    assert "waypoints" in json.loads(body["choices"][0]["message"]["content"])


@pytest.mark.parametrize(
    "payload,status,match",
    [
        (b"{not json", 400, "not valid JSON"),
        (json.dumps({"model": "x"}).encode(), 400, "messages"),
        (json.dumps({"messages": []}).encode(), 400, "messages"),
        (json.dumps({"messages": ["hi"]}).encode(), 400, "content"),
        (
            json.dumps(
                {
                    "messages": [
                        {
                            "role": "user",
                            "content": [
                                {"type": "text", "text": "TASK: locate"},
                                {
                                    "type": "image_url",
                                    "image_url": {"url": "data:image/jpeg;base64,AAAA"},
                                },
                            ],
                        }
                    ]
                }
            ).encode(),
            400,
            "decodable",
        ),
        (
            json.dumps(
                {
                    "messages": [
                        {
                            "role": "user",
                            "content": [
                                {
                                    "type": "image_url",
                                    "image_url": {"url": "http://example.com/a.jpg"},
                                }
                            ],
                        }
                    ]
                }
            ).encode(),
            400,
            "data: image URLs",
        ),
        (
            json.dumps({"messages": [{"role": "user", "content": "TASK: locate"}]}).encode(),
            400,
            "needs an image",
        ),
        (
            json.dumps({"messages": [{"role": "user", "content": "hello there"}]}).encode(),
            400,
            "cannot tell the task",
        ),
    ],
)
def test_malformed_requests_are_4xx_json(port, payload, status, match):
    got, body = _req(port, "POST", "/v1/chat/completions", raw=payload)
    assert got == status
    assert match in body["error"]["message"]


@pytest.mark.parametrize(
    "params,match",
    [({"seed": "7"}, "seed must be an integer"), ({"temperature": 5}, "temperature must be")],
)
def test_bad_sampling_parameters_are_400(port, params, match):
    body = {**_chat(prompts.locate(None, (160, 120)), [IMG]), **params}
    got, reply = _req(port, "POST", "/v1/chat/completions", body)
    assert got == 400 and match in reply["error"]["message"]


def test_oversized_body_is_413(port):
    big = b"x" * (1 << 20 + 1)
    got, body = _req(port, "POST", "/v1/chat/completions", raw=big)
    assert got == 413 and "exceeds" in body["error"]["message"]


def test_data_url_roundtrip_keeps_rgb_order():
    img = np.zeros((32, 32, 3), np.uint8)
    img[..., 0] = 220  # red
    back = decode_data_url(encode_image(img, 95))
    assert back.shape == img.shape and back[..., 0].mean() > 200 and back[..., 2].mean() < 20
    png = base64.b64encode(b"not an image").decode()
    with pytest.raises(Exception, match="decodable"):
        decode_data_url("data:image/png;base64," + png)


def test_main_rejects_bad_arguments(capsys):
    with pytest.raises(SystemExit):
        main(["--max-body-mb", "0"])
    assert "max-body-mb" in capsys.readouterr().err


# -- hardening: every bad request is answered, resources stay bounded ---------------------
def _chat_bytes(prompt="TASK: locate_planar\nfind the truck", url=None):
    url = url or encode_image(IMG)
    parts = [{"type": "text", "text": prompt}, {"type": "image_url", "image_url": {"url": url}}]
    return json.dumps({"model": "m", "messages": [{"role": "user", "content": parts}]}).encode()


def test_wrong_content_type_is_415_and_the_connection_stays_usable(port):
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
    path, body = "/v1/chat/completions", _chat_bytes()
    conn.request("POST", path, body, {"Content-Type": "text/plain"})
    resp = conn.getresponse()
    assert resp.status == 415 and "application/json" in json.loads(resp.read())["error"]["message"]
    conn.request("POST", path, body, {"Content-Type": "application/json"})
    resp = conn.getresponse()
    assert resp.status == 200 and json.loads(resp.read())["choices"]
    conn.close()


@pytest.mark.parametrize(
    "url,match",
    [
        ("data:image/png;base64,!!!not*base64!!!", "not valid base64"),
        ("data:image/png;base64,", "no data"),
        ("data:image/png;base64," + base64.b64encode(b"GIF89a....").decode(), "decodable"),
    ],
)
def test_bad_image_data_is_400(port, url, match):
    status, body = _req(port, "POST", "/v1/chat/completions", raw=_chat_bytes(url=url))
    assert status == 400 and match in body["error"]["message"]


def test_deeply_nested_json_is_400(port):
    status, body = _req(port, "POST", "/v1/chat/completions", raw=b"[" * 100_000)
    assert status == 400 and "nested too deeply" in body["error"]["message"]


def _png_header(width, height):
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    chunk = b"IHDR" + ihdr
    return b"\x89PNG\r\n\x1a\n" + struct.pack(">I", 13) + chunk + struct.pack(">I", 0)


def test_an_image_over_the_pixel_cap_is_413_before_decoding(port):
    # a 60 KB PNG can decode to 8000 x 8000 (428 MB here before): the header says so first
    bomb = _png_header(8000, 8000) + b"\0" * 60_000
    url = "data:image/png;base64," + base64.b64encode(bomb).decode()
    status, body = _req(port, "POST", "/v1/chat/completions", raw=_chat_bytes(url=url))
    assert status == 413 and "8000 x 8000" in body["error"]["message"]


@pytest.mark.parametrize(
    "ext,fmt,params",
    [
        (".jpg", "jpeg", []),
        (".jpg", "jpeg", [cv2.IMWRITE_JPEG_PROGRESSIVE, 1]),
        (".png", "png", []),
        (".webp", "webp", []),
        (".webp", "webp", [cv2.IMWRITE_WEBP_QUALITY, 101]),  # lossless: VP8L
        (".bmp", "bmp", []),
    ],
)
def test_image_size_reads_headers(ext, fmt, params):
    img = np.random.default_rng(0).integers(0, 255, (37, 53, 3), dtype=np.uint8)
    ok, buf = cv2.imencode(ext, img, params)
    assert ok
    assert image_size(buf.tobytes()) == (fmt, 53, 37)
    assert image_size(b"not an image") is None and image_size(b"\xff\xd8\xff") is None


def test_a_failing_responder_is_a_500_json_error():
    class Broken(OfflineVLM):
        def respond(self, task, prompt, images, **sampling):
            raise RuntimeError("boom")

    srv = serve("127.0.0.1", 0, responder=Broken())
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    try:
        status, body = _req(
            srv.server_address[1],
            "POST",
            "/v1/chat/completions",
            _chat(prompts.locate_planar(None, (160, 120)), [IMG]),
        )
        assert status == 500 and "RuntimeError" in body["error"]["message"]
    finally:
        srv.shutdown()
        srv.server_close()


@pytest.fixture
def small_server():
    srv = serve("127.0.0.1", 0, max_connections=4, timeout_s=0.5)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    yield srv
    srv.shutdown()
    srv.server_close()


def _serving_threads():
    return sum(t.name == "agc-serve" for t in threading.enumerate())


def test_stalled_clients_are_dropped(small_server):
    port = small_server.server_address[1]
    head = (
        b"POST /v1/chat/completions HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
        b"Content-Length: 1000\r\n\r\n{"
    )
    stalled, idle = socket.create_connection(("127.0.0.1", port)), None
    try:
        stalled.sendall(head)  # then nothing more
        idle = socket.create_connection(("127.0.0.1", port))  # never sends anything
        for s in (stalled, idle):
            s.settimeout(10.0)
            assert s.recv(1024) == b""  # the server closed it (before our 10 s)
    finally:
        stalled.close()
        if idle is not None:
            idle.close()


def test_connections_beyond_the_pool_wait_and_are_then_served(small_server):
    port = small_server.server_address[1]
    before = _serving_threads()
    idle = [socket.create_connection(("127.0.0.1", port)) for _ in range(10)]
    try:
        time.sleep(0.2)
        assert _serving_threads() - before <= 4  # bounded pool, not a thread per socket
    finally:
        for s in idle:
            s.close()
    assert _req(port, "GET", "/health") == (200, {"status": "ok"})


def test_fifty_concurrent_clients_without_resets():
    srv = serve("127.0.0.1", 0, max_connections=8)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    body = _chat(prompts.locate_planar(None, (160, 120)), [IMG])
    errors, statuses = [], []
    start = threading.Barrier(50)

    def client():
        try:
            start.wait()
            statuses.append(_req(srv.server_address[1], "POST", "/v1/chat/completions", body)[0])
        except Exception as e:  # a reset would land here
            errors.append(repr(e))

    threads = [threading.Thread(target=client) for _ in range(50)]
    try:
        for t in threads:
            t.start()
        for t in threads:
            t.join(60)
    finally:
        srv.shutdown()
        srv.server_close()
    assert not errors and statuses == [200] * 50
