"""3D-SPF / SPF on the real env with the offline VLM, and the altitude rule."""

import numpy as np
import pytest

import agc_env
from agc_agents import make_team
from agc_agents.uav import SPF, ThreeDSPF, UAVConfig
from agc_agents.vlm.offline import OfflineVLM


@pytest.mark.parametrize(
    "z, cmd, expected",
    [
        (60.0, -1, 50.0),  # a 10 m step down
        (10.5, -1, 4.6),  # not below target_z + min_clearance = 0.6 + 4
        (5.5, -1, 5.5),  # not more than 5 m above the target: no descent
        (75.0, 1, 85.0),  # ascend only below the 80 m ceiling ...
        (80.0, 1, 80.0),  # ... so not from it
        (30.0, 0, 30.0),
    ],
)
def test_altitude_rule(z, cmd, expected):
    uav = ThreeDSPF(OfflineVLM(), UAVConfig())
    assert uav._altitude_target(z, cmd) == pytest.approx(expected)


def run(team_name, episode, until, **options):
    env = agc_env.parallel_env(suite="town10hd", episodes=episode, seed=0)
    team = make_team(team_name, **options)
    observations, infos = env.reset(seed=0)
    team.reset(infos)
    trajectory = []
    while env.agents and infos["uav"]["time"] < until:
        observations, _, _, _, infos = env.step(team.act(observations, infos))
        sim = env.unwrapped.sim
        trajectory.append((sim.time, *sim.pose("uav")[:3], *sim.pose("ugv")[:2]))
    return team, np.array(trajectory), infos


def test_3dspf_decision_loop_timing_and_altitude_steps():
    team, traj, _ = run("agc-vln", episode=0, until=70.0, **{"latency.mode": "fixed"})
    uav = team.policies["uav"]
    log = team.episode_log()["uav"]
    locs, calls = log["localisations"], log["vlm"]["calls"]
    assert len(locs) >= 3 and log["failures"] == []
    for loc, call in zip(locs, calls, strict=False):
        # the reply arrives the fixed 3 s after the request
        assert loc["time"] == pytest.approx(call["issued"] + 3.0)
        # the frame was taken while the drone was stable (speed < 0.3 m/s)
        i = int(np.searchsorted(traj[:, 0], loc["image_time"] - 1e-6))
        step = traj[i] - traj[i - 1] if i > 0 else np.zeros(6)
        assert np.linalg.norm(step[1:4]) / 0.05 < 0.3
    # each height command "descend" moved the drone 10 m down, holding in between
    altitudes = [loc["altitude"] for loc in locs]
    assert altitudes[0] == pytest.approx(60.0)
    for a, b, loc in zip(altitudes, altitudes[1:], locs, strict=False):
        assert a - b == pytest.approx(10.0 if loc["height_cmd"] == -1 else 0.0, abs=0.3)
    # decisions start at least decision_interval apart
    starts = [t for t, phase in uav.phase_log if phase == "settle"]
    assert np.all(np.diff(starts) >= 3.0 - 1e-9)
    # while the UAV waited for its replies the UGV kept driving
    waits = [(c["issued"], c["delivered"]) for c in calls[1:]]
    ugv_moved = [
        np.linalg.norm(np.ptp(traj[(traj[:, 0] >= a) & (traj[:, 0] < b), 4:6], axis=0))
        for a, b in waits
    ]
    assert max(ugv_moved) > 2.0


def test_spf_keeps_its_altitude():
    team, traj, _ = run("uav-spf", episode=0, until=40.0)
    assert isinstance(team.policies["uav"], SPF)
    locs = team.episode_log()["uav"]["localisations"]
    assert len(locs) >= 2 and all(loc["height_cmd"] is None for loc in locs)
    np.testing.assert_allclose(traj[:, 3], 60.0, atol=0.05)
    assert np.ptp(traj[:, 1]) + np.ptp(traj[:, 2]) > 5.0  # it flew


def test_first_person_driver_drives():
    team, traj, infos = run("ugv-fpv", episode=3, until=30.0)
    log = team.episode_log()["ugv"]
    assert len(log["actions"]) >= 3 and log["failures"] == []
    assert infos["ugv"]["path_length"] > 5.0
    assert np.ptp(traj[:, 1:4], axis=0).max() < 1e-6  # the UAV hovers


def test_uav_reads_the_env_action_scale_from_the_reset_info():
    # A faster drone in the env must not make 3D-SPF fly faster than its own v_max.
    env = agc_env.parallel_env(episodes=0, uav_max_speed=10.0, uav_max_vz=10.0)
    team = make_team("uav-3dspf", vlm=OfflineVLM())
    observations, infos = env.reset(seed=0)
    assert infos["uav"]["action_scale"][:3] == [10.0, 10.0, 10.0]
    team.reset(infos)
    speeds = []
    while env.agents and infos["uav"]["time"] < 20.0:
        observations, _, _, _, infos = env.step(team.act(observations, infos))
        speeds.append(float(np.hypot(*env.unwrapped.sim.drone.velocity[:2])))
    assert 3.0 < max(speeds) <= UAVConfig().v_max + 0.05
