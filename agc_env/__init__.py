"""agc_env: a 2D town simulator for air-ground collaborative vision-and-language navigation.

``agc_env.parallel_env(suite="town10hd", episodes=0)`` gives a PettingZoo ParallelEnv with a
drone (``"uav"``) and a car (``"ugv"``); ``agc_env.env(...)`` the same through the AEC API;
``agc_env.load_town(...)`` a town; ``agc_env.load_suite(...)`` a suite's scenarios.

Most names are imported on first use; the env factories are imported at once, because
``agc_env.env`` must be the AEC factory, not the submodule of the same name.
"""

from __future__ import annotations

import contextlib
import importlib

__version__ = "0.1.0"

_EXPORTS = {
    "ConfigError": "agc_env.config",
    "DownwardCameraConfig": "agc_env.config",
    "EnvConfig": "agc_env.config",
    "ForwardCameraConfig": "agc_env.config",
    "Scenario": "agc_env.scenario",
    "SuiteError": "agc_env.scenario",
    "get_scenario": "agc_env.scenario",
    "load_suite": "agc_env.scenario",
    "make_suite": "agc_env.scenario",
    "Town": "agc_env.town",
    "load_town": "agc_env.town",
}

from agc_env.env import AirGroundEnv, env, parallel_env, raw_env  # noqa: E402

__all__ = [
    "AirGroundEnv",
    "ConfigError",
    "DownwardCameraConfig",
    "EnvConfig",
    "ForwardCameraConfig",
    "Scenario",
    "SuiteError",
    "Town",
    "env",
    "get_scenario",
    "load_suite",
    "load_town",
    "make_suite",
    "parallel_env",
    "raw_env",
]


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'agc_env' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))


def _register() -> None:
    """Register with PettingZoo's registry (1.27+): ``pettingzoo.make("parallel",
    "agc_vln/air_ground_v0")``, and the Gymnasium views (``agc_env:UGVNav-v0``,
    ``agc_env:UAVSearch-v0``)."""
    try:
        from pettingzoo import register
    except ImportError:  # older PettingZoo has no registry
        return
    for kind, entry in (("parallel", "parallel_env"), ("aec", "env")):
        # Already registered (a re-import) is not an error.
        with contextlib.suppress(Exception):
            register(kind, "agc_vln/air_ground_v0", entry_point=f"agc_env.env:{entry}")
    from agc_env.gym import register_envs

    register_envs()


_register()
