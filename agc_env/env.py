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

``step`` takes a dict ``{agent: action}``. An action must have its space's shape
(a list, tuple or array of 4 or 3 numbers); anything else (a (2, 2) array, a string, a
scalar, an unknown agent such as ``"UAV"``, ``step(None)``) raises a ``TypeError`` or
``ValueError`` that says what was expected. Values outside the bounds are clipped and
NaN entries count as 0 (no command). An agent left out of the dict (or given
``None``) gets its idle command: the UAV a zero velocity command (it brakes to a hover
within its acceleration limit), the UGV no throttle and full brake.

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

The spaces are built once per env: ``observation_spaces`` / ``action_spaces`` (dicts by
agent), and ``observation_space(agent)`` / ``action_space(agent)`` return those objects
(an unknown agent name is a ``KeyError``).

## Rewards

Per agent and step: ``reward_progress`` per metre of distance to the goal gained,
``reward_arrival`` once on first arrival, ``reward_collision`` per new collision.

## Starting State

The scenario's poses, at rest: the UGV on a driving lane (along or against it), the UAV
hovering ``uav_altitude`` (60 m) above the UGV's start with yaw 0 (east). Which
scenario runs is set by ``suite`` / ``episodes`` (see :mod:`agc_env.episodes`); the
reset seed fixes everything random (the draw from ``episodes``, the appearance, sensor
noise); ``appearance="fixed"`` gives the first release's look.

## Episode End

Terminated when both agents have arrived at least once (``termination="both"``, the
original) or either has (``"either"``); truncated at the time budget (``time_budget``
seconds, or ``max_cycles`` steps). An agent that has arrived keeps acting. Finished
agents leave ``env.agents``; ``step`` on a finished episode, or before the first
``reset``, raises a ``RuntimeError`` that says so.

## Infos

Every step, per agent: ``time``, ``distance``, ``arrived``, ``success``,
``arrival_time``, ``collisions``, ``collisions_by_kind``, ``path_length``, ``speed``.
At reset also: ``instruction``, ``scenario`` (the scenario's facts: id, suite, town,
target, goal, starts, time budget, success radius), ``camera`` (this agent's camera
size and FOV), ``pose_frame``, ``action_scale``, ``appearance`` (the conditions
drawn for the episode: sun, exposure, white balance, cloud, fog, rain, dusk, sensor
effects; :mod:`agc_env.sensors.appearance`) and ``traffic`` (the density the episode
runs with, its cars and pedestrians, and whether the suite or the config set it).

## Rendering

``render_mode="rgb_array"``: ``render()`` returns the frame (the town overview beside
both camera views, width and height even so any video encoder takes it).
``render_mode="human"``: every ``reset`` and ``step`` shows the frame in a matplotlib
window paced to ``metadata["render_fps"]`` (needs matplotlib); ``render()`` returns
None. ``render(mode=...)`` (RLlib's form) renders in that mode for one call.

## Arguments

``parallel_env(suite="town10hd", episodes=0, seed=None, scenario=None,
render_mode=None, config=None, config_overrides=None, max_cycles=None,
**config_kwargs)``:

- ``suite``: a suite name or a list of names; ``episodes``: an index, a list of indices
  drawn from at each reset, or None for the whole pool (:mod:`agc_env.episodes`).
- ``seed``: the seed of a ``reset()`` called without one.
- ``scenario``: run this :class:`Scenario` (or its dict) instead of a suite's.
- ``config`` / ``config_overrides`` / keywords: any :class:`EnvConfig` field (dotted
  names in a dict: ``config_overrides={"uav_camera.rate_hz": 2}``).
- ``max_cycles``: PettingZoo's name for the episode length in steps: sets
  ``time_budget = max_cycles * dt``.

## Version History

- v0 (next release): the reset seed draws the episode's appearance (``appearance``,
  default ``"varied"``; ``"fixed"`` keeps the earlier frames), recorded in the reset
  infos.
