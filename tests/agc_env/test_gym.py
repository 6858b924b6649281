"""Tests of agc_env.gym: path geometry, UGVNav-v0 and UAVSearch-v0."""

from __future__ import annotations

import math
import pickle
import subprocess
import sys
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env, data_equivalence

from agc_env.gym import (
    ENV_IDS,
    UAV_MOVES,
    UGV_PRIMITIVES,
    PathProgress,
    UAVSearchEnv,
    UGVNavEnv,
    path_feature_size,
    path_features,
    register_envs,
    resample_path,
    uav_move,
    ugv_primitive,
)

# -- path geometry (no simulator) -----------------------------------------------------------


def test_resample_path_spacing_and_ends():
    line = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 7.0]])
    wps = resample_path(line, 5.0)
    steps = np.hypot(*np.diff(np.vstack([line[:1], wps]), axis=0).T)
    assert np.allclose(wps[-1], [10.0, 7.0])
    assert len(wps) == 4  # 17 m in 4 even steps of 4.25 m (along the polyline)
    assert steps.max() <= 5.0 + 1e-9
    assert not np.allclose(wps[0], line[0])  # the start is not a waypoint


def test_resample_path_degenerate():
    assert np.allclose(resample_path([[3.0, 4.0], [3.0, 4.0]], 5.0), [[3.0, 4.0]])
    with pytest.raises(ValueError):
        resample_path(np.zeros((0, 2)))


def test_path_progress_advances_and_projects():
    wps = resample_path([[0.0, 0.0], [20.0, 0.0]], 5.0)
    p = PathProgress(wps, (0.0, 0.0), reach_radius=2.0)
    assert p.update((1.0, 0.5)) == 0 and p.index == 0
    assert p.arc == pytest.approx(1.0) and p.cross_track == pytest.approx(0.5)
    assert p.update((4.0, 0.0)) == 1  # within 2 m of (5, 0)
    assert p.update((10.4, 3.5)) == 1  # passed (10, 0) while 3.5 m <= 4 m off the path
    assert p.index == 2 and not p.done
    assert p.update((10.4, 9.0)) == 0  # far off the path: nothing passes
    p.skip()  # a tracker's timeout: (15, 0) is given up
    assert p.index == 3 and p.update((19.0, 0.0)) == 1 and p.done
    p.skip()
    assert p.index == len(wps)
    assert np.allclose(p.upcoming(3), [[20.0, 0.0]] * 3)


def test_path_progress_window_does_not_shortcut_a_u_turn():
    # Out 30 m east, 6 m north, back 30 m west: the return leg passes 6 m from the start.
    line = [[0.0, 0.0], [30.0, 0.0], [30.0, 6.0], [0.0, 6.0]]
    p = PathProgress(resample_path(line, 5.0), (0.0, 0.0), reach_radius=2.0)
    p.update((2.0, 5.0))  # near the end of the path, but the car has not driven it
    assert p.index == 0 and p.arc < 3.0


def test_path_features_body_frame():
    # Car at the origin facing north (+y); the path goes 10 m north then 10 m west.
    wps = resample_path([[0.0, 0.0], [0.0, 10.0], [-10.0, 10.0]], 5.0)
    p = PathProgress(wps, (0.0, 0.0))
    pose = np.array([0.0, 0.0, 0.0, math.pi / 2, 0.0, 3.0, 0.0, 0.5])
    f = path_features(pose, p, k=3)
    assert f.shape == (path_feature_size(3),) and f.dtype == np.float32
    assert f[0] == pytest.approx(10.0 / 100) and f[1] == pytest.approx(10.0 / 100)  # ahead, left
    assert f[2] == pytest.approx(math.hypot(10, 10) / 100)
    assert f[3] == pytest.approx(3.0 / 12) and f[4] == pytest.approx(0.0, abs=1e-7)
    assert f[5] == pytest.approx(0.25)
    assert f[6] == pytest.approx(0.0, abs=1e-7) and f[7] == pytest.approx(1.0)  # dead ahead
    assert f[8] == pytest.approx(5.0 / 25)
    assert np.allclose(f[9:], np.array([[5, 0], [10, 0], [10, 5]]).ravel() / 25, atol=1e-6)
    far = path_features(np.array([0, 0, 0, 0, 50, 0, 0, 0.0]), PathProgress([[900, 0]], (0, 0)))
    assert far.max() <= 1.0 and far.min() >= -1.0


