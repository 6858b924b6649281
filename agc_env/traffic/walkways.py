"""The walkway network pedestrians walk: the centrelines of a town's sidewalks and
crosswalks, found from the surfaces themselves.

Built once per town, the same way for every map (OpenDRIVE or procedural):

1. The walkable area, on a 0.5 m grid: the sidewalk polygons and the crosswalks; a
   crosswalk is lengthened along its crossing direction until it meets a sidewalk
   (CARLA's crosswalks stop at the kerb line, short of the pavement, by up to
   :data:`MAX_BRIDGE` m). Building footprints and parked vehicles are cut out of it.
2. Its skeleton (Zhang-Suen thinning), kept where the clearance to any edge or obstacle
   is at least :data:`MIN_CLEARANCE`, so a pedestrian on it touches nothing.
3. The skeleton as a graph: branch points become nodes, the pixel chains between them
   edges (spurs shorter than 4 m dropped, chains simplified within 0.25 m).

An edge that passes over a crosswalk is a *crossing*: the stretch of it off the
sidewalk (``road_in``..``road_out``) is where pedestrians meet cars.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from agc_env.town.model import Town, per_town, rasterize_polygons
from agc_env.traffic.lanes import inside_polygon
from agc_env.traffic.paths import PathSet

RES = 0.5  # m per cell of the walkable grid
MIN_CLEARANCE = 0.6  # m from a skeleton cell centre to the nearest unwalkable cell centre
MAX_BRIDGE = 5.0  # m a crosswalk may be lengthened to reach a sidewalk
SPUR = 4.0  # m: dead-end branches shorter than this are dropped


@dataclass
class Crossing:
    """A walkway edge over a crosswalk: the crosswalk's polygon (index into
    ``town.crosswalks``) and the edge's arc-length span off the sidewalk."""

    crosswalk: int
    road_in: float
    road_out: float


