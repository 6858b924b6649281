"""AirGround: a drone and a car look for a parked truck in a town (PettingZoo ParallelEnv).

## Description

A UAV with a downward camera and a UGV with a forward (hood) camera must reach a static
target truck that a text instruction describes. The team succeeds if, before the time
budget ``T_max`` (180 s), any member comes within ``eps`` (5 m) of the goal: the UAV's
distance is measured in 3D, the UGV's in the plane (as in the released AGC-VLN code).
The town is a real OpenDRIVE road network (CARLA's Town10HD by default) or a generated
one, dressed with buildings, trees and parked vehicles; the car is a pymunk rigid body
that collides with them, the drone is kinematic with acceleration limits.

## Agents

``"uav"`` and ``"ugv"``. One ``step`` advances the physics by ``dt`` (0.05 s).

## Action Space

- ``uav``: ``Box(-1, 1, (4,))``: vx, vy, vz, yaw rate, scaled by ``uav_max_speed``,
  ``uav_max_vz`` and ``uav_max_yaw_rate``; world frame (NED in ``carla_air`` mode).
- ``ugv``: ``Box([-1, -1, 0], [1, 1, 1])``: throttle (negative = reverse), steer
  (positive = right, as in CARLA), brake.

## Observation Space

A ``Dict`` per agent:

- ``image``: ``uint8 (H, W, 3)`` RGB, the agent's camera (UAV: downward 1280x960, FOV
  108; UGV: forward 960x540, FOV 110). Cameras capture at their own ``rate_hz``; between
  captures the last frame is returned.
- ``image_time``: ``float32 (1,)`` the frame's capture time (sim seconds; -1: none yet).
- ``pose``: ``float32 (8,)`` x, y, z, yaw, vx, vy, vz, yaw rate, in the agent's reporting
  frame (``pose_frame``: world, or CARLA for the UGV and NED-from-spawn for the UAV).
- ``teammate``: ``float32 (8,)`` the other agent's pose as that agent reports it.
- ``goal``: ``float32 (3,)`` the episode's goal coordinate (world, or CARLA in
  ``carla_air`` mode); absent when ``observe_goal=False``.

## Rewards

Per agent and step: ``reward_progress`` per metre of distance to the goal gained,
``reward_arrival`` once on first arrival, ``reward_collision`` per new collision.

## Episode End

Terminated when both agents have arrived at least once (``termination="both"``, the
original) or either has (``"either"``); truncated at the time budget. An agent that has
arrived keeps acting. Finished agents leave ``env.agents``.

## Infos

Every step, per agent: ``time``, ``distance``, ``arrived``, ``success``,
``arrival_time``, ``collisions``, ``collisions_by_kind``, ``path_length``, ``speed``.
At reset also: ``instruction``, ``episode`` (the scenario's facts), ``camera`` (this
agent's camera size and FOV) and ``pose_frame``.

## Arguments

``parallel_env(suite="town10hd", episode=0, seed=None, scenario=None,
render_mode=None, config=None, **config_overrides)``: any :class:`EnvConfig` field
can be passed as a keyword (dotted names as a dict:
``config_overrides={"uav_camera.rate_hz": 2}``).

## Version History

- v0: initial release.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle
from pettingzoo import ParallelEnv
from pettingzoo.utils import parallel_to_aec

from agc_env import frames
from agc_env.config import EnvConfig, apply_changes
from agc_env.scenario import Scenario, get_scenario
from agc_env.simulation import Simulation

AGENTS = ("uav", "ugv")
POSE_DIM = 8


def _clip(v: float, lo: float, hi: float) -> float:
    v = float(v)
    if v != v:  # NaN: no command rather than a poisoned physics state
        return 0.0
    return lo if v < lo else hi if v > hi else v


def _four(action, n: int) -> list[float]:
    """The ``n`` numbers of an action (array, list or tuple); a clear error otherwise."""
    values = action.ravel().tolist() if isinstance(action, np.ndarray) else list(action)
    if len(values) != n:
        raise ValueError(f"expected an action of {n} numbers, got {len(values)}")
    return values


class AirGroundEnv(ParallelEnv, EzPickle):
    """The air-ground VLN environment; see the module docstring for the spaces."""

    metadata = {
        "name": "agc_vln_v0",
        "render_modes": ["rgb_array"],
        "render_fps": 20,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        suite: str = "town10hd",
        episode: int = 0,
        seed: int | None = None,
        scenario: Scenario | dict | None = None,
        render_mode: str | None = None,
        config: EnvConfig | dict | None = None,
        config_overrides: dict[str, Any] | None = None,
        **config_kwargs: Any,
    ):
        EzPickle.__init__(
            self,
            suite=suite,
            episode=episode,
            seed=seed,
            scenario=scenario,
            render_mode=render_mode,
            config=config,
            config_overrides=config_overrides,
            **config_kwargs,
        )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        base = config if isinstance(config, EnvConfig) else EnvConfig.from_dict(config or {})
        self.config = apply_changes(base, {**(config_overrides or {}), **config_kwargs})
        if isinstance(scenario, dict):
            scenario = Scenario.from_dict(scenario)
        self.suite = suite
        self.episode = int(episode)
        self.scenario = scenario if scenario is not None else get_scenario(suite, self.episode)
        self.render_mode = render_mode
        self.possible_agents = list(AGENTS)
        self.agents: list[str] = []
        self._default_seed = seed
        self.sim = Simulation(self.scenario, self.config)
        self._prev_distance: dict[str, float] = {}
        self._prev_collisions: dict[str, int] = {}
        self._rewarded_arrival: set[str] = set()

    # -- spaces ---------------------------------------------------------------------------

    @functools.cache  # noqa: B019 - PettingZoo wants the same object each call
    def observation_space(self, agent: str) -> spaces.Dict:
        cam = self.config.uav_camera if agent == "uav" else self.config.ugv_camera
        inf = np.float32(np.inf)
        d = {
            "image": spaces.Box(0, 255, (cam.height, cam.width, 3), np.uint8),
            "image_time": spaces.Box(-1.0, inf, (1,), np.float32),
            "pose": spaces.Box(-inf, inf, (POSE_DIM,), np.float32),
            "teammate": spaces.Box(-inf, inf, (POSE_DIM,), np.float32),
        }
        if self.config.observe_goal:
            d["goal"] = spaces.Box(-inf, inf, (3,), np.float32)
        return spaces.Dict(d)

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Box:
        if agent == "uav":
            return spaces.Box(-1.0, 1.0, (4,), np.float32)
        return spaces.Box(
            np.array([-1.0, -1.0, 0.0], np.float32), np.array([1.0, 1.0, 1.0], np.float32)
        )

    @functools.cached_property
    def state_space(self) -> spaces.Box:
        """Ground-truth world poses of both agents (8 each), the goal (3) and the time."""
        return spaces.Box(-np.inf, np.inf, (2 * POSE_DIM + 4,), np.float32)

    def state(self) -> np.ndarray:
        return np.concatenate(
            [self.sim.pose("uav"), self.sim.pose("ugv"), self.sim.goal, [self.sim.time]]
        ).astype(np.float32)

    # -- frames ---------------------------------------------------------------------------

    def _reported_pose(self, agent: str) -> np.ndarray:
        pose = self.sim.pose(agent)
        if self.config.pose_frame == "world":
            return pose
        out = pose.copy()
        if agent == "ugv":
            out[0:3] = frames.world_to_carla(pose[0:3])
            out[4:7] = frames.vector_world_to_carla(pose[4:7])
        else:
            out[0:3] = frames.world_to_ned(pose[0:3], self.sim.scenario.uav_start[:3])
            out[4:7] = frames.vector_world_to_ned(pose[4:7])
        out[3] = frames.yaw_world_to_carla(pose[3])
        out[7] = -pose[7]
        return out

    def _reported_goal(self) -> np.ndarray:
        goal = self.sim.goal
        return frames.world_to_carla(goal) if self.config.pose_frame == "carla_air" else goal

    def _uav_command(self, action) -> tuple[float, float, float, float]:
        ax, ay, az, aw = (_clip(a, -1.0, 1.0) for a in _four(action, 4))
        cfg = self.config
        vx, vy, vz = ax * cfg.uav_max_speed, ay * cfg.uav_max_speed, az * cfg.uav_max_vz
        wz = aw * cfg.uav_max_yaw_rate
        if cfg.pose_frame == "carla_air":  # NED (north = CARLA x = world x, east = -world y)
            vx, vy, vz = frames.vector_ned_to_world((vx, vy, vz))
            wz = -wz
        return float(vx), float(vy), float(vz), wz

    # -- API ------------------------------------------------------------------------------

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is None:
            seed = self._default_seed
        options = options or {}
        if "scenario" in options or "episode" in options:
            scenario = options.get("scenario")
            if isinstance(scenario, dict):
                scenario = Scenario.from_dict(scenario)
            if scenario is None:
                self.episode = int(options["episode"])
                scenario = get_scenario(self.suite, self.episode)
            self.scenario = scenario
            self.sim = Simulation(self.scenario, self.config)
        self.sim.reset(seed)
        for agent in AGENTS:
            self.action_space(agent).seed(None if seed is None else seed + AGENTS.index(agent))
        self.agents = list(self.possible_agents)
        self._prev_distance = {a: self.sim.distance(a) for a in AGENTS}
        self._prev_collisions = {a: 0 for a in AGENTS}
        self._rewarded_arrival = set()
        observations = {a: self._observe(a) for a in self.agents}
        infos = {a: self._info(a) for a in self.agents}
        # The episode as run: config overrides of the budget and radius included.
        facts = {
            **self.sim.scenario.facts(),
            "time_budget": self.sim.time_budget,
            "success_radius": self.sim.success_radius,
        }
        cfg = self.config
        scales = {
            "uav": [cfg.uav_max_speed, cfg.uav_max_speed, cfg.uav_max_vz, cfg.uav_max_yaw_rate],
            "ugv": [1.0, 1.0, 1.0],
        }
        for agent in self.agents:
            cam = self.config.uav_camera if agent == "uav" else self.config.ugv_camera
            infos[agent].update(
                instruction=self.sim.scenario.instruction,
                episode=facts,
                camera={"width": cam.width, "height": cam.height, "fov_deg": cam.fov_deg},
                pose_frame=self.config.pose_frame,
                action_scale=scales[agent],
            )
        return observations, infos

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise RuntimeError("step() called on a finished episode; call reset() first")
        uav = actions.get("uav")
        ugv = actions.get("ugv")
        uav_cmd = self._uav_command(uav) if uav is not None else (0.0, 0.0, 0.0, 0.0)
        if ugv is not None:
            t, st, b = _four(ugv, 3)
            ugv_ctl = (_clip(t, -1.0, 1.0), _clip(st, -1.0, 1.0), _clip(b, 0.0, 1.0))
        else:
            ugv_ctl = (0.0, 0.0, 1.0)
        self.sim.step(uav_cmd, ugv_ctl)

        cfg = self.config
        sim = self.sim
        # per-agent facts read once per step (they are pure reads of the new state)
        success = {a: sim.success(a) for a in AGENTS}
        collisions = {a: sim.collisions(a) for a in self.agents}
        rewards = {}
        for agent in self.agents:
            dist = sim.distance(agent)
            r = cfg.reward_progress * (self._prev_distance[agent] - dist)
            self._prev_distance[agent] = dist
            if success[agent] and agent not in self._rewarded_arrival:
                self._rewarded_arrival.add(agent)
                r += cfg.reward_arrival
            n = collisions[agent][0]
            r += cfg.reward_collision * (n - self._prev_collisions[agent])
            self._prev_collisions[agent] = n
            rewards[agent] = float(r)

        done_flags = [success[a] for a in AGENTS]
        finished = all(done_flags) if cfg.termination == "both" else any(done_flags)
        out_of_time = sim.time >= sim.time_budget - 1e-9
        terminations = {a: bool(finished) for a in self.agents}
        truncations = {a: bool(out_of_time and not finished) for a in self.agents}
        observations = self._observations(self.agents)
        infos = {a: self._info(a, collisions[a]) for a in self.agents}
        self.agents = [a for a in self.agents if not (terminations[a] or truncations[a])]
        return observations, rewards, terminations, truncations, infos

    def _observations(self, agents: list[str]) -> dict[str, dict[str, np.ndarray]]:
        """:meth:`_observe` of several agents, each pose and the goal computed once."""
        poses = {a: self._reported_pose(a).astype(np.float32) for a in AGENTS}
        goal = self._reported_goal().astype(np.float32) if self.config.observe_goal else None
        out = {}
        for agent in agents:
            other = "ugv" if agent == "uav" else "uav"
            obs = {
                "image": self.sim.frames[agent],
                "image_time": np.array([self.sim.frame_times[agent]], np.float32),
                "pose": poses[agent],
                "teammate": poses[other].copy(),
            }
            if goal is not None:
                obs["goal"] = goal.copy()
            out[agent] = obs
        return out

    def _observe(self, agent: str) -> dict[str, np.ndarray]:
        return self._observations([agent])[agent]

    def _info(self, agent: str, collisions: tuple[int, dict] | None = None) -> dict[str, Any]:
        n, by_kind = collisions if collisions is not None else self.sim.collisions(agent)
        return {
            "time": self.sim.time,
            "distance": self.sim.distance(agent),
            "arrived": self.sim.arrived(agent),
            "success": self.sim.success(agent),
            "arrival_time": self.sim.records[agent].arrival_time,
            "collisions": n,
            "collisions_by_kind": by_kind,
            "path_length": self.sim.path_length(agent),
            "speed": self.sim.speed(agent),
        }

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        from agc_env.sensors import compose_frame, render_overview

        sim = self.sim
        overview = render_overview(
            sim.raster,
            sim.town,
            [*sim.static_vehicles, sim.ugv_vehicle()],
            agents={"uav": sim.pose("uav"), "ugv": sim.pose("ugv")},
            trajectories={a: np.asarray(r.trajectory) for a, r in sim.records.items()},
            footprint=sim.drone_footprint(),
            target=sim.scenario.target,
        )
        return compose_frame(overview, sim.render_camera("uav"), sim.render_camera("ugv"))

    def close(self) -> None:
        pass


def parallel_env(
    suite: str = "town10hd", episode: int = 0, seed: int | None = None, **kwargs: Any
) -> AirGroundEnv:
    """The ParallelEnv for ``episode`` of ``suite`` (see :class:`AirGroundEnv`)."""
    return AirGroundEnv(suite=suite, episode=episode, seed=seed, **kwargs)


def env(suite: str = "town10hd", episode: int = 0, seed: int | None = None, **kwargs: Any):
    """The same environment through PettingZoo's AEC API."""
    return parallel_to_aec(parallel_env(suite=suite, episode=episode, seed=seed, **kwargs))


raw_env = AirGroundEnv
