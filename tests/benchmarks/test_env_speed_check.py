"""The camera regression guard of benchmarks/env_speed.py (CI runs ``--check``): its
verdicts from committed figures, never from a wall-clock limit."""

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import env_speed  # noqa: E402


@pytest.fixture(scope="module")
def sim():
    import agc_env

    return agc_env.parallel_env().sim


@pytest.fixture(autouse=True)
def two_cases(monkeypatch):
    """Two of the camera cases (real frames and warps, fewer of them)."""
    cases = env_speed.camera_cases

    def first_two(sim):
        return dict(list(cases(sim).items())[:2])

    monkeypatch.setattr(env_speed, "camera_cases", first_two)


def test_missing_figures_fail_instead_of_being_written(sim, tmp_path):
    baseline = tmp_path / "baseline.json"
    assert env_speed.check(sim, 1, False, baseline) == 2
    assert not baseline.exists()
    assert env_speed.check(sim, 1, True, baseline) == 0
    assert set(json.loads(baseline.read_text())) == set(env_speed.camera_cases(sim))


def test_verdicts_against_committed_figures(sim, tmp_path):
    baseline = tmp_path / "baseline.json"
    names = list(env_speed.camera_cases(sim))
    baseline.write_text(json.dumps({n: 1000.0 for n in names}))
    assert env_speed.check(sim, 1, False, baseline) == 0
    baseline.write_text(json.dumps({names[0]: 1000.0, names[1]: 0.01}))  # impossibly fast
    assert env_speed.check(sim, 1, False, baseline, retries=1) == 1
