"""The simulation of one episode: town, scenario, physics, both vehicles and cameras.

This is the game; :class:`agc_env.env.AirGroundEnv` only wraps it in PettingZoo's API
(as cooperative_pong keeps its game in a class of its own). Everything here is in the
world frame and in SI units: commands are velocities in m/s and the car's pedals.
"""

from __future__ import annotations

import dataclasses
import math
import weakref
from dataclasses import dataclass, field

import numpy as np

from agc_env.config import EnvConfig
from agc_env.physics import Car, CarParams, Drone, DroneParams, ObstacleHeights, PhysicsWorld
from agc_env.scenario import CAR_COLORS, Scenario
from agc_env.seeding import stream
from agc_env.sensors import DownwardCamera, ForwardCamera, TownRaster
from agc_env.sensors.appearance import Conditions, draw
from agc_env.sensors.paint import repaint
from agc_env.town import Town, Vehicle, load_town
from agc_env.traffic import (
    Traffic,
    TrafficObstacles,
    episode_traffic,
    traffic_counts,
    without_parked,
)
from agc_env.traffic.traffic import ugv_box

UGV_COLOR = (0, 168, 170)
"""The UGV is painted teal, a colour no truck or parked car uses."""


@dataclass
class CameraClock:
    """When a camera with rate ``rate_hz`` captures, in whole physics steps."""

    rate_hz: float
    dt: float
    next_index: int = 0

    def due(self, step: int) -> bool:
        if self.rate_hz <= 0:
            return False
        if step >= self._step_of(self.next_index):
            # Skip captures that fell inside one step (rates above 1/dt).
            while self._step_of(self.next_index) <= step:
                self.next_index += 1
            return True
        return False

    def _step_of(self, k: int) -> int:
        return math.ceil(k / (self.rate_hz * self.dt) - 1e-9)


@dataclass
class AgentRecord:
    """Running per-agent facts of an episode."""

    arrival_time: float | None = None
    trajectory: list[tuple[float, float, float]] = field(default_factory=list)


