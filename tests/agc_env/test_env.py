"""The ParallelEnv's behaviour: spaces, actions, frames, infos, episodes, rendering.

PettingZoo's own checkers, pickling and garbage collection: test_env_conformance.py."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from small_env import SMALL, make

import agc_env
from agc_env import frames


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


def test_render_draws_the_car_as_a_car_and_the_drone_as_a_drone():
    """The overview gets the car as a car (its box, in the UGV's colour) and the drone as
    the drone's marker: at reset they stand on one spot, and two drone markers with
    their labels on top of each other read "UAUGV"."""
    from agc_env.sensors import palette

    cameras_off = {"uav_camera.rate_hz": 0, "ugv_camera.rate_hz": 0}  # black panels
    e = make(render_mode="rgb_array", config_overrides=cameras_off)
    e.reset(seed=0)
    frame = e.render()

    def count(color):
        return int((np.abs(frame.astype(int) - color).sum(-1) <= 24).sum())

    assert count(palette.UGV_MARK) > 20 and count(palette.UAV_MARK) > 20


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


# -- spaces ----------------------------------------------------------------------------------


def test_spaces_are_built_once_as_pettingzoo_attributes():
    e = make()
    assert set(e.observation_spaces) == set(e.action_spaces) == set(e.possible_agents)
    for a in e.possible_agents:
        assert e.observation_space(a) is e.observation_spaces[a] is e.observation_space(a)
        assert e.action_space(a) is e.action_spaces[a]
    with pytest.raises(KeyError, match="unknown agent 'UAV'.*'uav', 'ugv'"):
        e.action_space("UAV")
    with pytest.raises(KeyError, match="unknown agent 'car'"):
        e.observation_space("car")


def test_image_spaces_hold_no_arrays_of_the_image_size_and_act_as_plain_boxes():
    import pickle

    from gymnasium import spaces

    e = agc_env.parallel_env()  # the full-size cameras: 1280x960 and 960x540
    for agent in e.possible_agents:
        box = e.observation_space(agent)["image"]
        plain = spaces.Box(0, 255, box.shape, np.uint8)
        for bound in (box.low, box.high, box.bounded_below, box.bounded_above):
            assert bound.shape == box.shape and bound.strides == (0, 0, 0)
        assert box == plain and plain == box and box.is_bounded()
        frame = box.sample()
        assert frame.shape == box.shape and frame.dtype == np.uint8 and box.contains(frame)
        assert not box.contains(frame.astype(np.float32) + 300)
        assert pickle.loads(pickle.dumps(box)) == plain
    e.close()


# -- actions ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def running():
    e = make()
    e.reset(seed=0)
    return e


@pytest.mark.parametrize(
    "actions, error, message",
    [
        (
            {"uav": np.zeros((2, 2))},
            ValueError,
            r"'uav' must be an array of shape \(4,\).*\(2, 2\)",
        ),
        ({"uav": "0 0 0 0"}, TypeError, r"'uav' must be an array of shape \(4,\)"),
        ({"ugv": 0.5}, ValueError, r"'ugv' must be an array of shape \(3,\).*shape \(\)"),
        ({"ugv": [1.0, 0.0, 0.0, 0.0]}, ValueError, r"shape \(3,\).*shape \(4,\)"),
        ({"ugv": ["a", "b", "c"]}, TypeError, r"'ugv' must be"),
        ({"ugv": {"throttle": 1.0}}, TypeError, r"'ugv' must be"),
        ({"UAV": np.zeros(4)}, ValueError, r"unknown agent\(s\) 'UAV'.*'uav', 'ugv'"),
        (None, TypeError, r"step\(\) takes a dict of actions by agent.*NoneType"),
        ([np.zeros(4), np.zeros(3)], TypeError, r"step\(\) takes a dict.*list"),
    ],
    ids=["2x2", "string", "scalar", "too-long", "strings", "dict", "typo", "None", "list"],
)
def test_malformed_actions_are_clear_errors(running, actions, error, message):
    t0 = running.sim.time
    with pytest.raises(error, match=message):
        running.step(actions)
    assert running.sim.time == t0  # nothing was stepped


def test_step_before_reset_and_after_the_end_say_so():
    e = make(time_budget=0.05)
    with pytest.raises(RuntimeError, match=r"before reset\(\)"):
        e.step({})
    e.reset(seed=0)
    e.step({})
    with pytest.raises(RuntimeError, match="finished episode"):
        e.step({})


def test_a_missing_agent_gets_its_idle_command():
    """Documented: a missing key (or None) is the idle command: the UAV brakes to a hover
    within its acceleration limit, the UGV gets no throttle and full brake."""
    e = make()
    e.reset(seed=0)
    for _ in range(40):
        e.step({"uav": np.array([1.0, 0.0, 0.0, 0.0]), "ugv": np.array([1.0, 0.0, 0.0])})
    assert e.sim.speed("uav") > 4.0 and e.sim.speed("ugv") > 2.0
    for i in range(60):  # 3 s, alternating the two spellings of "no action"
        e.step({} if i % 2 else {"uav": None, "ugv": None})
    assert e.sim.speed("uav") < 1e-6 and e.sim.speed("ugv") < 0.05


def test_nan_entries_are_no_command():
    nan, zero = make(), make()
    nan.reset(seed=0)
    zero.reset(seed=0)
    for _ in range(10):
        o1, *_ = nan.step({"uav": np.full(4, np.nan), "ugv": [np.nan, np.nan, np.nan]})
        o2, *_ = zero.step({"uav": np.zeros(4), "ugv": np.zeros(3)})
    np.testing.assert_array_equal(o1["uav"]["pose"], o2["uav"]["pose"])
    np.testing.assert_array_equal(o1["ugv"]["pose"], o2["ugv"]["pose"])
    assert np.isfinite(o1["uav"]["pose"]).all()


# -- episodes, max_cycles ----------------------------------------------------------------------


def test_episodes_list_is_drawn_by_the_reset_seed():
    e = make(episodes=[3, 7, 9])
    ids = [e.reset(seed=s)[1]["ugv"]["scenario"]["id"] for s in range(6)]
    assert set(ids) <= {"town10hd_004", "town10hd_008", "town10hd_010"} and len(set(ids)) > 1
    again = make(episodes=[3, 7, 9])
    assert [again.reset(seed=s)[1]["ugv"]["scenario"]["id"] for s in range(6)] == ids
    # options pick any index of the suite, as the benchmark's records number them
    _, infos = e.reset(seed=0, options={"episode": 20})
    assert infos["uav"]["scenario"]["id"] == "town10hd_021" and e.episode == 20


def test_episode_keyword_is_deprecated_but_works():
    with pytest.warns(DeprecationWarning, match=r"episodes=") as caught:
        e = agc_env.parallel_env(episode=3, config_overrides=SMALL)
    assert caught[0].filename == __file__  # points at the caller's line
    assert e.reset(seed=0)[1]["uav"]["scenario"]["id"] == "town10hd_004"


def test_max_cycles_is_the_budget_in_steps():
    e = make(max_cycles=7)
    e.reset(seed=0)
    steps = 0
    while e.agents:
        _, _, term, trunc, _ = e.step({})
        steps += 1
    assert steps == 7 and all(trunc.values()) and not any(term.values())
    with pytest.raises(ValueError, match="not both"):
        make(max_cycles=7, time_budget=3.0)
    with pytest.raises(ValueError, match="max_cycles must be an integer >= 1"):
        make(max_cycles=0)


def test_reset_info_key_scenario_leaves_episode_to_gymnasium():
    _, infos = make().reset(seed=0)
    for info in infos.values():
        assert "episode" not in info  # RecordEpisodeStatistics writes info["episode"]
        assert set(info["scenario"]) >= {"id", "suite", "town", "goal", "target", "uav_start"}


# -- rendering -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "suite, cameras",
    [
        ("town10hd", {}),
        # odd sizes before the fix: overview 860x645, camera column 491 px wide
        ("procedural:7", {"raster_resolution": 0.5}),
    ],
    ids=["town10hd", "procedural-7"],
)
def test_frames_have_even_sides(suite, cameras):
    e = make(suite=suite, render_mode="rgb_array", config_overrides=cameras)
    e.reset(seed=0)
    h, w, c = e.render().shape
    assert (h % 2, w % 2, c) == (0, 0, 3)


def test_render_mode_argument_and_no_mode():
    e = make()  # no render_mode
    e.reset(seed=0)
    with pytest.warns(UserWarning, match="without specifying any render mode"):
        assert e.render() is None
    frame = e.render(mode="rgb_array")  # RLlib's spelling
    assert frame.dtype == np.uint8 and frame.ndim == 3
    with pytest.raises(ValueError, match="render mode must be one of"):
        e.render(mode="ansi")
    with pytest.raises(ValueError, match="render_mode must be one of"):
        make(render_mode="rgb")


def test_human_mode_shows_each_step():
    pytest.importorskip("matplotlib")
    e = make(render_mode="human")
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", 'render_mode="human": matplotlib backend')
        e.reset(seed=0)
        e.step({})
        assert e.render() is None
    window = e.viewer
    assert window.frames == 3  # reset, step, render
    shown = np.asarray(window.figure.axes[0].images[0].get_array())
    np.testing.assert_array_equal(shown, e.render(mode="rgb_array"))
    e.close()
    assert window.figure is None
