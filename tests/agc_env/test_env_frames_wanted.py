"""Captures nobody reads: skipped when the harness says so, never when the camera draws
noise, wanted again at every reset."""

from __future__ import annotations

import numpy as np
import pytest
from small_env import make

HOLD = {"uav": [0, 0, 0, 0], "ugv": [0, 0, 1]}
RATES = {"uav_camera.rate_hz": 4.0, "ugv_camera.rate_hz": 4.0}


def step_for(env, seconds: float):
    for _ in range(round(seconds / env.unwrapped.config.dt)):
        obs, *_ = env.step(HOLD)
    return obs


def test_an_unwanted_capture_keeps_the_last_frame_and_its_time():
    env = make(config_overrides=RATES)
    obs, _ = env.reset(seed=0)
    first = obs["uav"]["image"].copy()
    env.set_frames_wanted({"uav": False})
    obs = step_for(env, 1.0)
    assert obs["uav"]["image_time"][0] == 0.0
    np.testing.assert_array_equal(obs["uav"]["image"], first)
    assert obs["ugv"]["image_time"][0] == pytest.approx(1.0)  # the other camera goes on
    env.set_frames_wanted({"uav": True})
    obs = step_for(env, 0.25)
    assert obs["uav"]["image_time"][0] == pytest.approx(1.25)
    env.set_frames_wanted({"uav": False, "ugv": False})
    env.reset(seed=0)
    obs = step_for(env, 0.25)
    assert obs["uav"]["image_time"][0] == obs["ugv"]["image_time"][0] == pytest.approx(0.25)


def test_a_camera_drawing_from_the_simulation_stream_renders_every_capture():
    # the first release's noise (the fixed look): one stream across frames
    env = make(appearance="fixed", config_overrides={**RATES, "uav_camera.noise_std": 4.0})
    env.reset(seed=0)
    env.set_frames_wanted({"uav": False, "ugv": False})
    obs = step_for(env, 0.5)
    assert obs["uav"]["image_time"][0] == pytest.approx(0.5)
    assert obs["ugv"]["image_time"][0] == 0.0


def test_an_unknown_agent_is_refused():
    env = make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="unknown agent"):
        env.set_frames_wanted({"car": False})
