"""The UGV's policies: the map road planner with its path tracker, and the first-person baseline.

- :class:`PathTracker`: the released code's closed-loop follower. At 10 Hz: heading error
  to the current waypoint, one of six primitives by its angle, throttle
  ``clip(d / 10, 0.3, 1)``; a waypoint is reached within 2 m (0.2 s brake) or skipped
  after 15 s; stall detection (speed < 0.15 m/s and < 0.02 m moved per tick accumulate,
  otherwise decay twice as fast) past 2 s triggers brake 0.3 s, reverse at 0.8 steering
  away for 2 s, brake 0.3 s.
- :class:`MapRoadPlanner`: waits for a shared map newer than the last one it used
  (creeps forward 2 s when none comes within 10 s), asks ``plan_path``, checks the path
  (at least 2 points, the first inside the image, first within 200 px of CAR and last
  within 200 px of GOAL; else retries after 1 s), inverts the waypoints with the UAV pose
  saved at annotation time and tracks them; a path attempt that moved the car under 1 m
  is followed by 2 s of reverse.
- :class:`FirstPersonDriver`: the UGV-only baseline; the VLM sees the hood camera and the
  goal's distance and bearing and picks a primitive each decision.

Angles follow the released code, which measures the heading error clockwise (CARLA):
``e > 0`` means the waypoint is to the right, and steer ``+`` turns right.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agc_agents.geometry import FrameAdapter, heading_error, in_image, pixel_to_ground
from agc_agents.latency import DelayedVLM, LatencyConfig, error_kind
from agc_agents.policy import Info, Observation
from agc_agents.shared_map import REFERENCE_WIDTH, MapBoard, SharedMap
from agc_agents.vlm import prompts
from agc_agents.vlm.types import VLMClient
from agc_env.config import ConfigError

Control = tuple[float, float, float]  # throttle (sign = direction), steer (+ right), brake
BRAKE: Control = (0.0, 0.0, 1.0)


@dataclass(frozen=True)
class TrackerConfig:
    """Path-tracker constants; defaults are the released code's."""

    tick: float = 0.1
    reach_radius: float = 2.0
    waypoint_timeout: float = 15.0
    throttle_distance: float = 10.0
    throttle_min: float = 0.3
    throttle_max: float = 1.0
    forward_angle_deg: float = 30.0
    turn_angle_deg: float = 120.0
    reverse_angle_deg: float = 150.0
    steer: float = 0.6
    stall_speed: float = 0.15
    stall_move: float = 0.02
    stall_time: float = 2.0
    stall_decay: float = 2.0
    escape_brake_s: float = 0.3
    escape_reverse_s: float = 2.0
    escape_throttle: float = 0.8
    waypoint_brake_s: float = 0.2
    end_brake_s: float = 0.3

    def __post_init__(self):
        if not 0 < self.tick <= 1.0:
            raise ConfigError(f"tick must be in (0, 1] s, got {self.tick}")
        if not self.forward_angle_deg <= self.turn_angle_deg <= self.reverse_angle_deg:
            raise ConfigError("need forward_angle_deg <= turn_angle_deg <= reverse_angle_deg")


def primitive(
    error_deg: float,
    steer: float = 0.6,
    forward_deg: float = 30.0,
    turn_deg: float = 120.0,
    reverse_deg: float = 150.0,
) -> tuple[str, float, bool]:
    """The released code's six primitives from a clockwise heading error (degrees).

    Returns ``(name, steer, reverse)``; "reverse-right" swings the nose to the right.
    """
    e = float(error_deg)
    if abs(e) < forward_deg:
        return "forward", 0.0, False
    if abs(e) > reverse_deg:
        return "reverse", 0.0, True
    if e > 0:
        return ("reverse-right", -steer, True) if e > turn_deg else ("forward-right", steer, False)
    return ("reverse-left", steer, True) if e < -turn_deg else ("forward-left", -steer, False)


class Maneuvers:
    """A queue of timed controls (``(control, seconds)``), played back in sim time."""

    def __init__(self):
        self._queue: list[tuple[Control, float]] = []
        self._current: tuple[Control, float] | None = None  # control, end time

    def clear(self) -> None:
        self._queue = []
        self._current = None

    def push(self, *steps: tuple[Control, float]) -> None:
        self._queue.extend(steps)

    def control(self, t: float) -> Control | None:
        """The control to apply at ``t``, or None once the queue has played out."""
        if self._current is not None and t + 1e-9 < self._current[1]:
            return self._current[0]
        self._current = None
        while self._queue:
            ctl, dur = self._queue.pop(0)
            if dur > 0:
                self._current = (ctl, t + dur)
                return ctl
        return None


