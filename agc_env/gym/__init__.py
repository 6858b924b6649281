"""Gymnasium single-agent views of the air-ground world: ``UGVNav-v0`` and ``UAVSearch-v0``.

Each view learns one agent of :class:`agc_env.env.AirGroundEnv`; the other agent is a
*teammate*: any callable ``(observation, info) -> action`` fed that agent's own
observation and info exactly as the ParallelEnv gives them (an object with ``act`` and
``reset`` methods, such as an ``agc_agents`` policy, works too). ``agc_env`` never imports
``agc_agents``.

``register_envs()`` registers both ids with Gymnasium; ``import agc_env`` calls it, so
``gymnasium.make("agc_env:UGVNav-v0", obs_mode="image")`` works in a fresh process.

Modules: :mod:`~agc_env.gym.ugv_nav` and :mod:`~agc_env.gym.uav_search` (the two
envs), :mod:`~agc_env.gym.base` (what they share), :mod:`~agc_env.gym.paths` (the
path-following geometry the UGV view is built on, which ``agc_agents.learned`` reuses
so a trained policy sees the same inputs inside the team) and
:mod:`~agc_env.gym.primitives` (the discrete action tables). Every public name is
importable from ``agc_env.gym``.
"""

from __future__ import annotations

import gymnasium

from agc_env.gym.base import AirGroundView, Teammate
from agc_env.gym.paths import (
    PATH_GOAL_SCALE,
    PATH_SPEED_SCALE,
    PATH_WAYPOINT_SCALE,
    PATH_YAW_RATE_SCALE,
    PathProgress,
    path_feature_size,
    path_features,
    resample_path,
    road_plan,
)
from agc_env.gym.primitives import (
    PRIMITIVE_STEER,
    UAV_MOVES,
    UGV_PRIMITIVES,
    uav_move,
    ugv_primitive,
)
from agc_env.gym.uav_search import (
    UAV_ALT_SCALE,
    UAV_POS_SCALE,
    UAVSearchEnv,
    UAVSearchRewards,
    uav_vector_size,
)
from agc_env.gym.ugv_nav import UGV_OBS_KEYS, UGVNavEnv, UGVNavRewards

ENV_IDS: dict[str, str] = {
    "UGVNav-v0": "agc_env.gym:UGVNavEnv",
    "UAVSearch-v0": "agc_env.gym:UAVSearchEnv",
}
"""Gymnasium id -> entry point of every view this package registers."""


def register_envs() -> None:
    """Register :data:`ENV_IDS` with Gymnasium. Idempotent: ids already present are kept."""
    for env_id, entry_point in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry_point)


__all__ = [
    "ENV_IDS",
    "PATH_GOAL_SCALE",
    "PATH_SPEED_SCALE",
    "PATH_WAYPOINT_SCALE",
    "PATH_YAW_RATE_SCALE",
    "PRIMITIVE_STEER",
    "UAV_ALT_SCALE",
    "UAV_MOVES",
    "UAV_POS_SCALE",
    "UGV_OBS_KEYS",
    "UGV_PRIMITIVES",
    "AirGroundView",
    "PathProgress",
    "Teammate",
    "UAVSearchEnv",
    "UAVSearchRewards",
    "UGVNavEnv",
    "UGVNavRewards",
    "path_feature_size",
    "path_features",
    "register_envs",
    "resample_path",
    "road_plan",
    "uav_move",
    "uav_vector_size",
    "ugv_primitive",
]
