"""The ParallelEnv with small cameras, for the env tests (geometry and defaults are
tested with the real sizes elsewhere)."""

from __future__ import annotations

import agc_env

SMALL = {
    "uav_camera.width": 96,
    "uav_camera.height": 72,
    "ugv_camera.width": 96,
    "ugv_camera.height": 54,
}


def make(**kw) -> agc_env.AirGroundEnv:
    """``agc_env.parallel_env(**kw)`` with :data:`SMALL` cameras (``config_overrides``
    in ``kw`` are applied on top)."""
    overrides = {**SMALL, **kw.pop("config_overrides", {})}
    return agc_env.parallel_env(config_overrides=overrides, **kw)


def make_aec(**kw):
    """``agc_env.env(**kw)`` (the AEC API) with :data:`SMALL` cameras."""
    overrides = {**SMALL, **kw.pop("config_overrides", {})}
    return agc_env.env(config_overrides=overrides, **kw)
