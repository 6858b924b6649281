"""Workers forked from a warmed bench process begin with the batch's suite, town and
raster loaded; with threads about, or when asked, workers are spawned as before."""

from __future__ import annotations

import os
import sys
import threading

import pytest

from agc_agents.bench import BenchConfig, run_benchmark
from agc_agents.bench.records import AgentOutcome, read_records
from agc_agents.bench.warm import can_fork, start_method

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="fork: Linux")


def loaded_state_episode(spec, vlm=None):
    """A trivial record noting what this worker had loaded when the episode began."""
    from agc_env.scenario import _cached_suite
    from agc_env.sensors import TownRaster

    return spec.base_record(
        agents={"uav": AgentOutcome(), "ugv": AgentOutcome(active=False)},
        config={
            "pid": os.getpid(),
            "suites_loaded": _cached_suite.cache_info().currsize,
            "rasters_loaded": len(TownRaster._cache),
        },
    )


def run(tmp_path, start: str):
    config = BenchConfig(
        out=str(tmp_path / start),
        methods=("uav-spf",),
        runs=1,
        episodes=(0, 1),
        workers=2,
        progress=False,
        figures=False,
        start_method=start,
    )
    run_benchmark(config, episode_fn=loaded_state_episode)
    return [r.config for r in read_records(config.out)]


@linux_only
def test_auto_forks_only_without_other_threads():
    assert can_fork() and start_method("auto") == "fork"
    release = threading.Event()
    t = threading.Thread(target=release.wait)
    t.start()
    try:
        assert not can_fork() and start_method("auto") == "spawn"
    finally:
        release.set()
        t.join()
    assert start_method("spawn") == "spawn" and start_method("forkserver") == "forkserver"


@linux_only
def test_forked_workers_begin_with_the_suite_and_raster_loaded(tmp_path):
    configs = run(tmp_path, "auto")
    assert len(configs) == 2 and all(c["pid"] != os.getpid() for c in configs)
    assert all(c["suites_loaded"] >= 1 and c["rasters_loaded"] >= 1 for c in configs)


def test_spawned_workers_load_for_themselves(tmp_path):
    configs = run(tmp_path, "spawn")
    assert len(configs) == 2 and all(c["pid"] != os.getpid() for c in configs)
    assert all(c["suites_loaded"] == 0 and c["rasters_loaded"] == 0 for c in configs)
