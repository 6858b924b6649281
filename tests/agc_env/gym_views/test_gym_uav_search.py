"""UAVSearch-v0: a plain callable teammate car, the moves, arrival."""

from __future__ import annotations

import numpy as np
from gym_envs import FAST, uav

from agc_env.gym import UAV_MOVES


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