class WalkNetwork:
    """Walkway edges as a :class:`PathSet` plus their graph.

    Attributes:
        paths: the edges.
        ends: ``(E, 2)`` node index at each end of each edge.
        nodes: ``(N, 2)`` node positions.
        incident: per node, ``(edge, end)`` pairs (end 0: the edge starts there).
        crossings: per edge, a :class:`Crossing` or None.
        clearance: ``(points,)`` clearance (m) at each point of ``paths``.
        trunk: ``(points, 2)`` position of a tree trunk beside each point, or NaN.
    """

    def __init__(self, town: Town):
        free, x0, y1 = walkable_area(town)
        clear = cv2.distanceTransform(free.astype(np.uint8), cv2.DIST_L2, 5) * RES
        skeleton = thin(free) & (clear >= MIN_CLEARANCE)
        centres, chains = skeleton_chains(skeleton)
        centres = np.column_stack([x0 + (centres[:, 1] + 0.5) * RES,
                                   y1 - (centres[:, 0] + 0.5) * RES])  # fmt: skip
        polylines, ends = [], []
        for a, b, chain in chains:
            rows, cols = chain[:, 0], chain[:, 1]
            pts = np.column_stack([x0 + (cols + 0.5) * RES, y1 - (rows + 0.5) * RES])
            pts = _simplify(pts, 0.25)
            pts[0], pts[-1] = centres[a], centres[b]  # edges meet exactly at their nodes
            if len(pts) >= 2 and np.hypot(*np.diff(pts, axis=0).T).sum() >= 1.0:
                polylines.append(pts)
                ends.append((a, b))
        used = sorted({n for e in ends for n in e})
        renumber = {n: k for k, n in enumerate(used)}
        self.nodes = centres[used] if used else np.zeros((0, 2))
        self.ends = np.array([(renumber[a], renumber[b]) for a, b in ends], np.int64).reshape(-1, 2)
        nodes = self.nodes
        self.paths = PathSet(polylines) if polylines else None
        self.incident: list[list[tuple[int, int]]] = [[] for _ in range(len(nodes))]
        for e, (a, b) in enumerate(self.ends.tolist()):
            self.incident[a].append((e, 0))
            self.incident[b].append((e, 1))
        self.crossings = [self._crossing(town, e) for e in range(len(polylines))]
        if self.paths is not None:
            p = self.paths
            rows = np.floor((y1 - p.y) / RES).astype(int).clip(0, clear.shape[0] - 1)
            cols = np.floor((p.x - x0) / RES).astype(int).clip(0, clear.shape[1] - 1)
            self.clearance = clear[rows, cols]
            self.trunk = self._trunks(town)
        else:
            self.clearance = np.zeros(0)
            self.trunk = np.zeros((0, 2))

    @classmethod
    def for_town(cls, town: Town) -> WalkNetwork:
        """The network of ``town``, built on first use and cached with the town."""
        return _walk_network(town)

    def __len__(self) -> int:
        return len(self.ends)

    def _trunks(self, town: Town) -> np.ndarray:
        """Per point of :attr:`paths`: the position ``(x, y)`` of the tree trunk nearest
        along the walkway within 2.5 m along and 1.5 m across it, else NaN."""
        p = self.paths
        out = np.full((len(p.x), 2), np.nan)
        if not town.trees:
            return out
        tx = np.array([t.x for t in town.trees])
        ty = np.array([t.y for t in town.trees])
        for k in range(len(p.x)):
            dx, dy = tx - p.x[k], ty - p.y[k]
            near = np.nonzero((np.abs(dx) < 3.0) & (np.abs(dy) < 3.0))[0]
            if len(near) == 0:
                continue
            c, s = np.cos(p.heading[k]), np.sin(p.heading[k])
            along = dx[near] * c + dy[near] * s
            lateral = -dx[near] * s + dy[near] * c
            ok = (np.abs(along) < 2.5) & (np.abs(lateral) < 1.5)
            if ok.any():
                j = near[int(np.argmin(np.where(ok, np.abs(along), np.inf)))]
                out[k] = tx[j], ty[j]
        return out

    def _crossing(self, town: Town, e: int) -> Crossing | None:
        xy, s = self.paths.sample(e, 0.25)
        lo, hi = xy.min(axis=0), xy.max(axis=0)
        for k, cw in enumerate(town.crosswalks):
            poly = np.asarray(cw, float)
            if (poly.max(axis=0) < lo).any() or (poly.min(axis=0) > hi).any():
                continue
            if not inside_polygon(xy, poly).any():
                continue
            off = ~town.on_surface(xy, "sidewalk")
            if not off.any():
                continue
            return Crossing(k, float(s[off].min()), float(s[off].max()))
        return None