class Simulation:
    """One episode's world. ``reset`` rebuilds it; ``step`` advances it by ``dt``.

    Attributes (read-only for users; ground truth, never handed to policies):
        town, scenario, config, world (:class:`PhysicsWorld`), car (:class:`Car`),
        drone (:class:`Drone`), raster, time, step_count, frames (latest camera frames
        and their capture times, by agent), traffic (:class:`~agc_env.traffic.Traffic`
        or None when ``config.traffic`` puts no cars and no pedestrians in the town).
        ``config.traffic`` is the traffic the episode runs with: the suite's density
        (``scenario.traffic``) unless the given config sets its own; ``traffic_source``
        says which (``"config"``, ``"suite"``, ``"default"``), ``traffic_counts`` the
        cars and pedestrians it makes.

    With moving cars and ``traffic.parked_turnover > 0`` the town's parked cars belong
    to the traffic: the static world (raster, scene, physics, drone heights) is then
    :attr:`scene_town`, the town without them, and they are drawn and collided with as
    the traffic's.
    """

    AGENTS = ("uav", "ugv")
    appearance: Conditions
    traffic: Traffic | None
    static_vehicles: list[Vehicle]

    def __init__(
        self, scenario: Scenario, config: EnvConfig | None = None, town: Town | None = None
    ):
        self.config = config or EnvConfig()
        self.scenario = scenario
        if self.config.uav_altitude is not None:
            self.scenario = scenario.with_uav_altitude(self.config.uav_altitude)
        self.town = town if town is not None else load_town(scenario.town)
        self.time_budget = float(self.config.time_budget or self.scenario.time_budget)
        self.success_radius = float(self.config.success_radius or self.scenario.success_radius)
        self.down_cam = DownwardCamera(self.config.uav_camera)
        self.fwd_cam = ForwardCamera(self.config.ugv_camera)
        self._base_effects = {"uav": self.down_cam.effects, "ugv": self.fwd_cam.effects}
        self._raster: TownRaster | None = None
        # the suite's traffic density unless the config sets one (config records it)
        tc, self.traffic_source = episode_traffic(self.config.traffic, self.scenario.traffic)
        self.config = dataclasses.replace(self.config, traffic=tc)
        self.traffic_counts = traffic_counts(tc, self.town)
        self.manage_parked = bool(
            self.traffic_counts[0] > 0 and tc.parked_turnover > 0 and self.town.parked
        )
        self.scene_town = without_parked(self.town) if self.manage_parked else self.town
        self.heights = ObstacleHeights.of(self.scene_town, self.scenario.vehicles)
        self.car_params = CarParams()
        # The world itself (physics, traffic, first frames) is built by the first reset:
        # reset(seed) when the caller resets first (an env does), else reset(0) at the
        # first read of an attribute only a reset makes (see __getattr__).

    _MADE_BY_RESET = frozenset(
        [
            "rng",
            "appearance",
            "static_vehicles",
            "world",
            "car",
            "traffic",
            "drone",
            "time",
            "step_count",
            "records",
            "clocks",
            "frames",
            "frame_times",
            "frames_wanted",
            "_frame_seed",
            "_positions",
            "_distances",
        ]
    )

    def __getattr__(self, name: str):
        # only called for a missing attribute: the world of a simulation never reset
        if name in Simulation._MADE_BY_RESET and "config" in self.__dict__:
            self.reset(0)
            return getattr(self, name)
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    @property
    def raster(self) -> TownRaster:
        if self._raster is None:
            self._raster = TownRaster.for_town(self.scene_town, self.config.raster_resolution)
        return self._raster

    @property
    def goal(self) -> np.ndarray:
        return np.asarray(self.scenario.goal, dtype=float)

    def reset(self, seed: int | None) -> None:
        cfg = self.config
        self.rng = np.random.default_rng(seed)
        self.appearance = draw(cfg.appearance, stream(seed, "appearance"))
        self._frame_seed = int(stream(seed, "frames").integers(2**62))
        self.appearance.apply(self.down_cam, self._base_effects["uav"])
        self.appearance.apply(self.fwd_cam, self._base_effects["ugv"])
        vehicles = list(self.scenario.vehicles)
        if self.appearance.paint:  # the scenario's trucks and cars: shades of their word
            rng = np.random.default_rng([self.appearance.seed, 1])
            vehicles = repaint(vehicles, CAR_COLORS, rng)
        self.static_vehicles = [*self.scene_town.parked, *vehicles]
        self.world = PhysicsWorld(self.scene_town, dt=cfg.dt, extra_vehicles=self.scenario.vehicles)
        x, y, yaw = self.scenario.ugv_start
        self.car: Car = self.world.add_car(x, y, yaw, self.car_params)
        self.traffic = None
        obstacles = self.heights
        if sum(self.traffic_counts) > 0:
            self.traffic = Traffic(
                self.town,
                cfg.traffic,
                seed,
                cfg.dt,
                self.world,
                self.static_vehicles,
                ugv_box(self.car),
                self.time_budget,
                manage_parked=self.manage_parked,
            )
            # the clock by weak reference: a closure over self would make the simulation
            # (and its cameras' frame buffers) garbage only for the cycle collector
            sim = weakref.ref(self)
            obstacles = TrafficObstacles(self.heights, self.traffic, lambda: sim().time)
        ux, uy, uz, uyaw = self.scenario.uav_start
        self.drone = Drone(
            ux,
            uy,
            uz,
            uyaw,
            DroneParams(
                max_speed=cfg.uav_max_speed,
                max_vz=cfg.uav_max_vz,
                max_accel=cfg.uav_max_accel,
                max_yaw_rate=cfg.uav_max_yaw_rate,
            ),
            obstacles=obstacles,
        )
        self.time = 0.0
        self.step_count = 0
        self.records = {a: AgentRecord() for a in self.AGENTS}
        self.clocks = {
            "uav": CameraClock(cfg.uav_camera.rate_hz if cfg.uav_camera.enabled else 0, cfg.dt),
            "ugv": CameraClock(cfg.ugv_camera.rate_hz if cfg.ugv_camera.enabled else 0, cfg.dt),
        }
        self.frames = {
            "uav": np.zeros((cfg.uav_camera.height, cfg.uav_camera.width, 3), np.uint8),
            "ugv": np.zeros((cfg.ugv_camera.height, cfg.ugv_camera.width, 3), np.uint8),
        }
        self.frame_times = {"uav": -1.0, "ugv": -1.0}
        self.frames_wanted = {"uav": True, "ugv": True}
        self._after_step()

    def step(self, uav_velocity, ugv_control) -> None:
        """Advance ``dt``: UAV velocity command (vx, vy, vz, yaw_rate) in m/s and rad/s,
        world frame; UGV pedals (throttle in [-1, 1], steer in [-1, 1], brake in [0, 1])."""
        vx, vy, vz, wz = uav_velocity
        self.drone.command(float(vx), float(vy), float(vz), float(wz))
        throttle, steer, brake = ugv_control
        self.car.control(float(throttle), float(steer), float(brake))
        if self.traffic is not None:
            self.traffic.step(self.step_count, self.car, self.drone.position[2])
        self.world.step()
        self.drone.step(self.config.dt)
        self.step_count += 1
        self.time = self.step_count * self.config.dt
        self._after_step()

    def _after_step(self) -> None:
        # Poses and distances are computed once per step in plain floats: every query
        # below reads these, and numpy on 3-vectors would cost more than the physics.
        dx, dy, dz = self.drone.position
        cx, cy, cyaw = self.car.pose
        gx, gy, gz = self.scenario.goal
        self._positions = {"uav": (dx, dy, dz), "ugv": (cx, cy, 0.0)}
        self._distances = {
            "uav": math.sqrt((dx - gx) ** 2 + (dy - gy) ** 2 + (dz - gz) ** 2),
            "ugv": math.hypot(cx - gx, cy - gy),
        }
        for agent in self.AGENTS:
            rec = self.records[agent]
            rec.trajectory.append(self._positions[agent])
            if rec.arrival_time is None and self._distances[agent] <= self.success_radius:
                rec.arrival_time = self.time
            if self.clocks[agent].due(self.step_count) and self._renders_capture(agent):
                self.frames[agent] = self.render_camera(agent)
                self.frame_times[agent] = self.time

    def _renders_capture(self, agent: str) -> bool:
        """Whether a due capture is rendered: always, unless it is not wanted (see
        :meth:`AirGroundEnv.set_frames_wanted`) and skipping it changes nothing else (a
        camera with the first release's noise draws from the simulation's random stream
        at every frame; the appearance's effects draw from a generator per frame)."""
        if self.frames_wanted[agent]:
            return True
        cam = self.config.uav_camera if agent == "uav" else self.config.ugv_camera
        return cam.noise_std > 0 and not self.appearance.random_effects

    # -- ground truth ---------------------------------------------------------------------

    def position(self, agent: str) -> np.ndarray:
        """World position ``(x, y, z)``; the UGV's z is 0."""
        return np.array(self._positions[agent])

    def pose(self, agent: str) -> np.ndarray:
        """World pose ``(x, y, z, yaw, vx, vy, vz, yaw_rate)``."""
        if agent == "uav":
            vx, vy, vz = self.drone.velocity
            yaw, rate = self.drone.yaw, self.drone.yaw_rate
        else:
            (vx, vy), vz = self.car.velocity, 0.0
            yaw, rate = self.car.pose[2], self.car.yaw_rate
        return np.array([*self._positions[agent], yaw, vx, vy, vz, rate])

    def distance(self, agent: str) -> float:
        """Distance to the goal: the UAV's in 3D, the UGV's in the plane (as released)."""
        return self._distances[agent]

    def arrived(self, agent: str) -> bool:
        return self.distance(agent) <= self.success_radius

    def success(self, agent: str) -> bool:
        return self.records[agent].arrival_time is not None

    def collisions(self, agent: str) -> tuple[int, dict[str, int]]:
        body = self.drone if agent == "uav" else self.car
        return int(body.collisions), dict(body.collisions_by_kind)

    def path_length(self, agent: str) -> float:
        return float(self.drone.odometer if agent == "uav" else self.car.odometer)

    def speed(self, agent: str) -> float:
        if agent == "uav":
            return math.hypot(*self.drone.velocity)
        return abs(float(self.car.speed))

    # -- rendering ------------------------------------------------------------------------

    def ugv_vehicle(self) -> Vehicle:
        x, y, yaw = self.car.pose
        p = self.car_params
        return Vehicle(
            x=x,
            y=y,
            yaw=yaw,
            length=p.length,
            width=p.width,
            height=1.45,
            color=UGV_COLOR,
            color_name="teal",
            kind="car",
            id="ugv",
        )

    def traffic_info(self) -> dict:
        """The traffic this episode runs with: ``density``, ``cars``, ``pedestrians`` (the
        moving cars and pedestrians it makes) and ``source`` (``"config"``, ``"suite"``
        or ``"default"``; see :func:`agc_env.traffic.episode_traffic`)."""
        cars, pedestrians = self.traffic_counts
        return {"density": self.config.traffic.density, "cars": int(cars),
                "pedestrians": int(pedestrians), "source": self.traffic_source}  # fmt: skip

    def traffic_vehicles(self, keep=None) -> list[Vehicle]:
        """The traffic's cars and pedestrians now, as drawables (pedestrians have kind
        ``"pedestrian"``); ``keep(x, y, person)`` (arrays -> bool array) selects which."""
        if self.traffic is None:
            return []
        return self.traffic.vehicles(self.time, keep)

    def dynamic_vehicles(self) -> list[Vehicle]:
        """Everything the cameras draw besides the static scene: the scenario's
        vehicles (and the parked cars), the UGV and the traffic."""
        return [*self.static_vehicles, self.ugv_vehicle(), *self.traffic_vehicles()]

    def render_camera(self, agent: str) -> np.ndarray:
        """A fresh frame of ``agent``'s camera at the current state."""
        cam = self.down_cam if agent == "uav" else self.fwd_cam
        rng = None
        if self.appearance.random_effects:
            # a generator per frame: a frame is a function of the state (render() shows
            # what the agent saw, and drawing it takes nothing from the next frame)
            rng = np.random.default_rng(
                [self._frame_seed, self.AGENTS.index(agent), self.step_count]
            )
        elif (self.config.uav_camera if agent == "uav" else self.config.ugv_camera).noise_std > 0:
            rng = self.rng  # the first release's noise stream
        if cam.effects:
            cam.time = self.time
            cam.velocity = tuple(float(a) for a in self.pose(agent)[4:8])
        if agent == "uav":
            x, y, z = self.drone.position
            pose = (x, y, z, self.drone.yaw)
            seen = self.traffic_vehicles(_near_footprint(cam.footprint(pose), 4.0))
            return cam.render(
                self.raster,
                self.scene_town,
                [*self.static_vehicles, self.ugv_vehicle(), *seen],
                pose,
                rng=rng,
            )
        seen = self.traffic_vehicles(_ahead(self.car.pose, cam.fov))
        return cam.render(
            self.raster, self.scene_town, [*self.static_vehicles, *seen], self.car.pose, rng=rng
        )

    def drone_footprint(self) -> np.ndarray:
        """The downward camera's ground footprint (4, 2), world frame."""
        x, y, z = self.drone.position
        cfg = self.config.uav_camera
        half_w = z * math.tan(math.radians(cfg.fov_deg) / 2)
        half_h = half_w * cfg.height / cfg.width
        c, s = math.cos(self.drone.yaw), math.sin(self.drone.yaw)
        fwd, right = np.array([c, s]), np.array([s, -c])
        corners = [(half_h, -half_w), (half_h, half_w), (-half_h, half_w), (-half_h, -half_w)]
        return np.array([[x, y] + a * fwd + b * right for a, b in corners])


