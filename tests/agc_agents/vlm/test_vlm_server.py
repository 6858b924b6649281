"""The offline server's HTTP surface, with raw stdlib requests (no litellm)."""

import base64
import http.client
import json
import threading

import numpy as np
import pytest

from agc_agents.vlm import encode_image, prompts
from agc_agents.vlm.server import decode_data_url, main, serve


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