def test_action_tables():
    assert len(UGV_PRIMITIVES) == 7 and len(UAV_MOVES) == 11
    assert np.allclose(ugv_primitive(UGV_PRIMITIVES.index("forward_right"), 0.5), [0.5, 0.6, 0])
    assert np.allclose(ugv_primitive(UGV_PRIMITIVES.index("reverse"), 0.5), [-0.5, 0, 0])
    assert np.allclose(ugv_primitive(UGV_PRIMITIVES.index("stop")), [0, 0, 1])
    assert np.allclose(uav_move(UAV_MOVES.index("north-west")), [-(0.5**0.5), 0.5**0.5, 0, 0])
    assert np.allclose(uav_move(UAV_MOVES.index("down")), [0, 0, -1, 0])


# -- the environments ------------------------------------------------------------------------

SMALL = 36  # smallest image SB3's CNN policies accept: cheap cameras keep the tests fast
FAST = {"raster_resolution": 0.5}  # coarse town raster: built in a fraction of the time

CHECK_ENV_IGNORE: tuple[str, ...] = ()  # substrings of checker warnings that are accepted


def ugv(**kw) -> UGVNavEnv:
    kw.setdefault("episodes", [0, 1])
    kw.setdefault("image_size", SMALL)
    kw.setdefault("time_limit", 10.0)
    kw.setdefault("config_overrides", FAST)
    return UGVNavEnv(**kw)


def uav(**kw) -> UAVSearchEnv:
    kw.setdefault("episodes", [0, 1])
    kw.setdefault("image_size", SMALL)
    kw.setdefault("time_limit", 10.0)
    kw.setdefault("config_overrides", FAST)
    return UAVSearchEnv(**kw)


def _checked(env) -> None:
    """Gymnasium's and SB3's checkers, failing on any warning they raise."""
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
        sb3_check_env(env, warn=True)
    unexpected = [
        str(w.message) for w in caught if not any(s in str(w.message) for s in CHECK_ENV_IGNORE)
    ]
    assert not unexpected, unexpected


UGV_OBS = ["image", "map", "vector", "dict"]


@pytest.mark.parametrize("action_mode", ["continuous", "discrete"])
@pytest.mark.parametrize("obs_mode", UGV_OBS)
def test_ugv_nav_passes_checkers(obs_mode, action_mode):
    env = ugv(obs_mode=obs_mode, action_mode=action_mode, obs_keys=("image", "map", "vector"))
    _checked(env)
    obs, _ = env.reset(seed=3)
    assert env.observation_space.contains(obs)


@pytest.mark.parametrize("action_mode", ["continuous", "discrete"])
@pytest.mark.parametrize("obs_mode", ["image", "vector", "dict"])
def test_uav_search_passes_checkers(obs_mode, action_mode):
    env = uav(obs_mode=obs_mode, action_mode=action_mode, observe_goal=obs_mode == "vector")
    _checked(env)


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


def _rollout(env, seed: int, n: int):
    out = [env.reset(seed=seed)]
    env.action_space.seed(seed)
    for _ in range(n):
        step = env.step(env.action_space.sample())
        out.append(step)
        if step[2] or step[3]:
            out.append(env.reset())
    return out


@pytest.mark.parametrize("make", [ugv, uav], ids=["ugv", "uav"])
def test_determinism_by_seed(make):
    a = _rollout(make(obs_mode="dict" if make is uav else "vector", episodes=None), 7, 30)
    b = _rollout(make(obs_mode="dict" if make is uav else "vector", episodes=None), 7, 30)
    assert data_equivalence(a, b, exact=True)
    c = _rollout(make(obs_mode="dict" if make is uav else "vector", episodes=None), 8, 30)
    assert not data_equivalence(a, c)


