"""A remote-model run end to end: litellm over HTTP to the offline server on loopback,
episodes in threads sharing one bounded client."""

from __future__ import annotations

import json
import threading

import pytest

pytest.importorskip("litellm")

from agc_agents.bench.batch import BenchConfig, run_benchmark  # noqa: E402
from agc_agents.bench.runner import VLMSpec  # noqa: E402
from agc_agents.vlm.server import MODEL_ID, serve  # noqa: E402


@pytest.fixture
def server():
    srv = serve(port=0)
    thread = threading.Thread(target=srv.serve_forever, daemon=True)
    thread.start()
    host, port = srv.server_address[:2]
    yield f"http://{host}:{port}/v1"
    srv.shutdown()
    srv.server_close()


def test_litellm_over_http(tmp_path, server):
    config = BenchConfig(
        out=str(tmp_path / "remote"),
        methods=("uav-3dspf", "agc-vln"),
        runs=1,
        episodes=(0,),
        vlm=VLMSpec(model=f"openai/{MODEL_ID}", api_base=server, options={"retries": 0}),
        env_options={"time_budget": 9.0},
        max_in_flight=2,
        progress=False,
        figures=False,
    )
    report = run_benchmark(config)
    assert set(report.summaries) == {"uav-3dspf", "agc-vln"}
    records = [json.loads(x) for x in (tmp_path / "remote" / "episodes.jsonl").open()]
    assert len(records) == 2
    for r in records:
        assert r["status"] == "ok", r.get("error")
        assert r["config"]["vlm"]["model"] == f"openai/{MODEL_ID}"
        uav = r["agents"]["uav"]["vlm"]
        assert uav["calls"] >= 1 and uav["ok"] >= 1
        assert uav["latency_s"] is not None and uav["latency_s"] > 0  # kept for remote models
    assert json.loads((tmp_path / "remote" / "config.json").read_text())["executor"] == "local"
