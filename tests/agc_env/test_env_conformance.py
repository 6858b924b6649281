"""The ParallelEnv against PettingZoo's own test suite, plus pickling and lifetimes.

PettingZoo's ``api_test`` (AEC, through ``parallel_to_aec`` and the ``agc_env.env``
factory), ``parallel_api_test``, ``seed_test`` / ``parallel_seed_test``, ``render_test``
(both render modes) and ``max_cycles_test`` (on the real ``agc_env.env`` module).
"""

from __future__ import annotations

import gc
import importlib
import pickle
import warnings
import weakref

import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    seed_test,
)
from pettingzoo.utils import parallel_to_aec
from small_env import make, make_aec

# api_test's style advice, not API violations: agent names "uav"/"ugv" are not "name_N",
# and the two agents have different spaces by design.
PETTINGZOO_ADVICE = (
    r"ignore:We recommend agents to be named:UserWarning",
    r"ignore:Agents have different:UserWarning",
)


def test_parallel_api():
    parallel_api_test(make(time_budget=3.0), num_cycles=80)


@pytest.mark.filterwarnings(*PETTINGZOO_ADVICE)
def test_aec_api_through_conversion():
    api_test(parallel_to_aec(make(time_budget=2.0)), num_cycles=30)


@pytest.mark.filterwarnings(*PETTINGZOO_ADVICE)
def test_aec_api_of_the_aec_factory():
    api_test(make_aec(time_budget=1.0), num_cycles=20)


def test_parallel_seed():
    parallel_seed_test(lambda: make(time_budget=2.0), num_cycles=30)


def test_aec_seed():
    seed_test(lambda: make_aec(time_budget=1.0), num_cycles=20)


def test_seed_draws_the_same_episode_from_a_list():
    parallel_seed_test(lambda: make(episodes=[2, 5, 9], time_budget=0.5), num_cycles=10)


def test_render_test_in_both_modes():
    """PettingZoo's render_test: human mode returns None (frames go to a matplotlib window:
    off-screen without a display, as PettingZoo's CI renders to a dummy video driver),
    rgb_array returns images."""
    plt = pytest.importorskip("matplotlib.pyplot")
    before = set(plt.get_fignums())

    def window_open(result) -> bool:
        return result is None and set(plt.get_fignums()) - before != set()

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", 'render_mode="human": matplotlib backend')
        render_test(
            lambda render_mode=None: make_aec(render_mode=render_mode, time_budget=2.0),
            custom_tests={"human": window_open, "rgb_array": lambda f: f.std() > 5},
        )
    # close() closed the window of every env render_test stepped
    assert set(plt.get_fignums()) == before


def test_max_cycles_test_on_the_env_module():
    # The real module's factories with their default config (full-size cameras).
    max_cycles_test(importlib.import_module("agc_env.env"))


def test_pickle_round_trip_gives_the_same_episode():
    e = make(time_budget=2.0, episodes=[1, 4])
    e2 = pickle.loads(pickle.dumps(e))
    assert data_equivalence(e.reset(seed=5), e2.reset(seed=5))
    action = {"uav": np.array([0.5, 0.0, 0.1, 0.0]), "ugv": np.array([0.7, 0.2, 0.0])}
    assert data_equivalence(e.step(action), e2.step(action))


def test_same_seed_same_rollout_other_seed_other_draw():
    def rollout(seed):
        e = make(episodes=None, time_budget=0.5)
        out = [e.reset(seed=seed)]
        for agent in e.agents:
            e.action_space(agent).seed(seed)
        while e.agents:
            out.append(e.step({a: e.action_space(a).sample() for a in e.agents}))
        return out

    a, b = rollout(11), rollout(11)
    assert data_equivalence(a, b, exact=True)
    ids = {rollout(s)[0][1]["uav"]["scenario"]["id"] for s in (11, 12, 13, 14)}
    assert len(ids) > 1  # the seed draws the episode from the whole suite


def test_closed_envs_are_garbage_collected():
    """Nothing global holds an env (the old functools.cache on the space methods did)."""
    refs = []
    for i in range(3):
        e = make(episodes=i)
        e.reset(seed=i)
        e.observation_space("uav"), e.action_space("ugv")
        e.step({"uav": e.action_space("uav").sample(), "ugv": e.action_space("ugv").sample()})
        e.close()
        refs.append(weakref.ref(e))
        aec = make_aec(episodes=i)
        aec.reset(seed=i)
        aec.close()
        refs.append(weakref.ref(aec.unwrapped))
    del e, aec
    gc.collect()
    assert [r() for r in refs] == [None] * len(refs)


def test_a_closed_env_is_freed_at_once_with_its_frame_buffers():
    """Reference counting alone frees a closed env's simulation and cameras (no cycle
    waits for the collector while holding the frame buffers), and the lit rasters and
    scenes of earlier seeds' light go with them."""
    from agc_env.sensors import TownRaster
    from agc_env.sensors.batch import Scene

    gc.collect()
    gc.disable()
    try:
        refs, lights = [], set()
        for seed in (1, 2, 3, 4):
            e = make(episodes=0, config_overrides={"appearance": "varied"})
            e.reset(seed=seed)
            e.step({a: e.action_space(a).sample() for a in e.agents})
            refs += [weakref.ref(e.sim), weakref.ref(e.sim.down_cam), weakref.ref(e.sim.fwd_cam)]
            lights.add(e.sim.down_cam.lighting)
            e.close()
            del e
        assert [r() for r in refs] == [None] * len(refs)
    finally:
        gc.enable()
    gc.collect()
    assert len(lights) == 4
    # of the four lights drawn, only the last one's raster and scene stay (as recent)
    lit = {
        id(r)
        for g in TownRaster._cache.values()
        for r in g.ground._lit.values()
        if r.lighting in lights
    }
    assert len(lit) <= 1
    assert len([s for s in Scene._cache.values() if s.lighting in lights]) <= 1
