"""A 3-episode bench against a real loopback server that misbehaves: each fault mode ends
within a stated bound, with a clear message, and every episode that ran recorded.

Bounds are generous (a loaded 2-core machine); what they catch is the old behaviour of
minutes per query and no record at all.
"""

from __future__ import annotations

import importlib.util
import json
import time

import pytest

from agc_agents.cli import main
from agc_agents.vlm.testing import FaultServer, closed_port_url

pytestmark = pytest.mark.skipif(importlib.util.find_spec("litellm") is None, reason="needs litellm")

BOUND_S = 60.0


def bench(out, api_base, *extra):
    argv = ["bench", "--methods", "uav-3dspf", "--episodes", "0-2", "--runs", "1"]
    argv += ["--vlm", "openai/agc-offline", "--api-base", api_base]
    argv += ["--set", "env.time_budget=12", "--set", "vlm.retries=0", "--set", "vlm.timeout=1"]
    argv += ["--no-progress", "--no-figures", "--out", str(out), *extra]
    t0 = time.monotonic()
    code = main(argv)
    return code, time.monotonic() - t0


def records(out):
    return [json.loads(x) for x in (out / "episodes.jsonl").read_text().splitlines()]


@pytest.mark.parametrize(
    "fault,words",
    [("auth", "credentials"), ("server_error", "server"), ("hang", "timeout")],
)
def test_preflight_refuses_a_model_that_cannot_answer(tmp_path, capsys, fault, words):
    with FaultServer(fault, hang_s=10) as srv:
        code, took = bench(tmp_path / "run", srv.url)
        assert srv.calls == 1  # one probe, no episode
    err = capsys.readouterr().err
    assert code == 2 and took < BOUND_S
    assert "cannot be used" in err and words in err and "Traceback" not in err
    assert not (tmp_path / "run").exists()


def test_preflight_refuses_an_unreachable_server(tmp_path, capsys):
    code, took = bench(tmp_path / "run", closed_port_url())
    err = capsys.readouterr().err
    assert code == 2 and took < BOUND_S
    assert "cannot be used" in err and "cannot connect" in err
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("fault", ["server_error", "hang"])
def test_breaker_stops_a_batch_whose_server_fails_after_the_preflight(tmp_path, capsys, fault):
    with FaultServer(script=["ok", fault], hang_s=10) as srv:
        code, took = bench(tmp_path / "run", srv.url, "--max-failures", "3")
        calls = srv.calls
    err = capsys.readouterr().err
    assert code == 3 and took < BOUND_S, err
    assert "stopped early" in err and "VLM calls in a row failed" in err
    assert "fix the cause, then resume with" in err
    rs = records(tmp_path / "run")
    assert sorted(r["episode"] for r in rs) == [0, 1, 2]  # all three were in flight
    assert {r["status"] for r in rs} == {"error"}
    assert {r["error_kind"] for r in rs} <= {"circuit_open", "vlm_unavailable"}
    assert calls <= 1 + 3 + 3  # the probe, the failures that opened it, those in flight


def test_garbage_replies_are_the_methods_result_and_flagged(tmp_path, capsys):
    with FaultServer("garbage") as srv:
        code, took = bench(tmp_path / "run", srv.url)
    err = capsys.readouterr().err
    assert code == 3 and took < BOUND_S, err  # most calls failed: said by the exit code
    assert "not usable" in err  # the preflight's note
    assert "VLM calls failed" in err and "not in a usable form" in err
    rs = records(tmp_path / "run")
    assert sorted(r["episode"] for r in rs) == [0, 1, 2]
    assert all(r["status"] == "ok" for r in rs)  # scored: the model answered, badly
    assert all(r["agents"]["uav"]["vlm"]["failures"].get("no_json") for r in rs)
    summary = (tmp_path / "run" / "summary.md").read_text()
    assert "## Notes" in summary and "VLM calls failed" in summary


def test_unavailable_episodes_are_errors_not_method_failures(tmp_path, capsys):
    """Without the preflight and a breaker too high to open, a dead server still costs
    little: every episode is recorded as vlm_unavailable, none scored as a failure of the
    method or attributed to global localisation."""
    url = closed_port_url()
    code, took = bench(tmp_path / "run", url, "--no-preflight", "--max-failures", "100000")
    err = capsys.readouterr().err
    assert code == 1 and took < BOUND_S, err
    rs = records(tmp_path / "run")
    assert sorted(r["episode"] for r in rs) == [0, 1, 2]
    assert {r["error_kind"] for r in rs} == {"vlm_unavailable"}
    assert all("the VLM was unavailable" in r["error"] for r in rs)
    details = json.loads((tmp_path / "run" / "details.json").read_text())
    assert details["attribution"] == {}
    assert "mostly unavailable" in err


def test_preflight_without_litellm_says_how_to_install_it(tmp_path):
    import os
    import subprocess
    import sys

    shadow = tmp_path / "shadow" / "litellm"
    shadow.mkdir(parents=True)
    (shadow / "__init__.py").write_text("raise ImportError('litellm is not installed here')\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(shadow.parent), *sys.path])}
    out = tmp_path / "run"
    argv = ["bench", "--vlm", "openai/some-model", "--api-base", closed_port_url()]
    argv += ["--episodes", "0", "--runs", "1", "--out", str(out)]
    proc = subprocess.run(
        [sys.executable, "-m", "agc_agents.cli", *argv],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 2, proc.stderr
    assert 'pip install "agc-vln[vlm]"' in proc.stderr and "Traceback" not in proc.stderr
    assert not out.exists()
