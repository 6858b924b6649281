"""Gymnasium single-agent views of the air-ground world: ``UGVNav-v0`` and ``UAVSearch-v0``.

Each view learns one agent of :class:`agc_env.env.AirGroundEnv`; the other agent is a
*teammate*: any callable ``(observation, info) -> action`` fed that agent's own
observation and info exactly as the ParallelEnv gives them (an object with ``act`` and
``reset`` methods, such as an ``agc_agents`` policy, works too). ``agc_env`` never imports
``agc_agents``.

``register_envs()`` registers both ids with Gymnasium; ``import agc_env`` calls it, so
``gymnasium.make("agc_env:UGVNav-v0", obs_mode="image")`` works in a fresh process.

This module also holds the path-following geometry the UGV view is built on
(:func:`resample_path`, :class:`PathProgress`, :func:`path_features`), so a policy trained
here sees exactly the same inputs when it drives inside the team (``agc_agents.learned``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from agc_env.config import EnvConfig, apply_changes
from agc_env.frames import COMPASS_WORDS

if TYPE_CHECKING:
    from agc_env.env import AirGroundEnv
    from agc_env.scenario import Scenario
    from agc_env.town import Town

ENV_IDS: dict[str, str] = {
    "UGVNav-v0": "agc_env.gym:UGVNavEnv",
    "UAVSearch-v0": "agc_env.gym:UAVSearchEnv",
}
"""Gymnasium id -> entry point of every view this module registers."""


def register_envs() -> None:
    """Register :data:`ENV_IDS` with Gymnasium. Idempotent: ids already present are kept."""
    for env_id, entry_point in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry_point)


# -- action tables --------------------------------------------------------------------------

UGV_PRIMITIVES: tuple[str, ...] = (
    "forward",
    "forward_right",
    "forward_left",
    "reverse_right",
    "reverse_left",
    "reverse",
    "stop",
)
"""``Discrete(7)`` UGV actions: the path tracker's six primitives (DESIGN section 1) + stop.
Names match ``agc_agents.vlm.types.DRIVE_ACTIONS``."""

PRIMITIVE_STEER = 0.6
"""Steering of the turning primitives (positive = right), as in the released tracker."""


def ugv_primitive(index: int, throttle: float = 0.5) -> np.ndarray:
    """Pedals ``(throttle, steer, brake)`` of primitive ``index`` (see :data:`UGV_PRIMITIVES`).

    The turning primitives swing the nose the way they are named: ``forward_right``
    steers right, ``reverse_right`` backs up steering left (as the released tracker and
    ``agc_agents.ugv.drive_action``)."""
    name = UGV_PRIMITIVES[int(index)]
    if name == "stop":
        return np.array([0.0, 0.0, 1.0])
    side = name.rpartition("_")[2]
    steer = {"right": PRIMITIVE_STEER, "left": -PRIMITIVE_STEER}.get(side, 0.0)
    if name.startswith("reverse"):
        return np.array([-throttle, -steer, 0.0])
    return np.array([throttle, steer, 0.0])


UAV_MOVES: tuple[str, ...] = (*COMPASS_WORDS, "hover", "up", "down")
"""``Discrete(11)`` UAV actions: eight horizontal world-frame directions at full speed,
hover, and the height command (climb / descend at full vertical speed)."""


def uav_move(index: int) -> np.ndarray:
    """Normalised UAV action ``(vx, vy, vz, yaw_rate)`` in [-1, 1] of move ``index``."""
    name = UAV_MOVES[int(index)]
    if name == "hover":
        return np.zeros(4)
    if name in ("up", "down"):
        return np.array([0.0, 0.0, 1.0 if name == "up" else -1.0, 0.0])
    ang = int(index) * math.pi / 4
    return np.array([math.cos(ang), math.sin(ang), 0.0, 0.0])


# -- path geometry --------------------------------------------------------------------------


def resample_path(points, spacing: float = 5.0) -> np.ndarray:
    """Points every ``spacing`` metres of arc length along polyline ``points`` (N, 2).

    The first point (where the vehicle stands) is dropped and the last point is always
    kept, so the result is the list of waypoints still to reach. Repeated points are
    ignored; a path of zero length gives its single end point.
    """
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(p) == 0:
        raise ValueError("resample_path: empty path")
    keep = np.concatenate([[True], np.hypot(*np.diff(p, axis=0).T) > 1e-6])
    p = p[keep]
    if len(p) == 1:
        return p.copy()
    seg = np.hypot(*np.diff(p, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(1, int(math.ceil(s[-1] / spacing - 1e-9)))
    targets = np.linspace(0.0, s[-1], n + 1)[1:]  # even spacing <= ``spacing``
    return np.column_stack([np.interp(targets, s, p[:, 0]), np.interp(targets, s, p[:, 1])])


def road_plan(town: Town, start, goal, spacing: float = 5.0) -> np.ndarray:
    """The ground-truth road plan from ``start`` to ``goal`` (world x, y): the town's
    shortest drivable path, resampled every ``spacing`` metres (ends at ``goal``; the
    straight line if the road graph does not connect them)."""
    start = np.asarray(start, dtype=float)[:2]
    goal = np.asarray(goal, dtype=float)[:2]
    _, poly = town.shortest_drivable_path(start, goal)
    return resample_path(np.vstack([start, np.asarray(poly, float).reshape(-1, 2), goal]), spacing)


class PathProgress:
    """How far a vehicle has come along a waypoint path, and which waypoint is next.

    The path is the polyline ``start -> waypoints[0] -> ... -> waypoints[-1]``. ``update``
    projects the position onto the segments around the next waypoint (a window, so a
    path that loops past itself is not short-cut) and advances the next-waypoint index
    past every waypoint that is within ``reach_radius`` or that the projection has passed
    while the vehicle is within ``2 * reach_radius`` of the path.

    Attributes:
        waypoints: ``(N, 2)`` world coordinates.
        index: the next waypoint (``N`` once all are reached).
        arc: the position's projection, metres of path from ``start``.
        cross_track: distance from the path at that projection, metres.
        length: the path's total length.
    """

    def __init__(self, waypoints, start, reach_radius: float = 2.5):
        self.waypoints = np.asarray(waypoints, dtype=float).reshape(-1, 2)
        if len(self.waypoints) == 0:
            raise ValueError("PathProgress: no waypoints")
        self.reach_radius = float(reach_radius)
        self._vertices = np.vstack([np.asarray(start, dtype=float)[:2], self.waypoints])
        seg = np.hypot(*np.diff(self._vertices, axis=0).T)
        self._seg_len = seg
        self._vertex_arc = np.concatenate([[0.0], np.cumsum(seg)])
        self.length = float(self._vertex_arc[-1])
        self.index = 0
        self.arc = 0.0
        self.cross_track = 0.0

    @property
    def done(self) -> bool:
        return self.index >= len(self.waypoints)

    def _project(self, xy: np.ndarray) -> tuple[float, float]:
        lo = max(0, self.index - 1)
        hi = min(len(self._seg_len), self.index + 2)
        a = self._vertices[lo:hi]
        b = self._vertices[lo + 1 : hi + 1]
        ab = b - a
        den = np.maximum((ab**2).sum(1), 1e-12)
        t = np.clip(((xy - a) * ab).sum(1) / den, 0.0, 1.0)
        d = np.hypot(*(a + ab * t[:, None] - xy).T)
        j = int(np.argmin(d))
        return float(self._vertex_arc[lo + j] + t[j] * self._seg_len[lo + j]), float(d[j])

    def update(self, xy) -> int:
        """Move to position ``xy``; returns how many waypoints were reached by this move."""
        xy = np.asarray(xy, dtype=float)[:2]
        self.arc, self.cross_track = self._project(xy)
        reached = 0
        while not self.done:
            w = self.waypoints[self.index]
            near = math.hypot(w[0] - xy[0], w[1] - xy[1]) <= self.reach_radius
            passed = (
                self.arc >= self._vertex_arc[self.index + 1] - 1e-9
                and self.cross_track <= 2 * self.reach_radius
            )
            if not (near or passed):
                break
            self.index += 1
            reached += 1
            self.arc, self.cross_track = self._project(xy)
        return reached

    def skip(self) -> None:
        """Give up on the next waypoint (a tracker's timeout) and aim for the one after."""
        if not self.done:
            self.index += 1

    def upcoming(self, k: int) -> np.ndarray:
        """The next ``k`` waypoints ``(k, 2)``, padded with the last one."""
        idx = np.minimum(np.arange(self.index, self.index + k), len(self.waypoints) - 1)
        return self.waypoints[idx]


PATH_GOAL_SCALE = 100.0  # m: goal offsets and distance are divided by this (then clipped)
PATH_WAYPOINT_SCALE = 25.0  # m: waypoint offsets are divided by this (then clipped)
PATH_SPEED_SCALE = 12.0  # m/s: the car's top speed
PATH_YAW_RATE_SCALE = 2.0  # rad/s


def path_feature_size(k: int) -> int:
    """Length of :func:`path_features`' vector for ``k`` look-ahead waypoints."""
    return 9 + 2 * k


def path_features(pose, progress: PathProgress, k: int = 5) -> np.ndarray:
    """The UGV's vector observation, float32 in [-1, 1], length ``9 + 2k``.

    ``pose`` is the world pose ``(x, y, z, yaw, vx, vy, vz, yaw_rate)`` (an env
    observation's ``"pose"`` in the world frame). Body frame: x forward, y left.

    0-1: path end (the goal) in the body frame / 100 m; 2: its distance / 100 m;
    3-4: forward and leftward speed / 12 m/s; 5: yaw rate / 2 rad/s;
    6-7: sin and cos of the heading error to the next waypoint; 8: its distance / 25 m;
    9...: the next ``k`` waypoints in the body frame / 25 m (padded with the last).
    """
    x, y, _, yaw, vx, vy, _, wz = (float(v) for v in np.asarray(pose, dtype=float)[:8])
    c, s = math.cos(yaw), math.sin(yaw)

    def body(pts: np.ndarray) -> np.ndarray:
        d = np.atleast_2d(pts) - (x, y)
        return np.column_stack([d[:, 0] * c + d[:, 1] * s, -d[:, 0] * s + d[:, 1] * c])

    goal = body(progress.waypoints[-1])[0]
    ahead = body(progress.upcoming(k))
    nxt = ahead[0]
    err = math.atan2(nxt[1], nxt[0])
    out = np.concatenate(
        [
            goal / PATH_GOAL_SCALE,
            [math.hypot(*goal) / PATH_GOAL_SCALE],
            [(vx * c + vy * s) / PATH_SPEED_SCALE, (-vx * s + vy * c) / PATH_SPEED_SCALE],
            [wz / PATH_YAW_RATE_SCALE],
            [math.sin(err), math.cos(err), math.hypot(*nxt) / PATH_WAYPOINT_SCALE],
            (ahead / PATH_WAYPOINT_SCALE).ravel(),
        ]
    )
    return np.clip(out, -1.0, 1.0).astype(np.float32)


# -- shared plumbing ------------------------------------------------------------------------


def _image_size(size) -> tuple[int, int]:
    w, h = (size, size) if np.isscalar(size) else tuple(size)
    w, h = int(w), int(h)
    if w < 36 or h < 36:
        raise ValueError(f"image_size must be at least 36x36 (CNN policies), got {w}x{h}")
    return w, h


def _resize(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    if image.shape[1] == size[0] and image.shape[0] == size[1]:
        return np.array(image, dtype=np.uint8, copy=True)
    import cv2

    return cv2.resize(image, size, interpolation=cv2.INTER_AREA)


def _stackable(info: dict[str, Any]) -> dict[str, Any]:
    """The env's info made safe for Gymnasium's vector envs, which stack each key across
    sub-envs with the first one's type: ``arrival_time`` is -1.0 (not None) until arrival
    (not NaN either, which would never compare equal in determinism checks)."""
    if info.get("arrival_time", 0.0) is None:
        info = {**info, "arrival_time": -1.0}
    return info


class Teammate:
    """Adapts a teammate to ``(observation, info) -> action``: a plain callable, or an
    object with ``act(observation, info)`` (and optional ``reset(info)``)."""

    def __init__(self, fn: Any):
        self.fn = fn
        act = getattr(fn, "act", None)
        self._act = act if callable(act) else fn
        if not callable(self._act):
            raise TypeError(f"teammate must be callable or have an act() method, got {fn!r}")

    def reset(self, info) -> None:
        reset = getattr(self.fn, "reset", None)
        if callable(reset):
            reset(info)

    def __call__(self, observation, info):
        return self._act(observation, info)


def _scenario_list(suite: str | Sequence[str], episodes) -> list[Scenario]:
    from agc_env.scenario import SuiteError, load_suite

    suites = [suite] if isinstance(suite, str) else list(suite)
    pool = [s for name in suites for s in load_suite(name)]
    if episodes is None:
        return pool
    idx = [int(episodes)] if np.isscalar(episodes) else [int(i) for i in episodes]
    for i in idx:
        if not 0 <= i < len(pool):
            raise SuiteError(f"episode {i} out of range: the suite(s) have {len(pool)}")
    if not idx:
        raise SuiteError("episodes is empty")
    return [pool[i] for i in idx]


class _AirGroundView(gymnasium.Env, EzPickle):
    """One agent of :class:`AirGroundEnv` learned, the other a teammate (see subclasses)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}
    AGENT = ""
    OTHER = ""

    def __init__(
        self,
        *,
        suite: str | Sequence[str],
        episodes,
        frame_skip: int,
        time_limit: float | None,
        teammate,
        render_mode: str | None,
        config: EnvConfig | dict | None,
        config_overrides: dict[str, Any] | None,
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        if int(frame_skip) < 1:
            raise ValueError(f"frame_skip must be >= 1, got {frame_skip}")
        self.frame_skip = int(frame_skip)
        self.render_mode = render_mode
        self.scenarios = _scenario_list(suite, episodes)
        base = config if isinstance(config, EnvConfig) else EnvConfig.from_dict(config or {})
        overrides = dict(config_overrides or {})
        dt = apply_changes(base, overrides).dt
        # The view's episode is the learned agent's: the env must not end it early when the
        # teammate arrives first, and it ends at the view's own time limit. The user's
        # overrides come last, so they can switch a camera back on.
        changes: dict[str, Any] = {
            "termination": "both",
            **self._camera_changes(1.0 / (dt * self.frame_skip), teammate is not None),
        }
        if time_limit is not None:
            changes["time_budget"] = float(time_limit)
        self.config = apply_changes(apply_changes(base, changes), overrides)
        self.decision_dt = self.config.dt * self.frame_skip
        self.metadata = {**self.metadata, "render_fps": 1.0 / self.decision_dt}
        self.teammate = Teammate(teammate) if teammate is not None else None
        self._env: AirGroundEnv = self._make_env(self.scenarios[0])
        self._obs: dict[str, Any] = {}
        self._infos: dict[str, Any] = {}

    def _make_env(self, scenario: Scenario) -> AirGroundEnv:
        from agc_env.env import AirGroundEnv

        return AirGroundEnv(scenario=scenario, config=self.config, render_mode=self.render_mode)

    @property
    def sim(self):
        """The underlying :class:`agc_env.simulation.Simulation` (ground truth)."""
        return self._env.sim

    def _camera_changes(self, decision_hz: float, has_teammate: bool) -> dict[str, Any]:
        """Camera config changes (dotted keys) this view needs; rendering costs, so a
        camera nobody looks at is switched off."""
        raise NotImplementedError

    def _idle_action(self) -> np.ndarray:
        """The teammate's action when there is none (or it returns None)."""
        raise NotImplementedError

    def _reset_world(self, seed: int | None, options: dict | None) -> dict[str, Any]:
        """Reset Gymnasium's rng, pick a scenario and reset the env; the agent's reset info."""
        super().reset(seed=seed)
        options = options or {}
        if "scenario" in options:
            from agc_env.scenario import Scenario

            sc = options["scenario"]
            scenario = Scenario.from_dict(sc) if isinstance(sc, dict) else sc
        elif "episode" in options:
            scenario = self.scenarios[int(options["episode"])]
        else:
            scenario = self.scenarios[int(self.np_random.integers(len(self.scenarios)))]
        sim_seed = int(self.np_random.integers(2**31 - 1))
        opts = {"scenario": scenario} if scenario is not self._env.scenario else None
        self._obs, self._infos = self._env.reset(seed=sim_seed, options=opts)
        if self.teammate is not None:
            self.teammate.reset(self._infos[self.OTHER])
        return self._infos[self.AGENT]

    def _advance(self, command: np.ndarray) -> Any:
        """Hold the agent's env action for ``frame_skip`` physics steps; returns what the
        teammate returned this decision (or None)."""
        published = None
        if self.teammate is not None:
            published = self.teammate(self._obs[self.OTHER], self._infos[self.OTHER])
            mate = published.get("action") if isinstance(published, dict) else published
            mate = self._idle_action() if mate is None else np.asarray(mate, dtype=float)
        else:
            mate = self._idle_action()
        for _ in range(self.frame_skip):
            obs, _, terms, truncs, infos = self._env.step({self.AGENT: command, self.OTHER: mate})
            self._obs, self._infos = obs, infos
            if terms[self.AGENT] or truncs[self.AGENT] or self._stop_early():
                break
        return published

    def _stop_early(self) -> bool:
        return self.sim.success(self.AGENT)

    def _out_of_time(self) -> bool:
        return self.sim.time >= self.sim.time_budget - 1e-9

    def render(self) -> np.ndarray | None:
        return self._env.render()

    def close(self) -> None:
        self._env.close()


# -- UGVNav-v0 ------------------------------------------------------------------------------


@dataclass(frozen=True)
class UGVNavRewards:
    """Reward weights of :class:`UGVNavEnv` (see its docstring)."""

    progress: float = 0.2  # per metre of progress along the path (negative when backing)
    waypoint: float = 0.1  # per waypoint reached
    collision: float = -2.0  # per new collision event
    arrival: float = 10.0  # once, on arrival at the goal
    time: float = -0.1  # per simulated second


UGV_OBS_KEYS = ("image", "map", "vector")


class UGVNavEnv(_AirGroundView):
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

    The scenario's UGV start (on a driving lane, along or against it), at rest.

    ## Episode End

    Terminated when the car comes within the success radius (5 m) of the goal (or, with
    ``terminate_on_collision``, at its first collision); truncated at ``time_limit``
    simulated seconds (None: the scenario's 180 s budget).

    ## Infos

    The UGV's env info (``time``, ``distance``, ``success``, ``collisions``, ...) plus
    ``is_success``, ``waypoint_index``, ``waypoints_total``, ``path_progress`` (m),
    ``cross_track`` (m); at reset also ``waypoints`` (the plan: a list of world
    ``[x, y]``) and the episode facts. ``arrival_time`` is -1 until arrival (None in the
    ParallelEnv), so infos stack in vector envs.

    ## Arguments

    ``suite`` (name or list of names, see :func:`agc_env.load_suite`), ``episodes``
    (None: the whole suite, one drawn per reset with the seeded rng; an int: fixed; a
    list: drawn from it; ``reset(options={"episode": i})`` picks one), ``obs_mode``,
    ``obs_keys``, ``action_mode``, ``image_size`` (int or (W, H), >= 36),
    ``lookahead`` (K), ``frame_skip``, ``time_limit``, ``waypoints`` (``"road"``,
    ``"straight"``, or a callable ``(scenario, town) -> (N, 2)``), ``waypoint_spacing``,
    ``reach_radius``, ``waypoint_noise`` (std in m of seeded lateral noise on the plan),
    ``discrete_throttle``, ``rewards``, ``terminate_on_collision``, ``teammate``,
    ``render_mode`` (``"rgb_array"``), ``config`` and ``config_overrides`` (any
    :class:`EnvConfig` field, dotted keys for cameras; applied last).

    ## Version History

    - v0: initial release.
    """

    AGENT = "ugv"
    OTHER = "uav"

    def __init__(
        self,
        suite: str | Sequence[str] = "town10hd",
        episodes: int | Sequence[int] | None = None,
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
        if action_mode not in ("continuous", "discrete"):
            raise ValueError(f"action_mode must be 'continuous' or 'discrete', got {action_mode!r}")
        if not (isinstance(waypoints, str) and waypoints in ("road", "straight")) and not callable(
            waypoints
        ):
            raise ValueError(f"waypoints must be 'road', 'straight' or callable: {waypoints!r}")
        if int(lookahead) < 1 or waypoint_spacing <= 0 or reach_radius <= 0 or waypoint_noise < 0:
            raise ValueError("lookahead >= 1, waypoint_spacing > 0, reach_radius > 0 required")
        self.obs_mode, self.obs_keys, self.action_mode = obs_mode, keys, action_mode
        self.image_size = _image_size(image_size)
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
        self._collisions = 0
        self._rewarded_arrival = False
        super().__init__(
            suite=suite,
            episodes=episodes,
            frame_skip=frame_skip,
            time_limit=time_limit,
            teammate=teammate,
            render_mode=render_mode,
            config=config,
            config_overrides=config_overrides,
        )
        w, h = self.image_size
        image = spaces.Box(0, 255, (h, w, 3), np.uint8)
        parts = {
            "image": image,
            "map": image,
            "vector": spaces.Box(-1.0, 1.0, (path_feature_size(self.lookahead),), np.float32),
        }
        self.observation_space = (
            spaces.Dict({k: parts[k] for k in keys}) if obs_mode == "dict" else parts[obs_mode]
        )
        self.action_space = (
            spaces.Box(-1.0, 1.0, (3,), np.float32)
            if action_mode == "continuous"
            else spaces.Discrete(len(UGV_PRIMITIVES))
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

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        info = self._reset_world(seed, options)
        plan_rng = np.random.default_rng(int(self.np_random.integers(2**31 - 1)))
        self.progress = PathProgress(
            self._plan(plan_rng), self.sim.scenario.ugv_start[:2], self.reach_radius
        )
        self.progress.update(self.sim.position("ugv"))
        self._map = None
        self._collisions = 0
        self._rewarded_arrival = False
        # A list, not an array: plans differ in length and vector envs stack arrays.
        info = {**info, **self._path_info(), "waypoints": self.progress.waypoints.tolist()}
        return self._observe(), _stackable(info)

    def step(self, action):
        if self.progress is None:
            raise RuntimeError("call reset() before step()")
        if self.action_mode == "discrete":
            command = ugv_primitive(int(action), self.discrete_throttle)
        else:
            a = np.clip(np.asarray(action, dtype=float).reshape(3), -1.0, 1.0)
            command = np.array([a[0], a[1], max(0.0, a[2])])
        arc0 = self.progress.arc
        t0 = self.sim.time
        published = self._advance(command)
        if isinstance(published, dict) and published.get("map") is not None:
            self._map = np.asarray(published["map"], dtype=np.uint8)
        reached = self.progress.update(self.sim.position("ugv"))
        rw = self.rewards
        collisions, _ = self.sim.collisions("ugv")
        new_collisions = collisions - self._collisions
        self._collisions = collisions
        arrived = self.sim.success("ugv")
        reward = (
            rw.progress * (self.progress.arc - arc0)
            + rw.waypoint * reached
            + rw.collision * new_collisions
            + rw.time * (self.sim.time - t0)
        )
        if arrived and not self._rewarded_arrival:
            self._rewarded_arrival = True
            reward += rw.arrival
        terminated = bool(arrived or (self.terminate_on_collision and collisions > 0))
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

    def _observe(self):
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


# -- UAVSearch-v0 ---------------------------------------------------------------------------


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


class UAVSearchEnv(_AirGroundView):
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

    The scenario's UAV start, hovering.

    ## Episode End

    Terminated on arrival; truncated at ``time_limit`` simulated seconds (None: the
    scenario's 180 s).

    ## Infos

    The UAV's env info plus ``is_success`` (``arrival_time`` -1 until arrival); at reset
    also ``instruction`` and the episode facts.

    ## Arguments

    ``suite``, ``episodes``, ``obs_mode``, ``action_mode``, ``image_size`` (>= 36),
    ``observe_goal`` (default False: a real search), ``frame_skip`` (default 10: 0.5 s
    decisions), ``time_limit``, ``rewards``, ``teammate``, ``render_mode``, ``config``,
    ``config_overrides`` (as :class:`UGVNavEnv`).

    ## Version History

    - v0: initial release.
    """

    AGENT = "uav"
    OTHER = "ugv"

    def __init__(
        self,
        suite: str | Sequence[str] = "town10hd",
        episodes: int | Sequence[int] | None = None,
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
        if action_mode not in ("continuous", "discrete"):
            raise ValueError(f"action_mode must be 'continuous' or 'discrete', got {action_mode!r}")
        self.obs_mode, self.action_mode = obs_mode, action_mode
        self.image_size = _image_size(image_size)
        self.observe_goal = bool(observe_goal)
        self.rewards = (
            rewards
            if isinstance(rewards, UAVSearchRewards)
            else UAVSearchRewards(**(rewards or {}))
        )
        self._distance = 0.0
        self._collisions = 0
        self._rewarded_arrival = False
        super().__init__(
            suite=suite,
            episodes=episodes,
            frame_skip=frame_skip,
            time_limit=time_limit,
            teammate=teammate,
            render_mode=render_mode,
            config=config,
            config_overrides=config_overrides,
        )
        w, h = self.image_size
        parts = {
            "image": spaces.Box(0, 255, (h, w, 3), np.uint8),
            "vector": spaces.Box(-1.0, 1.0, (uav_vector_size(self.observe_goal),), np.float32),
        }
        self.observation_space = spaces.Dict(parts) if obs_mode == "dict" else parts[obs_mode]
        self.action_space = (
            spaces.Box(-1.0, 1.0, (4,), np.float32)
            if action_mode == "continuous"
            else spaces.Discrete(len(UAV_MOVES))
        )
        self._started = False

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

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        info = self._reset_world(seed, options)
        self._started = True
        self._distance = self.sim.distance("uav")
        self._collisions = 0
        self._rewarded_arrival = False
        return self._observe(), _stackable({**info, "is_success": bool(self.sim.success("uav"))})

    def step(self, action):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        if self.action_mode == "discrete":
            command = uav_move(int(action))
        else:
            command = np.clip(np.asarray(action, dtype=float).reshape(4), -1.0, 1.0)
        t0 = self.sim.time
        self._advance(command)
        rw = self.rewards
        dist = self.sim.distance("uav")
        collisions, _ = self.sim.collisions("uav")
        reward = (
            rw.progress * (self._distance - dist)
            + rw.collision * (collisions - self._collisions)
            + rw.time * (self.sim.time - t0)
        )
        self._distance, self._collisions = dist, collisions
        arrived = self.sim.success("uav")
        if arrived and not self._rewarded_arrival:
            self._rewarded_arrival = True
            reward += rw.arrival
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

    def _observe(self):
        parts = {}
        if self.obs_mode != "vector":
            parts["image"] = _resize(self._obs["uav"]["image"], self.image_size)
        if self.obs_mode != "image":
            parts["vector"] = self._vector()
        return parts if self.obs_mode == "dict" else parts[self.obs_mode]
