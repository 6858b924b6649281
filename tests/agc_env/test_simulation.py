"""The simulation's world is built by its first reset: an env's construction builds no
physics, traffic or frames its own reset would replace, and nothing it skips changes
what a reset shows."""

import numpy as np
from small_env import make

from agc_env.scenario import load_suite
from agc_env.simulation import Simulation


def test_the_world_is_built_by_the_first_reset():
    sim = Simulation(load_suite("town10hd")[0])
    assert not {"world", "car", "traffic", "frames"} & set(vars(sim))
    sim.reset(4)
    assert sim.time == 0.0 and sim.records["uav"].trajectory
    assert {"world", "car", "frames"} <= set(vars(sim))


def test_a_simulation_read_before_any_reset_is_reset_with_seed_0():
    sim = Simulation(load_suite("town10hd")[0])
    first = sim.frames["uav"].copy()  # the read builds the world, as reset(0)
    sim.reset(0)
    assert np.array_equal(sim.frames["uav"], first)


def test_frames_do_not_depend_on_a_world_built_before_the_reset():
    every = {"uav_camera.rate_hz": 10, "ugv_camera.rate_hz": 10}
    touched, fresh = (make(seed=3, config_overrides=every) for _ in range(2))
    assert touched.sim.car is not None  # builds the seed-0 world first
    a, _ = touched.reset(seed=3)
    b, _ = fresh.reset(seed=3)
    act = {"uav": np.array([0.5, 0.2, 0.0, 0.1], np.float32), "ugv": np.array([0.6, 0.1, 0.0])}
    for _ in range(25):
        for agent in ("uav", "ugv"):
            assert np.array_equal(a[agent]["image"], b[agent]["image"])
        a, *_ = touched.step(act)
        b, *_ = fresh.step(act)