class PathTracker:
    """Follows world waypoints with the six primitives; see the module docstring.

    ``start(waypoints, t)``, then ``update(t, pose)`` every step until ``active`` is
    False. ``events`` logs reached waypoints, timeouts and stuck recoveries.
    """

    def __init__(self, config: TrackerConfig | None = None):
        self.config = config or TrackerConfig()
        self.events: list[dict[str, Any]] = []
        self._waypoints = np.zeros((0, 2))
        self._moves = Maneuvers()
        self._active = False

    @property
    def active(self) -> bool:
        return self._active

    def start(self, waypoints, t: float) -> None:
        self._waypoints = np.asarray(waypoints, dtype=float).reshape(-1, 2)
        self._index = 0
        self._active = len(self._waypoints) > 0
        self._moves.clear()
        self._last: Control = BRAKE
        self._next_tick = t
        self._begin_waypoint(t)

    def stop(self) -> None:
        self._active = False
        self._moves.clear()

    def _begin_waypoint(self, t: float) -> None:
        self._wp_start = t
        self._stall = 0.0
        self._last_pos: np.ndarray | None = None

    def update(self, t: float, pose) -> Control:
        """The control for this step; ``pose`` is the car's world 8-vector."""
        if not self._active:
            return BRAKE
        ctl = self._moves.control(t)
        if ctl is not None:
            return ctl
        if self._index >= len(self._waypoints):
            self._active = False
            return BRAKE
        if t + 1e-9 < self._next_tick:
            return self._last
        c = self.config
        self._next_tick = t + c.tick
        self._last = self._tick(t, np.asarray(pose, dtype=float))
        return self._last

    def _tick(self, t: float, pose: np.ndarray) -> Control:
        c = self.config
        wp = self._waypoints[self._index]
        d = float(np.hypot(wp[0] - pose[0], wp[1] - pose[1]))
        last_waypoint = self._index == len(self._waypoints) - 1
        if d < c.reach_radius or t - self._wp_start > c.waypoint_timeout:
            kind = "reached" if d < c.reach_radius else "timeout"
            self.events.append({"time": t, "event": kind, "waypoint": self._index, "distance": d})
            self._index += 1
            self._begin_waypoint(t)
            self._moves.push((BRAKE, c.end_brake_s if last_waypoint else c.waypoint_brake_s))
            return self._moves.control(t) or BRAKE
        if self._last_pos is not None:
            moved = float(np.hypot(*(pose[:2] - self._last_pos)))
            speed = float(np.hypot(pose[4], pose[5]))
            if speed < c.stall_speed and moved < c.stall_move:
                self._stall += c.tick
            else:
                self._stall = max(0.0, self._stall - c.tick * c.stall_decay)
        self._last_pos = pose[:2].copy()
        err = -math.degrees(heading_error(pose, wp))  # clockwise, as the released code
        if self._stall > c.stall_time:
            rev_steer = -c.steer if err > 0 else c.steer
            self.events.append({"time": t, "event": "stuck", "waypoint": self._index})
            self._moves.push(
                (BRAKE, c.escape_brake_s),
                ((-c.escape_throttle, rev_steer, 0.0), c.escape_reverse_s),
                (BRAKE, c.escape_brake_s),
            )
            self._stall = 0.0
            self._last_pos = None
            return self._moves.control(t) or BRAKE
        _, steer, reverse = primitive(
            err, c.steer, c.forward_angle_deg, c.turn_angle_deg, c.reverse_angle_deg
        )
        throttle = min(c.throttle_max, max(c.throttle_min, d / c.throttle_distance))
        return (-throttle if reverse else throttle, steer, 0.0)


