"""The ground physics world: a top-down pymunk space of a town's static obstacles.

Static shapes (all on the space's static body, friction 1, elasticity 0; polygons get a
5 cm rounding skin, so contacts start just before the true outline):

- buildings: footprints as convex pieces (the polygon itself when convex, else
  ``pymunk.autogeometry.convex_decomposition``; a polygon that does not decompose
  cleanly falls back to thin segments along its edges);
- trees: trunk circles of ``trunk_radius``;
- vehicles (``town.parked`` and ``extra_vehicles``): boxes; kind ``"target"`` for the
  vehicle whose ``id == "target"``, else ``"vehicle"``;
- the map border: thick segments just outside ``town.bounds``;
- in towns with bridges, railings along raised roads, and each car and obstacle on its
  road level (:mod:`agc_env.physics.levels`): cars on a bridge and below it never meet.

Moving obstacles (the traffic's cars and pedestrians) are kinematic bodies that their
owner moves (:meth:`PhysicsWorld.add_mover`): cars collide with them, counted under the
kind their owner names at the moment of contact; they pass through the static shapes and
each other (one shape filter group), so they cost the solver nothing until a car is near.

Each :meth:`PhysicsWorld.step` advances ``dt`` in equal substeps of at most
:data:`MAX_SUBSTEP` seconds (4 at the default 0.05 s), so a car at its 12 m/s top
speed moves at most 0.15 m per substep and cannot tunnel through a 0.1 m wall or a
tree trunk. Contacts are counted as events per car and obstacle via begin/separate
callbacks (see :attr:`Car.collisions`).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import numpy as np
import pymunk
from pymunk.autogeometry import convex_decomposition

from agc_env.config import ConfigError
from agc_env.physics.car import COLLISION_KINDS, Car, CarParams
from agc_env.physics.levels import RoadLevels
from agc_env.town.model import Town, Vehicle, per_town

try:  # chipmunk's step itself, for substeps where pymunk's wrapper has nothing to do
    from pymunk._chipmunk import lib as _cp

    _cp_space_step = _cp.cpSpaceStep
except (ImportError, AttributeError):
    _cp_space_step = None
_PENDING = ("_bodies_to_check", "_add_later", "_remove_later", "_post_step_callbacks")

MAX_SUBSTEP = 0.0125
"""Longest physics substep, seconds."""

CAR_TYPE = 1
KIND_TYPES = {kind: i + 2 for i, kind in enumerate(COLLISION_KINDS)}
"""pymunk collision types of the static obstacle kinds (the car is :data:`CAR_TYPE`)."""
MOVER_TYPE = len(COLLISION_KINDS) + 2
"""pymunk collision type of moving obstacles (:meth:`PhysicsWorld.add_mover`)."""
MOVER_GROUP = 1  # shape filter group of static shapes and movers: they never collide

_BORDER_RADIUS = 1.0
_EDGE_RADIUS = 0.05  # half-thickness of fallback wall segments
_SKIN = 0.05  # collision skin (rounding radius) of static polygons, m
_DECOMPOSITION_TOLERANCE = 0.05  # m of concavity the convex pieces may ignore


def _polygon_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _is_convex(poly: np.ndarray) -> bool:
    d = np.roll(poly, -1, axis=0) - poly
    cross = d[:, 0] * np.roll(d[:, 1], -1) - d[:, 1] * np.roll(d[:, 0], -1)
    return bool(np.all(cross >= -1e-9) or np.all(cross <= 1e-9))


def convex_pieces(footprint: np.ndarray) -> list[np.ndarray] | None:
    """Convex polygons covering ``footprint`` (N, 2), or None if it does not decompose
    cleanly (degenerate or self-intersecting): the caller then uses edge segments."""
    poly = np.asarray(footprint, dtype=float)
    if len(poly) < 3:
        return None
    area = _polygon_area(poly)
    if abs(area) < 1e-6:
        return None
    if area < 0:
        poly = poly[::-1]
        area = -area
    if _is_convex(poly):
        return [poly]
    closed = [tuple(p) for p in poly] + [tuple(poly[0])]
    try:
        pieces = convex_decomposition(closed, _DECOMPOSITION_TOLERANCE)
    except (AssertionError, ValueError):
        return None
    out = [np.array([(v.x, v.y) for v in piece[:-1]]) for piece in pieces if len(piece) >= 4]
    covered = sum(abs(_polygon_area(p)) for p in out)
    if not out or abs(covered - area) > 0.02 * area + 0.5:
        return None
    return out


@per_town
def _building_pieces(town: Town) -> list[list[list[tuple]] | None]:
    """Per building, the vertices of the :func:`convex_pieces` of its footprint (None: it
    does not decompose), once per town: every reset builds its world from them."""
    out = []
    for building in town.buildings:
        pieces = convex_pieces(building.footprint)
        out.append(None if pieces is None else [[tuple(v) for v in p] for p in pieces])
    return out


class PhysicsWorld:
    """A town's static obstacles and the cars driving among them.

    Args:
        town: the town (buildings, trees, parked vehicles, bounds).
        dt: the step :meth:`step` advances, seconds.
        extra_vehicles: more static vehicles (scenario target and distractors).
        substeps: substeps per step (default: enough for substeps of at most
            :data:`MAX_SUBSTEP`).
    """

    def __init__(
        self,
        town: Town,
        dt: float = 0.05,
        extra_vehicles: Sequence[Vehicle] = (),
        substeps: int | None = None,
    ):
        if not (math.isfinite(dt) and dt > 0):
            raise ConfigError(f"dt: must be a finite number > 0, got {dt!r}")
        if substeps is None:
            substeps = max(1, math.ceil(dt / MAX_SUBSTEP - 1e-9))
        if not (isinstance(substeps, int) and substeps >= 1):
            raise ConfigError(f"substeps: must be an int >= 1, got {substeps!r}")
        self.town = town
        self.dt = float(dt)
        self.substeps = substeps
        self._h = self.dt / substeps
        self.time = 0.0
        self._steps = 0
        self._now = 0.0
        self.cars: list[Car] = []

        space = pymunk.Space()
        space.gravity = (0.0, 0.0)
        space.collision_slop = 0.01
        self.space = space
        self._obstacle: dict[pymunk.Shape, tuple[int, str]] = {}
        self._car_of: dict[pymunk.Shape, Car] = {}
        self._n_obstacles = 0
        self._add_static(town, extra_vehicles)
        self.levels = RoadLevels.of(town)
        if self.levels is not None:
            for shapes, _ in self.levels.railings(space.static_body):
                self._register(shapes, "border")
            self.levels.assign(self._obstacle)
        for ctype in KIND_TYPES.values():
            space.on_collision(
                CAR_TYPE, ctype, begin=self._begin_static, separate=self._separate_static
            )
        space.on_collision(CAR_TYPE, CAR_TYPE, begin=self._begin_cars, separate=self._separate_cars)
        space.on_collision(
            CAR_TYPE, MOVER_TYPE, begin=self._begin_mover, separate=self._separate_mover
        )
        self._movers: dict[pymunk.Shape, tuple[int, object, object]] = {}
        self._grouped = False
        # chipmunk's step itself when pymunk's wrapper would have nothing else to do: no
        # bodies to validate, nothing queued to add or remove, no post-step callbacks
        # (the collision callbacks here never change the space)
        direct = _cp_space_step is not None and all(hasattr(space, n) for n in _PENDING)
        ptr = getattr(space, "_space", None)
        self._fast_step = functools.partial(_cp_space_step, ptr) if direct and ptr else None

    # -- construction ---------------------------------------------------------------------

    def _register(self, shapes: list[pymunk.Shape], kind: str) -> None:
        key = self._n_obstacles
        self._n_obstacles += 1
        for shape in shapes:
            shape.friction = 1.0
            shape.elasticity = 0.0
            shape.collision_type = KIND_TYPES[kind]
            self._obstacle[shape] = (key, kind)
        self.space.add(*shapes)

    def _add_static(self, town: Town, extra_vehicles: Sequence[Vehicle]) -> None:
        sb = self.space.static_body
        for building, pieces in zip(town.buildings, _building_pieces(town)):
            if pieces is None:
                fp = np.asarray(building.footprint, dtype=float)
                shapes = [
                    pymunk.Segment(sb, tuple(fp[i]), tuple(fp[(i + 1) % len(fp)]), _EDGE_RADIUS)
                    for i in range(len(fp))
                    if np.any(fp[i] != fp[(i + 1) % len(fp)])
                ]
            else:
                shapes = [pymunk.Poly(sb, p, radius=_SKIN) for p in pieces]
            if shapes:
                self._register(shapes, "building")
        for tree in town.trees:
            self._register([pymunk.Circle(sb, tree.trunk_radius, (tree.x, tree.y))], "tree")
        for vehicle in [*town.parked, *extra_vehicles]:
            kind = "target" if vehicle.id == "target" else "vehicle"
            corners = [tuple(c) for c in vehicle.corners()]
            self._register([pymunk.Poly(sb, corners, radius=_SKIN)], kind)
        x0, y0, x1, y1 = town.bounds
        if x1 > x0 and y1 > y0:
            r = _BORDER_RADIUS
            a, b, c, d = (x0 - r, y0 - r), (x1 + r, y0 - r), (x1 + r, y1 + r), (x0 - r, y1 + r)
            sides = ((a, b), (b, c), (c, d), (d, a))
            self._register([pymunk.Segment(sb, p, q, r) for p, q in sides], "border")

    # -- cars -----------------------------------------------------------------------------

    def add_car(self, x: float, y: float, yaw: float, params: CarParams | None = None) -> Car:
        """Put a car at rest at ``(x, y)`` heading ``yaw`` (radians, CCW from +x);
        ``params`` defaults to ``CarParams()``."""
        car = Car(self.space, x, y, yaw, params or CarParams(), CAR_TYPE)
        if self.levels is not None:
            self.levels.place(car)
        self.cars.append(car)
        self._car_of[car._shape] = car
        return car

    # -- moving obstacles -----------------------------------------------------------------

    def add_mover(self, shape: pymunk.Shape, key: int, kind_of, on_contact=None) -> None:
        """Add ``shape`` (the only shape of a kinematic body its owner moves) as a moving
        obstacle.

        ``key`` identifies it in the cars' contact counts (use values below -10**6, clear
        of static obstacles and other cars); ``kind_of()`` names the kind at each new
        contact (one of :data:`COLLISION_KINDS`); ``on_contact(touching: bool)`` is
        called when a car starts and stops touching it. Add and remove between steps.
        """
        if not self._grouped:  # static shapes join the movers' group: they never meet
            for static in self._obstacle:
                static.filter = pymunk.ShapeFilter(group=MOVER_GROUP)
            self._grouped = True
        shape.collision_type = MOVER_TYPE
        shape.filter = pymunk.ShapeFilter(group=MOVER_GROUP)
        shape.friction = 1.0
        shape.elasticity = 0.0
        self._movers[shape] = (int(key), kind_of, on_contact)
        self.space.add(shape.body, shape)

    def remove_mover(self, shape: pymunk.Shape) -> None:
        """Remove a moving obstacle (and its body) added by :meth:`add_mover`."""
        self.space.remove(shape, shape.body)
        self._movers.pop(shape, None)

    def _begin_mover(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data) -> None:
        car_shape, other = arbiter.shapes
        key, kind_of, on_contact = self._movers[other]
        self._car_of[car_shape]._contact_begin(key, kind_of(), self._now)
        if on_contact is not None:
            on_contact(True)

    def _separate_mover(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data) -> None:
        car_shape, other = arbiter.shapes
        car = self._car_of.get(car_shape)
        hit = self._movers.get(other)
        if car is None or hit is None:
            return
        car._contact_end(hit[0], self._now)
        if hit[2] is not None:
            hit[2](False)

    # -- stepping -------------------------------------------------------------------------

    def step(self) -> None:
        """Advance the world by ``dt`` (in :attr:`substeps` equal substeps)."""
        h = self._h
        cars = self.cars
        space = self.space
        space_step = self._fast_step
        if space_step is None or (
            space._bodies_to_check
            or space._add_later
            or space._remove_later
            or space._post_step_callbacks
        ):
            space_step = space.step
        t0 = self.time
        if len(cars) == 1:  # the common case, without the per-car loops
            cars[0]._substeps(self.substeps, h, t0, self, space_step)
        else:
            for i in range(1, self.substeps + 1):
                for car in cars:
                    car._apply(h)
                self._now = t0 + i * h
                space_step(h)
                for car in cars:
                    car._read()
        for car in cars:
            car._end_step()
        if self.levels is not None:
            self.levels.update(cars)
        self._steps += 1
        self.time = self._steps * self.dt

    # -- collision callbacks --------------------------------------------------------------

    def _begin_static(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data) -> None:
        car_shape, other = arbiter.shapes
        key, kind = self._obstacle[other]
        self._car_of[car_shape]._contact_begin(key, kind, self._now)

    def _separate_static(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data) -> None:
        car_shape, other = arbiter.shapes
        car = self._car_of.get(car_shape)
        if car is not None and other in self._obstacle:
            car._contact_end(self._obstacle[other][0], self._now)

    def _begin_cars(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data) -> None:
        a, b = (self._car_of[s] for s in arbiter.shapes)
        a._contact_begin(-1 - self.cars.index(b), "vehicle", self._now)
        b._contact_begin(-1 - self.cars.index(a), "vehicle", self._now)

    def _separate_cars(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data) -> None:
        cars = [self._car_of.get(s) for s in arbiter.shapes]
        if None not in cars:
            a, b = cars
            a._contact_end(-1 - self.cars.index(b), self._now)
            b._contact_end(-1 - self.cars.index(a), self._now)
