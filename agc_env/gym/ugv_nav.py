"""``UGVNav-v0``: the car learns to drive a road plan to the target; the drone is a teammate."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from agc_env.config import EnvConfig
from agc_env.env import image_space
from agc_env.episodes import Episodes
from agc_env.gym.base import AirGroundView, _resize, _stackable
from agc_env.gym.paths import (
    PathProgress,
    path_feature_size,
    path_features,
    resample_path,
    road_plan,
)
from agc_env.gym.primitives import UGV_PRIMITIVES, ugv_primitive

UGVObservation = np.ndarray | dict[str, np.ndarray]
"""An observation of :class:`UGVNavEnv`: one array, or a dict of them (``obs_mode="dict"``)."""


@dataclass(frozen=True)
class UGVNavRewards:
    """Reward weights of :class:`UGVNavEnv` (see its docstring)."""

    progress: float = 0.2  # per metre of progress along the path (negative when backing)
    waypoint: float = 0.1  # per waypoint reached
    collision: float = -2.0  # per new collision event
    arrival: float = 10.0  # once, on arrival at the goal
    time: float = -0.1  # per simulated second


UGV_OBS_KEYS = ("image", "map", "vector")


class UGVNavEnv(AirGroundView):
    """The car learns to drive a road plan to the target; the drone is a teammate.

    ## Description

    The UGV of :class:`agc_env.env.AirGroundEnv` must reach the target truck by following
    a list of world waypoints: by default the ground-truth shortest drivable path from its
    start to the goal (``Town.shortest_drivable_path``), resampled every
    ``waypoint_spacing`` metres — the *road plan* a path tracker follows in AGC-VLN. The
    car is a pymunk rigid body that collides with buildings, trees and parked vehicles
    (the plan runs along lane centrelines, so parked cars can stand on it). The UAV is a
    teammate callable given at construction (none: it hovers at its start).

    ## Action Space

    ``action_mode="continuous"``: ``Box(-1, 1, (3,))`` = throttle (negative = reverse),
    steer (positive = right), brake (values <= 0 mean no brake). ``"discrete"``:
    ``Discrete(7)``, :data:`UGV_PRIMITIVES` = forward, forward-right (steer +0.6),
    forward-left, reverse-right, reverse-left, reverse at ``discrete_throttle``, and stop
    (full brake). An action is held for ``frame_skip`` physics steps (``dt`` = 0.05 s).

    ## Observation Space

    ``obs_mode``:

    - ``"image"``: ``uint8 (H, W, 3)`` RGB forward camera, rendered at ``image_size``
      (each decision).
    - ``"map"``: ``uint8 (H, W, 3)`` the shared map resized to ``image_size``: the map the
      teammate last published (it returns ``{"action": a, "map": image}``), else the
      drone's latest downward frame.
    - ``"vector"``: ``float32 (9 + 2K,)`` in [-1, 1], :func:`path_features`: the goal
      (path end) in the car's body frame and its distance, speed, yaw rate, heading error
      and distance to the next waypoint, and the next ``K = lookahead`` waypoints in the
      body frame.
    - ``"dict"``: a flat ``Dict`` of the keys in ``obs_keys`` (from image, map, vector).

    Cameras nobody looks at are switched off (no rendering cost): the forward camera
    unless an image is observed, the downward camera unless a map is observed or a
    teammate flies.

    ## Rewards

    Per decision (weights in :class:`UGVNavRewards`): ``progress`` x metres gained along
    the path (the projection's arc length; backing up costs the same), ``waypoint`` per
    waypoint reached, ``collision`` per new collision event, ``arrival`` once on reaching
    the goal, ``time`` per simulated second.

    ## Starting State

    The scenario's UGV start (on a driving lane, along or against it), at rest; the UAV
    60 m above it, hovering. The scenario is drawn from ``episodes`` with the reset's
    seed (or given by ``options``), and so is the plan's noise (``waypoint_noise``).

    ## Episode End

    Terminated when the car comes within the success radius (5 m) of the goal (or, with
    ``terminate_on_collision``, at its first collision); truncated at ``time_limit``
    simulated seconds (None: the scenario's 180 s budget).

    ## Infos

    The UGV's env info (``time``, ``distance``, ``success``, ``collisions``, ...) plus
    ``is_success``, ``waypoint_index``, ``waypoints_total``, ``path_progress`` (m),
    ``cross_track`` (m); at reset also ``instruction``, ``scenario`` (the scenario's
    facts) and ``waypoints`` (the plan: a list of world ``[x, y]``). ``arrival_time`` is
    -1 until arrival (None in the ParallelEnv), so infos stack in vector envs. The key
    ``"episode"`` is left to Gymnasium's ``RecordEpisodeStatistics``.

    ## Arguments

    - ``suite``: a suite name or a list of names (see :func:`agc_env.load_suite`).
    - ``episodes``: None (default) draws one scenario of the whole suite per reset with
      the seeded rng; an int fixes one; a list draws from it. Indices are the suite's
      (:mod:`agc_env.episodes`); ``reset(options={"episode": i})`` runs index ``i``,
      ``options={"scenario": s}`` a :class:`agc_env.Scenario`.
    - ``obs_mode``, ``obs_keys``: see Observation Space.
    - ``action_mode``: ``"discrete"`` (default) or ``"continuous"``.
    - ``image_size``: int or ``(W, H)``, at least 36 (SB3's CNN); cameras render at it.
    - ``lookahead``: K, the waypoints in the vector.
    - ``frame_skip``: physics steps per decision (default 2: 0.1 s).
    - ``time_limit``: simulated seconds before truncation (default 60; None: 180 s).
    - ``waypoints``: ``"road"`` (default), ``"straight"``, or a callable
      ``(scenario, town) -> (N, 2)``; ``waypoint_spacing`` (m), ``reach_radius`` (m),
      ``waypoint_noise`` (std in m of seeded lateral noise on the plan).
    - ``discrete_throttle``: throttle of the discrete primitives.
    - ``rewards``: :class:`UGVNavRewards` or a dict of its fields.
    - ``terminate_on_collision``: end the episode at the first collision.
    - ``teammate``: the drone, ``(observation, info) -> action`` (None: it hovers).
    - ``render_mode``: ``"rgb_array"`` (``render()`` returns the ParallelEnv's frame) or
      ``"human"`` (a window shows every physics step).
    - ``config``, ``config_overrides``: any :class:`EnvConfig` field, dotted keys for
      cameras; applied last.

    ## Version History

    - v0 (agc-vln 0.2): the reset info's scenario facts moved from ``"episode"`` to
      ``"scenario"``; ``options={"episode": i}`` is the suite's index ``i`` (it was the
      ``i``-th of ``episodes``); ``"human"`` render mode; malformed actions are refused
      with a clear error instead of being reshaped.
    - v0 (agc-vln 0.1): initial release.
    """

    AGENT = "ugv"
    OTHER = "uav"
    CONTINUOUS_DIM = 3
    DISCRETE = UGV_PRIMITIVES

    def __init__(
        self,
        suite: str | Sequence[str] = "town10hd",
        episodes: Episodes = None,
        obs_mode: str = "vector",
        obs_keys: Sequence[str] = ("image", "vector"),
        action_mode: str = "discrete",
        image_size: int | tuple[int, int] = 64,
        lookahead: int = 5,
        frame_skip: int = 2,
        time_limit: float | None = 60.0,
        waypoints: str | Callable[..., Any] = "road",
        waypoint_spacing: float = 5.0,
        reach_radius: float = 2.5,
        waypoint_noise: float = 0.0,
        discrete_throttle: float = 0.5,
        rewards: UGVNavRewards | dict | None = None,
        terminate_on_collision: bool = False,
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
            obs_keys=obs_keys,
            action_mode=action_mode,
            image_size=image_size,
            lookahead=lookahead,
            frame_skip=frame_skip,
            time_limit=time_limit,
            waypoints=waypoints,
            waypoint_spacing=waypoint_spacing,
            reach_radius=reach_radius,
            waypoint_noise=waypoint_noise,
            discrete_throttle=discrete_throttle,
            rewards=rewards,
            terminate_on_collision=terminate_on_collision,
            teammate=teammate,
            render_mode=render_mode,
            config=config,
            config_overrides=config_overrides,
        )
        if obs_mode not in (*UGV_OBS_KEYS, "dict"):
            raise ValueError(f"obs_mode must be one of image, map, vector, dict; got {obs_mode!r}")
        keys = tuple(obs_keys) if obs_mode == "dict" else (obs_mode,)
        if not keys or any(k not in UGV_OBS_KEYS for k in keys) or len(set(keys)) != len(keys):
            raise ValueError(f"obs_keys must be distinct names from {UGV_OBS_KEYS}, got {keys}")
        if not (isinstance(waypoints, str) and waypoints in ("road", "straight")) and not callable(
            waypoints
        ):
            raise ValueError(f"waypoints must be 'road', 'straight' or callable: {waypoints!r}")
        if int(lookahead) < 1 or waypoint_spacing <= 0 or reach_radius <= 0 or waypoint_noise < 0:
            raise ValueError("lookahead >= 1, waypoint_spacing > 0, reach_radius > 0 required")
        self.obs_mode, self.obs_keys = obs_mode, keys
        self.lookahead = int(lookahead)
        self.waypoint_source = waypoints
        self.waypoint_spacing = float(waypoint_spacing)
        self.reach_radius = float(reach_radius)
        self.waypoint_noise = float(waypoint_noise)
        self.discrete_throttle = float(discrete_throttle)
        self.rewards = (
            rewards if isinstance(rewards, UGVNavRewards) else UGVNavRewards(**(rewards or {}))
        )
        self.terminate_on_collision = bool(terminate_on_collision)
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
        image = image_space(h, w)
        parts = {
            "image": image,
            "map": image,
            "vector": spaces.Box(-1.0, 1.0, (path_feature_size(self.lookahead),), np.float32),
        }
        self.observation_space = (
            spaces.Dict({k: parts[k] for k in keys}) if obs_mode == "dict" else parts[obs_mode]
        )
        self._map: np.ndarray | None = None
        self.progress: PathProgress | None = None

    def _camera_changes(self, decision_hz: float, has_teammate: bool) -> dict[str, Any]:
        w, h = self.image_size
        cams: dict[str, Any] = {
            "ugv_camera.enabled": "image" in self.obs_keys,
            "ugv_camera.width": w,
            "ugv_camera.height": h,
            "ugv_camera.rate_hz": decision_hz,
            "uav_camera.enabled": "map" in self.obs_keys or has_teammate,
        }
        if not has_teammate:  # nobody else looks: render the map at the observed size
            cams.update({"uav_camera.width": w, "uav_camera.height": h})
        return cams

    def _idle_action(self) -> np.ndarray:
        return np.zeros(4)  # no teammate: the drone hovers

    # -- the plan -------------------------------------------------------------------------

    def _plan(self, rng: np.random.Generator) -> np.ndarray:
        sim = self.sim
        start = np.asarray(sim.scenario.ugv_start[:2], dtype=float)
        goal = sim.goal[:2]
        if callable(self.waypoint_source):
            line = np.asarray(self.waypoint_source(sim.scenario, sim.town), dtype=float)
            wps = resample_path(np.vstack([start, line.reshape(-1, 2)]), self.waypoint_spacing)
        elif self.waypoint_source == "straight":
            wps = resample_path(np.vstack([start, goal]), self.waypoint_spacing)
        else:
            wps = road_plan(sim.town, start, goal, self.waypoint_spacing)
        if self.waypoint_noise > 0 and len(wps) > 1:
            d = np.gradient(np.vstack([start, wps]), axis=0)[1:]
            normal = np.column_stack([-d[:, 1], d[:, 0]])
            normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-9)
            offset = rng.normal(0.0, self.waypoint_noise, len(wps))
            offset[-1] = 0.0  # the goal stays where it is
            wps = wps + normal * offset[:, None]
        return wps

    # -- API ------------------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[UGVObservation, dict[str, Any]]:
        info = self._reset_world(seed, options)
        plan_rng = np.random.default_rng(int(self.np_random.integers(2**31 - 1)))
        self.progress = PathProgress(
            self._plan(plan_rng), self.sim.scenario.ugv_start[:2], self.reach_radius
        )
        self.progress.update(self.sim.position("ugv"))
        self._map = None
        # A list, not an array: plans differ in length and vector envs stack arrays.
        info = {**info, **self._path_info(), "waypoints": self.progress.waypoints.tolist()}
        return self._observe(), _stackable(info)

    def _discrete_command(self, index: int) -> np.ndarray:
        return ugv_primitive(index, self.discrete_throttle)

    def _continuous_command(self, action: np.ndarray) -> np.ndarray:
        return np.array([action[0], action[1], max(0.0, action[2])])

    def step(self, action: Any) -> tuple[UGVObservation, float, bool, bool, dict[str, Any]]:
        command = self._command(action)
        assert self.progress is not None
        arc0 = self.progress.arc
        t0 = self.sim.time
        published = self._advance(command)
        if isinstance(published, dict) and published.get("map") is not None:
            self._map = np.asarray(published["map"], dtype=np.uint8)
        reached = self.progress.update(self.sim.position("ugv"))
        rw = self.rewards
        reward = (
            rw.progress * (self.progress.arc - arc0)
            + rw.waypoint * reached
            + rw.collision * self._new_collisions()
            + rw.time * (self.sim.time - t0)
            + self._arrival_bonus(rw.arrival)
        )
        arrived = self.sim.success("ugv")
        terminated = bool(arrived or (self.terminate_on_collision and self._collisions > 0))
        truncated = bool(not terminated and self._out_of_time())
        info = _stackable({**self._infos["ugv"], **self._path_info()})
        return self._observe(), float(reward), terminated, truncated, info

    def _path_info(self) -> dict[str, Any]:
        p = self.progress
        assert p is not None
        return {
            "is_success": bool(self.sim.success("ugv")),
            "waypoint_index": int(p.index),
            "waypoints_total": len(p.waypoints),
            "path_progress": float(p.arc),
            "cross_track": float(p.cross_track),
        }

    def _observe(self) -> UGVObservation:
        parts: dict[str, np.ndarray] = {}
        for key in self.obs_keys:
            if key == "vector":
                assert self.progress is not None
                parts[key] = path_features(self.sim.pose("ugv"), self.progress, self.lookahead)
            elif key == "image":
                parts[key] = _resize(self._obs["ugv"]["image"], self.image_size)
            else:
                src = self._map if self._map is not None else self._obs["uav"]["image"]
                parts[key] = _resize(src, self.image_size)
        return parts if self.obs_mode == "dict" else parts[self.obs_mode]
