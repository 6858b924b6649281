"""The ParallelEnv against PettingZoo's own tests, plus spaces, frames, pickling, render."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test
from pettingzoo.utils import parallel_to_aec

import agc_env
from agc_env import frames

# Small cameras keep these tests fast; geometry and defaults are tested elsewhere.
SMALL = {
    "uav_camera.width": 96,
    "uav_camera.height": 72,
    "ugv_camera.width": 96,
    "ugv_camera.height": 54,
}


def make(**kw):
    overrides = {**SMALL, **kw.pop("config_overrides", {})}
    return agc_env.parallel_env(config_overrides=overrides, **kw)


def test_parallel_api():
    parallel_api_test(make(time_budget=3.0), num_cycles=80)


def test_parallel_seed():
    parallel_seed_test(lambda: make(time_budget=2.0), num_cycles=30)


def test_aec_api_through_conversion():
    api_test(parallel_to_aec(make(time_budget=2.0)), num_cycles=30)


def test_aec_factory():
    e = agc_env.env(config_overrides=SMALL, time_budget=1.0)
    e.reset(seed=1)
    assert set(e.agents) == {"uav", "ugv"}


def test_registry_make():
    import pettingzoo

    e = pettingzoo.make("parallel", "agc_vln/air_ground_v0", config_overrides=SMALL)
    obs, _ = e.reset(seed=0)
    assert set(obs) == {"uav", "ugv"}


def test_spaces_contain_every_observation_of_a_random_rollout():
    e = make(time_budget=4.0, config_overrides={"uav_camera.rate_hz": 5, "ugv_camera.rate_hz": 5})
    obs, infos = e.reset(seed=3)
    steps = 0
    while e.agents:
        for a, o in obs.items():
            assert e.observation_space(a).contains(o), (a, {k: v.dtype for k, v in o.items()})
        obs, rew, term, trunc, infos = e.step({a: e.action_space(a).sample() for a in e.agents})
        assert set(infos) >= set(term)
        assert all(isinstance(v, bool) for v in term.values())
        steps += 1
    assert steps == 80  # 4 s at 0.05 s
    assert all(trunc.values())


def test_spaces_are_cached_objects():
    e = make()
    assert e.observation_space("uav") is e.observation_space("uav")
    assert e.action_space("ugv") is e.action_space("ugv")


def test_reset_infos_carry_the_episode_and_instruction():
    e = make(episodes=4)
    _, infos = e.reset(seed=0)
    for a in ("uav", "ugv"):
        assert infos[a]["instruction"]
        assert infos[a]["scenario"]["id"] == "town10hd_005"
        assert infos[a]["camera"]["fov_deg"] == (108.0 if a == "uav" else 110.0)
    # The UAV starts 60 m above the UGV.
    facts = infos["uav"]["scenario"]
    assert facts["uav_start"][2] == 60.0
    assert facts["uav_start"][:2] == facts["ugv_start"][:2]


def test_cameras_capture_at_their_rate_and_stamp_frames():
    e = make(config_overrides={"uav_camera.rate_hz": 2.0, "ugv_camera.rate_hz": 0.0})
    obs, _ = e.reset(seed=0)
    assert obs["uav"]["image_time"][0] == 0.0
    assert obs["ugv"]["image_time"][0] == -1.0
    stamps = set()
    for _ in range(30):  # 1.5 s
        obs, *_ = e.step({"uav": np.zeros(4), "ugv": np.zeros(3)})
        stamps.add(round(float(obs["uav"]["image_time"][0]), 3))
    assert stamps == {0.0, 0.5, 1.0, 1.5}
    assert obs["ugv"]["image"].max() == 0


def test_uav_velocity_action_moves_the_drone_in_the_world_frame():
    e = make()
    obs, _ = e.reset(seed=0)
    start = obs["uav"]["pose"][:3].copy()
    for _ in range(60):  # 3 s east at full speed, after the acceleration ramp
        obs, *_ = e.step({"uav": np.array([1.0, 0, 0, 0]), "ugv": np.zeros(3)})
    moved = obs["uav"]["pose"][:3] - start
    assert moved[0] > 10.0 and abs(moved[1]) < 0.5 and abs(moved[2]) < 0.5
    assert obs["uav"]["pose"][4] == pytest.approx(5.0, abs=0.1)


def test_carla_air_pose_frame_reports_ugv_in_carla_and_uav_in_ned():
    world = make()
    carla = make(pose_frame="carla_air")
    ow, _ = world.reset(seed=0)
    oc, infos = carla.reset(seed=0)
    np.testing.assert_allclose(
        oc["ugv"]["pose"][:3], frames.world_to_carla(ow["ugv"]["pose"][:3]), atol=1e-4
    )
    np.testing.assert_allclose(oc["uav"]["pose"][:3], 0.0, atol=1e-4)  # NED from its spawn
    np.testing.assert_allclose(oc["uav"]["goal"], frames.world_to_carla(ow["uav"]["goal"]))
    # Calibration from one pose pair maps NED back to CARLA.
    origin = frames.calibrate_ned_origin(
        oc["uav"]["pose"][:3], infos["uav"]["scenario"]["uav_start_carla"]
    )
    # Fly north in NED (= CARLA +x = world +x) and check both envs agree.
    for _ in range(40):
        ow, *_ = world.step({"uav": np.array([1.0, 0, 0, 0]), "ugv": np.zeros(3)})
        oc, *_ = carla.step({"uav": np.array([1.0, 0, 0, 0]), "ugv": np.zeros(3)})
    np.testing.assert_allclose(
        frames.carla_to_world(frames.ned_to_carla(oc["uav"]["pose"][:3], origin)),
        ow["uav"]["pose"][:3],
        atol=1e-3,
    )


def test_observe_goal_off_removes_the_key():
    e = make(observe_goal=False)
    obs, _ = e.reset(seed=0)
    assert "goal" not in obs["uav"] and "goal" not in e.observation_space("uav").spaces


def test_bad_config_is_a_clear_error_naming_the_field():
    with pytest.raises(agc_env.ConfigError, match="termination"):
        make(termination="sometimes")
    with pytest.raises(agc_env.ConfigError, match="uav_camera.fov_deg"):
        make(config_overrides={"uav_camera.fov_deg": 400})
    with pytest.raises(agc_env.ConfigError, match="no field"):
        make(not_a_field=1)


def test_unknown_suite_or_episode_is_a_clear_error():
    with pytest.raises(agc_env.SuiteError, match="unknown suite"):
        agc_env.parallel_env(suite="nowhere")
    with pytest.raises(agc_env.SuiteError, match="out of range"):
        agc_env.parallel_env(episodes=50)


def test_pickle_round_trip_gives_the_same_episode():
    e = make(time_budget=2.0)
    e2 = pickle.loads(pickle.dumps(e))
    o1, _ = e.reset(seed=5)
    o2, _ = e2.reset(seed=5)
    for a in o1:
        for k in o1[a]:
            np.testing.assert_array_equal(o1[a][k], o2[a][k])


def test_state_matches_state_space():
    e = make()
    e.reset(seed=0)
    assert e.state_space.contains(e.state())


def test_render_rgb_array():
    e = make(render_mode="rgb_array")
    e.reset(seed=0)
    frame = e.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.shape[0] >= 200 and frame.std() > 5


def test_ugv_drives_and_collisions_are_reported():
    e = make()
    obs, infos = e.reset(seed=0)
    for _ in range(100):
        obs, rew, term, trunc, infos = e.step({"uav": np.zeros(4), "ugv": np.array([1.0, 0, 0])})
    assert infos["ugv"]["path_length"] > 10.0
    assert isinstance(infos["ugv"]["collisions"], int)


def test_episode_ends_when_both_have_arrived():
    e = make(success_radius=200.0)  # everyone is "there" at once
    obs, infos = e.reset(seed=0)
    _, _, term, trunc, infos = e.step({"uav": np.zeros(4), "ugv": np.zeros(3)})
    assert all(term.values()) and not any(trunc.values())
    assert e.agents == []
    assert infos["uav"]["arrival_time"] == 0.0


def test_termination_either():
    e = make(termination="either", success_radius=59.5)  # only the UGV starts within range
    e.reset(seed=0)
    _, _, term, _, infos = e.step({"uav": np.zeros(4), "ugv": np.zeros(3)})
    assert not infos["uav"]["success"]
    assert infos["ugv"]["success"] == (infos["ugv"]["distance"] <= 59.5)
    assert all(term.values()) == infos["ugv"]["success"]


def test_different_suite_episodes_via_reset_options():
    e = make()
    _, i0 = e.reset(seed=0)
    _, i1 = e.reset(seed=0, options={"episode": 7})
    assert i0["ugv"]["scenario"]["id"] != i1["ugv"]["scenario"]["id"]
    assert i1["ugv"]["scenario"]["id"] == "town10hd_008"
