"""The UAV's policies: 3D-SPF (see, point, fly, with a height command) and planar SPF.

Each decision (every ``decision_interval`` sim seconds at the earliest):

1. wait until stable (speed < 0.3 m/s, at most 5 s) and for a frame captured since then;
2. (AGC-VLN) annotate that frame and publish it as the shared map;
3. ask the VLM where the target is (``locate``: pixel + height command; SPF:
   ``locate_planar``: pixel only); the reply arrives after the simulated latency while
   the drone hovers;
4. cast the pixel to the ground with the pose at capture, fly there with
   ``v = min(v_max, k_p d)`` (moves under 0.3 m are skipped), wait until stable;
5. (3D-SPF) step the altitude by 10 m: descend only while more than 5 m above the target
   and never below ``target_z + min_clearance``; ascend only below 80 m; wait until stable;
6. hover until the next decision.

A failed or unparseable reply means: hover, try again at the next decision. Once the UAV
has arrived (``info["success"]``) it stops asking and only keeps publishing maps, as the
released code does.

Search (beyond the paper; :attr:`UAVConfig.search`, default ``"none"``, the published
behaviour): 3D-SPF asks to climb while the target is not visible and, at the ceiling,
hovers. With ``"spiral"`` (a square spiral out from where the search starts) or
``"lawnmower"`` (parallel lines through it, outward in turn), a "not visible" reply at
the ceiling sends the drone to the next point of the sweep instead, about an image's
width apart (:attr:`UAVConfig.search_spacing`), until a reply finds the target; the loop
then goes on as published. The sweep never reads the goal coordinate; every decision
still publishes its map, so the shared map covers more ground.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from agc_agents.geometry import PROJECTIONS, FrameAdapter, pixel_to_ground, proportional_velocity
from agc_agents.latency import DelayedVLM, LatencyConfig, error_kind
from agc_agents.policy import Info, Observation
from agc_agents.shared_map import MapPublisher
from agc_agents.vlm import prompts
from agc_agents.vlm.types import VLMClient
from agc_env.config import ConfigError, EnvConfig

_ENV = EnvConfig()
SEARCHES = ("none", "spiral", "lawnmower")


@dataclass(frozen=True)
class UAVConfig:
    """3D-SPF / SPF constants; defaults are the released code's.

    Attributes:
        decision_interval: seconds between decision starts (at least).
        k_p, v_max: proportional flight gain (1/s) and speed cap (m/s).
        min_move: casts closer than this (m) are not flown to; also the arrival tolerance.
        stable_speed, stable_timeout: "stable" is speed below this (m/s); give up waiting
            after this many seconds.
        frame_timeout: give up waiting for a fresh frame after this many seconds.
        altitude_step: metres per height command.
        descend_margin: descend only while more than this above the target (m).
        min_clearance: never descend below ``target_z + min_clearance`` (m). The released
            code has no such floor (it flies into the ground below 10 m); 4 m keeps the
            drone above a 3.4 m truck roof and still within eps = 5 m (3D) of a goal at
            z = 0.6 when within 3 m horizontally.
        ceiling: ascend only below this altitude (m).
        climb_speed: vertical speed of an altitude step (m/s; 10 m in 2 s as released).
        brake_accel: the step's speed profile brakes at this deceleration (m/s^2, below
            the drone's acceleration limit) so it stops on the new altitude.
        projection: ``"original"`` (one half-width on both axes) or ``"pinhole"``.
        target_z: the target's height when the episode gives no goal coordinate.
        max_speed, max_vz: the env's action scale (its ``uav_max_speed``, ``uav_max_vz``),
            used when the reset info carries no ``action_scale``.
        search: what to do when the target is not visible at the ceiling: ``"none"``
            (hover, as published), ``"spiral"`` or ``"lawnmower"`` (see the module doc).
        search_spacing: metres between sweep points and lines (None: 0.8 of the ground
            the image's shorter side spans from where the sweep starts).
        search_radius: the sweep stays within this many metres of where it started.
        search_after: "not visible" replies at the ceiling before the sweep starts.
    """

    decision_interval: float = 3.0
    k_p: float = 1.0
    v_max: float = 5.0
    min_move: float = 0.3
    stable_speed: float = 0.3
    stable_timeout: float = 5.0
    frame_timeout: float = 3.0
    altitude_step: float = 10.0
    descend_margin: float = 5.0
    min_clearance: float = 4.0
    ceiling: float = 80.0
    climb_speed: float = 5.0
    brake_accel: float = 0.75 * _ENV.uav_max_accel
    projection: str = "original"
    target_z: float = 0.6
    max_speed: float = _ENV.uav_max_speed
    max_vz: float = _ENV.uav_max_vz
    search: str = "none"
    search_spacing: float | None = None
    search_radius: float = 350.0
    search_after: int = 1

    def __post_init__(self):
        if self.projection not in PROJECTIONS:
            raise ConfigError(f"projection must be one of {PROJECTIONS}, got {self.projection!r}")
        if self.search not in SEARCHES:
            raise ConfigError(f"search must be one of {SEARCHES}, got {self.search!r}")
        if self.search_spacing is not None and not self.search_spacing > 0:
            raise ConfigError(f"search_spacing must be > 0 or None, got {self.search_spacing}")
        if not self.search_radius > 0 or self.search_after < 1:
            raise ConfigError("search_radius must be > 0 and search_after >= 1")
        for name in (
            "decision_interval",
            "k_p",
            "v_max",
            "stable_speed",
            "climb_speed",
            "brake_accel",
        ):
            if getattr(self, name) <= 0:
                raise ConfigError(f"{name} must be > 0, got {getattr(self, name)}")


@dataclass
class _Frame:
    image: np.ndarray
    time: float
    pose: np.ndarray  # world (x, y, z, yaw) at capture


@dataclass
class _Localisation:
    time: float
    image_time: float
    pixel: tuple[float, float]
    world_xy: tuple[float, float]
    altitude: float
    height_cmd: int | None

    def record(self) -> dict[str, Any]:
        return {
            "time": self.time,
            "image_time": self.image_time,
            "pixel": list(self.pixel),
            "world_xy": list(self.world_xy),
            "altitude": self.altitude,
            "height_cmd": self.height_cmd,
        }


class ThreeDSPF:
    """3D-SPF as a per-agent :class:`~agc_agents.policy.Policy` for the ``"uav"``.

    Args:
        vlm: the client that answers ``locate`` prompts.
        config: constants (:class:`UAVConfig`).
        latency: simulated VLM latency.
        instruction_in_prompt: send the episode's instruction (the original does not).
        publisher: if given, every decision's frame is annotated and posted (AGC-VLN).
    """

    task = "locate"
    uses_height = True

    def __init__(
        self,
        vlm: VLMClient,
        config: UAVConfig | None = None,
        latency: LatencyConfig | None = None,
        instruction_in_prompt: bool = False,
        publisher: MapPublisher | None = None,
    ):
        self.config = config or UAVConfig()
        self.vlm = DelayedVLM(vlm, latency or LatencyConfig(), agent="uav")
        self.instruction_in_prompt = instruction_in_prompt
        self.publisher = publisher
        self.reset({})

    # -- Policy API ----------------------------------------------------------------------

    def reset(self, info: Info) -> None:
        self._info = dict(info)
        cam = info.get("camera", {})
        self._fov = float(cam.get("fov_deg", _ENV.uav_camera.fov_deg))
        scale = info.get("action_scale") or (self.config.max_speed, None, self.config.max_vz)
        self._scale = (float(scale[0]), float(scale[2]))  # horizontal, vertical (m/s per unit)
        self._adapter: FrameAdapter | None = None
        self._frame: _Frame | None = None
        self._phase = "settle"
        self._phase_start = 0.0
        self._decision_start = 0.0
        self._stable_since = 0.0
        self._target_xy: np.ndarray | None = None
        self._target_alt = 0.0
        self._height_cmd: int | None = None
        self._fly_budget = 0.0
        self._climb_budget = 0.0
        self._goal_world: np.ndarray | None = None
        self._sweep: Sweep | None = None
        self._misses = 0
        self.vlm.reset(info.get("seed"))
        self.decisions = 0
        self.localisations: list[_Localisation] = []
        self.failures: list[dict[str, Any]] = []
        self.phase_log: list[tuple[float, str]] = []

    def wants_frame(self) -> bool:
        """Whether the frame of the coming step may be read: only a frame captured while
        settling or waiting for one (from the moment the drone is stable) is decided on."""
        return self._phase in ("settle", "capture")

    def act(self, observation: Observation, info: Info) -> np.ndarray:
        t = float(info.get("time", 0.0))
        if self._adapter is None:
            self._adapter = FrameAdapter.calibrate(self._info, observation["pose"])
        pose = self._adapter.pose_to_world("uav", observation["pose"])
        if "goal" in observation:
            self._goal_world = self._adapter.point_to_world(observation["goal"])
        image_time = float(np.asarray(observation["image_time"]).reshape(-1)[0])
        if image_time >= 0 and (self._frame is None or image_time != self._frame.time):
            self._frame = _Frame(observation["image"], image_time, pose[:4].copy())
        cmd = self._control(t, pose, observation, bool(info.get("success", False)))
        v = self._adapter.uav_velocity_from_world(cmd)
        sh, sv = self._scale
        return np.clip(np.array([v[0] / sh, v[1] / sh, v[2] / sv, 0.0]), -1, 1).astype(np.float32)

    # -- the decision loop ---------------------------------------------------------------

    def _enter(self, phase: str, t: float) -> None:
        self._phase = phase
        self._phase_start = t
        self.phase_log.append((t, phase))

    def _stable(self, pose: np.ndarray, t: float) -> bool:
        c = self.config
        return (
            float(np.linalg.norm(pose[4:7])) < c.stable_speed
            or t - self._phase_start >= c.stable_timeout
        )

    @property
    def target_z(self) -> float:
        return float(self._goal_world[2]) if self._goal_world is not None else self.config.target_z

    @property
    def perceived_goal(self) -> tuple[float, float] | None:
        """The world point of the latest successful localisation."""
        return self.localisations[-1].world_xy if self.localisations else None

    def _control(self, t: float, pose: np.ndarray, obs: Observation, done: bool) -> np.ndarray:
        """The world-frame velocity command ``(vx, vy, vz, yaw_rate)`` for this step."""
        c = self.config
        zero = np.zeros(4)
        phase = self._phase
        if phase == "settle":
            if self._stable(pose, t):
                self._stable_since = t
                self._enter("capture", t)
            return zero
        if phase == "capture":
            f = self._frame
            if f is not None and f.time >= self._stable_since - 1e-6:
                self._decide(t, f, obs, done)
            elif t - self._phase_start >= c.frame_timeout:
                self.failures.append({"time": t, "error": "no_frame"})
                self._enter("hover", t)
            return zero
        if phase == "query":
            got = self.vlm.poll(t)
            if got is not None:
                self._use_reply(t, pose, *got)
            return zero
        if phase == "fly":
            v, d = proportional_velocity(pose[:2], self._target_xy, c.k_p, c.v_max)
            if d < c.min_move or t - self._phase_start >= self._fly_budget:
                self._enter("settle_after_fly", t)
                return zero
            return np.array([v[0], v[1], 0.0, 0.0])
        if phase == "settle_after_fly":
            if self._stable(pose, t):
                if self.uses_height and self._height_cmd:
                    self._target_alt = self._altitude_target(float(pose[2]), self._height_cmd)
                    self._enter("climb", t)
                else:
                    self._enter("hover", t)
            return zero
        if phase == "climb":
            err = self._target_alt - float(pose[2])
            if abs(err) < 0.05 or t - self._phase_start >= self._climb_budget:
                self._enter("settle_after_climb", t)
                return zero
            vz = min(c.climb_speed, 2.0 * abs(err), np.sqrt(2.0 * c.brake_accel * abs(err)))
            return np.array([0.0, 0.0, float(np.copysign(vz, err)), 0.0])
        if phase == "settle_after_climb":
            if self._stable(pose, t):
                self._enter("hover", t)
            return zero
        # hover: wait for the next decision
        if t >= self._decision_start + c.decision_interval - 1e-9:
            self._decision_start = t
            self._enter("settle", t)
        return zero

    def _decide(self, t: float, frame: _Frame, obs: Observation, done: bool) -> None:
        """A fresh stable frame: publish the map, then ask the VLM (unless arrived)."""
        if self.publisher is not None:
            car = None
            if "teammate" in obs:
                car = self._adapter.pose_to_world("ugv", obs["teammate"])[:2]
            goal = None if self._goal_world is None else self._goal_world[:2]
            self.publisher.publish(
                frame.image, frame.pose, self._fov, frame.time, t, car, goal, self.perceived_goal
            )
        if done:
            self._enter("hover", t)
            return
        self.decisions += 1
        size = (int(frame.image.shape[1]), int(frame.image.shape[0]))
        instruction = self._info.get("instruction") if self.instruction_in_prompt else None
        target = self._info.get("scenario", {}).get("target")
        build = prompts.locate if self.uses_height else prompts.locate_planar
        prompt = build(instruction, size, target=target)
        self.vlm.submit(t, self.task, prompt, [frame.image], context=frame)
        self._enter("query", t)

    def _use_reply(self, t: float, pose: np.ndarray, reply, frame: _Frame) -> None:
        if not reply.ok:
            self.failures.append({"time": t, "error": error_kind(reply)})
            self._enter("hover", t)
            return
        u, v = (float(a) for a in reply.parsed["point"][:2])
        size = (int(frame.image.shape[1]), int(frame.image.shape[0]))
        world = pixel_to_ground([[u, v]], frame.pose, size, self._fov, self.config.projection)[0]
        self._height_cmd = int(reply.parsed.get("height", 0)) if self.uses_height else None
        self.localisations.append(
            _Localisation(
                t,
                frame.time,
                (u, v),
                (float(world[0]), float(world[1])),
                float(frame.pose[2]),
                self._height_cmd,
            )
        )
        self._target_xy = world
        sweep_to = self._search_step(t, pose, frame)
        if sweep_to is not None:
            self._target_xy = world = sweep_to
            self._height_cmd = 0
        d = float(np.linalg.norm(world - pose[:2]))
        if d < self.config.min_move:
            self._enter("settle_after_fly", t)
        else:
            self._fly_budget = d / self.config.v_max * 2.0 + 5.0
            self._enter("fly", t)

    def _search_step(self, t: float, pose: np.ndarray, frame: _Frame) -> np.ndarray | None:
        """The next sweep point if the target is not visible at the ceiling (else None)."""
        c = self.config
        if c.search == "none" or not self.uses_height:
            return None
        if self._height_cmd is None or self._height_cmd <= 0:  # found: 3D-SPF takes over
            self._misses = 0
            return None
        z = float(pose[2])
        if z < c.ceiling:
            return None  # the published climb goes on (it stops at or above the ceiling)
        self._misses += 1
        if self._misses < c.search_after:
            return None
        if self._sweep is None:
            spacing = c.search_spacing or 0.8 * _short_side(frame, self._fov, z)
            self._sweep = Sweep(c.search, pose[:2], spacing, c.search_radius, t)
        return self._sweep.next()

    def _altitude_target(self, z: float, height_cmd: int) -> float:
        c = self.config
        if height_cmd < 0 and z - self.target_z > c.descend_margin:
            target = max(z - c.altitude_step, self.target_z + c.min_clearance)
        elif height_cmd > 0 and z < c.ceiling:
            target = z + c.altitude_step
        else:
            target = z
        self._climb_budget = abs(target - z) / c.climb_speed * 2.0 + 3.0
        return target

    # -- logging -------------------------------------------------------------------------

    def episode_log(self) -> dict[str, Any]:
        return {
            "policy": type(self).__name__,
            "decisions": self.decisions,
            "vlm": self.vlm.log(),
            "localisations": [loc.record() for loc in self.localisations],
            "failures": list(self.failures),
            "search": None if self._sweep is None else self._sweep.record(),
        }


def _short_side(frame: _Frame, fov_deg: float, altitude: float) -> float:
    """Metres of ground the image's shorter side spans from ``altitude`` (pinhole)."""
    h, w = frame.image.shape[:2]
    return 2.0 * altitude * float(np.tan(np.radians(fov_deg) / 2)) * min(h, w) / max(h, w)


class Sweep:
    """The points of a search sweep around ``centre`` (world x, y), ``spacing`` m apart,
    within ``radius`` m of it: a square spiral out from the centre (``"spiral"``), or
    (``"lawnmower"``) the line along x through the centre eastward, whole lines north and
    south of it in turn (boustrophedon), and the centre line's western half last."""

    def __init__(self, kind: str, centre, spacing: float, radius: float, time: float):
        self.kind = kind
        self.centre = np.asarray(centre, dtype=float)[:2].copy()
        self.spacing = float(spacing)
        self.radius = float(radius)
        self.started = float(time)
        self.flown = 0
        self._points = self._spiral() if kind == "spiral" else self._lawnmower()

    def next(self) -> np.ndarray | None:
        """The next point, or None once the sweep is done (the drone then hovers)."""
        p = next(self._points, None)
        if p is not None:
            self.flown += 1
        return p

    def _spiral(self):
        s, r = self.spacing, self.radius
        p = self.centre.copy()
        directions = ((1, 0), (0, 1), (-1, 0), (0, -1))
        leg, k = 1, 0
        while leg * s <= 2 * r + s:
            for _ in range(2):
                d = np.array(directions[k % 4], float)
                for _ in range(leg):
                    p = p + d * s
                    if np.all(np.abs(p - self.centre) <= r + 1e-6):
                        yield p.copy()
                k += 1
            leg += 1

    def _lawnmower(self):
        s, r = self.spacing, self.radius
        n = int(r // s)
        xs = np.arange(-n, n + 1) * s
        for x in xs[n + 1 :]:
            yield self.centre + np.array([x, 0.0])
        rows = [k * sign for k in range(1, n + 1) for sign in (1, -1)]
        for i, row in enumerate(rows):
            for x in xs[::-1] if i % 2 == 0 else xs:
                yield self.centre + np.array([x, row * s])
        for x in xs[:n][::-1]:
            yield self.centre + np.array([x, 0.0])

    def record(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "centre": self.centre.tolist(),
            "spacing": self.spacing,
            "started": self.started,
            "points_flown": self.flown,
        }


class SPF(ThreeDSPF):
    """Planar SPF: the same loop at a fixed altitude, ``locate_planar``, no height command."""

    task = "locate_planar"
    uses_height = False
