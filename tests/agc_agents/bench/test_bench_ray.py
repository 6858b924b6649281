"""The Ray executor on a local Ray instance (pytest -m ray; CI runs them after the default
run, see .ci/run)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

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


def test_ray_run_killed_then_resumed_through_the_cli(tmp_path):
    """A real `agc-vln bench --executor ray` killed mid-run (the whole process group:
    driver, local Ray and its workers), then resumed with the same command: every episode
    recorded once, the lines written before the kill untouched, nothing left running."""
    pytest.importorskip("ray")
    from agc_agents.bench.workers import processes_in_session
    from agc_agents.cli import main

    out = tmp_path / "ray"
    argv = ["bench", "--executor", "ray", "--workers", "2", "--methods", "uav-3dspf"]
    argv += ["--episodes", "0-3", "--runs", "1", "--set", "env.time_budget=4", "--no-figures"]
    argv += ["--out", str(out)]
    path = out / "episodes.jsonl"
    proc = subprocess.Popen(
        [sys.executable, "-m", "agc_agents.cli", *argv, "--no-progress"],
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        deadline = time.monotonic() + 300
        while not (path.exists() and path.read_text().count("\n") >= 1):
            assert proc.poll() is None, proc.stderr.read().decode()[-3000:]
            assert time.monotonic() < deadline, "no record within 300 s"
            time.sleep(0.2)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    before = path.read_text().splitlines()
    end = time.monotonic() + 30
    while processes_in_session(proc.pid) and time.monotonic() < end:
        time.sleep(0.2)
    assert processes_in_session(proc.pid) == []

    assert main([*argv, "--no-progress"]) == 0
    after = path.read_text().splitlines()
    assert after[: len(before)] == before
    records = [json.loads(x) for x in after]
    assert sorted(r["episode"] for r in records) == [0, 1, 2, 3]
    assert all(r["status"] == "ok" for r in records), [r.get("error") for r in records]