def _near_footprint(footprint: np.ndarray, margin: float):
    """A ``keep(x, y, person)`` for points within about ``margin`` m of a convex
    footprint (its sides moved out by ``margin``): a turned view's bounding box would
    hand the camera up to twice the objects it shows."""
    a = np.asarray(footprint, float)
    edge = np.roll(a, -1, axis=0) - a
    normal = np.column_stack([edge[:, 1], -edge[:, 0]])
    normal /= np.maximum(np.hypot(*normal.T), 1e-12)[:, None]
    if np.dot(a.mean(axis=0) - a[0], normal[0]) > 0:  # make the normals point outward
        normal = -normal
    limit = (a * normal).sum(axis=1) + margin

    def keep(x, y, person):
        return (np.outer(x, normal[:, 0]) + np.outer(y, normal[:, 1]) <= limit).all(axis=1)

    return keep


def _ahead(pose, fov: float, cars: float = 120.0, people: float = 60.0):
    """A ``keep(x, y, person)`` for what a hood camera at ``pose`` shows: within the
    field of view (widened for the objects' size) or 6 m, cars up to ``cars`` m away,
    pedestrians (a few pixels tall beyond) up to ``people`` m."""
    cx, cy, yaw = (float(a) for a in pose[:3])
    c, s = math.cos(yaw), math.sin(yaw)
    cos_half = math.cos(min(fov / 2 + math.radians(20), math.pi))

    def keep(x, y, person):
        dx, dy = x - cx, y - cy
        d = np.hypot(dx, dy)
        reach = np.where(person, people, cars)
        return (d < 6.0) | ((d < reach) & (dx * c + dy * s >= d * cos_half))

    return keep
