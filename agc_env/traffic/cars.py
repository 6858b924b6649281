"""Moving cars on the lane network: IDM following, first-come junctions, MOBIL lane
changes, and parked cars that pull out and park.

Every car is a row of numpy arrays (lane, arc length ``s`` of its centre, speed, ...);
:meth:`Fleet.update` advances all of them by one decision interval ``T`` with a fixed
number of array operations plus Python only at events (a car reaching a junction,
changing lane, passing a lane end, parking). The model, in order:

1. Obstacles on the lanes ("entities"): the cars themselves, a car that is changing
   lane also on the lane it is leaving (until it has cleared it), static vehicles that
   reach into a lane (the episode's trucks; their lane is closed to routing), the UGV
   wherever its box reaches into a lane corridor (moving at its speed along the lane),
   parked cars that stick out, and a stop mark before every crosswalk a pedestrian is
   on.
2. Junctions, first come first served: a car nearing a junction asks for the chain of
   junction lanes its route takes; it is granted when no conflicting junction lane (see
   :class:`LaneNetwork`) is held and no older request conflicts, and when its exit lane
   has room for it. Until then it brakes for the lane's end. It holds each junction
   lane until it has left it.
3. IDM: each car follows the nearest entity ahead on its lane or the next two lanes of
   its route, and a stop mark (junction, parking spot); the smaller acceleration wins.
   Desired speeds are capped by the lane's curve speed and the next lane's.
4. MOBIL, every 2 s per car (staggered), where the lane has a neighbour of the
   same direction, away from lane ends and junctions. The change moves the car to the
   new lane with a lateral offset that decays over ``max(10 m, 3 s * v)`` of travel.
5. Integration (ballistic, no reversing), with every car kept behind its leader's new
   position: the model never overlaps two cars.
6. Parking turnover (every 2 s): a parked car whose departure time has come pulls out when its lane
   is clear behind and beside it (a lateral move over 9 m of travel); a car whose
   parking time has come takes a free spot ahead on its lane, stops at it and moves
   aside over the last 9-18 m, from where it stood at the decision before. Both moves
   are laid out for the car's end nearest the kerb (its rear pulling out, its front
   parking), the body turning about it, so no corner swings over the kerb; a spot whose
   moves would touch a static vehicle is not used.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from agc_env.town.city import CAR_COLORS
from agc_env.town.model import Vehicle
from agc_env.traffic.idm import DriverParams, idm_accel, idm_scalar, mobil_change
from agc_env.traffic.lanes import LaneNetwork

DRIVING, PARKED = 0, 1
NONE, CHANGE, PULL_OUT, PARK_IN = 0, 1, 2, 3
MANEUVER_LENGTH = 9.0  # m of travel to pull out of or into a parking spot
MAX_PARK_IN = 2 * MANEUVER_LENGTH  # m: the longest move into a spot (a fast arrival)
STATIC_CLEARANCE = 0.3  # m a car moving in or out of a spot keeps from static vehicles
PARKING_SPEED = 6.0  # m/s: the desired speed near a spot and while moving in or out
STATIC_GAP = 4.0  # m of extra standstill distance behind static obstacles
UGV_GAP = 1.0  # m of extra standstill distance behind the UGV
CLEARED = 1.3  # m from the old lane's centre to a changing car's body: that lane is free
_KEY = 1.0e5  # sort key stride per lane (longer than any lane)
_SPAWN_CLEAR = 12.0  # m between a spawned car's centre and the UGV's
MODELS = (
    ("car", 4.0, 1.75, 1.45),
    ("car", 4.3, 1.8, 1.5),
    ("car", 4.3, 1.8, 1.5),
    ("car", 4.6, 1.85, 1.45),
    ("car", 4.7, 1.85, 1.65),
    ("van", 5.1, 1.95, 2.0),
)
"""The traffic's vehicle models (kind, length, width, height), drawn uniformly: a few
sizes, as in a real fleet, so that the cameras compile each shape once."""


def _pose_delta(target, pose) -> tuple[float, float, float]:
    """``target - pose`` for ``(x, y, yaw)`` poses (``pose`` as 1-element arrays), the yaw
    wrapped to [-pi, pi)."""
    x, y, h = (float(np.asarray(a).ravel()[0]) for a in pose)
    dh = (target[2] - h + math.pi) % (2 * math.pi) - math.pi
    return target[0] - x, target[1] - y, dh


def box_corners(x, y, yaw, length: float, width: float) -> np.ndarray:
    """``(N, 4, 2)`` corners of boxes centred at ``x, y`` (arrays) facing ``yaw``."""
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    u = np.array([1.0, 1.0, -1.0, -1.0]) * (length / 2)
    w = np.array([-1.0, 1.0, 1.0, -1.0]) * (width / 2)
    return np.stack([x[:, None] + u * c - w * s, y[:, None] + u * s + w * c], axis=-1)


def boxes_touch(boxes: np.ndarray, other: np.ndarray, margin: float) -> np.ndarray:
    """Per box of ``boxes`` ``(N, 4, 2)``: whether it comes within ``margin`` of the
    box ``other`` ``(4, 2)`` (separating axes: the sides of both)."""
    sides = np.concatenate(
        [
            boxes[:, 1:3] - boxes[:, 0:2],
            np.broadcast_to(other[1:3] - other[0:2], (len(boxes), 2, 2)),
        ],
        axis=1,
    )
    axes = np.stack([-sides[..., 1], sides[..., 0]], axis=-1)
    axes /= np.maximum(np.linalg.norm(axes, axis=-1, keepdims=True), 1e-12)
    pa = np.einsum("nkd,nad->nka", boxes, axes)
    pb = np.einsum("kd,nad->nka", other, axes)
    apart = (pa.max(axis=1) + margin < pb.min(axis=1)) | (pb.max(axis=1) + margin < pa.min(axis=1))
    return ~apart.any(axis=1)


def lateral_path(man, x, length, d0) -> tuple[np.ndarray, np.ndarray]:
    """Lateral offset (left +) and its slope along the lane after ``x`` m of a manoeuvre
    ``man`` over ``length`` m between the lane's centre and offset ``d0``."""
    u = x / np.maximum(length, 1e-6)
    away = (man == CHANGE) | (man == PULL_OUT)  # from d0 to the centre, else the reverse
    park = man == PARK_IN
    d = np.where(away, d0 * (1.0 - smoothstep(u)), np.where(park, d0 * smoothstep(u), 0.0))
    k = np.where(away, -d0, np.where(park, d0, 0.0)) / np.maximum(length, 1e-6)
    return d, k * smoothstep_slope(u)