def test_seeded_reset_draws_scenarios_from_the_suite():
    env = ugv(episodes=None, obs_mode="vector")
    ids = {env.reset(seed=s)[1]["scenario"]["id"] for s in range(12)}
    assert len(ids) > 3  # drawn from the 50 episodes, not stuck on one
    _, info = env.reset(seed=0, options={"episode": 5})
    assert info["scenario"]["id"] == env.scenarios[5].id


@pytest.mark.parametrize("make", [ugv, uav], ids=["ugv", "uav"])
def test_pickle_round_trip(make):
    env = make(obs_mode="dict" if make is uav else "vector")
    clone = pickle.loads(pickle.dumps(env))
    assert data_equivalence(env.reset(seed=2), clone.reset(seed=2))
    action = env.action_space.sample()
    assert data_equivalence(env.step(action), clone.step(action))


def test_registration():
    register_envs()
    register_envs()  # idempotent
    for env_id, entry in ENV_IDS.items():
        assert gymnasium.spec(env_id).entry_point == entry
    env = gymnasium.make("UGVNav-v0", episodes=0, time_limit=5.0, config_overrides=FAST)
    assert isinstance(env.unwrapped, UGVNavEnv) and env.unwrapped.sim.time_budget == 5.0


def test_import_agc_env_registers_the_ids():
    code = (
        f"import gymnasium, agc_env; assert all(i in gymnasium.registry for i in {list(ENV_IDS)!r})"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_async_vector_env_in_subprocesses():
    kw = {"episodes": [0, 1], "time_limit": 3.0, "config_overrides": FAST}
    fns = [lambda: gymnasium.make("agc_env:UGVNav-v0", **kw) for _ in range(2)]
    # "spawn": fresh interpreters, so "agc_env:" must import and register by itself.
    envs = gymnasium.vector.AsyncVectorEnv(fns, context="spawn")
    try:
        obs, info = envs.reset(seed=[0, 1])
        assert obs.shape == (2, path_feature_size(5)) and len(info["waypoints"]) == 2
        truncated = []
        for _ in range(31):  # 3 s at 0.1 s per decision: both truncate, then autoreset
            obs, rew, term, trunc, info = envs.step(envs.action_space.sample())
            truncated.append(trunc.copy())
        assert [bool(t.all()) for t in truncated] == [False] * 29 + [True, False]
        assert obs.shape == (2, path_feature_size(5)) and rew.dtype == np.float64
    finally:
        envs.close()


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
    and the arrival bonus, waypoint bonus and termination are paid once."""
    env = ugv(episodes=0, action_mode="continuous", time_limit=90.0, frame_skip=2)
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


def test_plain_callable_teammate_car():
    seen = []

    def car(observation, info):
        seen.append(info["time"])
        return np.array([0.8, 0.0, 0.0])

    env = uav(obs_mode="vector", teammate=car, frame_skip=4)
    env.reset(seed=0)
    for _ in range(10):
        env.step(env.action_space.sample())
    assert env.config.ugv_camera.enabled  # a teammate may look
    assert len(seen) == 10 and env.unwrapped.sim.path_length("ugv") > 1.0


def test_uav_moves_and_arrival():
    probe = uav(obs_mode="vector", action_mode="discrete", observe_goal=True, episodes=0)
    _, info = probe.reset(seed=0)
    d0 = info["distance"]
    sim = probe.unwrapped.sim
    z0 = sim.pose("uav")[2]
    for _ in range(4):
        probe.step(UAV_MOVES.index("up"))
    assert sim.pose("uav")[2] > z0 + 2
    # arrival: a radius just under the start distance, then fly at the goal
    env = uav(
        obs_mode="vector",
        action_mode="continuous",
        observe_goal=True,
        episodes=0,
        config_overrides={**FAST, "success_radius": d0 - 3.0},
    )
    obs, _ = env.reset(seed=0)
    for _ in range(40):
        direction = obs[10:13] / max(np.linalg.norm(obs[10:13]), 1e-9)
        obs, r, term, trunc, info = env.step(np.array([*direction, 0.0], np.float32))
        if term:
            break
    assert term and info["is_success"] and r > env.unwrapped.rewards.arrival * 0.9


def test_render_rgb_array():
    env = ugv(obs_mode="vector", render_mode="rgb_array", episodes=0)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
