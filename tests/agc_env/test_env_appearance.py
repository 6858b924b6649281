"""The env draws an appearance per reset: recorded in the infos, reproducible from the
seed, different across seeds, and configurable like any other field."""

import json

import numpy as np
import pytest
from small_env import make

from agc_env import ConfigError


def frames(env, seed):
    obs, infos = env.reset(seed=seed)
    return obs["uav"]["image"], obs["ugv"]["image"], infos["uav"]["appearance"]


def test_the_draw_is_recorded_and_reproduced_by_the_seed():
    env = make()
    a_uav, a_ugv, a = frames(env, 4)
    b_uav, b_ugv, b = frames(env, 4)
    _, c_ugv, c = frames(env, 5)
    assert a == b and a != c
    assert np.array_equal(a_uav, b_uav) and np.array_equal(a_ugv, b_ugv)
    assert not np.array_equal(a_ugv, c_ugv)
    assert a["weather"] in ("clear", "overcast", "fog", "rain")
    assert set(a) >= {"sun_azimuth_deg", "fog", "rain", "dusk", "jpeg_quality", "paint"}
    assert env.reset(seed=4)[1]["ugv"]["appearance"] == a


def plain(value) -> bool:
    """Whether ``value`` is built of Python's own JSON types only (no numpy scalars)."""
    if isinstance(value, dict):
        return all(isinstance(k, str) and plain(v) for k, v in value.items())
    if isinstance(value, (list, tuple)):
        return all(plain(v) for v in value)
    return value is None or type(value) in (bool, int, float, str)


def test_infos_hold_plain_values():
    env = make()
    for seed in (0, 1, 2):
        _, infos = env.reset(seed=seed)
        assert all(plain(infos[a]["appearance"]) for a in infos), infos["uav"]["appearance"]
        assert plain(infos)
        json.dumps(infos)  # a record as it is written
    _, _, _, _, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
    assert plain(infos)


def test_fixed_is_the_same_look_whatever_the_seed():
    # Without traffic: the seed moves the cars and pedestrians, not the look.
    env = make(appearance="fixed", config_overrides={"traffic.density": "off"})
    a_uav, a_ugv, a = frames(env, 1)
    b_uav, b_ugv, b = frames(env, 2)
    assert a == b and a["fog"] == 0 and not a["paint"]
    assert np.array_equal(a_uav, b_uav) and np.array_equal(a_ugv, b_ugv)


def test_a_factor_set_through_config_overrides_holds():
    env = make(config_overrides={"appearance.distribution": "fixed", "appearance.fog": 0.3})
    assert frames(env, 1)[2]["fog"] == 0.3


def test_paint_varies_the_scenario_vehicles_within_their_colour_word():
    from agc_env.scenario import CAR_COLORS
    from agc_env.sensors.paint import nearest_word

    env = make()
    env.reset(seed=3)
    painted = {v.id: v for v in env.unwrapped.sim.static_vehicles}
    for v in env.unwrapped.sim.scenario.vehicles:
        assert nearest_word(painted[v.id].color, CAR_COLORS) == v.color_name
    assert any(painted[v.id].color != v.color for v in env.unwrapped.sim.scenario.vehicles)


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"appearance": "sunny"}, r"^appearance\.distribution: must be one of"),
        ({"appearance.fog": 1.5}, r"^appearance\.fog: must be in \[0, 1\]"),
        ({"appearance.rain": "nan"}, r"^appearance\.rain: must be a finite number"),
        ({"appearance.jpeg_quality": 2}, r"^appearance\.jpeg_quality: must be 0 or in"),
        ({"appearance.haze": 0.2}, r"has no field 'haze'"),
    ],
)
def test_bad_appearance_values_are_clear_errors(overrides, message):
    with pytest.raises(ConfigError, match=message):
        make(config_overrides=overrides)
