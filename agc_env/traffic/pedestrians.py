"""Pedestrians on the walkway network: walking, keeping right, queueing, crossing.

Each pedestrian is a row of numpy arrays (walkway edge, arc length, walking direction
along the edge, speed, ...); :meth:`Crowd.update` moves all of them by one decision
interval:

- they walk at their own pace (1.1-1.6 m/s), to the right of the walkway's centreline
  by 0.7-1.1 m where the walkway is wide enough (so two walking towards each other
  pass), stepping around street trees;
- they stop behind a pedestrian walking their way less than 1 m ahead, and for the UGV
  or a car less than a metre in front of them;
- at a node they take another edge at random (a crossing with :data:`CROSS_CHANCE`),
  turning back only at dead ends;
- at the kerb of a crossing they take turns with the cars: onto an empty crosswalk
  they step only when every car on the lanes through it could stop comfortably before
  it (distance > v^2 / (2 * 3 m/s^2) + 4 m), no car is already waiting at it, and the
  UGV is neither near (8 m) nor approaching within 30 m; onto an occupied one they join
  within :data:`GROUP_WINDOW` s of the first. While anyone is on a crosswalk the cars
  stop before it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from agc_env.town.model import Vehicle
from agc_env.traffic.cars import Box, Fleet
from agc_env.traffic.walkways import WalkNetwork

WALK, WAIT, CROSS = 0, 1, 2
CROSS_CHANCE = 0.4
KERB_WAIT = 0.4  # m before the kerb where a waiting pedestrian stands
STOP_DECEL = 3.0  # m/s^2 a car must be able to stop with for a pedestrian to cross
GROUP_WINDOW = 4.0  # s after the first pedestrian steps onto a crosswalk others may join
BODY_RADIUS = 0.3  # m
BUILDS = ((1.58, 0.44), (1.68, 0.47), (1.76, 0.5), (1.86, 0.53))
"""Heights and shoulder widths of the pedestrians (m), drawn uniformly."""
PASS_TREE = 0.65  # m between a trunk's centre and a passing pedestrian's
SHIRTS = (
    (200, 40, 40), (40, 70, 150), (235, 235, 230), (30, 30, 34), (60, 120, 60),
    (230, 190, 60), (130, 60, 130), (200, 110, 40), (120, 125, 130), (90, 160, 200),
)  # fmt: skip


class Crowd:
    """The pedestrians of one episode (see the module docstring).

    Args:
        walk: the town's walkways.
        rng: the pedestrian stream (:func:`agc_env.seeding.stream`).
        n: how many.
        crossing_lanes: per walkway edge, the ``(lane, s_enter, s_exit)`` lane stretches
            its crosswalk covers (empty for edges that cross nothing).
        avoid: the UGV's start box: nobody spawns within 4 m of it.
        closed: walkway edges nobody may use (a crossing blocked by a parked truck).
    """

    def __init__(
        self,
        walk: WalkNetwork,
        rng: np.random.Generator,
        n: int,
        crossing_lanes: Sequence[Sequence[tuple[int, float, float]]] = (),
        avoid: Box | None = None,
        closed: Sequence[int] = (),
    ):
        self.walk = walk
        self.rng = rng
        self.crossing_lanes = [list(c) for c in crossing_lanes] or [[] for _ in range(len(walk))]
        self.closed = set(int(e) for e in closed)
        paths = walk.paths
        if paths is None or len(walk) == 0:
            n = 0
        self.n = n
        self.edge = np.zeros(n, np.int64)
        self.s = np.zeros(n)
        self.dir = np.ones(n)
        self.v0 = rng.uniform(1.1, 1.6, size=n)
        self.v = self.v0.copy()
        self.offset = rng.uniform(0.7, 1.1, size=n)
        build = rng.integers(len(BUILDS), size=n)
        self.height = np.array([BUILDS[k][0] for k in build], float)
        self.width = np.array([BUILDS[k][1] for k in build], float)
        self.state = np.full(n, WALK, np.int8)
        self.frozen = np.zeros(n, bool)
        self.colors = [SHIRTS[int(k)] for k in rng.integers(len(SHIRTS), size=n)]
        self.x = np.zeros(n)
        self.y = np.zeros(n)
        self.yaw = np.zeros(n)
        self.time = 0.0
        self._opened: dict[int, float] = {}  # crosswalk -> when its current group started
        self._verdicts: dict[int, bool] = {}
        # per walkway edge: its crossing's kerbs (NaN: no crossing), crosswalk, centre
        cr = walk.crossings
        self._road_in = np.array([c.road_in if c else np.nan for c in cr] + [np.nan])
        self._road_out = np.array([c.road_out if c else np.nan for c in cr] + [np.nan])
        self._crosswalk = np.array([c.crosswalk if c else -1 for c in cr] + [-1], np.int64)
        self._centre = {
            e: walk.paths.pose(np.array([e]), np.array([walk.paths.length[e] / 2]))[:2]
            for e, c in enumerate(cr)
            if c is not None
        }
        self._centre = {e: (float(x[0]), float(y[0])) for e, (x, y) in self._centre.items()}
        self._lanes_of = {  # per crossing edge: its lanes, entry and exit arc lengths
            e: tuple(np.array(col, dtype=t) for col, t in zip(zip(*c), (np.int64, float, float)))
            for e, c in enumerate(self.crossing_lanes)
            if c
        }
        trunk = walk.trunk
        self._tree_near = (
            np.isfinite(trunk[:, 0]) | np.isfinite(np.roll(trunk[:, 0], -1))
            if len(trunk)
            else np.zeros(0, bool)
        )
        if n:
            self._spawn(avoid)
        self._poses()

    def _spawn(self, avoid: Box | None) -> None:
        walk, rng = self.walk, self.rng
        length = walk.paths.length
        usable = np.array([
            e not in self.closed and walk.crossings[e] is None and length[e] > 2.0
            for e in range(len(walk))
        ])  # fmt: skip
        if not usable.any():
            usable = length > 2.0
        cand = np.nonzero(usable)[0]
        weights = length[cand] / length[cand].sum()
        placed: list[tuple[float, float]] = []
        for i in range(self.n):
            for _attempt in range(60):
                e = int(cand[rng.choice(len(cand), p=weights)])
                s = float(rng.uniform(0.5, length[e] - 0.5))
                d = 1.0 if rng.random() < 0.5 else -1.0
                x, y, _ = walk.paths.pose(np.array([e]), np.array([s]))
                x, y = float(x[0]), float(y[0])
                if any((x - a) ** 2 + (y - b) ** 2 < 1.5**2 for a, b in placed):
                    continue
                if avoid is not None and np.hypot(x - avoid.x, y - avoid.y) < 4.0 + avoid.length:
                    continue
                self.edge[i], self.s[i], self.dir[i] = e, s, d
                placed.append((x, y))
                break

    # -- one decision interval --------------------------------------------------------------

    def stops(self) -> list[tuple[int, float]]:
        """``(lane, s)`` marks the cars must stop before: the crosswalks someone is on."""
        out = []
        for e in set(self.edge[self.state == CROSS].tolist()):
            out.extend((lane, a) for lane, a, _ in self.crossing_lanes[e])
        return out

    def update(self, T: float, ugv: Box | None = None, fleet: Fleet | None = None) -> None:
        """Advance every pedestrian by ``T`` seconds."""
        if self.n == 0:
            return
        self.time += T
        move = ~self.frozen
        blocked = self._blocked(ugv, fleet)
        self._kerbs(ugv, fleet, T)
        v = np.where(blocked | (self.state == WAIT) | ~move, 0.0, self.v0)
        self.v = v
        self.s = self.s + self.dir * v * T
        length = self.walk.paths.length
        for i in np.nonzero((self.s < 0.0) | (self.s > length[self.edge]))[0].tolist():
            self._next_edge(i)
        self._poses()

    def _blocked(self, ugv: Box | None, fleet: Fleet | None) -> np.ndarray:
        """Who has a pedestrian walking their way less than 1 m ahead on their walkway
        edge, or the UGV or a car just ahead (cars only matter on crossings)."""
        # pedestrians in order along each (edge, direction): the next one is ahead
        group = self.edge * 2 + (self.dir > 0)
        pos = self.s * self.dir
        order = np.lexsort((pos, group))
        g, p = group[order], pos[order]
        gap = np.append(np.where(g[1:] == g[:-1], p[1:] - p[:-1], np.inf), np.inf)
        blocked = np.empty(self.n, bool)
        blocked[order] = gap < 1.0
        px = self.x + 0.8 * np.cos(self.yaw)
        py = self.y + 0.8 * np.sin(self.yaw)
        if ugv is not None:
            dx, dy = px - ugv.x, py - ugv.y
            c, s = math.cos(ugv.yaw), math.sin(ugv.yaw)
            blocked |= (np.abs(dx * c + dy * s) < ugv.length / 2 + 0.5) & (
                np.abs(dy * c - dx * s) < ugv.width / 2 + 0.5
            )
        on_road = np.nonzero(self.state != WALK)[0]
        if fleet is not None and fleet.n and len(on_road):
            c, s = np.cos(fleet.yaw), np.sin(fleet.yaw)
            dx = px[on_road, None] - fleet.x
            dy = py[on_road, None] - fleet.y
            inside = (np.abs(dx * c + dy * s) < fleet.half + 0.5) & (
                np.abs(dy * c - dx * s) < fleet.width / 2 + 0.5
            )
            blocked[on_road] |= inside.any(axis=1)
        return blocked

    def _kerbs(self, ugv: Box | None, fleet: Fleet | None, T: float) -> None:
        """Wait at or commit to crossings; finish crossings."""
        self._verdicts: dict[int, bool] = {}  # crosswalk -> clear of cars, this interval
        d = self.dir
        for i in np.nonzero(self.state != WALK)[0].tolist():
            e = int(self.edge[i])
            if self.state[i] == CROSS:
                far = self._road_out[e] if d[i] > 0 else self._road_in[e]
                if (far - self.s[i]) * d[i] < 0.0:
                    self.state[i] = WALK
            elif self._safe(e, ugv, fleet, T):
                self.state[i] = CROSS
        kerb = np.where(d > 0, self._road_in[self.edge], self._road_out[self.edge])
        to_kerb = (kerb - self.s) * d  # NaN off crossings
        near = (self.state == WALK) & (to_kerb >= 0.0) & (to_kerb <= self.v0 * T + KERB_WAIT + 0.2)
        for i in np.nonzero(near)[0].tolist():
            if self._safe(int(self.edge[i]), ugv, fleet, T):
                self.state[i] = CROSS
            else:
                self.state[i] = WAIT
                self.s[i] = kerb[i] - d[i] * KERB_WAIT

    def _safe(self, edge: int, ugv: Box | None, fleet: Fleet | None, T: float) -> bool:
        """Whether a pedestrian may step onto crossing ``edge`` now (and if so, note
        when its crosswalk opened)."""
        cw = int(self._crosswalk[edge])
        crossing = self.state == CROSS
        if crossing.any() and cw in set(self._crosswalk[self.edge[crossing]].tolist()):
            return self.time - self._opened.get(cw, -np.inf) < GROUP_WINDOW
        if cw not in self._verdicts:
            self._verdicts[cw] = self._clear(edge, ugv, fleet, T)
        if not self._verdicts[cw]:
            return False
        self._opened[cw] = self.time
        return True

    def _clear(self, edge: int, ugv: Box | None, fleet: Fleet | None, T: float) -> bool:
        """No car on its way to the crosswalk that could not stop comfortably before it
        (decided one interval late), none already waiting at it, the UGV neither near nor
        approaching."""
        if ugv is not None:
            cx, cy = self._centre[edge]
            dx, dy = cx - ugv.x, cy - ugv.y
            dist = math.hypot(dx, dy)
            speed = math.hypot(ugv.vx, ugv.vy)
            if dist < 8.0 or (dist < 30.0 and speed > 1.0 and dx * ugv.vx + dy * ugv.vy > 0):
                return False
        lanes = self._lanes_of.get(edge)
        if fleet is not None and fleet.n and lanes is not None:
            d, v = fleet.arrival(*lanes)
            stop = v * v / (2 * STOP_DECEL) + v * T + 4.0
            waiting = (d < 8.0) & (v <= 0.3)  # a car stopped at it goes first
            if ((d < 0.0) | ((d < stop) & (v > 0.3)) | waiting).any():
                return False
        return True

    def _next_edge(self, i: int) -> None:
        walk = self.walk
        e = int(self.edge[i])
        length = walk.paths.length
        end = 1 if self.s[i] > length[e] else 0
        over = self.s[i] - length[e] if end else -self.s[i]
        node = int(walk.ends[e, end])
        options = [
            (f, k) for f, k in walk.incident[node] if (f, k) != (e, end) and f not in self.closed
        ]
        if not options:
            self.dir[i] = -self.dir[i]
            self.s[i] = length[e] - over if end else over
            return
        crossing = [o for o in options if walk.crossings[o[0]] is not None]
        plain = [o for o in options if walk.crossings[o[0]] is None]
        pool = crossing if crossing and (not plain or self.rng.random() < CROSS_CHANCE) else plain
        f, k = pool[int(self.rng.integers(len(pool)))] if len(pool) > 1 else pool[0]
        self.edge[i] = f
        self.dir[i] = 1.0 if k == 0 else -1.0
        self.s[i] = min(over, length[f]) if k == 0 else max(length[f] - over, 0.0)
        self.state[i] = WALK

    # -- poses ------------------------------------------------------------------------------

    def _poses(self) -> None:
        if self.n == 0:
            return
        p = self.walk.paths
        k, t = p.locate(self.edge, self.s)
        clear = self.walk.clearance[k]
        room = np.maximum(clear - (BODY_RADIUS + 0.4), 0.0)  # + the grid's quantisation
        d = -self.dir * np.minimum(self.offset, room)  # to the right of the walking direction
        # a tree trunk beside the way: pass it with a body's width to spare, on the side
        # with room for it
        cx, cy, h = p.pose_at(k, t)
        if self._tree_near[k].any():
            tree, _ = self._trunk_offset(k, cx, cy, h)
            close = np.abs(d - tree) < PASS_TREE  # NaN compares False
        else:
            close = None
        if close is not None and close.any():
            right = d >= tree
            same = np.where(right, tree + PASS_TREE, tree - PASS_TREE)
            other = np.where(right, tree - PASS_TREE, tree + PASS_TREE)
            switch = (np.abs(same) > room) & (np.abs(other) <= room)
            d = np.where(close, np.where(switch, other, np.clip(same, -room, room)), d)
        self.x, self.y = cx - d * np.sin(h), cy + d * np.cos(h)
        self.yaw = np.where(self.dir > 0, h, h + np.pi)

    def _trunk_offset(self, k, cx, cy, h) -> tuple[np.ndarray, np.ndarray]:
        """The lateral offset (left +; NaN: none) and the distance along the way of the
        trunk nearest along each pedestrian's way within 2.5 m, from the centreline pose
        ``(cx, cy, h)``."""
        trunk = self.walk.trunk
        c, s = np.cos(h), np.sin(h)
        best_along = np.full(len(k), np.inf)
        lat = np.full(len(k), np.nan)
        for kk in (k, np.minimum(k + 1, len(trunk) - 1)):
            dx, dy = trunk[kk, 0] - cx, trunk[kk, 1] - cy
            along = np.abs(dx * c + dy * s)
            take = (along < 2.5) & (along < best_along)  # NaN compares False
            lat = np.where(take, -dx * s + dy * c, lat)
            best_along = np.where(take, along, best_along)
        return lat, best_along

    def resync(self, i: int, x: float, y: float) -> None:
        """Put pedestrian ``i`` where its body stands (after a collision stopped it)."""
        self.v[i] = 0.0
        p = self.walk.paths
        e = int(self.edge[i])
        _, s, lateral, _, _ = p.project((x, y), np.arange(p.offset[e], p.offset[e + 1] - 1))
        self.s[i] = float(s[int(np.argmin(np.abs(lateral)))])
        self._poses()

    def vehicle(self, i: int, x=None, y=None, yaw=None) -> Vehicle:
        """Pedestrian ``i`` as the cameras' drawable record (kind ``"pedestrian"``)."""
        return Vehicle(
            x=float(self.x[i] if x is None else x),
            y=float(self.y[i] if y is None else y),
            yaw=float(self.yaw[i] if yaw is None else yaw),
            length=0.3,
            width=float(self.width[i]),
            height=float(self.height[i]),
            color=self.colors[i],
            color_name="",
            kind="pedestrian",
            id=f"pedestrian-{i}",
        )