def crossing_axis(polygon: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Centre, unit crossing direction (the long axis), half length and half width of
    a crosswalk's minimum-area rectangle."""
    (cx, cy), (w, h), angle = cv2.minAreaRect(np.asarray(polygon, np.float32))
    a = math.radians(angle)
    u = np.array([math.cos(a), math.sin(a)])
    if h > w:
        u = np.array([-u[1], u[0]])
        w, h = h, w
    return np.array([cx, cy]), u, w / 2, h / 2


def bridged_crosswalks(town: Town) -> list[np.ndarray]:
    """Crosswalk rectangles lengthened at each end until they meet a sidewalk (at most
    :data:`MAX_BRIDGE` m; an end that meets none stays as it is)."""
    out = []
    steps = np.arange(0.0, MAX_BRIDGE + 1e-9, 0.25)
    for cw in town.crosswalks:
        c, u, hl, hw = crossing_axis(cw)
        v = np.array([-u[1], u[0]])
        reach = []
        for sign in (1.0, -1.0):
            probe = c + sign * u * (hl + steps[:, None])
            on = town.on_surface(probe, "sidewalk")
            reach.append(float(steps[np.argmax(on)]) + 1.0 if on.any() else 0.0)
        a = c + u * (hl + reach[0])
        b = c - u * (hl + reach[1])
        out.append(np.array([a - v * hw, a + v * hw, b + v * hw, b - v * hw]))
    return out


def walkable_area(town: Town) -> tuple[np.ndarray, float, float]:
    """Boolean grid (row 0 north) of the walkable area (sidewalks and bridged
    crosswalks, less buildings and parked cars), and its ``(x0, y1)``. Street trees
    stand on the middle of sidewalks: they are left in, and pedestrians pass them by
    walking to the right of the centreline."""
    x0, y0, x1, y1 = town.bounds
    w = int(math.ceil((x1 - x0) / RES)) + 1
    h = int(math.ceil((y1 - y0) / RES)) + 1
    walk = rasterize_polygons(
        [*town.lanes.get("sidewalk", []), *bridged_crosswalks(town)], x0, y1, RES, (h, w)
    )
    blocked = rasterize_polygons(
        [b.footprint for b in town.buildings] + [v.corners() for v in town.parked],
        x0,
        y1,
        RES,
        (h, w),
    )
    return walk & ~blocked, x0, y1


# -- skeleton -------------------------------------------------------------------------------


def _luts() -> tuple[np.ndarray, np.ndarray]:
    code = np.arange(256)
    bits = (code[:, None] >> np.arange(8)) & 1  # P2..P9 (N, NE, E, SE, S, SW, W, NW)
    b = bits.sum(axis=1)
    a = ((bits == 0) & (np.roll(bits, -1, axis=1) == 1)).sum(axis=1)
    p2, p4, p6, p8 = bits[:, 0], bits[:, 2], bits[:, 4], bits[:, 6]
    base = (b >= 2) & (b <= 6) & (a == 1)
    first = base & (p2 * p4 * p6 == 0) & (p4 * p6 * p8 == 0)
    second = base & (p2 * p4 * p8 == 0) & (p2 * p6 * p8 == 0)
    return first.astype(np.uint8), second.astype(np.uint8)


_OFFSETS = ((-1, 0), (-1, 1), (0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1))


def thin(mask: np.ndarray) -> np.ndarray:
    """Zhang-Suen thinning of a boolean image to one-pixel-wide lines."""
    lut = _luts()
    img = np.pad(mask.astype(np.uint8), 1)
    h, w = img.shape
    while True:
        changed = False
        for table in lut:
            code = np.zeros((h - 2, w - 2), np.uint8)
            for k, (dr, dc) in enumerate(_OFFSETS):
                code |= img[1 + dr : h - 1 + dr, 1 + dc : w - 1 + dc] << k
            core = img[1:-1, 1:-1]
            drop = core & table[code]
            if drop.any():
                core &= 1 - drop
                changed = True
        if not changed:
            return img[1:-1, 1:-1].astype(bool)


def skeleton_chains(skeleton: np.ndarray) -> tuple[np.ndarray, list]:
    """The graph of a one-pixel-wide skeleton: node centres ``(N, 2)`` (row, col; the
    centroids of connected branch-point clusters) and edges ``(a, b, chain)`` with the
    pixel chain ``(n, 2)`` (row, col) from node a to node b. Short spurs are dropped,
    chains through two-way nodes joined."""
    rows, cols = np.nonzero(skeleton)
    if len(rows) == 0:
        return np.zeros((0, 2)), []
    index = -np.ones(skeleton.shape, np.int64)
    index[rows, cols] = np.arange(len(rows))
    pad = np.pad(index, 1, constant_values=-1)
    nbrs = np.stack([pad[1 + rows + dr, 1 + cols + dc] for dr, dc in _OFFSETS], axis=1)
    degree = (nbrs >= 0).sum(axis=1)
    adj = [[int(j) for j in row if j >= 0] for row in nbrs]
    # branch clusters: connected groups of pixels with degree != 2
    node_of = -np.ones(len(rows), np.int64)
    n_nodes = 0
    for start in np.nonzero(degree != 2)[0].tolist():
        if node_of[start] >= 0:
            continue
        node_of[start] = n_nodes
        stack = [start]
        while stack:
            u = stack.pop()
            for v in adj[u]:
                if node_of[v] < 0 and degree[v] != 2:
                    node_of[v] = n_nodes
                    stack.append(v)
        n_nodes += 1
    # walk every chain of degree-2 pixels from a cluster to a cluster
    seen = np.zeros(len(rows), bool)
    edges: list[tuple[int, int, list[int]]] = []
    for u in np.nonzero(node_of >= 0)[0].tolist():
        for v in adj[u]:
            if node_of[v] >= 0:
                continue
            if seen[v]:
                continue
            chain = [u, v]
            seen[v] = True
            prev, cur = u, v
            while node_of[cur] < 0:
                nxt = [w for w in adj[cur] if w != prev and not (node_of[w] < 0 and seen[w])]
                if not nxt:
                    break
                # prefer the next chain pixel over a cluster, then a 4-neighbour
                nxt.sort(
                    key=lambda w: (
                        node_of[w] >= 0,
                        abs(rows[w] - rows[cur]) + abs(cols[w] - cols[cur]),
                    )
                )
                prev, cur = cur, nxt[0]
                chain.append(cur)
                if node_of[cur] < 0:
                    seen[cur] = True
            if node_of[cur] >= 0:
                edges.append((int(node_of[u]), int(node_of[cur]), chain))
    # loops without any branch point
    for start in np.nonzero((node_of < 0) & ~seen)[0].tolist():
        if seen[start]:
            continue
        chain = [start]
        seen[start] = True
        prev, cur = -1, start
        while True:
            nxt = [w for w in adj[cur] if w != prev and not seen[w]]
            if not nxt:
                break
            prev, cur = cur, nxt[0]
            seen[cur] = True
            chain.append(cur)
        if len(chain) > 3:
            chain.append(start)
            node_of[start] = n_nodes
            n_nodes += 1
            edges.append((int(node_of[start]), int(node_of[start]), chain))
    edges = _prune(edges, rows, cols)
    centres = np.zeros((n_nodes, 2))
    member = node_of >= 0
    np.add.at(centres, node_of[member], np.column_stack([rows[member], cols[member]]))
    centres /= np.maximum(np.bincount(node_of[member], minlength=n_nodes), 1)[:, None]
    return centres, [(a, b, np.column_stack([rows[c], cols[c]])) for a, b, c in edges]


def _chain_length(chain: list[int], rows, cols) -> float:
    r, c = rows[chain], cols[chain]
    return float(np.hypot(np.diff(r), np.diff(c)).sum()) * RES


def _prune(edges, rows, cols):
    """Drop short dead-end spurs, then join chains that meet at two-way nodes."""
    for _ in range(3):
        deg: dict[int, int] = {}
        for a, b, _ in edges:
            deg[a] = deg.get(a, 0) + 1
            deg[b] = deg.get(b, 0) + 1
        keep = [
            (a, b, c)
            for a, b, c in edges
            if not ((deg[a] == 1 or deg[b] == 1) and a != b and _chain_length(c, rows, cols) < SPUR)
        ]
        if len(keep) == len(edges):
            break
        edges = keep
    while True:
        deg = {}
        at: dict[int, list[int]] = {}
        for k, (a, b, _) in enumerate(edges):
            for n in (a, b):
                deg[n] = deg.get(n, 0) + 1
                at.setdefault(n, []).append(k)
        two = [n for n, d in deg.items() if d == 2 and len(set(at[n])) == 2]
        if not two:
            return edges
        n = two[0]
        i, j = at[n]
        a1, b1, c1 = edges[i]
        a2, b2, c2 = edges[j]
        if b1 != n:
            a1, b1, c1 = b1, a1, c1[::-1]
        if a2 != n:
            a2, b2, c2 = b2, a2, c2[::-1]
        joined = (a1, b2, c1 + c2[1:])
        edges = [e for k, e in enumerate(edges) if k not in (i, j)] + [joined]


def _simplify(pts: np.ndarray, eps: float) -> np.ndarray:
    """Douglas-Peucker within ``eps`` m, then resampled every metre or less."""
    closed = len(pts) > 2 and np.allclose(pts[0], pts[-1])
    approx = cv2.approxPolyDP(pts.astype(np.float32).reshape(-1, 1, 2), eps, False)
    q = approx.reshape(-1, 2).astype(float)
    q[0], q[-1] = pts[0], pts[-1]
    if closed and len(q) < 3:
        q = pts[[0, len(pts) // 3, 2 * len(pts) // 3, -1]]
    seg = np.hypot(*np.diff(q, axis=0).T)
    out = [q[:1]]
    for a, b, d in zip(q[:-1], q[1:], seg):
        n = max(1, int(math.ceil(d / 1.0)))
        t = np.linspace(0.0, 1.0, n + 1)[1:, None]
        out.append(a + (b - a) * t)
    return np.concatenate(out)


_walk_network = per_town(WalkNetwork)
