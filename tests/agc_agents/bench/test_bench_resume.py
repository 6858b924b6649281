"""A benchmark killed midway resumes into the same --out without duplicates or losses."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

from agc_agents.bench.records import RunDir, iter_records

SCRIPT = textwrap.dedent(
    """
    import sys, time
    from agc_agents.bench.batch import BenchConfig, run_benchmark
    from agc_agents.bench.records import AgentOutcome

    def fake(spec, vlm=None):
        time.sleep(float(sys.argv[2]))
        win = (spec.episode + spec.run) % 3 != 0
        uav = AgentOutcome(success=win, arrival_time=20.0 + spec.episode if win else None,
                           final_distance=2.0 if win else 40.0, path_length=60.0,
                           path_length_at_arrival=60.0 if win else None, shortest_path=55.0)
        return spec.base_record(agents={"uav": uav, "ugv": AgentOutcome(active=False)},
                                success=win, config={"seed": spec.seed})

    if __name__ == "__main__":
        cfg = BenchConfig(out=sys.argv[1], methods=("uav-3dspf", "uav-spf"), runs=2,
                          episodes=tuple(range(5)), executor=sys.argv[3], workers=2,
                          progress=False, figures=False)
        run_benchmark(cfg, episode_fn=fake)
    """
)


def _lines(path):
    return path.read_text().splitlines() if path.exists() else []


def test_kill_and_resume(tmp_path):
    script = tmp_path / "fake_bench.py"
    script.write_text(SCRIPT)
    out = tmp_path / "run"
    records = out / "episodes.jsonl"
    proc = subprocess.Popen(
        [sys.executable, str(script), str(out), "0.4", "processes"],
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        # the runner warms its workers (town, raster) first: minutes on a loaded machine
        deadline = time.monotonic() + 300
        while len(_lines(records)) < 6 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert proc.poll() is None, proc.stderr.read().decode()
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the runner and its workers, mid-batch
        proc.wait()
    before = _lines(records)
    assert 6 <= len(before) < 20

    done = subprocess.run(
        [sys.executable, str(script), str(out), "0", "serial"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    after = _lines(records)
    assert after[: len(before)] == before  # nothing rewritten
    keys = [
        tuple(json.loads(line)[k] for k in ("method", "suite", "episode", "run")) for line in after
    ]
    assert len(keys) == len(set(keys)) == 20  # every episode once, no duplicates
    summary = json.loads((out / "summary.json").read_text())
    assert summary["uav-3dspf"]["episodes"] == summary["uav-spf"]["episodes"] == 10
    # 7 of the 10 (episode, run) pairs have (episode + run) % 3 != 0
    assert summary["uav-spf"]["SR_joint"] == 0.7

    again = subprocess.run(
        [sys.executable, str(script), str(out), "0", "serial"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert again.returncode == 0
    assert _lines(records) == after  # a complete run is not rerun
    assert len(list(iter_records(records))) == 20
    assert RunDir(out).read_config()["methods"] == ["uav-3dspf", "uav-spf"]


def test_resume_past_a_garbage_line_warns_with_file_and_line(tmp_path, capsys):
    """A line corrupted in the middle of episodes.jsonl is skipped with a warning naming
    the file and line; its episode is rerun, the other records are kept."""
    from agc_agents.cli import main

    out = tmp_path / "run"
    argv = ["bench", "--methods", "uav-spf", "--episodes", "0-2", "--runs", "1"]
    argv += ["--set", "env.time_budget=3", "--executor", "serial", "--no-progress"]
    argv += ["--no-figures", "--out", str(out)]
    assert main(argv) == 0
    path = out / "episodes.jsonl"
    lines = _lines(path)
    path.write_text("\n".join([lines[0], "}}garbage{{", lines[2]]) + "\n")
    capsys.readouterr()
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert f"agc-vln: warning: {path}:2: not an episode record" in err
    episodes = sorted(json.loads(x)["episode"] for x in _lines(path) if x.startswith("{"))
    assert episodes == [0, 1, 2]  # the lost episode 1 ran again; 0 and 2 were kept


def test_a_corrupt_cache_stops_the_batch_at_once(tmp_path):
    """An error that no later episode can get past (an unreadable VLM cache) stops the
    batch with its message: no further episode starts."""
    from agc_agents.bench.batch import BenchConfig, run_benchmark

    config = BenchConfig(
        out=str(tmp_path / "run"),
        methods=("uav-3dspf",),
        runs=1,
        episodes=tuple(range(6)),
        executor="serial",
        progress=False,
        figures=False,
    )
    report = run_benchmark(config, episode_fn=corrupt_after_first)
    assert report.stopped and "file is not a database" in report.stopped
    rs = [json.loads(x) for x in _lines(tmp_path / "run" / "episodes.jsonl")]
    assert [(r["episode"], r["status"], r["error_kind"]) for r in rs] == [
        (0, "ok", None),
        (1, "error", "fatal"),
    ]


def corrupt_after_first(spec, vlm=None):
    import sqlite3

    from agc_agents.bench.records import AgentOutcome

    if spec.episode >= 1:
        raise sqlite3.DatabaseError("file is not a database")
    return spec.base_record(agents={"uav": AgentOutcome(), "ugv": AgentOutcome(active=False)})
