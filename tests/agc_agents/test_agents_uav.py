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
    # each height command "descend" moved the drone 10 m down (never below the floor
    # above the target), holding in between
    altitudes = [loc["altitude"] for loc in locs]
    assert altitudes[0] == pytest.approx(60.0)
    c = uav.config
    for a, b, loc in zip(altitudes, altitudes[1:], locs, strict=False):
        down = loc["height_cmd"] == -1 and a - uav.target_z > c.descend_margin
        want = a - max(a - c.altitude_step, uav.target_z + c.min_clearance) if down else 0.0
        assert a - b == pytest.approx(want, abs=0.3)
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


# -- search beyond the paper -------------------------------------------------------------------


def test_sweeps_stay_in_their_square_one_spacing_apart():
    from agc_agents.uav import Sweep

    for kind in ("spiral", "lawnmower"):
        sweep = Sweep(kind, (10.0, -5.0), 100.0, 320.0, 0.0)
        pts = []
        while (p := sweep.next()) is not None:
            pts.append(p)
        pts = np.array(pts)
        assert len(pts) == sweep.flown >= 20
        assert np.abs(pts - [10.0, -5.0]).max() <= 320.0 + 1e-6
        steps = np.hypot(*np.diff(pts, axis=0).T)
        assert steps.min() == pytest.approx(100.0) and np.median(steps) == pytest.approx(100.0)
        # the sweep covers its square: every 100 m grid point within 300 m is visited
        grid = {(round(x / 100), round(y / 100)) for x, y in pts - [10.0, -5.0]}
        assert len(grid - {(0, 0)}) == 7 * 7 - 1
    spiral = Sweep("spiral", (0.0, 0.0), 50.0, 200.0, 0.0)
    assert list(spiral.next()) == [50.0, 0.0] and list(spiral.next()) == [50.0, 50.0]


class _Blind:
    """A VLM that never sees the target: "point at the image centre, climb"."""

    model = "blind"

    def query(self, task, prompt, images, seed=None):
        from agc_agents.vlm.types import VLMReply

        h, w = images[0].shape[:2]
        return VLMReply(task=task, parsed={"point": [w / 2, h / 2], "height": 1}, raw="{}")


@pytest.mark.parametrize("search", ["none", "spiral"])
def test_search_sweeps_when_the_target_is_not_found_after_the_climb(search):
    budget = 60.0 if search == "none" else 100.0
    env = agc_env.parallel_env(
        suite="town10hd",
        episodes=3,
        seed=0,
        time_budget=budget,
        config_overrides={"ugv_camera.rate_hz": 0},  # the UGV stays parked
    )
    team = make_team("uav-3dspf", vlm=_Blind(), **{"uav.search": search})
    observations, infos = env.reset(seed=0)
    team.reset(infos)
    xy = []
    while env.agents:
        observations, _, _, _, infos = env.step(team.act(observations, infos))
        xy.append(env.unwrapped.sim.pose("uav")[:3])
    xy = np.array(xy)
    log = team.episode_log()["uav"]
    top = xy[:, 2].max()
    assert top >= 80.0  # the published climb first: it stops at or above the 80 m ceiling
    moved = np.hypot(*(xy[:, :2] - xy[0, :2]).T).max()
    if search == "none":
        assert log["search"] is None and moved < 2.0  # hovers at the ceiling, as published
    else:
        assert log["search"]["kind"] == search and log["search"]["points_flown"] >= 2
        assert moved > log["search"]["spacing"]
        spacing = 0.8 * 2 * top * np.tan(np.radians(54)) * 0.75  # 0.8 of the short side
        assert log["search"]["spacing"] == pytest.approx(spacing, rel=0.02)


def test_search_names_are_checked():
    from agc_env.config import ConfigError

    with pytest.raises(ConfigError, match="search must be one of"):
        UAVConfig(search="zigzag")
