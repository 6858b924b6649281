"""The lane network cars drive: a town's driving-lane centrelines in their travel direction.

Built once per town from :attr:`Town.centerlines` (OpenDRIVE or procedural alike):

- lanes: the centrelines oriented along their ``direction``, as a :class:`PathSet`;
- successors: the lanes' own links where they join end to start (within 1.5 m), else
  lanes whose start lies at this lane's end with a heading change under 60 degrees;
- neighbours: lanes of the same road and travel direction running side by side
  (centres one lane width apart, same span), where cars may change lanes;
- junction conflicts: two junction lanes conflict when cars on them could touch (their
  centrelines come within :data:`CONFLICT_DISTANCE`: crossing, merging and diverging
  paths); a car enters a junction lane only while no conflicting one is held;
- curve speeds: the speed at which the lateral acceleration in the lane's tightest
  curve stays at :data:`LATERAL_ACCEL`.

:meth:`LaneNetwork.intrusions` finds where an oriented box (a parked truck, the UGV)
reaches into the lanes' corridors, as arc-length ranges per lane.
"""

from __future__ import annotations

import bisect
import functools
import math

import numpy as np

from agc_env.town.graph import pairs_within
from agc_env.town.model import Town, per_town
from agc_env.traffic.paths import PathSet

CONFLICT_DISTANCE = 2.4  # m between junction centrelines below which cars could touch
LATERAL_ACCEL = 2.5  # m/s^2 in curves
MIN_CURVE_SPEED = 3.0  # m/s
CORRIDOR = 1.25  # m either side of a centreline that a car on the lane occupies (+margin)
_LINK = 1.5  # m: lane ends this close are connected


