"""UGVNav-v0: spaces and cameras per mode, the plan, rewards, time limit, teammates."""

from __future__ import annotations

import math

import gymnasium
import numpy as np
import pytest
from gym_envs import FAST, SMALL, ugv

from agc_env.gym import UGV_PRIMITIVES, path_feature_size


def test_spaces_and_cameras_follow_the_mode():
    vec = ugv(obs_mode="vector")
    assert vec.observation_space.shape == (path_feature_size(5),)
    assert not vec.config.ugv_camera.enabled and not vec.config.uav_camera.enabled
    img = ugv(obs_mode="image", image_size=(48, 40), frame_skip=4)
    assert img.observation_space.shape == (40, 48, 3)
    cam = img.config.ugv_camera
    assert cam.enabled and (cam.width, cam.height) == (48, 40)
    assert cam.rate_hz == pytest.approx(1 / (4 * img.config.dt))  # a frame per decision
    assert not img.config.uav_camera.enabled
    d = ugv(obs_mode="dict", obs_keys=("map", "vector"))
    assert set(d.observation_space.spaces) == {"map", "vector"}
    assert d.config.uav_camera.enabled and not d.config.ugv_camera.enabled
    # the user's overrides win over the view's camera choices
    on = ugv(obs_mode="vector", config_overrides={**FAST, "ugv_camera.enabled": True})
    assert on.config.ugv_camera.enabled
    assert isinstance(ugv(action_mode="discrete").action_space, gymnasium.spaces.Discrete)
    with pytest.raises(ValueError):
        ugv(image_size=20)
    with pytest.raises(ValueError):
        ugv(obs_mode="dict", obs_keys=("image", "lidar"))
    with pytest.raises(ValueError):
        ugv(waypoints="teleport")


def test_image_observation_is_fresh_each_decision():
    env = ugv(obs_mode="image", action_mode="discrete", episodes=0)
    obs0, _ = env.reset(seed=0)
    frames = [obs0]
    for _ in range(6):
        obs, *_ = env.step(UGV_PRIMITIVES.index("forward"))
        frames.append(obs)
    assert frames[0].any()  # a real frame at reset, not the black placeholder
    assert not np.array_equal(frames[0], frames[-1])  # the car moved, the view changed
    assert env.unwrapped.sim.frame_times["ugv"] == pytest.approx(env.unwrapped.sim.time)


def test_seeded_reset_draws_scenarios_from_the_suite():
    env = ugv(episodes=None, obs_mode="vector")
    ids = {env.reset(seed=s)[1]["scenario"]["id"] for s in range(12)}
    assert len(ids) > 3  # drawn from the 50 episodes, not stuck on one
    _, info = env.reset(seed=0, options={"episode": 5})
    assert info["scenario"]["id"] == env.scenarios[5].id


def test_truncation_at_the_time_limit():
    env = ugv(episodes=0, time_limit=1.0, frame_skip=2)
    env.reset(seed=0)
    stop = UGV_PRIMITIVES.index("stop")
    flags = [env.step(stop)[3] for _ in range(10)]
    assert flags == [False] * 9 + [True]  # 10 decisions x 2 steps x 0.05 s = 1.0 s


def test_rewards_progress_time_and_collision():
    rw = {"progress": 1.0, "waypoint": 0.0, "collision": -5.0, "arrival": 0.0, "time": -1.0}
    env = ugv(episodes=0, action_mode="continuous", time_limit=30.0, rewards=rw)
    env.reset(seed=0)
    p = env.unwrapped.progress
    total = 0.0
    for _ in range(20):
        arc0, coll0, t0 = p.arc, env.unwrapped.sim.collisions("ugv")[0], env.unwrapped.sim.time
        _, r, term, trunc, info = env.step(np.array([0.6, 0.0, 0.0], np.float32))
        expect = (p.arc - arc0) - 5.0 * (info["collisions"] - coll0) - (info["time"] - t0)
        assert r == pytest.approx(expect)
        total += r
        if term or trunc:
            break
    assert info["path_progress"] == pytest.approx(p.arc)


def test_drive_the_plan_to_arrival():
    """A simple pursuit controller on the ground-truth plan arrives: the plan is drivable
    and the arrival bonus, waypoint bonus and termination are paid once. Traffic off: the
    controller is blind, and a moving car in its lane is not what this test is about."""
    env = ugv(
        episodes=0,
        action_mode="continuous",
        time_limit=90.0,
        frame_skip=2,
        config_overrides={**FAST, "traffic.density": "off"},
    )
    _, info = env.reset(seed=0)
    assert info["waypoints_total"] == len(info["waypoints"]) > 2
    sim = env.unwrapped.sim
    ret, reached = 0.0, 0
    for _ in range(900):
        x, y, _, yaw, *_ = sim.pose("ugv")
        wx, wy = env.unwrapped.progress.upcoming(1)[0]
        err = math.atan2(
            math.sin(math.atan2(wy - y, wx - x) - yaw), math.cos(math.atan2(wy - y, wx - x) - yaw)
        )
        _, r, term, trunc, info = env.step(np.array([0.5, np.clip(-2 * err, -1, 1), -1.0]))
        ret += r
        reached = info["waypoint_index"]
        if term or trunc:
            break
    assert term and info["is_success"] and info["distance"] <= 5.0
    assert reached >= info["waypoints_total"] - 2
    assert ret > env.unwrapped.rewards.arrival  # arrival + progress beat the time penalty


class Drone:
    """A teammate UAV: climbs, and publishes its frame with a wide red border as the map."""

    def __init__(self):
        self.calls = 0
        self.resets = 0

    def reset(self, info):
        self.resets += 1
        assert "instruction" in info

    def act(self, observation, info):
        self.calls += 1
        img = observation["image"].copy()
        b = img.shape[0] // 8  # survives the resize to SMALL x SMALL
        for edge in (np.s_[:b], np.s_[-b:], np.s_[:, :b], np.s_[:, -b:]):
            img[edge] = (255, 0, 0)
        return {"action": np.array([0.0, 0.0, 1.0, 0.0]), "map": img}


def test_teammate_publishes_the_map():
    drone = Drone()
    env = ugv(obs_mode="map", teammate=drone, frame_skip=2)
    assert env.config.uav_camera.enabled and env.config.uav_camera.width == 1280
    obs, _ = env.reset(seed=0)
    assert drone.resets == 1
    z0 = env.unwrapped.sim.pose("uav")[2]
    for _ in range(5):
        obs, *_ = env.step(UGV_PRIMITIVES.index("stop"))
    assert drone.calls == 5  # once per decision
    assert env.unwrapped.sim.pose("uav")[2] > z0  # the teammate's climb command was flown
    assert obs.shape == (SMALL, SMALL, 3)
    assert (obs[0, :, 0] > 200).all() and (obs[0, :, 1] < 60).all()  # the published border


def test_render_rgb_array():
    env = ugv(obs_mode="vector", render_mode="rgb_array", episodes=0)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8


def test_episode_option_is_the_suite_index():
    env = ugv(episodes=[3, 7], obs_mode="vector")
    assert [s.id for s in env.scenarios] == ["town10hd_004", "town10hd_008"]
    _, info = env.reset(seed=0, options={"episode": 0})  # the suite's, as in the records
    assert info["scenario"]["id"] == "town10hd_001"
    ids = {env.reset(seed=s)[1]["scenario"]["id"] for s in range(6)}
    assert ids == {"town10hd_004", "town10hd_008"}
