"""Views with small, cheap cameras for the Gymnasium tests, and the checkers' wrapper.

The tests of ``agc_env.gym`` live in ``gym_views/``, not ``gym/``: pytest puts
``tests/agc_env`` on ``sys.path``, where a ``gym`` folder would be what SB3's
``import gym`` finds (and fails on).
"""

from __future__ import annotations

import warnings

from gymnasium.utils.env_checker import check_env

from agc_env.gym import UAVSearchEnv, UGVNavEnv

SMALL = 36  # smallest image SB3's CNN policies accept: cheap cameras keep the tests fast
FAST = {"raster_resolution": 0.5}  # coarse town raster: built in a fraction of the time

CHECK_ENV_IGNORE: tuple[str, ...] = ()  # substrings of checker warnings that are accepted


DEFAULTS = {"episodes": [0, 1], "image_size": SMALL, "time_limit": 10.0, "config_overrides": FAST}


def ugv(**kw) -> UGVNavEnv:
    return UGVNavEnv(**{**DEFAULTS, **kw})


def uav(**kw) -> UAVSearchEnv:
    return UAVSearchEnv(**{**DEFAULTS, **kw})


def checked(env) -> None:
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