class LaneNetwork:
    """The driving lanes of a town (see the module docstring).

    Attributes:
        paths: the lanes' centrelines in travel direction.
        ids, roads: the centrelines' ids and road ids.
        width: ``(L,)`` lane widths, m. junction: ``(L,)`` bool.
        successors: per lane, the lanes a car may continue on.
        left, right: ``(L,)`` the neighbour lane on that side (-1: none).
        conflicts: ``(L, L)`` bool, between junction lanes; ``conflict_bits``: the same
            rows as Python integers (bit ``j`` set: conflicts with lane ``j``); see also
            :meth:`conflict_until`.
        curve_speed: ``(L,)`` m/s.
    """

    def __init__(self, town: Town):
        cls = [c for c in town.centerlines if len(c.points) >= 2]
        pts = [np.asarray(c.points, float)[:: 1 if c.direction >= 0 else -1] for c in cls]
        keep = [i for i, p in enumerate(pts) if np.hypot(*np.diff(p, axis=0).T).sum() > 0.5]
        cls = [cls[i] for i in keep]
        self.paths = PathSet([pts[i] for i in keep])
        self.ids = [c.id for c in cls]
        self.roads = [c.road for c in cls]
        self.width = np.array([c.width for c in cls], float)
        self.junction = np.array([c.junction for c in cls], bool)
        n = len(cls)
        self.successors = self._link(cls)
        self.predecessors: list[list[int]] = [[] for _ in range(n)]
        for a, succ in enumerate(self.successors):
            for b in succ:
                self.predecessors[b].append(a)
        self.left = np.full(n, -1, np.int64)
        self.right = np.full(n, -1, np.int64)
        self._neighbours()
        self._beside: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
        for a in range(n):  # built now, not mid-episode
            for b in (int(self.left[a]), int(self.right[a])):
                if b >= 0:
                    self.beside(a, b, 0.0)
                    self.beside(b, a, 0.0)
        self.conflicts = self._conflicts()
        self.conflict_bits = [
            sum(1 << int(b) for b in np.nonzero(row)[0]) for row in self.conflicts
        ]
        self.curve_speed = self._curve_speeds()
        self.paths.near_segments(0.0, 0.0)  # build the segment grid now, not mid-episode

    @classmethod
    def for_town(cls, town: Town) -> LaneNetwork:
        """The network of ``town``, built on first use and cached with the town."""
        return _lane_network(town)

    def __len__(self) -> int:
        return len(self.ids)

    @property
    def length(self) -> np.ndarray:
        return self.paths.length

    # -- construction -----------------------------------------------------------------------

    def _ends(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        p = self.paths
        first, last = p.offset[:-1], p.offset[1:] - 1
        start = np.column_stack([p.x[first], p.y[first]])
        end = np.column_stack([p.x[last], p.y[last]])
        return start, end, p.heading[first], p.heading[last]

    def _link(self, cls) -> list[list[int]]:
        index = {c.id: i for i, c in enumerate(cls)}
        start, end, h0, h1 = self._ends()
        out: list[list[int]] = []
        for a, c in enumerate(cls):
            own = [index[s] for s in c.successors if s in index]
            own = [b for b in own if np.hypot(*(end[a] - start[b])) <= _LINK and b != a]
            if not own:  # geometric links: a start at this end, heading within 60 degrees
                d = np.hypot(*(start - end[a]).T)
                turn = np.abs((h0 - h1[a] + math.pi) % (2 * math.pi) - math.pi)
                own = [int(b) for b in np.nonzero((d <= _LINK) & (turn < math.radians(60)))[0]]
                own = [b for b in own if b != a]
            out.append(sorted(set(own)))
        return out

    def _neighbours(self) -> None:
        p = self.paths
        mids = [p.pose(np.array([k]), np.array([p.length[k] / 2])) for k in range(len(self))]
        by_road: dict[str, list[int]] = {}
        for k, road in enumerate(self.roads):
            if not self.junction[k]:
                by_road.setdefault(road, []).append(k)
        for members in by_road.values():
            for a in members:
                best: dict[int, tuple[float, int]] = {}
                xa, ya, ha = (float(v[0]) for v in mids[a])
                for b in members:
                    if b == a:
                        continue
                    spacing = (self.width[a] + self.width[b]) / 2
                    bp, bs, blat, bh, _ = p.project(
                        (xa, ya), np.arange(p.offset[b], p.offset[b + 1] - 1)
                    )
                    i = int(np.argmin(np.abs(blat)))
                    turn = abs((bh[i] - ha + math.pi) % (2 * math.pi) - math.pi)
                    if turn > math.radians(20) or abs(abs(blat[i]) - spacing) > 0.6:
                        continue
                    if abs(p.length[a] - p.length[b]) > 0.25 * max(p.length[a], p.length[b]):
                        continue
                    side = 1 if blat[i] < 0 else -1  # a lies right of b: b is a's left
                    if side not in best or abs(blat[i]) < best[side][0]:
                        best[side] = (abs(blat[i]), b)
                if 1 in best:
                    self.left[a] = best[1][1]
                if -1 in best:
                    self.right[a] = best[-1][1]

    def _conflicts(self) -> np.ndarray:
        """The conflict matrix, and per junction lane where along it each conflict ends
        (:attr:`conflict_until`)."""
        n = len(self)
        out = np.zeros((n, n), bool)
        self._until: dict[int, tuple[list[float], list[int]]] = {}
        junction = np.nonzero(self.junction)[0]
        if len(junction) < 2:
            return out
        samples, owner, arc = [], [], []
        for k in junction:
            xy, s = self.paths.sample(int(k), 0.5)
            samples.append(xy)
            owner.append(np.full(len(xy), k))
            arc.append(s)
        xy, owner, arc = np.concatenate(samples), np.concatenate(owner), np.concatenate(arc)
        i, j = pairs_within(xy, xy, CONFLICT_DISTANCE)
        a, b = owner[i], owner[j]
        other = a != b
        a, b, s_a = a[other], b[other], arc[i[other]]
        out[a, b] = True
        # where on lane a the conflict with lane b ends: its last close sample (+ 1 m)
        for lane in np.unique(a).tolist():
            m = a == lane
            ends: dict[int, float] = {}
            for bb, ss in zip(b[m].tolist(), s_a[m].tolist()):
                ends[bb] = max(ends.get(bb, 0.0), ss + 1.0)
            order = sorted(ends, key=ends.get)
            until = [ends[bb] for bb in order]
            masks = [0] * (len(order) + 1)
            for k in range(len(order) - 1, -1, -1):
                masks[k] = masks[k + 1] | (1 << order[k])
            self._until[lane] = (until, masks)
        return out

    def conflict_until(self, lane: int, rear: float) -> int:
        """Bits of the lanes a car on junction lane ``lane`` still conflicts with when its
        rear is at arc length ``rear``: those whose conflict zone it has not passed."""
        hit = self._until.get(lane)
        if hit is None:
            return 0
        until, masks = hit
        return masks[bisect.bisect_right(until, rear)]

    def _curve_speeds(self) -> np.ndarray:
        out = np.empty(len(self))
        for k in range(len(self)):
            _, s = self.paths.sample(k, 1.0)
            _, _, h = self.paths.pose(np.full(len(s), k), s)
            if len(s) < 4:
                out[k] = np.inf
                continue
            win = min(3, len(s) - 1)
            kappa = np.abs(h[win:] - h[:-win]) / np.maximum(s[win:] - s[:-win], 1e-6)
            top = float(kappa.max())
            out[k] = max(math.sqrt(LATERAL_ACCEL / top), MIN_CURVE_SPEED) if top > 1e-4 else np.inf
        return out

    # -- queries ---------------------------------------------------------------------------

    def live(self, blocked=()) -> np.ndarray:
        """``(L,)`` bool: the lanes from which a car can drive on for ever (they reach a
        cycle of the network) without entering ``blocked`` lanes or a dead end."""
        n = len(self)
        skip = {int(b) for b in blocked}
        succ = [
            [] if a in skip else [b for b in s if b not in skip]
            for a, s in enumerate(self.successors)
        ]
        comp = _strong_components(succ)
        size = np.bincount(comp, minlength=int(comp.max()) + 1 if n else 0)
        out = np.zeros(n, bool)
        for a in range(n):
            if a not in skip and (size[comp[a]] > 1 or a in succ[a]):
                out[a] = True
        pred: list[list[int]] = [[] for _ in range(n)]
        for a, s in enumerate(succ):
            for b in s:
                pred[b].append(a)
        todo = list(np.nonzero(out)[0])
        while todo:
            b = todo.pop()
            for a in pred[b]:
                if not out[a]:
                    out[a] = True
                    todo.append(a)
        return out

    def crossings(self, polygon: np.ndarray) -> list[tuple[int, float, float]]:
        """Lanes passing through ``polygon`` (a crosswalk): ``(lane, s_enter, s_exit)``."""
        poly = np.asarray(polygon, float)
        lo, hi = poly.min(axis=0) - 1.0, poly.max(axis=0) + 1.0
        out = []
        for k in range(len(self)):
            pts = self.paths.points[k]
            if (pts.max(axis=0) < lo).any() or (pts.min(axis=0) > hi).any():
                continue
            xy, s = self.paths.sample(k, 0.25)
            m = inside_polygon(xy, poly)
            if m.any():
                out.append((k, float(s[m].min()), float(s[m].max())))
        return out

    def beside(self, a: int, b: int, s):
        """Arc length(s) on lane ``b`` beside arc length(s) ``s`` of its neighbour ``a``:
        where a car changing from ``a`` to ``b`` (or its trace on ``a``) stands. Lanes
        of one road differ in length where they curve, so this is a projection, not a
        ratio of lengths."""
        table = self._beside.get((a, b))
        if table is None:
            p = self.paths
            xy, s_a = p.sample(a, 1.0)
            k = np.arange(p.offset[b], p.offset[b + 1] - 1)  # b's segments
            k = k[p.inv_step[k] > 0]
            rx, ry = xy[:, :1] - p.x[k], xy[:, 1:] - p.y[k]  # (points, segments)
            t = np.clip((rx * p.dx[k] + ry * p.dy[k]) * p.inv_step[k] ** 2, 0.0, 1.0)
            dist = np.hypot(rx - t * p.dx[k], ry - t * p.dy[k])
            j = np.argmin(dist, axis=1)
            rows = np.arange(len(s_a))
            s_b = p.local_s[k[j]] + t[rows, j] / p.inv_step[k[j]]
            table = self._beside[(a, b)] = (s_a, np.maximum.accumulate(s_b))
        return np.interp(s, *table)

    def still_intrusions(
        self, x: float, y: float, yaw: float, length: float, width: float
    ) -> dict[int, tuple[float, float, float]]:
        """:meth:`intrusions` of a box that never moves (a parked car, a scenario's truck,
        the UGV's start), cached by the box: every episode on the town asks for the same
        ones (don't change the dict)."""
        cache = self.__dict__.setdefault("_still", {})
        key = (float(x), float(y), float(yaw), float(length), float(width))
        hit = cache.get(key)
        if hit is None:
            hit = cache[key] = self.intrusions(*key)
        return hit

    def nearest_per_lane(self, x: float, y: float) -> tuple[np.ndarray, ...]:
        """Each lane's point nearest to ``(x, y)``: ``(lane, s, lateral, heading)`` arrays
        (one entry per lane; a segment whose foot is clamped to its end is never a lane's
        nearest when another is nearer), cached per point (don't change the arrays)."""
        cache = self.__dict__.setdefault("_nearest", {})
        key = (float(x), float(y))
        hit = cache.get(key)
        if hit is None:
            lane, s, lateral, heading, _ = self.paths.project(key)
            order = np.lexsort((np.abs(lateral), lane))
            first = order[np.r_[True, lane[order][1:] != lane[order][:-1]]]
            hit = cache[key] = (lane[first], s[first], lateral[first], heading[first])
        return hit

    def intrusions(
        self,
        x: float,
        y: float,
        yaw: float,
        length: float,
        width: float,
        segments: np.ndarray | None = None,
    ) -> dict[int, tuple[float, float, float]]:
        """Lanes whose corridor (:data:`CORRIDOR` either side of the centreline) an
        oriented box reaches into: ``{lane: (s_min, s_max, heading)}``, the box's extent
        along each and the lane's heading there. ``segments`` limits the search (default:
        every lane segment)."""
        p = self.paths
        k = np.nonzero(p.inv_step > 0)[0] if segments is None else segments
        if len(k) == 0:
            return {}
        # segments within reach of the box at all (distance from its centre)
        ax, ay, dx, dy, inv = p.x[k], p.y[k], p.dx[k], p.dy[k], p.inv_step[k]
        t = np.clip(((x - ax) * dx + (y - ay) * dy) * inv * inv, 0.0, 1.0)
        reach = math.hypot(length / 2, width / 2) + CORRIDOR
        near = np.nonzero(np.hypot(x - (ax + t * dx), y - (ay + t * dy)) < reach)[0]
        if len(near) == 0:
            return {}
        k, ax, ay, dx, dy, inv = k[near], ax[near], ay[near], dx[near], dy[near], inv[near]
        uu, vv = _box_samples(float(length), float(width))
        c, s = math.cos(yaw), math.sin(yaw)
        px = (x + uu * c - vv * s)[:, None]
        py = (y + uu * s + vv * c)[:, None]
        t = np.clip(((px - ax) * dx + (py - ay) * dy) * (inv * inv), 0.0, 1.0)
        ex, ey = px - (ax + t * dx), py - (ay + t * dy)
        hit_p, hit_k = np.nonzero(ex * ex + ey * ey < CORRIDOR * CORRIDOR)
        out: dict[int, tuple[float, float]] = {}
        if len(hit_k) == 0:
            return out
        seg = k[hit_k]
        lane = p.path_of_point[seg]
        along = p.local_s[seg] + t[hit_p, hit_k] / np.maximum(inv[hit_k], 1e-12)
        heading = np.arctan2(dy[hit_k], dx[hit_k])
        for lane_id in set(lane.tolist()):
            m = lane == lane_id
            first = int(np.argmax(m))
            out[lane_id] = (float(along[m].min()), float(along[m].max()), float(heading[first]))
        return out


@functools.lru_cache(maxsize=64)
def _box_samples(length: float, width: float) -> tuple[np.ndarray, np.ndarray]:
    """Sample points of a box in its own frame: every metre along, three across."""
    na = max(2, int(math.ceil(length / 1.0)) + 1)
    uu, vv = np.meshgrid(np.linspace(-length / 2, length / 2, na), [-width / 2, 0.0, width / 2])
    return uu.ravel(), vv.ravel()


def inside_polygon(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd test of points ``(N, 2)`` against a polygon ``(M, 2)``."""
    px, py = points[:, 0][:, None], points[:, 1][:, None]
    ax, ay = poly[:, 0][None], poly[:, 1][None]
    bx, by = np.roll(poly[:, 0], -1)[None], np.roll(poly[:, 1], -1)[None]
    crosses = (ay > py) != (by > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        xi = ax + (py - ay) * (bx - ax) / (by - ay)
    return ((crosses & (px < xi)).sum(axis=1) % 2) == 1


def _strong_components(succ: list[list[int]]) -> np.ndarray:
    """Tarjan's strongly connected components (iterative): a label per node."""
    n = len(succ)
    index = [-1] * n
    low = [0] * n
    on = [False] * n
    comp = np.full(n, -1, np.int64)
    stack: list[int] = []
    counter = 0
    label = 0
    for root in range(n):
        if index[root] >= 0:
            continue
        work = [(root, 0)]
        while work:
            v, i = work.pop()
            if i == 0:
                index[v] = low[v] = counter
                counter += 1
                stack.append(v)
                on[v] = True
            if i < len(succ[v]):
                work.append((v, i + 1))
                w = succ[v][i]
                if index[w] < 0:
                    work.append((w, 0))
                elif on[w]:
                    low[v] = min(low[v], index[w])
                continue
            if low[v] == index[v]:
                while True:
                    w = stack.pop()
                    on[w] = False
                    comp[w] = label
                    if w == v:
                        break
                label += 1
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[v])
    return comp


_lane_network = per_town(LaneNetwork)
