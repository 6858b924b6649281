"""The traffic of one episode: cars and pedestrians, their pymunk bodies and drawables.

:class:`Traffic` is stepped by the simulation every physics step (after the UGV's
control, before the world step). Every ``1 / update_hz`` seconds it runs the cars'
model (:class:`~agc_env.traffic.cars.Fleet`) one interval ahead, every other time the
pedestrians' (:class:`~agc_env.traffic.pedestrians.Crowd`); in between, each agent moves
at constant velocity from its pose at its last decision to its pose at the next (its
drawn pose is the same interpolation), so the steps in between cost nearly nothing.

Bodies: each agent within :attr:`Traffic.near` metres of the UGV (checked every 0.25 s)
has a kinematic pymunk body (a box for a car, a 0.3 m disc for a pedestrian) driven
along that chord; farther agents have none, as nothing could touch them before the next
check. A body the UGV
touches stops at once, stays stopped while touching and for 1 s after, and its agent
resumes from where the body stands.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
import pymunk

from agc_env.config import TRAFFIC_DENSITIES, TrafficConfig
from agc_env.physics.world import PhysicsWorld
from agc_env.seeding import stream
from agc_env.town.model import Town, Vehicle, per_town
from agc_env.traffic.cars import PARKED, Box, Fleet
from agc_env.traffic.lanes import LaneNetwork, inside_polygon
from agc_env.traffic.pedestrians import BODY_RADIUS, Crowd
from agc_env.traffic.walkways import WalkNetwork

RELEASE = 1.0  # s after the last contact before a stopped agent moves again
LOW = 3.5  # m: below this the drone checks the traffic's boxes
_KEY_BASE = -(10**7)  # contact keys of the agents' bodies (clear of other obstacles)


DEFAULT_DENSITY = "moderate"  # of a suite that names none


def episode_traffic(config: TrafficConfig, suite=None) -> tuple[TrafficConfig, str]:
    """The traffic an episode runs with, and where it came from (``"config"``,
    ``"suite"`` or ``"default"``): ``config``'s when it sets ``density``; else each count
    the config sets, the rest from ``suite`` (a :class:`~agc_env.scenario.SuiteTraffic`
    or None) and its density, or from :data:`DEFAULT_DENSITY` without one. The result
    always names its density."""
    if config.density is not None:
        return config, "config"
    if suite is None:
        return dataclasses.replace(config, density=DEFAULT_DENSITY), "default"
    cars = config.cars if config.cars is not None else suite.cars
    peds = config.pedestrians if config.pedestrians is not None else suite.pedestrians
    source = "config" if config.cars is not None and config.pedestrians is not None else "suite"
    return dataclasses.replace(config, density=suite.density, cars=cars, pedestrians=peds), source


def traffic_counts(config: TrafficConfig, town: Town) -> tuple[int, int]:
    """Moving cars and pedestrians ``config`` puts in ``town``: the given counts, else
    the density (:data:`DEFAULT_DENSITY` if None) times the town's driving-lane length
    outside junctions (cars per km) and sidewalk area (pedestrians per 1000 m^2)."""
    cars_km, peds_k = TRAFFIC_DENSITIES[config.density or DEFAULT_DENSITY]
    cars = config.cars
    if cars is None:
        lane_m = sum(
            float(np.hypot(*np.diff(np.asarray(c.points, float), axis=0).T).sum())
            for c in town.centerlines
            if not c.junction
        )
        cars = int(round(cars_km * lane_m / 1000.0))
    peds = config.pedestrians
    if peds is None:
        peds = int(round(peds_k * town.surface_area("sidewalk") / 1000.0))
    return int(cars), int(peds)


@per_town
def without_parked(town: Town) -> Town:
    """``town`` without its parked cars (one shared copy per town): the static world
    when the traffic manages them."""
    return dataclasses.replace(town, parked=[], name=town.name)


@per_town
def crossing_lanes(town: Town) -> list[list[tuple[int, float, float]]]:
    """Per walkway edge, the lane stretches its crosswalk covers (cached per town)."""
    walk, net = WalkNetwork.for_town(town), LaneNetwork.for_town(town)
    by_crosswalk = {}
    out = []
    for c in walk.crossings:
        if c is None:
            out.append([])
            continue
        if c.crosswalk not in by_crosswalk:
            by_crosswalk[c.crosswalk] = net.crossings(town.crosswalks[c.crosswalk])
        out.append(by_crosswalk[c.crosswalk])
    return out


class Traffic:
    """Cars and pedestrians of one episode (see the module docstring).

    Args:
        town: the town (with its parked cars, also when ``manage_parked``).
        config: densities and behaviour.
        seed: the episode's seed (streams ``"traffic"`` and ``"pedestrians"``).
        dt: the physics step, s.
        world: the physics world the bodies live in.
        statics: the vehicles that never move (the scenario's trucks and cars; the
            town's parked cars unless ``manage_parked``).
        ugv: the UGV's start box (nothing spawns near it).
        horizon: the episode's length, s.
        manage_parked: the town's parked cars belong to the traffic (they may leave).
    """

    def __init__(
        self,
        town: Town,
        config: TrafficConfig,
        seed: int | None,
        dt: float,
        world: PhysicsWorld,
        statics: Sequence[Vehicle],
        ugv: Box,
        horizon: float,
        manage_parked: bool = False,
    ):
        n_cars, n_peds = traffic_counts(config, town)
        self.dt = float(dt)
        self.every = max(1, int(round(1.0 / (config.update_hz * dt))))
        self.T = self.every * self.dt
        self.ped_every = 2 * self.every  # pedestrians walk 1.4 m/s: half the rate will do
        self.T_people = self.ped_every * self.dt
        # bodies are handed out every quarter second within reach of the UGV: closing
        # speed (26 m/s) times that, plus the sizes of both
        self._check_every = max(1, int(round(0.25 / self.dt)))
        self.near = 26.0 * self._check_every * self.dt + 8.0
        self.world = world
        self.fleet: Fleet | None = None
        self.crowd: Crowd | None = None
        if n_cars > 0:
            self.fleet = Fleet(
                LaneNetwork.for_town(town),
                stream(seed, "traffic"),
                n_cars,
                speed=config.speed,
                statics=statics,
                avoid=ugv,
                parked=town.parked if manage_parked else (),
                turnover=config.parked_turnover,
                horizon=horizon,
            )
        if n_peds > 0:
            walk = WalkNetwork.for_town(town)
            lanes = crossing_lanes(town) if self.fleet is not None else []
            self.crowd = Crowd(
                walk,
                stream(seed, "pedestrians"),
                n_peds,
                crossing_lanes=lanes,
                avoid=ugv,
                closed=_closed_crossings(walk, statics),
            )
        self.n_cars = self.fleet.n if self.fleet is not None else 0
        self.n_peds = self.crowd.n if self.crowd is not None else 0
        n = self.n_cars + self.n_peds
        self.low = False
        self._t0 = np.zeros(n)  # per agent: when its current interval began, and its length
        self._span = np.where(np.arange(n) < self.n_cars, self.T, self.T_people)
        self._watch = np.ones(n, bool)
        x, y, yaw = self._model_poses()
        self._prev = (x.copy(), y.copy(), yaw.copy())
        self._next = (x, y, yaw)
        self._vel = (np.zeros(len(x)), np.zeros(len(x)), np.zeros(len(x)))
        self._bodies: list[pymunk.Body | None] = [None] * n
        self._present = np.zeros(n, bool)
        self._shapes: list[pymunk.Shape | None] = [None] * n
        self._touch = np.zeros(n, np.int64)
        self._release = np.full(n, -np.inf)
        self._stopped: set[int] = set()
        self._resync: set[int] = set()
        self._now = 0.0
        self._check_bodies(ugv.x, ugv.y, 0.0)

    # -- stepping ---------------------------------------------------------------------------

    def step(self, step_index: int, car, drone_z: float = math.inf) -> None:
        """Called before each physics step ``step_index`` (0-based) with the UGV
        (:class:`~agc_env.physics.Car`) and the drone's height; every :attr:`every` steps
        the cars decide one interval ahead, every :attr:`ped_every` the pedestrians."""
        self.low = drone_z < LOW
        cars = step_index % self.every == 0
        people = step_index % self.ped_every == 0
        if not (cars or people):
            if step_index % self._check_every == 0:
                x, y, _ = car.pose
                self._check_bodies(x, y, step_index * self.dt)
            return
        self._now = step_index * self.dt
        ugv = ugv_box(car)
        self._unfreeze()
        if cars and self.fleet is not None:
            stops = self.crowd.stops() if self.crowd is not None else []
            self._decide(self.fleet, slice(0, self.n_cars), self.T, ugv, stops)
        if people and self.crowd is not None:
            self._decide(self.crowd, slice(self.n_cars, None), self.T_people, ugv, self.fleet)
        self._check_bodies(ugv.x, ugv.y, self._now)

    def _decide(self, model, part: slice, T: float, ugv: Box, other) -> None:
        """One decision of ``model`` (its agents are ``part`` of the arrays): the next
        pose of each agent, ``T`` ahead, and the chord to it."""
        prev, nxt = self._prev, self._next
        for k in range(3):
            prev[k][part] = nxt[k][part]
        for a in self._stopped:  # a body stopped by a contact: start from where it is
            body = self._bodies[a]
            if body is not None and part.start <= a < (part.stop or len(self._bodies)):
                prev[0][a], prev[1][a] = body.position
                prev[2][a] = body.angle
        model.update(T, ugv, other)
        nxt[0][part], nxt[1][part], nxt[2][part] = model.x, model.y, model.yaw
        held = np.nonzero(self._touch[part] > 0)[0] + part.start  # held still while touching
        for k in range(3):
            nxt[k][held] = prev[k][held]
        self._t0[part] = self._now
        self._span[part] = T
        inv = 1.0 / T
        turn = (nxt[2][part] - prev[2][part] + math.pi) % (2 * math.pi) - math.pi
        for k, v in enumerate(((nxt[0][part] - prev[0][part]) * inv,
                               (nxt[1][part] - prev[1][part]) * inv, turn * inv)):  # fmt: skip
            self._vel[k][part] = v
        idx = np.nonzero(self._present[part])[0] + part.start
        self._set_velocities(idx)
        # who could come within reach of the UGV before this part decides again
        d = np.minimum(np.hypot(prev[0][part] - ugv.x, prev[1][part] - ugv.y),
                       np.hypot(nxt[0][part] - ugv.x, nxt[1][part] - ugv.y))  # fmt: skip
        self._watch[part] = d < self.near + 20.0 * T + 8.0  # the UGV and half a chord

    def _model_poses(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        parts = [m for m in (self.fleet, self.crowd) if m is not None and m.n]
        if not parts:
            return np.zeros(0), np.zeros(0), np.zeros(0)
        return (
            np.concatenate([m.x for m in parts]),
            np.concatenate([m.y for m in parts]),
            np.concatenate([m.yaw for m in parts]),
        )

    def _unfreeze(self) -> None:
        """Agents stopped by a contact: put their model where the body stands (once),
        and let them go 1 s after the contact ended."""
        for a in sorted(self._resync):
            body = self._bodies[a]
            if body is not None:
                model, i = self._agent(a)
                bx, by = body.position
                model.resync(i, float(bx), float(by))
        self._resync.clear()
        for a in sorted(self._stopped):
            if self._touch[a] == 0 and self._now >= self._release[a]:
                model, i = self._agent(a)
                model.frozen[i] = False
                self._stopped.discard(a)

    def _agent(self, a: int):
        if a < self.n_cars:
            return self.fleet, a
        return self.crowd, a - self.n_cars

    # -- bodies -----------------------------------------------------------------------------

    def _check_bodies(self, x: float, y: float, t: float) -> None:
        """Give a body to every agent that could touch the UGV before the next check
        (closing speed 26 m/s), take it from those well beyond."""
        present = self._present
        idx = np.nonzero(self._watch | present)[0]
        if len(idx) == 0:
            return
        ax, ay, ayaw = self.poses(t, idx)
        d = np.hypot(ax - x, ay - y)
        new = idx[(d < self.near) & ~present[idx]]
        for a in new.tolist():
            k = int(np.searchsorted(idx, a))
            self._add_body(a, ax[k], ay[k], ayaw[k])
        far = idx[(d > self.near + 8.0) & present[idx] & (self._touch[idx] == 0)]
        for a in far.tolist():
            self.world.remove_mover(self._shapes[a])
            self._bodies[a] = self._shapes[a] = None
            present[a] = False
        if len(new):
            self._set_velocities(new)

    def _set_velocities(self, idx: np.ndarray) -> None:
        vx, vy, w = (v[idx].tolist() for v in self._vel)
        still = (self._touch[idx] > 0).tolist()
        for a, ux, uy, wz, st in zip(idx.tolist(), vx, vy, w, still):
            body = self._bodies[a]
            body.velocity = (0.0, 0.0) if st else (ux, uy)
            body.angular_velocity = 0.0 if st else wz

    def _add_body(self, a: int, x: float, y: float, yaw: float) -> None:
        body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        body.position = (float(x), float(y))
        body.angle = float(yaw)
        if a < self.n_cars:
            f = self.fleet
            shape = pymunk.Poly.create_box(body, (float(f.length[a]), float(f.width[a])))

            def kind(i=a):
                return "vehicle" if self.fleet.state[i] == PARKED else "traffic"
        else:
            shape = pymunk.Circle(body, BODY_RADIUS)

            def kind():
                return "pedestrian"

        def contact(touching: bool, a=a) -> None:
            self._contact(a, touching)

        self.world.add_mover(shape, _KEY_BASE - a, kind, contact)
        self._bodies[a], self._shapes[a] = body, shape
        self._present[a] = True

    def _contact(self, a: int, touching: bool) -> None:
        """A car started or stopped touching agent ``a``'s body (called in the step)."""
        if touching:
            self._touch[a] += 1
            body = self._bodies[a]
            body.velocity = (0.0, 0.0)
            body.angular_velocity = 0.0
            model, i = self._agent(a)
            model.frozen[i] = True
            self._stopped.add(a)
            self._resync.add(a)
        else:
            self._touch[a] = max(self._touch[a] - 1, 0)
            self._release[a] = self.world._now + RELEASE

    # -- what the others see ----------------------------------------------------------------

    def poses(self, t: float, idx=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The agents' poses at simulation time ``t`` (within their current intervals):
        all (cars first, then pedestrians), or those of sorted indices ``idx``."""
        sel = slice(None) if idx is None else idx
        f = np.minimum(np.maximum((t - self._t0[sel]) / self._span[sel], 0.0), 1.0)
        px, py, pyaw = (a[sel] for a in self._prev)
        nx, ny, nyaw = (a[sel] for a in self._next)
        turn = (nyaw - pyaw + math.pi) % (2 * math.pi) - math.pi
        x, y, yaw = px + f * (nx - px), py + f * (ny - py), pyaw + f * turn
        for a in self._stopped:
            body = self._bodies[a]
            if body is not None and self._touch[a] > 0:
                k = a if idx is None else int(np.searchsorted(idx, a))
                if idx is None or (k < len(idx) and idx[k] == a):
                    x[k], y[k] = body.position
                    yaw[k] = body.angle
        return x, y, yaw

    def vehicles(self, t: float, keep=None) -> list[Vehicle]:
        """The agents as drawable :class:`Vehicle` s at time ``t`` (pedestrians have kind
        ``"pedestrian"``); ``keep(x, y, person)`` (arrays; ``person`` True for pedestrians)
        -> bool array selects which."""
        x, y, yaw = self.poses(t)
        if keep is None:
            idx = np.arange(len(x))
        else:
            idx = np.nonzero(keep(x, y, np.arange(len(x)) >= self.n_cars))[0]
        out = []
        for a in idx.tolist():
            model, i = self._agent(a)
            out.append(model.vehicle(i, x[a], y[a], yaw[a]))
        return out

    def top_at(self, x: float, y: float, t: float) -> tuple[float, str]:
        """Height and kind of the tallest agent covering ``(x, y)`` at time ``t``."""
        if not self.low or len(self._bodies) == 0:
            return 0.0, ""
        ax, ay, ayaw = self.poses(t)
        length, width, height = self._extents()
        c, s = np.cos(ayaw), np.sin(ayaw)
        dx, dy = x - ax, y - ay
        inside = (np.abs(dx * c + dy * s) <= length / 2) & (np.abs(-dx * s + dy * c) <= width / 2)
        if not inside.any():
            return 0.0, ""
        a = int(np.argmax(np.where(inside, height, -1.0)))
        model, i = self._agent(a)
        if a >= self.n_cars:
            return float(height[a]), "pedestrian"
        return float(height[a]), "vehicle" if model.state[i] == PARKED else "traffic"

    def _extents(self):
        parts = []
        if self.fleet is not None:
            f = self.fleet
            parts.append((f.length, f.width, f.height))
        if self.crowd is not None:
            c = self.crowd
            parts.append((np.full(c.n, 2 * BODY_RADIUS), np.full(c.n, 2 * BODY_RADIUS), c.height))
        length, width, height = (np.concatenate(p) for p in zip(*parts))
        return length, width, height


class TrafficObstacles:
    """A drone's obstacle grid plus the traffic's boxes (a duck-typed
    :class:`~agc_env.physics.ObstacleHeights`): the traffic is only looked at when the
    drone flies below :data:`LOW` metres."""

    def __init__(self, heights, traffic: Traffic, clock):
        self.static = heights
        self.traffic = traffic
        self.res = heights.res
        self._clock = clock

    def height_at(self, x: float, y: float) -> float:
        h = self.static.height_at(x, y)
        if self.traffic.low:
            h = max(h, self.traffic.top_at(x, y, self._clock())[0])
        return h

    def kind_at(self, x: float, y: float) -> str:
        if self.traffic.low:
            top, kind = self.traffic.top_at(x, y, self._clock())
            if top > self.static.height_at(x, y):
                return kind
        return self.static.kind_at(x, y)


def ugv_box(car) -> Box:
    """The UGV (a :class:`~agc_env.physics.Car`) as the traffic sees it."""
    x, y, yaw = car.pose
    vx, vy = car.velocity
    return Box(x, y, yaw, car.params.length, car.params.width, vx, vy)


def _closed_crossings(walk: WalkNetwork, statics: Sequence[Vehicle]) -> list[int]:
    """Crossing edges whose road stretch passes through a static vehicle (0.5 m margin)."""
    out = []
    for e, c in enumerate(walk.crossings):
        if c is None or not statics:
            continue
        xy, s = walk.paths.sample(e, 0.25)
        road = xy[(s >= c.road_in) & (s <= c.road_out)]
        if not len(road):
            continue
        lo, hi = road.min(axis=0), road.max(axis=0)
        for v in statics:
            reach = v.length / 2 + 0.5
            if not (
                lo[0] - reach <= v.x <= hi[0] + reach and lo[1] - reach <= v.y <= hi[1] + reach
            ):
                continue
            box = Vehicle(v.x, v.y, v.yaw, v.length + 1.0, v.width + 1.0, v.height,
                          v.color, v.color_name).corners()  # fmt: skip
            if inside_polygon(road, box).any():
                out.append(e)
                break
    return out
