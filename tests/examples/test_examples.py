"""The examples: each answers --help (and does nothing else), and the PPO hand-off
command that train_ugv_ppo.py prints is one `agc-vln bench` accepts and runs."""

from __future__ import annotations

import importlib.util
import json
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = sorted((Path(__file__).resolve().parents[2] / "examples").glob("*.py"))


def test_every_example_shows_help():
    assert EXAMPLES
    procs = {
        p.name: subprocess.Popen(
            [sys.executable, str(p), "--help"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for p in EXAMPLES
    }
    for name, proc in procs.items():
        out, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, f"{name}: {err[-2000:]}"
        assert out.startswith("usage:") and "--help" in out, f"{name} ran instead: {out[:300]}"


def load_example(name: str):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES[0].parent / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_printed_ppo_command_runs(tmp_path):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO

    from agc_agents.cli import main
    from agc_agents.learned import save_tracker
    from agc_env.gym import UGVNavEnv

    env = UGVNavEnv(obs_mode="vector", action_mode="discrete", time_limit=20.0)
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=32, seed=0, device="cpu")
    path = save_tracker(model, tmp_path / "tracker", env)
    command = load_example("train_ugv_ppo").bench_command(path)
    argv = shlex.split(command)
    assert argv[:2] == ["agc-vln", "bench"]
    out = tmp_path / "run"
    extra = ["--episodes", "0", "--runs", "1", "--set", "env.time_budget=6", "--executor"]
    extra += ["serial", "--no-progress", "--no-figures", "--out", str(out)]
    assert main(argv[1:] + extra) == 0
    (record,) = [json.loads(x) for x in (out / "episodes.jsonl").read_text().splitlines()]
    assert record["status"] == "ok", record.get("error")
    assert record["config"]["team_options"]["ugv.tracker"] == f"ppo:{path}"