@dataclass(frozen=True)
class UGVConfig:
    """Map road planner constants; defaults are the released code's.

    Attributes:
        decision_interval: seconds between decision starts (at least).
        map_wait: seconds to wait for a new map before creeping forward.
        creep_throttle, creep_time: the creep (throttle, seconds).
        retry_delay: seconds before retrying after a failed or rejected plan.
        n_waypoints: waypoints asked for.
        endpoint_tolerance_px: first/last waypoint must be this close to CAR/GOAL (pixels
            at 1280 px width, scaled with the image width).
        min_progress: a path attempt that moved the car less than this (m) ...
        unstall_throttle, unstall_time: ... is followed by this reverse.
        plan_with_car_off_image: ask for a plan even when the CAR marker is a border
            stand-in (the original does; we skip such maps by default).
        tracker: which tracker follows the paths: ``"rule"`` (the released one,
            :class:`PathTracker`) or ``"ppo:PATH"`` (a learned one, see
            :mod:`agc_agents.learned`; needs the ``rl`` extra).
        tracking: the rule-based tracker's constants.
    """

    decision_interval: float = 3.0
    map_wait: float = 10.0
    creep_throttle: float = 0.3
    creep_time: float = 2.0
    retry_delay: float = 1.0
    n_waypoints: int = 10
    endpoint_tolerance_px: float = 200.0
    min_progress: float = 1.0
    unstall_throttle: float = 0.5
    unstall_time: float = 2.0
    plan_with_car_off_image: bool = False
    tracker: str = "rule"
    tracking: TrackerConfig = field(default_factory=TrackerConfig)

    def __post_init__(self):
        if self.tracker != "rule" and not self.tracker.startswith("ppo:"):
            raise ConfigError(f"tracker: must be 'rule' or 'ppo:PATH', got {self.tracker!r}")

    def make_tracker(self):
        """A new tracker as :attr:`tracker` names it."""
        if self.tracker == "rule":
            return PathTracker(self.tracking)
        from agc_agents.learned import load_tracker

        return load_tracker(self.tracker)


def check_path(waypoints, shared: SharedMap, tolerance_px: float) -> str | None:
    """Why a planned pixel path is rejected (None: accepted).

    At least 2 points, the first inside the image, first within ``tolerance_px`` of CAR
    and last within ``tolerance_px`` of GOAL (scaled by width / 1280).
    """
    pts = np.asarray(waypoints, dtype=float).reshape(-1, 2)
    if len(pts) < 2:
        return "too_few_points"
    size = shared.image_size
    if not in_image(pts[:1], size)[0]:
        return "first_outside_image"
    tol = tolerance_px * size[0] / REFERENCE_WIDTH
    if shared.car_px is None or float(np.hypot(*(pts[0] - shared.car_px))) > tol:
        return "first_far_from_car"
    if float(np.hypot(*(pts[-1] - shared.goal_px))) > tol:
        return "last_far_from_goal"
    return None


class _UGVBase:
    """Clock, frame calibration and the done flag shared by the UGV policies."""

    def _begin(self, observation: Observation, info: Info) -> tuple[float, np.ndarray]:
        t = float(info.get("time", 0.0))
        if self._adapter is None:
            self._adapter = FrameAdapter.calibrate(self._info, observation["teammate"])
        if "goal" in observation:
            self._goal_world = self._adapter.point_to_world(observation["goal"])
        return t, self._adapter.pose_to_world("ugv", observation["pose"])