- v0 (agc-vln 0.2): ``episodes`` replaces ``episode`` (the old name works, with a
  DeprecationWarning, until 0.3); the reset info key ``episode`` is now ``scenario``
  (Gymnasium's ``RecordEpisodeStatistics`` owns ``info["episode"]``); ``"human"``
  render mode, ``render(mode=...)``, ``max_cycles``; clear errors for malformed actions;
  the spaces are built once per env (``observation_spaces`` / ``action_spaces``) instead
  of being cached on the method, which kept every env alive.
- v0 (agc-vln 0.1): initial release.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle
from pettingzoo import ParallelEnv
from pettingzoo.utils import parallel_to_aec

from agc_env import frames
from agc_env.actions import box_action
from agc_env.config import EnvConfig, apply_changes
from agc_env.episodes import Episodes, EpisodeSelection, resolve_episodes, scenario_option
from agc_env.scenario import Scenario
from agc_env.seeding import stream
from agc_env.simulation import Simulation

AGENTS = ("uav", "ugv")
POSE_DIM = 8

Observation = dict[str, np.ndarray]
"""One agent's observation: the keys of its ``Dict`` space."""
Info = dict[str, Any]
"""One agent's info dict."""


def _clip(v: float, lo: float, hi: float) -> float:
    v = float(v)
    if v != v:  # NaN: no command rather than a poisoned physics state
        return 0.0
    return lo if v < lo else hi if v > hi else v


def image_space(height: int, width: int) -> spaces.Box:
    """``Box(0, 255, (height, width, 3), uint8)`` whose bounds are broadcast views of one
    value each instead of four arrays of the image's size (about 15 MB for a 1280x960
    camera; gymnasium's ``Box`` materialises ``low``, ``high`` and both ``bounded_*``).
    It samples, checks, compares and pickles as the plain box does."""
    box = spaces.Box(0, 255, (height, width, 3), np.uint8)
    shape = box.shape
    box.low = np.broadcast_to(np.uint8(0), shape)
    box.high = np.broadcast_to(np.uint8(255), shape)
    box.bounded_below = box.bounded_above = np.broadcast_to(np.True_, shape)
    return box


class AirGroundEnv(ParallelEnv, EzPickle):
    """The air-ground VLN environment; see the module docstring for the spaces."""

    metadata = {
        "name": "agc_vln_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 20,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        suite: str | Sequence[str] = "town10hd",
        episodes: Episodes = 0,
        seed: int | None = None,
        scenario: Scenario | dict | None = None,
        render_mode: str | None = None,
        config: EnvConfig | dict | None = None,
        config_overrides: dict[str, Any] | None = None,
        max_cycles: int | None = None,
        episode: int | None = None,
        **config_kwargs: Any,
    ):
        episodes = resolve_episodes(episodes, episode, type(self).__name__)
        EzPickle.__init__(
            self,
            suite=suite,
            episodes=episodes,
            seed=seed,
            scenario=scenario,
            render_mode=render_mode,
            config=config,
            config_overrides=config_overrides,
            max_cycles=max_cycles,
            **config_kwargs,
        )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None,"
                f" got {render_mode!r}"
            )
        base = config if isinstance(config, EnvConfig) else EnvConfig.from_dict(config or {})
        self.config = apply_changes(base, {**(config_overrides or {}), **config_kwargs})
        if max_cycles is not None:
            self.config = self._with_max_cycles(self.config, max_cycles)
        self.max_cycles = max_cycles
        # One frame per physics step: "human" mode then plays in real time.
        self.metadata = {**self.metadata, "render_fps": 1.0 / self.config.dt}
        self.suite = suite
        if isinstance(scenario, dict):
            scenario = Scenario.from_dict(scenario)
        # A given scenario runs at every reset: no suite is loaded unless an
        # ``options={"episode": i}`` asks for one.
        self._selection = None if scenario is not None else EpisodeSelection(suite, episodes)
        self._episodes = episodes
        if scenario is None:
            self.episode: int | None = self._selection.indices[0]
            scenario = self._selection.pool[self.episode]
        else:
            self.episode = None
        self.scenario: Scenario = scenario
        self.render_mode = render_mode
        self.possible_agents = list(AGENTS)
        self.agents: list[str] = []
        self.observation_spaces: dict[str, spaces.Dict] = {
            a: self._make_observation_space(a) for a in AGENTS
        }
        self.action_spaces: dict[str, spaces.Box] = {a: self._make_action_space(a) for a in AGENTS}
        self._default_seed = seed
        self._draw_rng: np.random.Generator | None = None
        self.sim = Simulation(self.scenario, self.config)
        self._needs_reset = True
        self._prev_distance: dict[str, float] = {}
        self._prev_collisions: dict[str, int] = {}
        self._rewarded_arrival: set[str] = set()
        self.viewer = None
        if render_mode == "human":
            from agc_env.viewer import require_matplotlib

            require_matplotlib()  # fail here, not at the first frame

    @staticmethod
    def _with_max_cycles(config: EnvConfig, max_cycles: int) -> EnvConfig:
        if isinstance(max_cycles, bool) or not float(max_cycles).is_integer() or max_cycles < 1:
            raise ValueError(f"max_cycles must be an integer >= 1, got {max_cycles!r}")
        if config.time_budget is not None:
            raise ValueError(
                "give max_cycles (steps) or time_budget (seconds), not both:"
                f" max_cycles={max_cycles}, time_budget={config.time_budget}"
            )
        return config.replace(time_budget=int(max_cycles) * config.dt)

    # -- spaces ---------------------------------------------------------------------------

    def _make_observation_space(self, agent: str) -> spaces.Dict:
        cam = self.config.uav_camera if agent == "uav" else self.config.ugv_camera
        inf = np.float32(np.inf)
        d = {
            "image": image_space(cam.height, cam.width),
            "image_time": spaces.Box(-1.0, inf, (1,), np.float32),
            "pose": spaces.Box(-inf, inf, (POSE_DIM,), np.float32),
            "teammate": spaces.Box(-inf, inf, (POSE_DIM,), np.float32),
        }
        if self.config.observe_goal:
            d["goal"] = spaces.Box(-inf, inf, (3,), np.float32)
        return spaces.Dict(d)

    @staticmethod
    def _make_action_space(agent: str) -> spaces.Box:
        if agent == "uav":
            return spaces.Box(-1.0, 1.0, (4,), np.float32)
        return spaces.Box(
            np.array([-1.0, -1.0, 0.0], np.float32), np.array([1.0, 1.0, 1.0], np.float32)
        )

    def _known(self, agent: str) -> str:
        if agent not in self.observation_spaces:
            raise KeyError(
                f"unknown agent {agent!r}: the agents are {', '.join(map(repr, AGENTS))}"
            )
        return agent

    def observation_space(self, agent: str) -> spaces.Dict:
        """The observation space of ``agent`` (the same object at every call)."""
        return self.observation_spaces[self._known(agent)]

    def action_space(self, agent: str) -> spaces.Box:
        """The action space of ``agent`` (the same object at every call)."""
        return self.action_spaces[self._known(agent)]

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
        a = box_action(action, self.action_spaces["uav"], "action for 'uav'")
        ax, ay, az, aw = (_clip(v, -1.0, 1.0) for v in a.tolist())
        cfg = self.config
        vx, vy, vz = ax * cfg.uav_max_speed, ay * cfg.uav_max_speed, az * cfg.uav_max_vz
        wz = aw * cfg.uav_max_yaw_rate
        if cfg.pose_frame == "carla_air":  # NED (north = CARLA x = world x, east = -world y)
            vx, vy, vz = frames.vector_ned_to_world((vx, vy, vz))
            wz = -wz
        return float(vx), float(vy), float(vz), wz

    def _ugv_pedals(self, action) -> tuple[float, float, float]:
        t, st, b = box_action(action, self.action_spaces["ugv"], "action for 'ugv'").tolist()
        return _clip(t, -1.0, 1.0), _clip(st, -1.0, 1.0), _clip(b, 0.0, 1.0)

    # -- API ------------------------------------------------------------------------------

    def _next_scenario(self, seed: int | None, options: dict) -> Scenario:
        """The scenario this reset runs: the options', else a draw from ``episodes``."""
        scenario = scenario_option(options)
        if scenario is not None:
            self.episode = None
            return scenario
        if "episode" in options:
            if self._selection is None:
                self._selection = EpisodeSelection(self.suite, self._episodes)
            scenario = self._selection.scenario(options["episode"])
            self.episode = int(options["episode"])
            return scenario
        if self._selection is None or self._selection.fixed:
            return self.scenario
        if seed is not None or self._draw_rng is None:
            self._draw_rng = stream(seed, "episode_draw")
        self.episode = self._selection.draw(self._draw_rng)
        return self._selection.pool[self.episode]

    def reset(
        self, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, Observation], dict[str, Info]]:
        if seed is None:
            seed = self._default_seed
        scenario = self._next_scenario(seed, options or {})
        if scenario is not self.scenario:
            self.scenario = scenario
            self.sim = Simulation(self.scenario, self.config)
        self.sim.reset(seed)
        for agent in AGENTS:
            self.action_space(agent).seed(None if seed is None else seed + AGENTS.index(agent))
        self.agents = list(self.possible_agents)
        self._needs_reset = False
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
                scenario=facts,
                camera={"width": cam.width, "height": cam.height, "fov_deg": cam.fov_deg},
                pose_frame=self.config.pose_frame,
                action_scale=scales[agent],
                appearance=self.sim.appearance.to_dict(),
                traffic=self.sim.traffic_info(),
            )
        if self.render_mode == "human":
            self.render()
        return observations, infos

    def _commands(self, actions: Any) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """The UAV's velocity command and the UGV's pedals from ``actions`` (checked)."""
        if not isinstance(actions, Mapping):
            raise TypeError(
                "step() takes a dict of actions by agent, {'uav': ..., 'ugv': ...};"
                f" got {type(actions).__name__}"
            )
        unknown = [k for k in actions if k not in AGENTS]
        if unknown:
            raise ValueError(
                f"unknown agent(s) {', '.join(map(repr, unknown))} in actions:"
                f" the agents are {', '.join(map(repr, AGENTS))}"
            )
        uav, ugv = actions.get("uav"), actions.get("ugv")
        uav_cmd = self._uav_command(uav) if uav is not None else (0.0, 0.0, 0.0, 0.0)
        ugv_ctl = self._ugv_pedals(ugv) if ugv is not None else (0.0, 0.0, 1.0)
        return uav_cmd, ugv_ctl

    def set_frames_wanted(self, wanted: Mapping[str, bool]) -> None:
        """Say whose camera captures of the coming steps will be read (``{"uav": False}``:
        the UAV's will not). A capture nobody reads is not rendered: that agent's
        observation keeps its previous image and ``image_time``, as if the camera had not
        captured. Nothing else changes (a camera that draws noise renders every capture,
        so the random stream stays the same). For harnesses whose policies say which
        frames they read (:meth:`agc_agents.policy.Team.frames_wanted`); ``reset`` wants
        every frame again."""
        for agent, want in wanted.items():
            if agent not in self.sim.frames_wanted:
                raise ValueError(f"unknown agent {agent!r}; the agents are {AGENTS}")
            self.sim.frames_wanted[agent] = bool(want)

    def step(
        self, actions: dict[str, Any]
    ) -> tuple[
        dict[str, Observation],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, Info],
    ]:
        if self._needs_reset:
            raise RuntimeError("step() called before reset(): call reset() first")
        if not self.agents:
            raise RuntimeError("step() called on a finished episode; call reset() first")
        uav_cmd, ugv_ctl = self._commands(actions)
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
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def _observations(self, agents: list[str]) -> dict[str, Observation]:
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

    def _observe(self, agent: str) -> Observation:
        return self._observations([agent])[agent]

    def _info(self, agent: str, collisions: tuple[int, dict] | None = None) -> Info:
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

    # -- rendering ------------------------------------------------------------------------

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """The frame in ``render_mode`` (or ``mode``, for this call only).

        ``"rgb_array"`` returns ``(H, W, 3)`` uint8 with even H and W; ``"human"`` shows
        it in a window and returns None. Without any mode: a warning and None.
        """
        mode = self.render_mode if mode is None else mode
        if mode is None:
            gymnasium.logger.warn(
                "You are calling render method without specifying any render mode. You can"
                f' specify the render_mode at initialization, e.g. parallel_env(render_mode="'
                f'rgb_array"), or call render(mode=...); modes: {self.metadata["render_modes"]}'
            )
            return None
        if mode not in self.metadata["render_modes"]:
            raise ValueError(f"render mode must be one of {self.metadata['render_modes']}")
        frame = self._frame()
        if mode == "rgb_array":
            return frame
        if self.viewer is None:
            from agc_env.viewer import HumanViewer

            self.viewer = HumanViewer(self.metadata["name"], self.metadata["render_fps"])
        self.viewer.show(frame)
        return None

    def _frame(self) -> np.ndarray:
        from agc_env.sensors import compose_frame, render_overview

        sim = self.sim
        overview = render_overview(
            sim.raster,
            sim.town,
            [*sim.static_vehicles, sim.ugv_vehicle()],
            agents={"uav": sim.pose("uav"), "ugv": sim.ugv_vehicle()},  # the car as a car
            trajectories={a: np.asarray(r.trajectory) for a, r in sim.records.items()},
            footprint=sim.drone_footprint(),
            target=sim.scenario.target,
        )
        return compose_frame(overview, sim.render_camera("uav"), sim.render_camera("ugv"))

    def close(self) -> None:
        """Close the human-mode window, if one is open. The env can be reset again."""
        if self.viewer is not None:
            self.viewer.close()
            self.viewer = None


def parallel_env(
    suite: str | Sequence[str] = "town10hd",
    episodes: Episodes = 0,
    seed: int | None = None,
    **kwargs: Any,
) -> AirGroundEnv:
    """The ParallelEnv for ``episodes`` of ``suite`` (see :class:`AirGroundEnv`)."""
    return AirGroundEnv(suite, episodes, seed, **kwargs)


def env(
    suite: str | Sequence[str] = "town10hd",
    episodes: Episodes = 0,
    seed: int | None = None,
    **kwargs: Any,
):
    """The same environment through PettingZoo's AEC API."""
    return parallel_to_aec(AirGroundEnv(suite, episodes, seed, **kwargs))


raw_env = AirGroundEnv
