"""Tests of agc_agents.learned: the SB3 path tracker and its resolver."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO  # noqa: E402

from agc_agents.learned import (  # noqa: E402
    LearnedPathTracker,
    TrackerSpec,
    load_tracker,
    save_tracker,
)
from agc_agents.ugv import BRAKE, PathTracker, drive_action  # noqa: E402
from agc_agents.vlm.types import DRIVE_ACTIONS  # noqa: E402
from agc_env.gym import (  # noqa: E402
    UGV_PRIMITIVES,
    PathProgress,
    UGVNavEnv,
    path_features,
    resample_path,
    ugv_primitive,
)

FAST = {"raster_resolution": 0.5}


def small_env(**kw) -> UGVNavEnv:
    kw.setdefault("episodes", [0, 1, 2])
    kw.setdefault("time_limit", 20.0)
    kw.setdefault("config_overrides", FAST)
    return UGVNavEnv(obs_mode="vector", **kw)


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """A real (untrained) PPO policy saved with its env's spec."""
    env = small_env(action_mode="discrete", lookahead=4, frame_skip=3)
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=32, seed=0, device="cpu")
    path = save_tracker(model, tmp_path_factory.mktemp("m") / "tracker", env)
    return model, path


def test_primitives_match_the_team_drive_actions():
    assert set(UGV_PRIMITIVES) == set(DRIVE_ACTIONS)
    for i, name in enumerate(UGV_PRIMITIVES):
        assert np.allclose(ugv_primitive(i, 0.5), drive_action(name, 0.5, 0.6)), name


def test_interface_matches_path_tracker():
    for name in ("start", "update", "stop"):
        a = inspect.signature(getattr(PathTracker, name)).parameters
        b = inspect.signature(getattr(LearnedPathTracker, name)).parameters
        assert list(a) == list(b), name
    assert isinstance(LearnedPathTracker.active, property)


def test_save_and_load_round_trip(saved):
    model, path = saved
    assert path.suffix == ".zip" and path.is_file()
    tracker = load_tracker(f"ppo:{path}")
    assert isinstance(tracker, LearnedPathTracker)
    assert tracker.spec == TrackerSpec(
        action_mode="discrete", lookahead=4, tick=pytest.approx(0.15), discrete_throttle=0.5
    )
    assert load_tracker(f"ppo:{path.with_suffix('')}").spec == tracker.spec  # ".zip" optional
    assert load_tracker(f"ppo:{path}").model is tracker.model  # loaded once, shared
    obs = np.random.default_rng(0).uniform(-1, 1, (16, 17)).astype(np.float32)
    a, _ = model.predict(obs, deterministic=True)
    b, _ = tracker.model.predict(obs, deterministic=True)
    assert np.array_equal(a, b)


def test_resolver_errors(tmp_path):
    assert isinstance(load_tracker("rule"), PathTracker)
    with pytest.raises(ValueError):
        load_tracker("sac:x.zip")
    with pytest.raises(FileNotFoundError):
        load_tracker(f"ppo:{tmp_path / 'missing.zip'}")


def test_spec_is_checked_against_the_model(saved):
    model, _ = saved
    with pytest.raises(ValueError):
        LearnedPathTracker(model, TrackerSpec(lookahead=5))
    with pytest.raises(ValueError):
        LearnedPathTracker(model, TrackerSpec(action_mode="continuous", lookahead=4))


def test_tracker_decides_on_its_tick_and_sees_the_training_features(saved):
    model, _ = saved
    tracker = LearnedPathTracker(model)
    path = np.array([[10.0, 0.0], [20.0, 0.0], [20.0, 15.0]])
    tracker.start(path, t=0.0)
    pose = np.array([0.0, 0.0, 0.0, 0.3, 1.0, 0.5, 0.0, 0.1])
    ctl = tracker.update(0.0, pose)
    # The same features the env computes for the same resampled plan:
    expect = PathProgress(resample_path(np.vstack([pose[:2], path]), 5.0), pose[:2], 2.5)
    expect.update(pose[:2])
    action, _ = model.predict(path_features(pose, expect, 4), deterministic=True)
    assert ctl == tuple(ugv_primitive(int(action), 0.5))
    # Between ticks (0.15 s) the control is held whatever the pose.
    assert tracker.update(0.1, pose + 3.0) == ctl


def test_tracker_events_timeout_and_end(saved):
    model, _ = saved
    tracker = LearnedPathTracker(model)
    tracker.start([[5.0, 0.0], [10.0, 0.0]], t=0.0)
    pose = np.zeros(8)
    tracker.update(0.0, pose)
    assert tracker.active
    # Standing still: the first waypoint times out after 15 s, the tracker moves on.
    t = 0.0
    while not any(e["event"] == "timeout" for e in tracker.events):
        t += 0.15
        tracker.update(t, pose)
    assert t == pytest.approx(15.0 + 0.15, abs=0.2)
    # Driving onto the last waypoint ends the path with the brake on.
    out = tracker.update(t + 0.15, np.array([10.0, 0.0, 0, 0, 0, 0, 0, 0]))
    assert out == BRAKE and not tracker.active
    assert [e["event"] for e in tracker.events] == ["timeout", "reached"]
    tracker.start([], t=0.0)
    assert not tracker.active and tracker.update(0.0, pose) == BRAKE


def test_ppo_smoke_training_and_drive(tmp_path):
    """A few thousand PPO steps on UGVNav-v0 (vector obs), then the saved policy drives
    the env's plan through the tracker interface with valid controls."""
    env = small_env(action_mode="continuous", episodes=[0, 1])
    model = PPO("MlpPolicy", env, n_steps=512, batch_size=128, n_epochs=2, seed=0, device="cpu")
    model.learn(total_timesteps=2048)
    assert model.num_timesteps >= 2048
    tracker = load_tracker(f"ppo:{save_tracker(model, tmp_path / 'smoke', env)}")
    assert tracker.spec.action_mode == "continuous"
    _, info = env.reset(seed=0, options={"episode": 0})
    sim = env.unwrapped.sim
    tracker.start(info["waypoints"], sim.time)
    for _ in range(60):
        ctl = tracker.update(sim.time, sim.pose("ugv"))
        assert -1 <= ctl[0] <= 1 and -1 <= ctl[1] <= 1 and 0 <= ctl[2] <= 1
        sim.step(np.zeros(4), ctl)
    assert sim.time == pytest.approx(3.0)
