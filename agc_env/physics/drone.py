"""The UAV: a kinematic quadrotor tracking velocity commands, over a height grid.

:class:`Drone` tracks a world-frame velocity command: the horizontal velocity moves
toward the command by at most ``max_accel * dt`` (as a vector), the vertical by at most
``max_accel_z * dt``; commands are clipped to ``max_speed`` (horizontal norm), ``max_vz``
and ``max_yaw_rate``. Positions integrate the mean of the old and new velocity.

Obstacles are a 2.5D grid (:class:`ObstacleHeights`): the top of whatever stands on
each 0.5 m cell. The drone collides when it would be below the top at its (x, y), or
at or below the ground (z <= 0). Resolution (it never passes through):

- coming from above (it was at or above that top): it is held on the top, and its
  downward velocity is zeroed;
- coming from the side (it was already below that top): its horizontal move is undone
  and its horizontal velocity zeroed, so it stays outside; if it is below the top of
  its own cell (spawned inside), it is lifted onto it.

One contact is one event: a new event is counted when a collision happens and the drone
has not touched anything of that kind in the last 0.5 s (resting on a roof or the ground
keeps the contact alive).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from agc_env.config import ConfigError
from agc_env.memo import SharedCache
from agc_env.pages import lazy_zeros
from agc_env.town.model import Town, Vehicle

OBSTACLE_KINDS = ("", "building", "tree", "vehicle", "target")
"""Kind names by code in :attr:`ObstacleHeights.kinds` (0 = nothing)."""
DRONE_COLLISION_KINDS = ("building", "tree", "vehicle", "target", "ground", "traffic", "pedestrian")
"""What a drone can hit; the keys of :attr:`Drone.collisions_by_kind`."""

_DEBOUNCE = 0.5  # s without contact before a new contact of the same kind is a new event
_TOUCH = 0.05  # m above a top that still counts as resting on it
_TWO_PI = 2.0 * math.pi


class ObstacleHeights:
    """A height grid of a town's obstacles for O(1) ``height_at`` queries.

    Cells are ``res`` metres (0.5 by default); row 0 is the northern edge. A cell takes
    the greatest height of what covers its centre: building footprints (edges are
    rasterised too, so thin walls are never missed), tree crowns (discs of the crown
    radius at the tree's height), ``town.parked`` and ``vehicles`` (boxes at their
    heights; kind ``"target"`` for ``id == "target"``). Outside the grid: ground (0).

    Attributes:
        heights: float32 (H, W) tops in metres.
        kinds: uint8 (H, W) codes into :data:`OBSTACLE_KINDS`.
        res: metres per cell. origin: ``(x_min, y_max)`` of cell (0, 0)'s outer corner.
    """

    def __init__(self, town: Town, vehicles: Sequence[Vehicle] = (), res: float = 0.5):
        import cv2

        if not (math.isfinite(res) and res > 0):
            raise ConfigError(f"res: must be a finite number > 0, got {res!r}")
        all_vehicles = [*town.parked, *vehicles]
        pts = [np.asarray(b.footprint, dtype=float) for b in town.buildings]
        pts += [v.corners() for v in all_vehicles]
        pts += [
            np.array([[t.x - t.radius, t.y - t.radius], [t.x + t.radius, t.y + t.radius]])
            for t in town.trees
        ]
        x0, y0, x1, y1 = town.bounds
        if pts:
            allp = np.concatenate(pts)
            lo, hi = allp.min(axis=0), allp.max(axis=0)
            x0, y0 = min(x0, lo[0]), min(y0, lo[1])
            x1, y1 = max(x1, hi[0]), max(y1, hi[1])
        x0, y0, x1, y1 = x0 - res, y0 - res, x1 + res, y1 + res
        w = int(math.ceil((x1 - x0) / res))
        h = int(math.ceil((y1 - y0) / res))
        self.res = float(res)
        self.origin = (float(x0), float(y1))
        heights = lazy_zeros((h, w), np.float32)  # committed only where obstacles stand
        kinds = lazy_zeros((h, w), np.uint8)

        def to_px(poly: np.ndarray) -> np.ndarray:
            # pixel centres at integer coordinates; 2 fractional bits (shift=2)
            px = np.column_stack([(poly[:, 0] - x0) / res - 0.5, (y1 - poly[:, 1]) / res - 0.5])
            return np.round(px * 4).astype(np.int32)

        # (height, kind, painter) painted lowest first, so each cell ends with its maximum
        items: list[tuple[float, int, object]] = []
        for b in town.buildings:
            items.append((float(b.height), 1, to_px(np.asarray(b.footprint, dtype=float))))
        for t in town.trees:
            items.append((float(t.height), 2, (t.x, t.y, t.radius)))
        for v in all_vehicles:
            items.append((float(v.height), 4 if v.id == "target" else 3, to_px(v.corners())))
        items.sort(key=lambda item: item[0])
        for height, code, shape in items:
            if isinstance(shape, tuple):
                cx, cy, r = shape
                c0 = max(int((cx - r - x0) / res), 0)
                c1 = min(int((cx + r - x0) / res) + 1, w)
                r0 = max(int((y1 - cy - r) / res), 0)
                r1 = min(int((y1 - cy + r) / res) + 1, h)
                if c0 >= c1 or r0 >= r1:
                    continue
                xs = x0 + (np.arange(c0, c1) + 0.5) * res
                ys = y1 - (np.arange(r0, r1) + 0.5) * res
                disc = (xs[None, :] - cx) ** 2 + (ys[:, None] - cy) ** 2 <= r * r
                row, col = int((y1 - cy) / res), int((cx - x0) / res)
                if r0 <= row < r1 and c0 <= col < c1:
                    disc[row - r0, col - c0] = True  # crowns smaller than a cell
                heights[r0:r1, c0:c1][disc] = height
                kinds[r0:r1, c0:c1][disc] = code
            else:
                for img, value in ((heights, height), (kinds, code)):
                    cv2.fillPoly(img, [shape], value, lineType=cv2.LINE_8, shift=2)
                    cv2.polylines(img, [shape], True, value, 1, lineType=cv2.LINE_8, shift=2)
        self.heights = heights
        self.kinds = kinds
        self._x0, self._y1 = float(x0), float(y1)
        self._inv_res = 1.0 / res
        self._w, self._h = w, h
        self._height_item = heights.item
        self._kind_item = kinds.item

    _shared: ClassVar[SharedCache[ObstacleHeights]] = SharedCache(2)

    @classmethod
    def of(cls, town: Town, vehicles: Sequence[Vehicle] = ()) -> ObstacleHeights:
        """The grid of ``town`` and ``vehicles`` (default resolution), shared: the envs
        of one scenario (a bench worker's episodes of one seed) build it once. Nobody
        writes to a grid, so sharing it changes nothing."""
        vehicles = tuple(vehicles)
        try:
            key = (town, vehicles)
            hash(key)
        except TypeError:  # a vehicle with an unhashable field
            return cls(town, vehicles)
        return cls._shared.get(key, lambda: cls(town, vehicles))

    def height_at(self, x: float, y: float) -> float:
        """Top of the obstacle covering (x, y), metres (0 = open ground)."""
        fx = (x - self._x0) * self._inv_res
        fy = (self._y1 - y) * self._inv_res
        if fx < 0.0 or fy < 0.0 or fx >= self._w or fy >= self._h:
            return 0.0
        return self._height_item(int(fy), int(fx))

    def kind_at(self, x: float, y: float) -> str:
        """Kind of the obstacle covering (x, y) (``""`` for open ground)."""
        fx = (x - self._x0) * self._inv_res
        fy = (self._y1 - y) * self._inv_res
        if fx < 0.0 or fy < 0.0 or fx >= self._w or fy >= self._h:
            return ""
        return OBSTACLE_KINDS[self._kind_item(int(fy), int(fx))]


@dataclass(frozen=True)
class DroneParams:
    """Limits of the quadrotor: speeds (m/s), accelerations (m/s^2), yaw rate (rad/s)."""

    max_speed: float = 5.0
    max_vz: float = 5.0
    max_accel: float = 4.0
    max_accel_z: float = 4.0
    max_yaw_rate: float = math.pi / 2

    def __post_init__(self):
        for name in ("max_speed", "max_vz", "max_accel", "max_accel_z", "max_yaw_rate"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(f"{name}: must be a finite number > 0, got {value!r}")


class Drone:
    """A kinematic quadrotor: acceleration-limited tracking of velocity commands.

    Args:
        x: start position east (world frame, metres); the drone starts at rest.
        y: start position north.
        z: start altitude.
        yaw: start heading (radians, counter-clockwise from east).
        params: limits (default ``DroneParams()``).
        obstacles: the height grid to collide with; None: only the ground.
    """

    def __init__(
        self,
        x: float,
        y: float,
        z: float,
        yaw: float,
        params: DroneParams | None = None,
        obstacles: ObstacleHeights | None = None,
    ):
        self.params = params or DroneParams()
        self.obstacles = obstacles
        self._x, self._y, self._z = float(x), float(y), float(z)
        self._yaw = (float(yaw) + math.pi) % _TWO_PI - math.pi
        self._vx = self._vy = self._vz = self._w = 0.0
        self._cmd = (0.0, 0.0, 0.0, 0.0)
        self._time = 0.0
        self._odometer = 0.0
        self._collisions = 0
        self._by_kind = dict.fromkeys(DRONE_COLLISION_KINDS, 0)
        self._contact_kind: str | None = None
        self._last_contact = -math.inf

    def command(self, vx: float, vy: float, vz: float, yaw_rate: float) -> None:
        """Set the desired velocity (world frame, m/s) and yaw rate (rad/s, CCW), clipped
        to the limits; held until the next call. NaN raises."""
        for name, v in (("vx", vx), ("vy", vy), ("vz", vz), ("yaw_rate", yaw_rate)):
            if not math.isfinite(v):
                raise ValueError(f"{name} must be finite, got {v!r}")
        p = self.params
        vx, vy = float(vx), float(vy)
        n = math.hypot(vx, vy)
        if n > p.max_speed:
            vx, vy = vx * p.max_speed / n, vy * p.max_speed / n
        vz = min(p.max_vz, max(-p.max_vz, float(vz)))
        yaw_rate = min(p.max_yaw_rate, max(-p.max_yaw_rate, float(yaw_rate)))
        self._cmd = (vx, vy, vz, yaw_rate)

    def step(self, dt: float) -> None:
        """Advance ``dt`` seconds: accelerate toward the command, move, collide."""
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0, got {dt!r}")
        p = self.params
        cvx, cvy, cvz, cw = self._cmd
        vx0, vy0, vz0 = self._vx, self._vy, self._vz
        dvx, dvy = cvx - vx0, cvy - vy0
        dv = math.hypot(dvx, dvy)
        lim = p.max_accel * dt
        if dv > lim:
            dvx, dvy = dvx * lim / dv, dvy * lim / dv
        vx, vy = vx0 + dvx, vy0 + dvy
        limz = p.max_accel_z * dt
        vz = vz0 + min(limz, max(-limz, cvz - vz0))
        self._w = cw
        self._yaw = (self._yaw + cw * dt + math.pi) % _TWO_PI - math.pi
        self._time += dt

        x, y, z = self._x, self._y, self._z
        mx, my, mz = 0.5 * (vx0 + vx) * dt, 0.5 * (vy0 + vy) * dt, 0.5 * (vz0 + vz) * dt
        kind = None
        obstacles = self.obstacles
        if obstacles is None:
            nx, ny, nz = x + mx, y + my, z + mz
            top = 0.0
        else:
            # Sub-moves of at most half a cell, so no cell is jumped over.
            n = max(1, math.ceil(math.hypot(mx, my) / (0.5 * obstacles.res)))
            sx, sy, sz = mx / n, my / n, mz / n
            height_at = obstacles.height_at
            nx, ny, nz = x, y, z
            for _ in range(n):
                px, py, pz = nx, ny, nz
                nx, ny, nz = px + sx, py + sy, pz + sz
                top = height_at(nx, ny)
                if nz >= top or top <= 0.0:  # free (the ground is handled below)
                    continue
                kind = obstacles.kind_at(nx, ny)
                if pz < top:  # from the side: undo the horizontal move
                    nx, ny = px, py
                    vx = vy = sx = sy = 0.0
                    top = height_at(px, py)
                if nz < top:  # from above (or spawned inside): rest on the top
                    nz = top
                    vz = max(vz, 0.0)
        if nz <= 0.0:
            nz = 0.0
            vz = max(vz, 0.0)
            if kind is None:
                kind = "ground"
            top = 0.0

        now = self._time
        if kind is not None:
            if kind != self._contact_kind or now - self._last_contact > _DEBOUNCE:
                self._collisions += 1
                self._by_kind[kind] += 1
            self._contact_kind = kind
            self._last_contact = now
        elif (
            self._contact_kind is not None
            and nz <= max(top, 0.0) + _TOUCH
            and now - self._last_contact <= _DEBOUNCE
        ):
            self._last_contact = now  # resting on it: the same contact goes on

        self._odometer += math.sqrt((nx - x) ** 2 + (ny - y) ** 2 + (nz - z) ** 2)
        self._x, self._y, self._z = nx, ny, nz
        self._vx, self._vy, self._vz = vx, vy, vz

    @property
    def position(self) -> tuple[float, float, float]:
        """``(x, y, z)``, world frame, metres."""
        return self._x, self._y, self._z

    @property
    def yaw(self) -> float:
        """Heading, radians CCW from +x, in [-pi, pi)."""
        return self._yaw

    @property
    def velocity(self) -> tuple[float, float, float]:
        """``(vx, vy, vz)``, world frame, m/s."""
        return self._vx, self._vy, self._vz

    @property
    def yaw_rate(self) -> float:
        """rad/s, CCW positive."""
        return self._w

    @property
    def collisions(self) -> int:
        """Number of contact events so far."""
        return self._collisions

    @property
    def collisions_by_kind(self) -> dict[str, int]:
        """Contact events per kind (all of :data:`DRONE_COLLISION_KINDS`)."""
        return dict(self._by_kind)

    @property
    def odometer(self) -> float:
        """3D path length flown, metres."""
        return self._odometer
