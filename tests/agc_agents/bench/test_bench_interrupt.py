"""Ctrl-C and kills of a real `agc-vln bench`: prompt exits, no leftover worker processes,
the resume command printed once, the records intact and resumable."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from agc_agents.bench.workers import processes_in_session

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs /proc")

EXIT_BOUND_S = 20.0
"""Generous for a loaded 2-core machine; benchmarks/soak.py measures the real figure."""


def start_bench(out, *extra):
    cmd = [sys.executable, "-m", "agc_agents.cli", "bench", "--runs", "1"]
    cmd += ["--methods", "agc-vln", "--workers", "2", "--no-figures", "--out", str(out), *extra]
    return subprocess.Popen(
        cmd,
        start_new_session=True,  # its own process group, as a terminal's foreground job
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=default_sigint,  # as in a terminal, even if this test runs in background
    )


def default_sigint():
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def wait_for(predicate, timeout, proc):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        assert proc.poll() is None, proc.communicate()[1][-3000:]
        time.sleep(0.1)
    raise AssertionError("timed out waiting")


def records(out):
    path = out / "episodes.jsonl"
    return path.read_text().splitlines() if path.exists() else []


def gone(sid, timeout=10.0):
    deadline = time.monotonic() + timeout
    while processes_in_session(sid) and time.monotonic() < deadline:
        time.sleep(0.1)
    return processes_in_session(sid)


def test_ctrl_c_of_the_process_group_then_resume(tmp_path):
    out = tmp_path / "run"
    args = ("--episodes", "0-3", "--set", "env.time_budget=12")
    proc = start_bench(out, *args)
    try:
        wait_for(lambda: len(records(out)) >= 1, 300, proc)
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal does
        t0 = time.monotonic()
        _, err = proc.communicate(timeout=EXIT_BOUND_S)
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    assert took < EXIT_BOUND_S
    assert gone(proc.pid) == []
    assert err.count("Resume with:") == 1 and "Traceback" not in err, err
    resume = err.split("Resume with:", 1)[1].strip().splitlines()[0]
    assert resume.startswith("agc-vln bench ") and f"--out {out}" in resume
    before = records(out)
    assert before and all(json.loads(line)["status"] == "ok" for line in before)

    # the printed command finishes the run: every episode once, the old lines untouched
    argv = resume.split()[1:]
    done = subprocess.run(
        [sys.executable, "-m", "agc_agents.cli", *argv, "--no-progress"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    after = records(out)
    assert after[: len(before)] == before
    assert sorted(json.loads(line)["episode"] for line in after) == [0, 1, 2, 3]


def test_workers_die_with_a_killed_parent(tmp_path):
    proc = start_bench(tmp_path / "run", "--episodes", "0-3")
    try:
        wait_for(lambda: len(processes_in_session(proc.pid)) >= 3, 300, proc)  # 2 workers
        proc.kill()  # SIGKILL to the parent alone: it runs no cleanup
        proc.wait(timeout=30)
        assert gone(proc.pid) == []
    finally:
        if processes_in_session(proc.pid):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()


def test_watchdog_ends_an_orphan_without_the_death_signal(tmp_path):
    """The portable fallback alone (no prctl): a worker notices its parent is gone."""
    script = tmp_path / "orphan.py"
    script.write_text(
        "import os, sys, time\n"
        "from agc_agents.bench.workers import _watch_parent\n"
        "parent = os.getpid()\n"
        "if os.fork() == 0:\n"
        "    print(os.getpid(), flush=True)\n"
        "    _watch_parent(parent, 0.1)\n"
        "else:\n"
        "    time.sleep(30)\n"
    )
    proc = subprocess.Popen(
        [sys.executable, str(script)],
        stdout=subprocess.PIPE,
        text=True,
        start_new_session=True,
        env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)},
    )
    try:
        child = int(proc.stdout.readline())
        proc.kill()
        proc.wait(timeout=10)
        assert gone(proc.pid) == [], f"orphan {child} still alive"
    finally:
        if processes_in_session(proc.pid):
            os.killpg(proc.pid, signal.SIGKILL)