class MapRoadPlanner(_UGVBase):
    """The AGC-VLN UGV: plans on the newest shared map and tracks the path.

    Args:
        vlm: the client that answers ``plan_path``.
        board: where the UAV posts its maps.
        config: constants (:class:`UGVConfig`).
        latency: simulated VLM latency.
        coords_in_prompt: state CAR/GOAL pixels in the prompt (the original, at every level).
        instruction_in_prompt: send the instruction (the original does not).
    """

    def __init__(
        self,
        vlm: VLMClient,
        board: MapBoard,
        config: UGVConfig | None = None,
        latency: LatencyConfig | None = None,
        coords_in_prompt: bool = True,
        instruction_in_prompt: bool = False,
    ):
        self.config = config or UGVConfig()
        self.vlm = DelayedVLM(vlm, latency or LatencyConfig(), agent="ugv")
        self.board = board
        self.coords_in_prompt = coords_in_prompt
        self.instruction_in_prompt = instruction_in_prompt
        self.reset({})

    def reset(self, info: Info) -> None:
        self._info = dict(info)
        self._adapter: FrameAdapter | None = None
        self._goal_world: np.ndarray | None = None
        self._phase = "decide"
        self._next_decision = 0.0
        self._decision_start = 0.0
        self._wait_start = 0.0
        self._last_map_time = -math.inf
        self._attempt_start = np.zeros(2)
        self._moves = Maneuvers()
        self.tracker = self.config.make_tracker()
        self.vlm.reset(info.get("seed"))
        self.decisions = 0
        self.paths: list[dict[str, Any]] = []
        self.events: list[dict[str, Any]] = []

    def act(self, observation: Observation, info: Info) -> np.ndarray:
        t, pose = self._begin(observation, info)
        if info.get("success", False):
            if self._phase != "done":
                self.tracker.stop()
                self._moves.clear()
                self._phase = "done"
            return np.array(BRAKE, np.float32)
        return np.array(self._control(t, pose), np.float32)

    def _control(self, t: float, pose: np.ndarray) -> Control:
        c = self.config
        ctl = self._moves.control(t)
        if ctl is not None:
            return ctl
        if self._phase == "decide":
            if t + 1e-9 < self._next_decision:
                return BRAKE
            self._decision_start = self._wait_start = t
            self.decisions += 1
            self._phase = "wait_map"
        if self._phase == "wait_map":
            shared = self.board.newer_than(self._last_map_time)
            if shared is not None:
                self._last_map_time = shared.time
                self._plan(t, shared)
            elif t - self._wait_start >= c.map_wait:
                self.events.append({"time": t, "event": "creep"})
                self._moves.push(((c.creep_throttle, 0.0, 0.0), c.creep_time))
                self._next_decision = t
                self._phase = "decide"
                return self._moves.control(t) or BRAKE
            return BRAKE
        if self._phase == "planning":
            got = self.vlm.poll(t)
            if got is not None:
                self._use_plan(t, pose, *got)
            if self._phase != "tracking":
                return BRAKE
        if self._phase == "tracking":
            if self.tracker.active:
                return self.tracker.update(t, pose)
            moved = float(np.hypot(*(pose[:2] - self._attempt_start)))
            self._phase = "decide"
            self._next_decision = max(self._decision_start + c.decision_interval, t)
            if moved < c.min_progress:
                self.events.append({"time": t, "event": "no_progress_reverse", "moved": moved})
                self._moves.push(((-c.unstall_throttle, 0.0, 0.0), c.unstall_time))
                return self._moves.control(t) or BRAKE
            return BRAKE
        return BRAKE

    def _reject(self, t: float, shared: SharedMap | None, reason: str, pixels=None) -> None:
        self.paths.append(
            {
                "time": t,
                "map_time": None if shared is None else shared.time,
                "pixels": [] if pixels is None else np.asarray(pixels, float).tolist(),
                "world_points": [],
                "accepted": False,
                "reject_reason": reason,
            }
        )
        self._next_decision = t + self.config.retry_delay
        self._phase = "decide"

    def _plan(self, t: float, shared: SharedMap) -> None:
        if not shared.car_in_image and not self.config.plan_with_car_off_image:
            self._reject(t, shared, "car_off_image")
            return
        coords = self.coords_in_prompt
        instruction = self._info.get("instruction") if self.instruction_in_prompt else None
        prompt = prompts.plan_path(
            shared.image_size,
            shared.level,
            car_px=shared.car_px if coords else None,
            goal_px=shared.goal_px if coords else None,
            instruction=instruction,
            n_waypoints=self.config.n_waypoints,
        )
        self.vlm.submit(t, "plan_path", prompt, [shared.image], context=shared)
        self._phase = "planning"

    def _use_plan(self, t: float, pose: np.ndarray, reply, shared: SharedMap) -> None:
        if not reply.ok:
            self._reject(t, shared, f"vlm_{error_kind(reply)}")
            return
        pixels = np.asarray(reply.parsed["waypoints"], dtype=float).reshape(-1, 2)
        reason = check_path(pixels, shared, self.config.endpoint_tolerance_px)
        if reason is not None:
            self._reject(t, shared, reason, pixels)
            return
        world = pixel_to_ground(
            pixels, shared.uav_pose, shared.image_size, shared.fov_deg, shared.projection
        )
        self.paths.append(
            {
                "time": t,
                "map_time": shared.time,
                "pixels": pixels.tolist(),
                "world_points": world.tolist(),
                "accepted": True,
                "reject_reason": None,
            }
        )
        self.tracker.start(world, t)
        self._attempt_start = pose[:2].copy()
        self._phase = "tracking"

    def episode_log(self) -> dict[str, Any]:
        return {
            "policy": type(self).__name__,
            "decisions": self.decisions,
            "vlm": self.vlm.log(),
            "paths": list(self.paths),
            "tracker_events": list(self.tracker.events),
            "events": list(self.events),
        }


@dataclass(frozen=True)
class FPVConfig:
    """First-person driver constants (ours: the released code has no UGV-only script).

    ``throttle`` and ``steer`` are the primitives' pedal and wheel; a chosen action is
    held for ``decision_interval`` seconds after its reply arrives.
    """

    decision_interval: float = 3.0
    throttle: float = 0.5
    steer: float = 0.6
    frame_timeout: float = 3.0