def smoothstep(u):
    u = np.minimum(np.maximum(u, 0.0), 1.0)
    return u * u * (3.0 - 2.0 * u)


def smoothstep_slope(u):
    u = np.minimum(np.maximum(u, 0.0), 1.0)
    return 6.0 * u * (1.0 - u)


@dataclass
class Spot:
    """A parking place: the town's parked car that stood there, the lane it pulls out to
    (-1: none usable), its arc length and signed lateral offset (left +) from the lane."""

    vehicle: Vehicle
    lane: int
    s: float
    d: float
    occupant: int = -1
    reserved: int = -1

    def offset(self, width: float) -> float:
        """The lateral offset of a car ``width`` wide parked here: its kerb side where the
        town's car had its own."""
        return self.d - math.copysign((width - self.vehicle.width) / 2, self.d)

    def pose(self, width: float) -> tuple[float, float, float]:
        """Where a car ``width`` wide parked here stands (the town's car's pose, moved
        off the kerb by the difference of their half widths)."""
        v = self.vehicle
        out = self.offset(width) - self.d  # to its left
        return v.x - out * math.sin(v.yaw), v.y + out * math.cos(v.yaw), v.yaw


@dataclass(frozen=True)
class Box:
    """An oriented box the cars treat as an obstacle: centre, heading, size, velocity."""

    x: float
    y: float
    yaw: float
    length: float
    width: float
    vx: float = 0.0
    vy: float = 0.0


