"""The Ray executor on a local Ray instance (opt-in: pytest -m ray)."""

from __future__ import annotations

import pytest

from agc_agents.bench.executors import run_batch
from agc_agents.bench.records import AgentOutcome
from agc_agents.bench.runner import EpisodeSpec

pytestmark = pytest.mark.ray


def ray_episode(spec: EpisodeSpec):
    if spec.episode == 2:
        raise ValueError("episode 2 raises")
    import os

    return spec.base_record(
        agents={
            "uav": AgentOutcome(success=True, arrival_time=1.0),
            "ugv": AgentOutcome(active=False),
        },
        success=True,
        config={"pid": os.getpid()},
    )


def test_ray_tasks():
    ray = pytest.importorskip("ray")
    specs = [
        EpisodeSpec(method="m", team="m", suite="s", episode=i, run=0, seed=i) for i in range(5)
    ]
    got = []
    n = run_batch(specs, ray_episode, got.append, executor="ray", workers=2)
    assert n == 5
    by_ep = {r.episode: r for r in got}
    assert sorted(by_ep) == list(range(5))
    assert by_ep[2].status == "error" and "episode 2 raises" in by_ep[2].error
    assert all(by_ep[i].ok for i in (0, 1, 3, 4))
    assert not ray.is_initialized()  # the executor shut down the Ray it started


def test_ray_real_episodes_through_the_cli(tmp_path):
    pytest.importorskip("ray")
    import json

    from agc_agents.cli import main

    out = tmp_path / "ray"
    rc = main(
        [
            "bench",
            "--executor",
            "ray",
            "--workers",
            "2",
            "--methods",
            "uav-3dspf",
            "--episodes",
            "0-1",
            "--runs",
            "1",
            "--set",
            "env.time_budget=4",
            "--no-progress",
            "--no-figures",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    records = [json.loads(x) for x in (out / "episodes.jsonl").read_text().splitlines()]
    assert sorted(r["episode"] for r in records) == [0, 1]
    assert all(r["status"] == "ok" for r in records), [r.get("error") for r in records]