def drive_action(action: str, throttle: float, steer: float) -> Control:
    """A :data:`~agc_agents.vlm.types.DRIVE_ACTIONS` name as pedals (the tracker's naming:
    ``reverse_right`` backs up swinging the nose to the right)."""
    table = {
        "forward": (throttle, 0.0, 0.0),
        "forward_left": (throttle, -steer, 0.0),
        "forward_right": (throttle, steer, 0.0),
        "reverse": (-throttle, 0.0, 0.0),
        "reverse_left": (-throttle, steer, 0.0),
        "reverse_right": (-throttle, -steer, 0.0),
        "stop": BRAKE,
    }
    return table[action]


class FirstPersonDriver(_UGVBase):
    """UGV-only baseline: each decision, the VLM sees the hood camera plus the goal's
    distance and bearing (from the episode's goal coordinate; ``goal_in_prompt=False``
    leaves them out) and picks a primitive."""

    def __init__(
        self,
        vlm: VLMClient,
        config: FPVConfig | None = None,
        latency: LatencyConfig | None = None,
        instruction_in_prompt: bool = False,
        goal_in_prompt: bool = True,
    ):
        self.config = config or FPVConfig()
        self.vlm = DelayedVLM(vlm, latency or LatencyConfig(), agent="ugv")
        self.instruction_in_prompt = instruction_in_prompt
        self.goal_in_prompt = goal_in_prompt
        self.reset({})

    def reset(self, info: Info) -> None:
        self._info = dict(info)
        self._adapter: FrameAdapter | None = None
        self._goal_world: np.ndarray | None = None
        self._frame: tuple[np.ndarray, float, np.ndarray] | None = None
        self._phase = "decide"
        self._phase_start = 0.0
        self._next_decision = 0.0
        self._moves = Maneuvers()
        self.vlm.reset(info.get("seed"))
        self.decisions = 0
        self.actions: list[dict[str, Any]] = []
        self.failures: list[dict[str, Any]] = []

    def act(self, observation: Observation, info: Info) -> np.ndarray:
        t, pose = self._begin(observation, info)
        image_time = float(np.asarray(observation["image_time"]).reshape(-1)[0])
        if image_time >= 0 and (self._frame is None or image_time != self._frame[1]):
            self._frame = (observation["image"], image_time, pose.copy())
        if info.get("success", False):
            self._moves.clear()
            return np.array(BRAKE, np.float32)
        return np.array(self._control(t), np.float32)

    def _control(self, t: float) -> Control:
        c = self.config
        ctl = self._moves.control(t)
        if ctl is not None:
            return ctl
        if self._phase == "decide":
            if t + 1e-9 < self._next_decision:
                return BRAKE
            self._phase, self._phase_start = "capture", t
        if self._phase == "capture":
            f = self._frame
            if f is not None and f[1] >= self._phase_start - 1e-6:
                self._ask(t, f)
            elif t - self._phase_start >= c.frame_timeout:
                self.failures.append({"time": t, "error": "no_frame"})
                self._phase, self._next_decision = "decide", t + c.decision_interval
            return BRAKE
        if self._phase == "query":
            got = self.vlm.poll(t)
            if got is None:
                return BRAKE
            reply, _ = got
            self._phase = "decide"
            self._next_decision = t + c.decision_interval
            if not reply.ok:
                self.failures.append({"time": t, "error": error_kind(reply)})
                return BRAKE
            action = str(reply.parsed["action"])
            self.actions.append({"time": t, "action": action})
            self._moves.push((drive_action(action, c.throttle, c.steer), c.decision_interval))
            return self._moves.control(t) or BRAKE
        return BRAKE

    def _ask(self, t: float, frame) -> None:
        image, _, pose = frame
        dist = bearing = None
        if self.goal_in_prompt:
            if self._goal_world is None:
                self.failures.append({"time": t, "error": "no_goal"})
                self._phase, self._next_decision = "decide", t + self.config.decision_interval
                return
            g = self._goal_world
            dist = float(np.hypot(g[0] - pose[0], g[1] - pose[1]))
            bearing = math.degrees(heading_error(pose, g))
        instruction = self._info.get("instruction") if self.instruction_in_prompt else None
        size = (int(image.shape[1]), int(image.shape[0]))
        prompt = prompts.drive_fpv(instruction, size, dist, bearing)
        self.decisions += 1
        self.vlm.submit(t, "drive_fpv", prompt, [image])
        self._phase = "query"

    def episode_log(self) -> dict[str, Any]:
        return {
            "policy": type(self).__name__,
            "decisions": self.decisions,
            "vlm": self.vlm.log(),
            "actions": list(self.actions),
            "failures": list(self.failures),
        }