class Fleet:
    """The cars of one episode (see the module docstring).

    Args:
        net: the town's lanes.
        rng: the traffic stream (:func:`agc_env.seeding.stream`).
        n_cars: moving cars at the start.
        speed: mean desired speed, m/s.
        statics: vehicles that never move (scenario trucks; the town's parked cars when
            they are not managed here).
        avoid: the UGV's start box: no car spawns near it.
        parked: the town's parked cars that this fleet manages (they may leave).
        turnover: the chance that each managed parked car leaves during ``horizon`` s.
        horizon: the episode's length, s.
    """

    def __init__(
        self,
        net: LaneNetwork,
        rng: np.random.Generator,
        n_cars: int,
        speed: float = 11.0,
        statics: Sequence[Vehicle] = (),
        avoid: Box | None = None,
        parked: Sequence[Vehicle] = (),
        turnover: float = 0.0,
        horizon: float = 180.0,
        driver: DriverParams | None = None,
    ):
        self.net = net
        self.rng = rng
        self.driver = driver or DriverParams()
        self.speed = float(speed)
        self.time = 0.0
        self.updates = 0
        statics_e: list[tuple[int, float, float]] = []
        blocked = set()
        for v in statics:
            for lane, (a, b, _) in net.still_intrusions(v.x, v.y, v.yaw, v.length, v.width).items():
                statics_e.append((lane, a, b))
                blocked.add(lane)
        self.live = net.live(blocked)
        self._next_live = [[b for b in succ if self.live[b]] for succ in net.successors]
        self._junction_list = net.junction.tolist()
        e = np.array(statics_e, float).reshape(-1, 3)
        self._static = (e[:, 0].astype(np.int64), e[:, 1], e[:, 2])
        self._ugv_hits: tuple | None = None  # (UGV box, its lane intrusions)
        self.spots = [self._attach(v) for v in parked]
        for sp in self.spots:
            if sp.lane >= 0 and not self._sweep_clear(sp, statics):
                sp.lane = -1  # moving in or out would touch a static vehicle: it stays

        n_park = len(self.spots)
        n = n_park + int(n_cars)
        self.n = n
        self.lane = np.full(n, -1, np.int64)
        self.s = np.zeros(n)
        self.v = np.zeros(n)
        self.v0 = np.zeros(n)
        self.length = np.zeros(n)
        self.width = np.zeros(n)
        self.height = np.zeros(n)
        self.state = np.full(n, PARKED, np.int8)
        self.man = np.zeros(n, np.int8)
        self.man_d0 = np.zeros(n)
        self.man_x = np.zeros(n)
        self.man_len = np.ones(n)
        self.man_fix = np.zeros((n, 3))  # pose correction to the parked pose (x, y, yaw)
        self.origin = np.full(n, -1, np.int64)
        self.prev_lane = np.full(n, -1, np.int64)
        self.spot = np.full(n, -1, np.int64)
        self.granted = np.zeros(n, bool)
        self.request = np.full(n, np.inf)
        self.park_time = np.full(n, np.inf)
        self.depart_time = np.full(n, np.inf)
        self.frozen = np.zeros(n, bool)
        self.next1 = np.full(n, -1, np.int64)
        self.next2 = np.full(n, -1, np.int64)
        self.route: list[list[int]] = [[] for _ in range(n)]
        self.held: list[list[int]] = [[] for _ in range(n)]
        self.exit_of = np.full(n, -1, np.int64)
        self.held_count = np.zeros(len(net), np.int64)
        self.exit_count = np.zeros(len(net), np.int64)
        self.colors: list[tuple[int, int, int]] = []
        self.color_names: list[str] = []
        self.kinds: list[str] = []
        self.ids: list[str] = []
        self.parked_pose = np.zeros((n, 3))
        self.x = np.zeros(n)
        self.y = np.zeros(n)
        self.yaw = np.zeros(n)

        for i, sp in enumerate(self.spots):
            pv = sp.vehicle
            self.length[i], self.width[i], self.height[i] = pv.length, pv.width, pv.height
            self.colors.append(tuple(pv.color))
            self.color_names.append(pv.color_name)
            self.kinds.append(pv.kind)
            self.ids.append(pv.id or f"parked-{i}")
            self.parked_pose[i] = (pv.x, pv.y, pv.yaw)
            self.spot[i] = i
            sp.occupant = i
            self.v0[i] = self._draw_speed()
            if sp.lane >= 0 and rng.random() < turnover:
                self.depart_time[i] = float(rng.uniform(0.0, 0.9 * horizon))
        leaving = int(np.isfinite(self.depart_time).sum())
        self._spawn(range(n_park, n), avoid)
        self._prepare()
        placed = self._placed
        if len(placed):
            # start at the speed the gap ahead allows (IDM's equilibrium), up to the limit
            E, F = self._entities(self.state == DRIVING, None, ())
            gap = self._leaders(E, F)[0][placed]
            want = np.minimum(self.v0[placed], net.curve_speed[self.lane[placed]])
            want *= rng.uniform(0.6, 1.0, size=len(placed))
            eq = np.maximum(gap - self.driver.min_gap, 0.0) / self.driver.time_gap
            self.v[placed] = np.minimum(want, eq)
        # as many moving cars park as parked ones leave, at times spread over the episode
        movers = np.arange(n_park, n)
        if leaving and len(movers):
            chosen = rng.choice(movers, size=min(leaving, len(movers)), replace=False)
            self.park_time[chosen] = rng.uniform(0.1 * horizon, horizon, size=len(chosen))
        self._poses()

    # -- construction -----------------------------------------------------------------------

    def _attach(self, v: Vehicle) -> Spot:
        """The spot of a parked car: the nearest live lane, outside junctions, running
        its way within 5 m, with room for the manoeuvre on that lane."""
        net = self.net
        # each lane's nearest point only: a segment whose foot is clamped to its end
        # gives a wrong arc length and offset (the car would jump to them on pulling out)
        lane, s, lateral, heading = net.nearest_per_lane(v.x, v.y)
        turn = np.abs((heading - v.yaw + math.pi) % (2 * math.pi) - math.pi)
        ok = (turn < math.radians(30)) & (np.abs(lateral) < 5.0) & self.live[lane]
        ok &= ~net.junction[lane]
        ok &= (s >= MANEUVER_LENGTH + v.length) & (s <= net.length[lane] - MANEUVER_LENGTH - 2)
        if not ok.any():
            return Spot(v, -1, 0.0, 0.0)
        i = int(np.argmin(np.where(ok, np.abs(lateral), np.inf)))
        return Spot(v, int(lane[i]), float(s[i]), float(lateral[i]))

    def _sweep_clear(self, spot: Spot, statics: Sequence[Vehicle]) -> bool:
        """Whether the largest of the traffic's models keeps :data:`STATIC_CLEARANCE`
        from ``statics`` all along every move into or out of ``spot``."""
        v = spot.vehicle
        reach = MAX_PARK_IN + 2 * MODELS[-1][1]
        near = [o for o in statics if math.hypot(o.x - v.x, o.y - v.y) < reach]
        if not near:
            return True
        length = max(max(m[1] for m in MODELS), v.length)
        width = max(max(m[2] for m in MODELS), v.width)
        d0 = spot.offset(width)
        u = np.linspace(0.0, 1.0, 25)
        lane = np.full(len(u), spot.lane)
        poses = []
        for man, move in ((PULL_OUT, MANEUVER_LENGTH), (PARK_IN, MANEUVER_LENGTH),
                          (PARK_IN, MAX_PARK_IN)):  # fmt: skip
            d, slope = lateral_path(np.full(len(u), man), u * move, move, d0)
            s = spot.s + u * move if man == PULL_OUT else spot.s - move * (1.0 - u)
            end = -1.0 if man == PULL_OUT else 1.0
            poses.append(self._kerb_end_pose(lane, s, d, end, length / 2, slope))
        x, y, h = (np.concatenate(c) for c in zip(*poses))
        bodies = box_corners(x, y, h, length, width)
        return not any(boxes_touch(bodies, o.corners(), STATIC_CLEARANCE).any() for o in near)

    def _draw_speed(self) -> float:
        return self.speed * float(self.rng.uniform(0.85, 1.15))

    def _spawn(self, indices, avoid: Box | None) -> None:
        """Place moving cars on live lanes outside junctions, clear of each other, of
        static vehicles, of parked cars that stick out and of the UGV's start."""
        net, rng = self.net, self.rng
        cand = np.nonzero(self.live & ~net.junction & (net.length > 12.0))[0]
        if len(cand) == 0:
            cand = np.nonzero(self.live & (net.length > 8.0))[0]
        weights = net.length[cand] / net.length[cand].sum() if len(cand) else None
        taken: dict[int, list[tuple[float, float]]] = {}
        for lane, a, b in zip(*self._static):
            taken.setdefault(int(lane), []).append((a, b))
        for _, (lane, a, b) in self._sticking_out:
            taken.setdefault(lane, []).append((a, b))
        if avoid is not None:
            for lane, (a, b, _) in net.still_intrusions(
                avoid.x, avoid.y, avoid.yaw, avoid.length + 2 * _SPAWN_CLEAR, avoid.width + 4.0
            ).items():
                taken.setdefault(lane, []).append((a, b))
        names = list(CAR_COLORS)
        placed = []
        for i in indices:
            kind, L, W, H = MODELS[int(rng.integers(len(MODELS)))]
            van = kind == "van"
            name = names[int(rng.integers(len(names)))]
            self.length[i], self.width[i], self.height[i] = L, W, H
            self.colors.append(CAR_COLORS[name])
            self.color_names.append(name)
            self.kinds.append("van" if van else "car")
            self.ids.append(f"traffic-{i - len(self.spots)}")
            self.v0[i] = self._draw_speed()
            if len(cand) == 0:
                continue
            for _attempt in range(60):
                lane = int(cand[rng.choice(len(cand), p=weights)])
                s = float(rng.uniform(L / 2 + 1.0, net.length[lane] - L / 2 - 1.0))
                lo, hi = s - L / 2 - 3.0, s + L / 2 + 3.0
                if any(a < hi and b > lo for a, b in taken.get(lane, ())):
                    continue
                taken.setdefault(lane, []).append((s - L / 2, s + L / 2))
                self.lane[i], self.s[i] = lane, s
                self.state[i] = DRIVING
                self.route[i] = [lane]
                self._extend(i)
                placed.append(i)
                break
        self._placed = np.array(placed, np.int64)

    def _extend(self, i: int) -> None:
        """Grow car ``i``'s route to two lanes ahead and past any junction, choosing
        among live successors uniformly."""
        junction, route = self._junction_list, self.route[i]
        while len(route) < 3 or junction[route[-1]]:
            choices = self._next_live[route[-1]]
            if not choices:
                break
            route.append(
                choices[int(self.rng.integers(len(choices)))] if len(choices) > 1 else choices[0]
            )
            if len(route) > 12:
                break
        self.next1[i] = route[1] if len(route) > 1 else -1
        self.next2[i] = route[2] if len(route) > 2 else -1

    # -- entities ---------------------------------------------------------------------------

    def _entities(self, drive: np.ndarray, ugv: Box | None, stops):
        """The obstacles on the lanes as one array sorted by (lane, rear s); rows: key,
        lane, rear s, speed along the lane, owner (car index, -1 for others), extra
        standstill distance. Also the first obstacle of every lane (+ a sentinel column
        for lane -1): rear s, speed, owner, extra."""
        blocks = [self._static_block]
        cars = self._car_block  # rows filled in place: no new arrays per decision
        np.copyto(cars[1], np.where(drive, self.lane, -2))
        np.subtract(self.s, self.half, out=cars[2])
        np.multiply(self.v, ~self.frozen, out=cars[3])
        np.multiply(cars[1], _KEY, out=cars[0])
        cars[0] += cars[2]
        blocks.append(cars)
        moving_v = cars[3]
        ghosts = self._ghosts = self._leaving()  # _leaders uses them too
        if len(ghosts):
            o = self.origin[ghosts]
            gb = self._beside(self.lane[ghosts], o, self.s[ghosts]) - self.half[ghosts]
            blocks.append(
                np.stack([o * _KEY + gb, o, gb, moving_v[ghosts], ghosts, np.zeros(len(ghosts))])
            )
        for k, (lane, a, _b) in self._sticking_out:  # parked cars reaching into a lane
            i = self.spots[k].occupant
            if i >= 0 and self.state[i] == PARKED:
                blocks.append(np.array([[lane * _KEY + a], [lane], [a], [0.0], [i], [0.0]]))
        # the UGV, unless it is so far from every car that none could reach it before
        # the next decision and still brake comfortably
        if ugv is not None and np.hypot(self.x - ugv.x, self.y - ugv.y).min() < 80.0:
            hits = self._ugv_intrusions(ugv)
            if hits:
                ul = np.array(list(hits), float)
                ua, ub, hh = np.array(list(hits.values())).T
                uv = np.maximum(ugv.vx * np.cos(hh) + ugv.vy * np.sin(hh), 0.0)
                blocks.append(
                    np.stack(
                        [
                            ul * _KEY + ua,
                            ul,
                            ua,
                            uv,
                            np.full(len(ul), -1.0),
                            np.full(len(ul), UGV_GAP),
                        ]
                    )
                )
        if stops:
            st = np.array(stops, float).reshape(-1, 2)
            sb = st[:, 1] - 0.5
            blocks.append(
                np.stack(
                    [
                        st[:, 0] * _KEY + sb,
                        st[:, 0],
                        sb,
                        np.zeros(len(st)),
                        np.full(len(st), -1.0),
                        np.full(len(st), 1.0 - self.driver.min_gap),
                    ]
                )
            )
        E = np.concatenate(blocks, axis=1) if len(blocks) > 1 else blocks[0]
        E = E[:, np.argsort(E[0], kind="stable")]
        n_e = E.shape[1]
        j = np.minimum(np.searchsorted(E[0], self._lane_keys), n_e - 1)
        has = E[1, j] == self._lane_ids
        F = np.concatenate([E[2:, j], self._sentinel], axis=1)
        F[0, :-1][~has] = np.inf
        F[1:, :-1][:, ~has] = self._sentinel[1:]
        return E, F

    def _ugv_intrusions(self, ugv: Box) -> dict:
        """The lanes the UGV's box reaches into (:meth:`LaneNetwork.intrusions`), kept for
        a box that has not moved since the last decision (a parked or waiting UGV)."""
        key = (ugv.x, ugv.y, ugv.yaw, ugv.length, ugv.width)
        if self._ugv_hits is None or self._ugv_hits[0] != key:
            near = self.net.paths.near_segments(ugv.x, ugv.y)
            self._ugv_hits = (key, self.net.intrusions(*key, near))
        return self._ugv_hits[1]

    def _leaving(self) -> np.ndarray:
        """The cars changing lane whose body still reaches within :data:`CLEARED` of the
        old lane's centre: its offset, and the corners of a body turned across the lanes
        (a car that stops mid-change stands at an angle)."""
        ch = np.nonzero((self.man == CHANGE) & (self.state == DRIVING))[0]
        if len(ch) == 0:
            return ch
        d, slope = self._lateral(ch)
        cos = 1.0 / np.sqrt(1.0 + slope * slope)
        reach = np.abs(d) + self.half[ch] * np.abs(slope) * cos + self.width[ch] / 2 * cos
        return ch[reach > np.abs(self.man_d0[ch]) - CLEARED]

    @property
    def _sticking_out(self) -> list[tuple[int, tuple[int, float, float]]]:
        """Per spot, the lane ranges a car parked there reaches into (usually none)."""
        if self._spot_intrusions is None:
            self._spot_intrusions = [
                (k, (lane, a, b))
                for k, sp in enumerate(self.spots)
                for lane, (a, b, _) in self.net.still_intrusions(
                    sp.vehicle.x, sp.vehicle.y, sp.vehicle.yaw, sp.vehicle.length, sp.vehicle.width
                ).items()
            ]
        return self._spot_intrusions

    _spot_intrusions: list | None = None

    def _beside(self, lanes: np.ndarray, others: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Per car, the arc length on neighbour lane ``others`` beside ``s`` on ``lanes``."""
        return np.array(
            [
                self.net.beside(a, b, x)
                for a, b, x in zip(lanes.tolist(), others.tolist(), s.tolist())
            ]
        )

    def _prepare(self) -> None:
        """Arrays the updates reuse."""
        net = self.net
        n, n_l = self.n, len(net)
        self.half = self.length / 2
        self._car_block = np.zeros((6, n))
        self._car_block[4] = np.arange(n)
        self._arange = np.arange(n)
        self._lane_ids = np.arange(n_l, dtype=float)
        self._lane_keys = self._lane_ids * _KEY - 1.0e3
        self._sentinel = np.array([[np.inf], [0.0], [-1.0], [0.0]])
        self._len_x = np.append(net.length, np.inf)  # index -1: no lane
        self._curve_x = np.append(net.curve_speed, np.inf)
        self._junction_x = np.append(net.junction, False)
        self._has_side = np.append((net.left >= 0) | (net.right >= 0), False)
        sl, sa, _ = self._static
        self._static_block = np.stack(
            [
                sl * _KEY + sa,
                sl,
                sa,
                np.zeros(len(sl)),
                np.full(len(sl), -1.0),
                np.full(len(sl), STATIC_GAP),
            ]
        )

    def _leaders(self, E: np.ndarray, F: np.ndarray):
        """Gap (m), speed, owner and extra standstill distance of every car's leader:
        the nearest obstacle ahead on its lane or the next two lanes of its route."""
        lane, s = self.lane, self.s
        front = s + self.half
        n_e = E.shape[1]
        j = np.searchsorted(E[0], lane * _KEY + s, side="right")
        e = E[:, np.minimum(j, n_e - 1)]
        hit = (e[1] == lane) & (j < n_e)
        n1, n2 = self.next1, self.next2
        ahead = self._len_x[lane] - front  # to the end of the lane
        gap = np.where(hit, e[2] - front, np.inf)
        rest = np.where(hit, e[3:6], self._sentinel[1:])  # speed, owner, extra
        for f_lane, extra in ((n1, ahead), (n2, ahead + self._len_x[n1])):
            g = extra + F[0, f_lane]
            nearer = g < gap
            gap = np.where(nearer, g, gap)
            rest = np.where(nearer, F[1:, f_lane], rest)
        lv, lo, ex = rest
        # a car changing lane also keeps behind what is ahead on the lane it leaves
        ch = self._ghosts  # as _entities found them
        if len(ch):
            o = self.origin[ch]
            sm = self._beside(lane[ch], o, s[ch])
            j = np.searchsorted(E[0], o * _KEY + sm, side="right")
            e = E[:, np.minimum(j, n_e - 1)]
            g2 = np.where((e[1] == o) & (j < n_e) & (e[4] != ch), e[2] - sm - self.half[ch], np.inf)
            better = g2 < gap[ch]
            gap[ch] = np.where(better, g2, gap[ch])
            lv[ch] = np.where(better, e[3], lv[ch])
            lo[ch] = np.where(better, e[4], lo[ch])
            ex[ch] = np.where(better, e[5], ex[ch])
        return gap, lv, lo.astype(np.int64), ex

    # -- one decision interval --------------------------------------------------------------

    def update(self, T: float, ugv: Box | None = None, stops: Sequence[tuple[int, float]] = ()):
        """Advance every car by ``T`` seconds. ``ugv``: the controlled car's box and
        velocity; ``stops``: ``(lane, s)`` marks to stop before (occupied crosswalks)."""
        self._interval = T
        if self.n == 0:
            self.time += T
            return
        drive = self.state == DRIVING
        E, F = self._entities(drive, ugv, stops)
        move = drive & ~self.frozen
        entry = self._entry()
        self._junctions(move, F, entry)
        gap, lv, lo, ex = self._leaders(E, F)
        a, stop = self._accelerations(gap, lv, ex, entry[0])
        a = self._lane_changes(move, a, E)
        heading = np.nonzero(move & (self.spot >= 0) & (self.man == NONE))[0]
        before = self._to_spot(heading)
        self._integrate(move, a, gap, lv, lo, stop, T)
        if len(heading):
            self._start_parking(heading, before)
        self.time += T
        self.updates += 1
        if self.spots and self.updates % max(1, int(round(2.0 / T))) == 0:
            self._turnover(E)  # every 2 s
        self._poses()

    def _accelerations(self, gap, lv, ex, entry):
        p = self.driver
        lane, v = self.lane, self.v
        front = self.s + self.half
        n1 = self.next1
        # desired speed: the car's own, capped by this lane's curves and, when it must
        # start braking for them, the next lane's
        want = np.minimum(self.v0, self._curve_x[lane])
        cap1 = self._curve_x[n1]
        to_end = self._len_x[lane] - front
        brake = (v * v - np.minimum(cap1, v) ** 2) * (0.5 / p.decel) + 5.0
        want = np.where(to_end < brake, np.minimum(want, cap1), want)
        manoeuvre = (self.man == PULL_OUT) | (self.man == PARK_IN)
        want = np.where(manoeuvre, np.minimum(want, PARKING_SPEED), want)
        # stop marks: the lane's end before an ungranted junction (a car in a junction
        # is granted only up to its exit lane), a parking spot
        stop = np.where(self.granted & ~self._junction_x[lane], np.inf, entry - 0.3)
        parking = np.nonzero((self.spot >= 0) & (self.state == DRIVING))[0]
        if len(parking):
            to_spot = self._to_spot(parking)
            stop[parking] = np.minimum(stop[parking], to_spot)
            # a car about to park slows to parking speed
            near = parking[to_spot < 2 * MAX_PARK_IN]
            want[near] = np.minimum(want[near], PARKING_SPEED)
        # follow whichever comes first: the leader (at its standstill distance) or the mark
        s0 = p.min_gap + ex
        mark = stop - 0.3 < gap - s0
        a = idm_accel(
            v,
            want,
            np.where(mark, stop, gap),
            np.where(mark, v, v - lv),
            p,
            np.where(mark, 0.3, s0),
        )
        return a, stop

    def _entry(self) -> tuple[np.ndarray, np.ndarray]:
        """Per car: the distance from its front to the next junction entry on its route
        within two lanes (inf: none), and whether that entry is after the next lane (a
        short lane in between). For a car in a junction, the entry of the next junction
        past the lane it exits onto: its grant ends at that lane, so however short the
        lane, it stops there unless granted again."""
        lane, n1, n2 = self.lane, self.next1, self.next2
        jx = self._junction_x
        outside = ~jx[lane]
        to_end = self._len_x[lane] - self.s - self.half
        first = outside & jx[n1]
        second = ~jx[n1] & jx[n2]
        dist = np.where(first, to_end, np.where(second, to_end + self._len_x[n1], np.inf))
        return dist, second

    def _junctions(self, move: np.ndarray, F: np.ndarray, entry) -> None:
        """Grant junction chains first come first served (see the module docstring)."""
        net = self.net
        to_end, second = entry
        # don't block the box: a car not yet in the junction whose exit has filled up
        # gives its grant back while it can still stop comfortably
        pending = self.granted & move & ~self._junction_x[self.lane] if self.granted.any() else ()
        for i in np.nonzero(pending)[0].tolist() if len(pending) else ():
            e = int(self.exit_of[i])
            if e < 0:
                continue
            need = self.exit_count[e] * (self.length[i] + 3.0)
            if F[0, e] < need and to_end[i] > self.v[i] ** 2 / (2 * self.driver.decel) + 0.5:
                self._revoke(i)
        reach = np.maximum(self.v * self.v * (0.5 / self.driver.decel) + 6.0, 10.0)
        ask = move & ~self.granted & (to_end < reach)
        cars = np.nonzero(ask)[0]
        if len(cars) == 0:
            return
        self.request[cars] = np.minimum(self.request[cars], self.time)
        order = cars[np.lexsort((cars, self.request[cars]))]
        conflict = net.conflict_bits
        blocked = self._blocking()  # lanes the granted cars' remaining paths conflict with
        waiting = 0  # bits of lanes wanted by older, refused requests
        for i in order.tolist():
            chain, exit_lane = [], -1
            for b in self.route[i][2 if second[i] else 1 :]:
                if net.junction[b]:
                    chain.append(b)
                else:
                    exit_lane = b
                    break
            mine = conf = 0
            for b in chain:
                mine |= 1 << b
                conf |= conflict[b]
            ok = not (mine & blocked) and not ((conf | mine) & waiting)
            if ok and exit_lane >= 0:
                need = (self.exit_count[exit_lane] + 1) * (self.length[i] + 3.0)
                ok = F[0, exit_lane] >= need
            if not ok:
                waiting |= mine
                continue
            self.granted[i] = True
            self.held[i] = list(chain)
            for b in chain:
                self.held_count[b] += 1
            blocked |= conf
            self.exit_of[i] = exit_lane
            if exit_lane >= 0:
                self.exit_count[exit_lane] += 1

    def _blocking(self) -> int:
        """Bits of the lanes no car may enter now: those conflicting with the rest of a
        granted car's junction path (a conflict zone it has passed no longer counts)."""
        net = self.net
        bits = 0
        for i in np.nonzero(self.granted)[0].tolist():
            lane = int(self.lane[i])
            for b in self.held[i]:
                if b == lane:
                    bits |= net.conflict_until(b, float(self.s[i] - self.half[i]))
                else:
                    bits |= net.conflict_bits[b]
        return bits

    def _revoke(self, i: int) -> None:
        for b in list(self.held[i]):
            self._release(i, b)
        if self.exit_of[i] >= 0:
            self.exit_count[self.exit_of[i]] -= 1
            self.exit_of[i] = -1
        self.granted[i] = False

    def _release(self, i: int, lane: int) -> None:
        self.held[i].remove(lane)
        self.held_count[lane] -= 1

    def _lane_changes(self, move: np.ndarray, a: np.ndarray, E: np.ndarray) -> np.ndarray:
        """MOBIL for this interval's share of the cars; returns the new accelerations."""
        net, p = self.net, self.driver
        per = max(1, int(round(2.0 / self._interval)))  # each car every 2 s
        lane = self.lane
        cand = move & self._has_side[lane] & (self.man == NONE) & ~self.granted
        cand &= (self.spot < 0) & (self.s > 5.0) & (self._len_x[lane] - self.s > 25.0)
        cand &= (self._arange + self.updates) % per == 0
        if not cand.any():
            return a
        keys, n_e = E[0].tolist(), E.shape[1]
        for i in np.nonzero(cand)[0].tolist():
            best = None
            li = int(lane[i])
            vi = float(self.v[i])
            half = float(self.half[i])
            for side, target in ((1, int(net.left[li])), (-1, int(net.right[li]))):
                if target < 0 or not self.live[target]:
                    continue
                st = float(net.beside(li, target, float(self.s[i])))
                j = bisect.bisect_right(keys, target * _KEY + st)
                if j < n_e and E[1, j] == target:
                    gap_l, v_l = E[2, j] - (st + half), E[3, j]
                else:
                    gap_l, v_l = math.inf, 0.0
                if gap_l < 1.0:
                    continue
                a_f = a_f_new = 0.0
                f = j - 1
                if f >= 0 and E[1, f] == target:
                    fo = int(E[4, f])
                    if fo < 0:
                        continue  # a static obstacle or the UGV just behind
                    gap_f = (st - half) - (E[2, f] + 2 * self.half[fo])
                    vf = float(self.v[fo])
                    if gap_f < max(2.0, 2.0 * (vf - vi) * self._interval + 1.0):
                        continue
                    a_f = float(a[fo])
                    a_f_new = idm_scalar(vf, float(self.v0[fo]), gap_f, vf - vi, p)
                want = min(float(self.v0[i]), float(net.curve_speed[target]))
                a_new = idm_scalar(vi, want, gap_l, vi - v_l, p)
                if mobil_change(float(a[i]), a_new, a_f, a_f_new, p):
                    gain = a_new - float(a[i])
                    if best is None or gain > best[0]:
                        best = (gain, side, target, st, a_new)
            if best is None:
                continue
            _, side, target, st, a_new = best
            self.origin[i] = li
            self.lane[i], self.s[i] = target, st
            self.man[i] = CHANGE
            self.man_d0[i] = -side * (net.width[li] + net.width[target]) / 2
            self.man_x[i] = 0.0
            self.man_len[i] = max(10.0, 3.0 * vi)
            self.route[i] = [target]
            self._extend(i)
            self.request[i] = np.inf
            a[i] = a_new
        return a

    _interval = 0.5  # s, the caller's decision interval (sets MOBIL's stagger)

    def _integrate(self, move, a, gap, lv, lo, stop, T: float) -> None:
        v = self.v
        v_new = v + a * T
        with np.errstate(divide="ignore", invalid="ignore"):
            ds = np.where(v_new >= 0.0, 0.5 * (v + v_new) * T, v * v / np.maximum(-2 * a, 1e-9))
        v_new = np.maximum(v_new, 0.0)
        ds = np.minimum(ds, np.maximum(stop - 0.05, 0.0))
        ds = np.where(move, ds, 0.0)
        # never into the leader: cars keep behind their leader's new position
        car = lo >= 0
        lead = np.maximum(lo, 0)
        fixed = gap + np.where(car, 0.0, lv * T) - 0.2
        room = np.where(car, gap + ds[lead] - 0.2, fixed)
        new = np.minimum(ds, np.maximum(room, 0.0))
        for _ in range(4):
            if not (new < ds).any():
                break
            ds = new
            room = np.where(car, gap + ds[lead] - 0.2, fixed)
            new = np.minimum(ds, np.maximum(room, 0.0))
        ds = new
        squeezed = ds < 0.5 * (v + v_new) * T - 1e-9
        self.v = np.where(move, np.where(squeezed, np.minimum(v_new, ds / T), v_new), 0.0)
        self.s = self.s + ds
        self.man_x = self.man_x + ds
        done = (self.man != NONE) & (self.man != PARK_IN) & (self.man_x >= self.man_len)
        if done.any():
            self.man[done] = NONE
            self.origin[done] = -1
        over = np.nonzero(move & (self.s >= self._len_x[self.lane]))[0]
        for i in over.tolist():
            self._advance_lane(i)

    def _advance_lane(self, i: int) -> None:
        net = self.net
        while self.s[i] >= net.length[self.lane[i]] and len(self.route[i]) > 1:
            old = int(self.lane[i])
            self.s[i] -= net.length[old]
            if old in self.held[i]:
                self._release(i, old)
            self.route[i].pop(0)
            new = self.route[i][0]
            self.prev_lane[i] = old
            self.lane[i] = new
            if not net.junction[new]:
                if self.exit_of[i] >= 0:
                    self.exit_count[self.exit_of[i]] -= 1
                    self.exit_of[i] = -1
                self.granted[i] = False
                self.request[i] = np.inf
                for h in list(self.held[i]):
                    self._release(i, h)
            elif not self.granted[i]:  # entered a junction it did not ask for (a spawn)
                self.granted[i] = True
                self.held[i].append(new)
                self.held_count[new] += 1
            self._extend(i)
        self.s[i] = min(self.s[i], net.length[self.lane[i]])

    # -- parking turnover -------------------------------------------------------------------

    def _turnover(self, E: np.ndarray) -> None:
        t = self.time
        # parking: a car due to park takes a free spot ahead on its lane or the next
        due = np.nonzero(
            (self.state == DRIVING)
            & (self.park_time <= t)
            & (self.spot < 0)
            & (self.man == NONE)
            & ~self.granted
            & ~self.frozen
        )[0]
        for i in due.tolist():
            self._find_spot(i)
        going = np.nonzero((self.state == DRIVING) & (self.man == PARK_IN))[0]
        for i in going.tolist():
            spot = self.spots[self.spot[i]]
            if abs(self.s[i] - spot.s) < 0.5 and self.v[i] < 0.5 and self.lane[i] == spot.lane:
                self.state[i] = PARKED
                self.man[i] = NONE
                self.v[i] = 0.0
                self.s[i] = spot.s
                self.parked_pose[i] = spot.pose(self.width[i])
                spot.occupant, spot.reserved = i, -1
                self.park_time[i] = np.inf
                self.depart_time[i] = t + float(self.rng.uniform(20.0, 120.0))
        # departures
        leave = np.nonzero((self.state == PARKED) & (self.depart_time <= t) & ~self.frozen)[0]
        for i in leave.tolist():
            self._pull_out(i, E)

    def _to_spot(self, idx: np.ndarray) -> np.ndarray:
        """Distance along the route from each car's centre to its reserved spot (inf:
        not on this lane or the next)."""
        out = np.full(len(idx), np.inf)
        for k, i in enumerate(idx.tolist()):
            spot = self.spots[self.spot[i]]
            if self.lane[i] == spot.lane:
                out[k] = spot.s - self.s[i]
            elif self.next1[i] == spot.lane:
                out[k] = self.net.length[self.lane[i]] - self.s[i] + spot.s
        return out

    def _start_parking(self, idx: np.ndarray, before: np.ndarray) -> None:
        """Cars ``idx`` that came within :data:`MANEUVER_LENGTH` of their spot in this
        interval (``before``: their distance at its start) begin moving aside. The move
        is laid out from where each stood at the interval's start, so that the car
        leaves its lane's centre exactly there (no sideways jump between decisions)."""
        after = self._to_spot(idx)
        for i, d0, d1 in zip(idx.tolist(), before.tolist(), after.tolist()):
            if d1 > MANEUVER_LENGTH:
                continue
            spot = self.spots[self.spot[i]]
            self.man[i] = PARK_IN
            self.man_len[i] = min(max(d0, MANEUVER_LENGTH), MAX_PARK_IN)
            self.man_x[i] = self.man_len[i] - d1
            d = spot.offset(self.width[i])
            end = self._kerb_end_pose(spot.lane, spot.s, d, 1.0, self.half[i])
            self.man_fix[i] = _pose_delta(spot.pose(self.width[i]), end)

    def _find_spot(self, i: int) -> None:
        net = self.net
        lane, n1 = int(self.lane[i]), int(self.next1[i])
        room = self.v[i] ** 2 / (2 * self.driver.decel) + MANEUVER_LENGTH + 2.0
        best, best_d = -1, np.inf
        for k, sp in enumerate(self.spots):
            if sp.lane < 0 or sp.occupant >= 0 or sp.reserved >= 0:
                continue
            if sp.lane == lane:
                d = sp.s - self.s[i]
            elif sp.lane == n1 and not net.junction[n1]:
                d = net.length[lane] - self.s[i] + sp.s
            else:
                continue
            if room <= d < best_d:
                best, best_d = k, d
        if best >= 0:
            self.spots[best].reserved = i
            self.spot[i] = best
            # the route must pass the spot's lane: it is this lane or the next one
            self.man_d0[i] = self.spots[best].offset(self.width[i])

    def _pull_out(self, i: int, E: np.ndarray) -> None:
        spot = self.spots[self.spot[i]]
        if spot.lane < 0:
            self.depart_time[i] = np.inf
            return
        lane, s, L = spot.lane, spot.s, self.length[i]
        e_back, e_v, e_owner = E[2], E[3], E[4]
        e_front = e_back + np.where(
            e_owner >= 0, 2 * self.half[np.maximum(e_owner, 0).astype(np.int64)], 1.0
        )
        on = (E[1] == lane) & (e_owner != i)
        beside = on & (e_back < s + MANEUVER_LENGTH + L) & (e_front > s - L - 2.0)
        behind = on & (e_front <= s - L - 2.0)
        arrive = (s - L / 2 - e_front[behind]) / np.maximum(e_v[behind], 0.1)
        if beside.any() or (behind.any() and arrive.min() < 5.0):
            self.depart_time[i] = self.time + 1.0  # look again in a second
            return
        self.state[i] = DRIVING
        self.lane[i], self.s[i], self.v[i] = lane, s, 0.0
        self.man[i] = PULL_OUT
        self.man_d0[i] = d = spot.offset(self.width[i])
        self.man_x[i] = 0.0
        self.man_len[i] = MANEUVER_LENGTH
        start = self._kerb_end_pose(lane, s, d, -1.0, self.half[i])
        self.man_fix[i] = _pose_delta(self.parked_pose[i], start)
        self.depart_time[i] = np.inf
        spot.occupant = -1
        self.spot[i] = -1
        self.route[i] = [lane]
        self._extend(i)

    # -- poses ------------------------------------------------------------------------------

    def _lateral(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Lateral offset (left +) and its slope along the lane, per car."""
        return lateral_path(self.man[idx], self.man_x[idx], self.man_len[idx], self.man_d0[idx])

    def _poses(self) -> None:
        drive = np.nonzero(self.state == DRIVING)[0]
        if len(drive):
            man = self.man[drive]
            if (man != NONE).any():
                d, slope = self._lateral(drive)
                end = np.where(man == PULL_OUT, -1.0, np.where(man == PARK_IN, 1.0, 0.0))
                x, y, h = self._kerb_end_pose(self.lane[drive], self.s[drive], d, end,
                                              self.half[drive], slope)  # fmt: skip
                # blend from / into the exact parked pose (the lane's curve makes the
                # path's ends differ from it by centimetres)
                u = smoothstep(self.man_x[drive] / np.maximum(self.man_len[drive], 1e-6))
                w = np.where(man == PULL_OUT, 1.0 - u, np.where(man == PARK_IN, u, 0.0))
                fix = self.man_fix[drive] * w[:, None]
                x, y, h = x + fix[:, 0], y + fix[:, 1], h + fix[:, 2]
            else:
                x, y, h = self.net.paths.pose(self.lane[drive], self.s[drive])
            self.x[drive], self.y[drive], self.yaw[drive] = x, y, h
        park = np.nonzero(self.state == PARKED)[0]
        if len(park):
            self.x[park], self.y[park], self.yaw[park] = self.parked_pose[park].T

    def _kerb_end_pose(self, lane, s, d, end, half, slope=0.0):
        """The pose of a car whose centre is at arc length ``s`` when the lateral path
        ``d`` (with ``slope``) is that of its rear (``end`` -1: pulling out), its front
        (+1: parking) or its centre (0: changing lane). The end nearest the kerb follows
        the path and the body pivots about it, so a car moving off or onto the kerb line
        never swings a corner over it."""
        ref = np.asarray(end, float) * half
        x, y, h = self.net.paths.pose(np.atleast_1d(lane), np.atleast_1d(s + ref),
                                      np.atleast_1d(np.asarray(d, float)))  # fmt: skip
        h = h + np.arctan(slope)
        return x - ref * np.cos(h), y - ref * np.sin(h), h

    def resync(self, i: int, x: float, y: float) -> None:
        """Put car ``i`` where its body stands (after a collision stopped it), at rest."""
        self.v[i] = 0.0
        if self.state[i] != DRIVING:
            return
        lane = int(self.lane[i])
        p = self.net.paths
        _, s, lateral, _, _ = p.project((x, y), np.arange(p.offset[lane], p.offset[lane + 1] - 1))
        self.s[i] = float(s[int(np.argmin(np.abs(lateral)))])
        self._poses()

    # -- queries ---------------------------------------------------------------------------

    def arrival(self, lane, s_enter, s_exit) -> tuple[np.ndarray, np.ndarray]:
        """For lane stretches ``(lane, s_enter, s_exit)`` (arrays of M) and every car
        (N): ``(M, N)`` distances its front must travel along its route to reach
        ``s_enter`` (-1: it is on the stretch; inf: not on its way within two lanes or
        not driving), and ``(N,)`` speeds."""
        lane = np.asarray(lane)[:, None]
        a = np.asarray(s_enter, float)[:, None]
        b = np.asarray(s_exit, float)[:, None]
        front = self.s + self.half
        rem = self._len_x[self.lane] - front
        d = np.where(self.next1 == lane, rem + a, np.inf)
        d = np.where(self.next2 == lane, rem + self._len_x[self.next1] + a, d)
        on = self.lane == lane
        d = np.where(
            on, np.where(front < a, a - front, np.where(self.s - self.half <= b, -1.0, np.inf)), d
        )
        d[:, self.state != DRIVING] = np.inf
        return d, self.v * ~self.frozen

    def vehicle(self, i: int, x=None, y=None, yaw=None) -> Vehicle:
        """Car ``i`` as a drawable :class:`Vehicle` (at its model pose unless given)."""
        return Vehicle(
            x=float(self.x[i] if x is None else x),
            y=float(self.y[i] if y is None else y),
            yaw=float(self.yaw[i] if yaw is None else yaw),
            length=float(self.length[i]),
            width=float(self.width[i]),
            height=float(self.height[i]),
            color=self.colors[i],
            color_name=self.color_names[i],
            kind=self.kinds[i],
            id=self.ids[i],
        )
