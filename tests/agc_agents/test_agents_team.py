"""The teams on the real env: registry, pose frames, failing VLMs, determinism, success."""

import json

import numpy as np
import pytest

import agc_env
from agc_agents import Policy, TeamPolicy, list_teams, make_team, team_config
from agc_agents.team import AGCVLN, AGCVLNConfig
from agc_agents.vlm.litellm_client import LiteLLMClient
from agc_env.config import ConfigError


def run(team, episode=0, until=None, **env_options):
    """Step ``team`` through an episode (or until sim time ``until``); the env and infos."""
    env = agc_env.parallel_env(suite="town10hd", episodes=episode, seed=0, **env_options)
    observations, infos = env.reset(seed=0)
    team.reset(infos)
    while env.agents and (until is None or infos["uav"]["time"] < until):
        observations, _, _, _, infos = env.step(team.act(observations, infos))
    return env, infos


def without_wall_clock(log):
    """The log minus the VLM stats' wall-clock latencies (the only non-reproducible part)."""
    log = json.loads(json.dumps(log))
    for agent in ("uav", "ugv"):
        stats = log.get(agent, {}).get("vlm", {}).get("stats")
        if stats:
            for key in ("latency_s", "latency_mean_s", "latency_max_s"):
                stats.pop(key)
    return log


def test_registry_and_options():
    assert list_teams() == ["agc-vln", "agc-vln-perceived", "uav-3dspf", "uav-spf", "ugv-fpv"]
    assert team_config("agc-vln-perceived").goal_source == "perceived"
    options = {"uav.k_p": "2", "ugv.tracking.reach_radius": 3, "annotation": "goal"}
    team = make_team("agc-vln", **options, **{"latency.mode": "none"})
    assert isinstance(team, AGCVLN) and isinstance(team, TeamPolicy)
    assert all(isinstance(p, Policy) for p in team.policies.values())
    c = team.config
    assert (c.uav.k_p, c.ugv.tracking.reach_radius, c.annotation) == (2.0, 3.0, "goal")
    assert team.policies["uav"].vlm.latency.mode == "none"
    assert team.policies["ugv"].tracker.config.reach_radius == 3.0
    default = team_config("agc-vln")
    assert default == AGCVLNConfig()
    assert (default.coords_in_prompt, default.instruction_in_prompt) == (True, False)
    assert (default.goal_source, default.annotation) == ("episode", "full")
    assert make_team("agc-vln").active_agents == ("uav", "ugv")
    assert make_team("uav-spf").active_agents == ("uav",)
    assert make_team("ugv-fpv").active_agents == ("ugv",)
    bad_options = [
        {"uav.kp": 1},
        {"annotation": "all"},
        {"goal_source": "oracle"},
        {"latency.mode": "slow"},
        {"uav.projection": "fisheye"},
        {"uav.k_p": "fast"},
        {"ugv.tracker": "pid"},
    ]
    for bad in bad_options:
        with pytest.raises(ConfigError):
            make_team("agc-vln", **bad)
    with pytest.raises(KeyError):
        make_team("agc-vln-2")
    with pytest.raises(FileNotFoundError):  # a learned tracker is loaded when the team is built
        make_team("agc-vln", **{"ugv.tracker": "ppo:/nonexistent/ugv_ppo.zip"})


def test_both_pose_frames_give_the_same_episode():
    logs, poses = [], []
    for frame in ("world", "carla_air"):
        team = make_team("agc-vln")
        env, _ = run(team, until=60.0, pose_frame=frame)
        logs.append(without_wall_clock(team.episode_log()))
        poses.append(np.concatenate([env.unwrapped.sim.pose("uav"), env.unwrapped.sim.pose("ugv")]))
    np.testing.assert_allclose(poses[0], poses[1], atol=1e-3)
    world, carla = logs
    a, b = world["uav"]["localisations"], carla["uav"]["localisations"]
    assert len(a) == len(b) >= 3
    for x, y in zip(a, b, strict=True):
        assert x["pixel"] == y["pixel"] and x["height_cmd"] == y["height_cmd"]
        np.testing.assert_allclose(x["world_xy"], y["world_xy"], atol=1e-3)
    pa, pb = world["ugv"]["paths"], carla["ugv"]["paths"]
    assert [p["accepted"] for p in pa] == [p["accepted"] for p in pb] and pa[0]["accepted"]
    for x, y in zip(pa, pb, strict=True):
        np.testing.assert_allclose(x["world_points"], y["world_points"], atol=1e-3)

    def events(log):
        return [(e["time"], e["event"], e["waypoint"]) for e in log["ugv"]["tracker_events"]]

    assert events(world) and events(world) == events(carla)
    assert world["maps"] and len(world["maps"]) == len(carla["maps"])


def test_same_seed_same_episode():
    logs = []
    for _ in range(2):
        team = make_team("agc-vln")
        run(team, until=40.0)
        logs.append(without_wall_clock(team.episode_log()))
    assert logs[0] == logs[1]


@pytest.fixture(scope="module")
def garbage_vlm():
    """Real litellm, answering every request with prose and no JSON (its own mock)."""
    return LiteLLMClient(
        "openai/gpt-4o",
        mock_response="I am not sure; it might be the red one.",
        retries=0,
        json_mode=False,
    )


def test_a_garbage_vlm_runs_to_the_time_limit(garbage_vlm):
    team = make_team("agc-vln", vlm=garbage_vlm)
    env, infos = run(team, time_budget=30.0)
    assert infos["uav"]["time"] == pytest.approx(30.0) and not env.agents
    log = team.episode_log()
    json.dumps(log)
    uav, ugv = log["uav"], log["ugv"]
    assert uav["vlm"]["stats"]["calls"] >= 4 and uav["vlm"]["stats"]["ok"] == 0
    assert {f["error"] for f in uav["failures"]} == {"no_json"}
    delivered = [c for c in uav["vlm"]["calls"] if c["delivered"] <= 30.0 + 1e-6]
    assert len(uav["failures"]) == len(delivered) >= uav["vlm"]["stats"]["calls"] - 1
    assert uav["localisations"] == []
    assert ugv["paths"] and all(not p["accepted"] for p in ugv["paths"])
    assert {p["reject_reason"] for p in ugv["paths"]} == {"vlm_no_json"}
    assert ugv["vlm"]["stats"]["failures"] == {"no_json": ugv["vlm"]["stats"]["calls"]}
    # the UAV hovered at its start and the UGV stayed parked
    np.testing.assert_allclose(env.unwrapped.sim.pose("uav")[:3], [-15.1, -69.7, 60.0], atol=0.05)
    assert infos["ugv"]["path_length"] < 0.5


def test_an_unreachable_vlm_runs_to_the_time_limit():
    dead = LiteLLMClient(
        "openai/agc-offline",
        api_base="http://127.0.0.1:9/v1",
        retries=0,
        timeout=2.0,
        json_mode=False,
    )
    for name in ("uav-3dspf", "ugv-fpv"):
        team = make_team(name, vlm=dead)
        env, infos = run(team, time_budget=20.0)
        assert infos["uav"]["time"] == pytest.approx(20.0) and not env.agents
        agent = "uav" if name == "uav-3dspf" else "ugv"
        log = team.episode_log()[agent]
        assert log["vlm"]["stats"]["calls"] >= 2 and log["vlm"]["stats"]["ok"] == 0
        assert log["failures"] and {f["error"] for f in log["failures"]} <= {"unreachable"}
