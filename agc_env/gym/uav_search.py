"""``UAVSearch-v0``: the drone learns to find and reach the target truck; the car is a
teammate."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from agc_env.config import EnvConfig
from agc_env.env import image_space
from agc_env.episodes import Episodes
from agc_env.gym.base import AirGroundView, _resize, _stackable
from agc_env.gym.primitives import UAV_MOVES, uav_move

UAVObservation = np.ndarray | dict[str, np.ndarray]
"""An observation of :class:`UAVSearchEnv`: one array, or a dict of them (``obs_mode="dict"``)."""


@dataclass(frozen=True)
class UAVSearchRewards:
    """Reward weights of :class:`UAVSearchEnv` (see its docstring)."""

    progress: float = 0.1  # per metre the 3D distance to the goal shrinks
    collision: float = -1.0  # per new collision event
    arrival: float = 10.0  # once, on arrival
    time: float = -0.05  # per simulated second


UAV_POS_SCALE = 200.0  # m: horizontal offsets are divided by this (then clipped)
UAV_ALT_SCALE = 120.0  # m


def uav_vector_size(observe_goal: bool) -> int:
    """Length of :class:`UAVSearchEnv`'s vector observation."""
    return 10 + (3 if observe_goal else 0)


class UAVSearchEnv(AirGroundView):
    """The drone learns to find and reach the target truck; the car is a teammate.

    ## Description

    The UAV of :class:`agc_env.env.AirGroundEnv` starts 60 m above the car and must come
    within the success radius (5 m, in 3D) of the target truck that the episode's
    instruction (``info["instruction"]`` at reset) describes, looking down with its
    camera. It is kinematic with acceleration limits and collides with anything taller
    than its altitude. The UGV is a teammate callable (none: it stays parked).

    ## Action Space

    ``action_mode="continuous"``: ``Box(-1, 1, (4,))`` = vx, vy, vz, yaw rate (world
    frame), scaled by ``uav_max_speed``, ``uav_max_vz`` and ``uav_max_yaw_rate``, as in
    the ParallelEnv. ``"discrete"``: ``Discrete(11)``, :data:`UAV_MOVES` = eight
    horizontal directions (east, north-east, ... counter-clockwise) at full speed, hover,
    up, down. An action is held for ``frame_skip`` physics steps.

    ## Observation Space

    ``obs_mode``: ``"image"``: ``uint8 (H, W, 3)`` downward camera rendered at
    ``image_size``, captured every decision. ``"vector"``: ``float32`` in [-1, 1]:
    altitude / 120 m, velocity / limits (3), sin and cos of yaw, offset from the start
    position / 200 m (2), yaw rate / limit, elapsed fraction of the time limit; with
    ``observe_goal`` also the goal offset (x, y, z) / 200 m. ``"dict"`` (default):
    ``{"image", "vector"}``.

    ## Rewards

    Per decision (:class:`UAVSearchRewards`): ``progress`` x metres the 3D distance to the
    goal shrank, ``collision`` per new collision event, ``arrival`` once on arrival,
    ``time`` per simulated second.

    ## Starting State

    The scenario's UAV start, hovering at rest 60 m (``uav_altitude``) above the car's
    start with yaw 0 (east); the car parked there. The scenario is drawn from
    ``episodes`` with the reset's seed (or given by ``options``).

    ## Episode End

    Terminated on arrival; truncated at ``time_limit`` simulated seconds (None, the
    default: the scenario's 180 s).

    ## Infos

    The UAV's env info plus ``is_success`` (``arrival_time`` -1 until arrival); at reset
    also ``instruction`` and ``scenario`` (the scenario's facts). The key ``"episode"``
    is left to Gymnasium's ``RecordEpisodeStatistics``.

    ## Arguments

    - ``suite``, ``episodes``: as :class:`UGVNavEnv` (:mod:`agc_env.episodes`).
    - ``obs_mode``: ``"dict"`` (default), ``"image"`` or ``"vector"``.
    - ``action_mode``: ``"continuous"`` (default) or ``"discrete"``.
    - ``image_size``: int or ``(W, H)``, at least 36; the camera renders at it.
    - ``observe_goal``: put the goal offset in the vector (default False: a real search).
    - ``frame_skip``: physics steps per decision (default 10: 0.5 s).
    - ``time_limit``: simulated seconds before truncation (None: 180 s).
    - ``rewards``: :class:`UAVSearchRewards` or a dict of its fields.
    - ``teammate``: the car, ``(observation, info) -> action`` (None: parked).
    - ``render_mode``: ``"rgb_array"`` or ``"human"``, as :class:`UGVNavEnv`.
    - ``config``, ``config_overrides``: any :class:`EnvConfig` field; applied last.

    ## Version History

    - v0 (agc-vln 0.2): the reset info's scenario facts moved from ``"episode"`` to
      ``"scenario"``; ``options={"episode": i}`` is the suite's index ``i``; ``"human"``
      render mode; malformed actions are refused with a clear error.
    - v0 (agc-vln 0.1): initial release.
    """

    AGENT = "uav"
    OTHER = "ugv"
    CONTINUOUS_DIM = 4
    DISCRETE = UAV_MOVES

    def __init__(
        self,
        suite: str | Sequence[str] = "town10hd",
        episodes: Episodes = None,
        obs_mode: str = "dict",
        action_mode: str = "continuous",
        image_size: int | tuple[int, int] = 64,
        observe_goal: bool = False,
        frame_skip: int = 10,
        time_limit: float | None = None,
        rewards: UAVSearchRewards | dict | None = None,
        teammate: Any = None,
        render_mode: str | None = None,
        config: EnvConfig | dict | None = None,
        config_overrides: dict[str, Any] | None = None,
    ):
        EzPickle.__init__(
            self,
            suite=suite,
            episodes=episodes,
            obs_mode=obs_mode,
            action_mode=action_mode,
            image_size=image_size,
            observe_goal=observe_goal,
            frame_skip=frame_skip,
            time_limit=time_limit,
            rewards=rewards,
            teammate=teammate,
            render_mode=render_mode,
            config=config,
            config_overrides=config_overrides,
        )
        if obs_mode not in ("image", "vector", "dict"):
            raise ValueError(f"obs_mode must be 'image', 'vector' or 'dict', got {obs_mode!r}")
        self.obs_mode = obs_mode
        self.observe_goal = bool(observe_goal)
        self.rewards = (
            rewards
            if isinstance(rewards, UAVSearchRewards)
            else UAVSearchRewards(**(rewards or {}))
        )
        self._distance = 0.0
        super().__init__(
            suite=suite,
            episodes=episodes,
            action_mode=action_mode,
            image_size=image_size,
            frame_skip=frame_skip,
            time_limit=time_limit,
            teammate=teammate,
            render_mode=render_mode,
            config=config,
            config_overrides=config_overrides,
        )
        w, h = self.image_size
        parts = {
            "image": image_space(h, w),
            "vector": spaces.Box(-1.0, 1.0, (uav_vector_size(self.observe_goal),), np.float32),
        }
        self.observation_space = spaces.Dict(parts) if obs_mode == "dict" else parts[obs_mode]

    def _camera_changes(self, decision_hz: float, has_teammate: bool) -> dict[str, Any]:
        w, h = self.image_size
        return {
            "uav_camera.enabled": self.obs_mode != "vector",
            "uav_camera.width": w,
            "uav_camera.height": h,
            "uav_camera.rate_hz": decision_hz,
            "ugv_camera.enabled": has_teammate,
        }

    def _idle_action(self) -> np.ndarray:
        return np.array([0.0, 0.0, 1.0])  # the teammate car parked

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[UAVObservation, dict[str, Any]]:
        info = self._reset_world(seed, options)
        self._distance = self.sim.distance("uav")
        return self._observe(), _stackable({**info, "is_success": bool(self.sim.success("uav"))})

    def _discrete_command(self, index: int) -> np.ndarray:
        return uav_move(index)

    def step(self, action: Any) -> tuple[UAVObservation, float, bool, bool, dict[str, Any]]:
        command = self._command(action)
        t0 = self.sim.time
        self._advance(command)
        rw = self.rewards
        dist = self.sim.distance("uav")
        reward = (
            rw.progress * (self._distance - dist)
            + rw.collision * self._new_collisions()
            + rw.time * (self.sim.time - t0)
            + self._arrival_bonus(rw.arrival)
        )
        self._distance = dist
        arrived = self.sim.success("uav")
        terminated = bool(arrived)
        truncated = bool(not terminated and self._out_of_time())
        info = _stackable({**self._infos["uav"], "is_success": bool(arrived)})
        return self._observe(), float(reward), terminated, truncated, info

    def _vector(self) -> np.ndarray:
        sim, cfg = self.sim, self.config
        x, y, z, yaw, vx, vy, vz, wz = sim.pose("uav")
        sx, sy = sim.scenario.uav_start[:2]
        v = [
            z / UAV_ALT_SCALE,
            vx / cfg.uav_max_speed,
            vy / cfg.uav_max_speed,
            vz / cfg.uav_max_vz,
            math.sin(yaw),
            math.cos(yaw),
            (x - sx) / UAV_POS_SCALE,
            (y - sy) / UAV_POS_SCALE,
            wz / cfg.uav_max_yaw_rate,
            sim.time / sim.time_budget,
        ]
        if self.observe_goal:
            gx, gy, gz = sim.goal
            v += [(gx - x) / UAV_POS_SCALE, (gy - y) / UAV_POS_SCALE, (gz - z) / UAV_POS_SCALE]
        return np.clip(np.asarray(v), -1.0, 1.0).astype(np.float32)

    def _observe(self) -> UAVObservation:
        parts = {}
        if self.obs_mode != "vector":
            parts["image"] = _resize(self._obs["uav"]["image"], self.image_size)
        if self.obs_mode != "image":
            parts["vector"] = self._vector()
        return parts if self.obs_mode == "dict" else parts[self.obs_mode]
