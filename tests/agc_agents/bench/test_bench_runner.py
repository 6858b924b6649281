"""run_episode on the real env and teams: ground truth, logs and their checks."""

from __future__ import annotations

import math

import pytest

from agc_agents.bench.metrics import first_arrival, joint_success
from agc_agents.bench.records import EpisodeRecord
from agc_agents.bench.runner import EpisodeSpec, derive_seed, run_episode

BUDGET = {"time_budget": 24.0}


def spec(team: str, episode: int = 0, **kw) -> EpisodeSpec:
    return EpisodeSpec(
        method=team,
        team=team,
        suite="town10hd",
        episode=episode,
        run=0,
        seed=derive_seed(0, episode, 0),
        env_options={**BUDGET, **kw.pop("env", {})},
        **kw,
    )


@pytest.fixture(scope="module")
def agc_record():
    return run_episode(spec("agc-vln"))


def test_agc_vln_record(agc_record):
    r = agc_record
    assert r.ok and r.episode_id == "town10hd_001"
    assert r.active_agents() == ["uav", "ugv"]
    assert r.config["env"]["time_budget"] == 24.0 and r.config["team"] == "agc-vln"
    assert 0 < r.sim_time <= 24.0 + 1e-6 and r.steps == round(r.sim_time / 0.05)
    for a in ("uav", "ugv"):
        out = r.agents[a]
        assert out.shortest_path is not None and out.shortest_path > 0
        assert out.min_distance <= out.final_distance + 1e-9
        assert out.trajectory[0][0] == 0.0 and out.trajectory[-1][0] == pytest.approx(r.sim_time)
        assert out.vlm.get("calls", 0) >= 1
    # the UAV starts 60 m above the UGV: its straight-line reference is at least that
    assert r.agents["uav"].shortest_path >= 59.0
    # a drivable path is never shorter than the straight line from start to goal
    from agc_env.scenario import get_scenario

    sc = get_scenario("town10hd", 0)
    assert r.agents["ugv"].shortest_path >= math.dist(sc.ugv_start[:2], sc.goal[:2]) - 1e-6
    # logs carry ground-truth annotations for attribution
    assert r.localisations and all("target_distance" in loc for loc in r.localisations)
    for p in r.planned_paths:
        if p["accepted"]:
            assert p["check"] is not None and "valid" in p["check"]
    assert r.success == joint_success(r)
    assert (r.first_arrival_agent, r.first_arrival_time) == first_arrival(r)
    if not r.success:
        assert r.failure_stage in ("global_localisation", "path_planning", "local_execution")
    # the record survives its JSON line
    assert EpisodeRecord.from_json(r.to_json()).to_json() == r.to_json()


def test_same_spec_same_record(agc_record):
    again = run_episode(spec("agc-vln"))
    assert again.to_json() == agc_record.to_json()


def test_another_run_is_another_draw(agc_record):
    """Run 1 of the episode has its own seed: its VLM requests and latencies are drawn
    anew (the outcome differs), and a rerun of run 1 repeats it exactly."""
    from dataclasses import replace

    from agc_agents.bench.metrics import outcome_fingerprint

    run1 = replace(spec("agc-vln"), run=1, seed=derive_seed(0, 0, 1))
    assert run1.seed != agc_record.seed
    other = run_episode(run1)
    assert outcome_fingerprint(other) != outcome_fingerprint(agc_record)
    assert run_episode(run1).to_json() == other.to_json()


@pytest.mark.parametrize("team,active", [("uav-3dspf", ["uav"]), ("ugv-fpv", ["ugv"])])
def test_single_agent_methods(team, active):
    r = run_episode(spec(team, env={"time_budget": 12.0}))
    assert r.ok and r.active_agents() == active
    idle = "ugv" if active == ["uav"] else "uav"
    assert r.agents[idle].path_length < 0.5  # the idle teammate stays put
    assert r.agents[active[0]].vlm.get("calls", 0) >= 1


def test_altitude_override_changes_uav_reference():
    r = run_episode(spec("uav-3dspf", env={"uav_altitude": 30.0, "time_budget": 3.0}))
    assert r.agents["uav"].trajectory[0][3] == pytest.approx(30.0)
    assert 29.0 <= r.agents["uav"].shortest_path < 59.0


def test_trajectory_plot(agc_record, tmp_path):
    pytest.importorskip("matplotlib")
    from agc_agents.bench import plots

    path = tmp_path / "traj.png"
    assert plots.plot_trajectory(agc_record, path)
    assert path.stat().st_size > 20_000
