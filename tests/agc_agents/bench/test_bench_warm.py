"""Workers forked from a warmed bench process begin with the batch's suite, town and
raster loaded; with threads about, or when asked, workers are spawned as before.

Each case runs in a fresh interpreter, as ``agc-vln bench`` does: the test process itself
may hold threads that other tests left behind, and then it rightly never forks."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from agc_agents.bench.records import AgentOutcome

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="fork: Linux")
HERE = Path(__file__).resolve().parent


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


def fresh_python(code: str) -> dict:
    """Run ``code`` in a new interpreter (this directory importable); its last line, JSON."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(HERE), *sys.path])}
    out = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


BATCH = """
    import json, os
    from agc_agents.bench import BenchConfig, run_benchmark
    from agc_agents.bench.records import read_records
    import test_bench_warm
    config = BenchConfig(out={out!r}, methods=("uav-spf",), runs=1, episodes=(0, 1),
                         workers=2, progress=False, figures=False, start_method={start!r})
    run_benchmark(config, episode_fn=test_bench_warm.loaded_state_episode)
    print(json.dumps({{"parent": os.getpid(),
                       "workers": [r.config for r in read_records(config.out)]}}))
"""


def batch(tmp_path, start: str) -> tuple[int, list[dict]]:
    got = fresh_python(BATCH.format(out=str(tmp_path / start), start=start))
    return got["parent"], got["workers"]


@linux_only
def test_auto_forks_only_without_other_threads():
    got = fresh_python(
        """
        import json, threading
        from agc_agents.bench.warm import can_fork, start_method
        alone = start_method("auto")
        release = threading.Event()
        t = threading.Thread(target=release.wait)
        t.start()
        busy = start_method("auto"), can_fork()
        release.set()
        t.join()
        print(json.dumps({"alone": alone, "busy": busy, "asked": start_method("spawn")}))
        """
    )
    assert got == {"alone": "fork", "busy": ["spawn", False], "asked": "spawn"}


@linux_only
def test_forked_workers_begin_with_the_suite_and_raster_loaded(tmp_path):
    parent, configs = batch(tmp_path, "auto")
    assert len(configs) == 2 and all(c["pid"] != parent for c in configs)
    assert all(c["suites_loaded"] >= 1 and c["rasters_loaded"] >= 1 for c in configs)


def test_spawned_workers_load_for_themselves(tmp_path):
    parent, configs = batch(tmp_path, "spawn")
    assert len(configs) == 2 and all(c["pid"] != parent for c in configs)
    assert all(c["suites_loaded"] == 0 and c["rasters_loaded"] == 0 for c in configs)
