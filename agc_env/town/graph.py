"""The road graph: an undirected graph over points sampled along driving-lane centrelines.

Nodes are spaced ~2 m along each centreline; consecutive nodes are joined. A lane end
is joined to every node of another lane within ``join_radius`` and ``LEVEL_STEP`` in
height (lane-to-lane and junction connections, merges; never from a bridge to the road
below). Nodes of neighbouring parallel lanes of one road are joined sideways, including
diagonally, so a lane change costs little more than its length. :func:`shortest_path`
runs A* over it.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence

import numpy as np

from agc_env.town.model import LaneCenterline, RoadGraph

NODE_SPACING = 2.0  # m between nodes along a centreline
JOIN_RADIUS = 1.2  # m: lane ends this close to another lane's node are connected
SIDE_SLACK = 0.4  # m of tolerance on the centre distance of neighbouring lanes
LEVEL_STEP = 1.0  # m: lane ends further apart in height are on different levels
DENSE_PAIRS = 250_000  # lane pairs with fewer node pairs are compared all against all


def resample_polyline(points: np.ndarray, spacing: float, values=None):
    """Points every ~``spacing`` m along a polyline, both ends included; with ``values``
    (one per point, e.g. heights) also those values interpolated at the new points."""
    seg = np.hypot(*np.diff(points, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    if cum[-1] <= 1e-9:
        s = np.zeros(1)
        out = points[:1]
    else:
        n = max(int(np.ceil(cum[-1] / spacing)), 1)
        s = np.linspace(0.0, cum[-1], n + 1)
        out = np.column_stack([np.interp(s, cum, points[:, 0]), np.interp(s, cum, points[:, 1])])
    if values is None:
        return out
    return out, np.interp(s, cum, np.asarray(values, dtype=float))


def pairs_within(a: np.ndarray, b: np.ndarray, r: float) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (i, j) with ``|a[i] - b[j]| <= r``, via a uniform grid on ``b``."""
    if len(a) == 0 or len(b) == 0:
        return np.zeros(0, int), np.zeros(0, int)
    cell_b = np.floor(b / r).astype(np.int64)
    key_b = cell_b[:, 0] * 1_000_003 + cell_b[:, 1]
    order = np.argsort(key_b, kind="stable")
    keys_sorted = key_b[order]
    cell_a = np.floor(a / r).astype(np.int64)
    ii, jj = [], []
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            key = (cell_a[:, 0] + dx) * 1_000_003 + cell_a[:, 1] + dy
            lo = np.searchsorted(keys_sorted, key, side="left")
            hi = np.searchsorted(keys_sorted, key, side="right")
            cnt = hi - lo
            if not cnt.any():
                continue
            i = np.repeat(np.arange(len(a)), cnt)
            start = np.repeat(lo - np.cumsum(cnt) + cnt, cnt)
            j = order[np.arange(len(i)) + start]
            ii.append(i)
            jj.append(j)
    if not ii:
        return np.zeros(0, int), np.zeros(0, int)
    i, j = np.concatenate(ii), np.concatenate(jj)
    keep = np.hypot(*(a[i] - b[j]).T) <= r
    return i[keep], j[keep]


def nearest_points(points, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each of ``points`` (N, 2), the index of the nearest of ``targets`` (M, 2) and
    the distance to it (the lowest index among equals, as ``argmin``)."""
    pts = np.atleast_2d(np.asarray(points, dtype=float))[:, :2]
    targets = np.asarray(targets, dtype=float)
    out = np.zeros(len(pts), dtype=int)
    best = np.full(len(pts), np.inf)
    if not len(targets):
        return out, best
    for r in (4.0, 16.0, 64.0):  # most points find theirs nearby: search widening rings
        todo = np.nonzero(~np.isfinite(best))[0]
        if not len(todo):
            break
        i, j = pairs_within(pts[todo], targets, r)
        d = np.hypot(*(pts[todo][i] - targets[j]).T)
        order = np.lexsort((j, d, i))  # per point, nearest first (ties: lowest index)
        i, j, d = i[order], j[order], d[order]
        first = np.concatenate([[True], i[1:] != i[:-1]]) if len(i) else np.zeros(0, bool)
        out[todo[i[first]]] = j[first]
        best[todo[i[first]]] = d[first]
    for k in np.nonzero(~np.isfinite(best))[0]:
        d = np.hypot(*(targets - pts[k]).T)
        out[k] = int(np.argmin(d))
        best[k] = float(d[out[k]])
    return out, best


def nearest_nodes(graph: RoadGraph, points) -> np.ndarray:
    """The index of the nearest node to each of ``points`` (N, 2), as
    :meth:`RoadGraph.nearest_node` gives for one point."""
    return nearest_points(points, graph.nodes)[0]


def build_road_graph(
    centerlines: Sequence[LaneCenterline],
    spacing: float = NODE_SPACING,
    join_radius: float = JOIN_RADIUS,
) -> RoadGraph:
    """The undirected :class:`RoadGraph` of ``centerlines`` (see the module docstring)."""
    samples, heights = [], []
    for c in centerlines:
        pts = np.asarray(c.points, dtype=float)
        z = c.z if c.z is not None else np.zeros(len(pts))
        p, h = resample_polyline(pts, spacing, z)
        samples.append(p)
        heights.append(h)
    sizes = np.array([len(s) for s in samples], dtype=int)
    offsets = np.concatenate([[0], np.cumsum(sizes)])
    if offsets[-1] == 0:
        return RoadGraph(np.zeros((0, 2)), [])
    nodes = np.concatenate(samples)
    node_z = np.concatenate(heights)
    lane_of = np.repeat(np.arange(len(samples)), sizes)

    # along each lane
    idx = np.arange(len(nodes))
    along = idx[:-1][lane_of[:-1] == lane_of[1:]]
    ei, ej = [along], [along + 1]

    # lane ends to nearby nodes of other lanes
    ends = np.unique(np.concatenate([offsets[:-1], offsets[1:] - 1]))
    i, j = pairs_within(nodes[ends], nodes, join_radius)
    i = ends[i]
    # another lane, at the same level (roads crossing on a bridge are not joined)
    other = (lane_of[i] != lane_of[j]) & (np.abs(node_z[i] - node_z[j]) <= LEVEL_STEP)
    ei.append(i[other])
    ej.append(j[other])

    # sideways between neighbouring lanes of one road (diagonals included)
    by_road: dict[str, list[int]] = {}
    for k, c in enumerate(centerlines):
        by_road.setdefault(c.road, []).append(k)
    for members in by_road.values():
        for a_pos, a in enumerate(members):
            for b in members[a_pos + 1 :]:
                lateral = (centerlines[a].width + centerlines[b].width) / 2 + SIDE_SLACK
                pa = nodes[offsets[a] : offsets[a + 1]]
                pb = nodes[offsets[b] : offsets[b + 1]]
                reach = math.hypot(lateral, 2 * spacing)
                if len(pa) * len(pb) <= DENSE_PAIRS:  # small: all pairs beat the hashing
                    dd = np.hypot(pa[:, None, 0] - pb[None, :, 0], pa[:, None, 1] - pb[None, :, 1])
                    ia, ib = np.nonzero(dd <= reach)
                else:
                    ia, ib = pairs_within(pa, pb, reach)
                d = np.hypot(*(pa[ia] - pb[ib]).T)
                # only where the lanes run side by side (closest approach ~ lateral)
                closest = np.full(len(pa), np.inf)
                np.minimum.at(closest, ia, d)
                near_a = closest <= lateral
                if not near_a.any():
                    continue
                keep = near_a[ia]
                order = np.lexsort((ib[keep], ia[keep]))
                ei.append(offsets[a] + ia[keep][order])
                ej.append(offsets[b] + ib[keep][order])

    i, j = np.concatenate(ei), np.concatenate(ej)
    lo, hi = np.minimum(i, j), np.maximum(i, j)
    keep = lo != hi
    n = np.int64(len(nodes))
    key = np.unique(lo[keep].astype(np.int64) * n + hi[keep])  # sorted by (lo, hi)
    a, b = key // n, key % n
    lengths = np.hypot(*(nodes[a] - nodes[b]).T)
    edges = list(zip(a.tolist(), b.tolist(), lengths.tolist(), strict=True))
    return RoadGraph(nodes=nodes, edges=edges, z=node_z if node_z.any() else None)


def _adjacency(graph: RoadGraph) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """CSR adjacency (indptr, neighbours, lengths) of ``graph``, cached on it."""
    cached = graph.__dict__.get("_csr")
    if cached is not None and cached[0] == len(graph.edges):
        return cached[1]
    n = len(graph.nodes)
    if graph.edges:
        e = np.array(graph.edges, dtype=float)
        a, b, w = e[:, 0].astype(int), e[:, 1].astype(int), e[:, 2]
    else:
        a = b = np.zeros(0, int)
        w = np.zeros(0)
    src = np.concatenate([a, b])
    dst = np.concatenate([b, a])
    ww = np.concatenate([w, w])
    order = np.argsort(src, kind="stable")
    indptr = np.concatenate([[0], np.cumsum(np.bincount(src, minlength=n))])
    csr = (indptr, dst[order], ww[order])
    graph.__dict__["_csr"] = (len(graph.edges), csr)
    return csr


def connected_components(graph: RoadGraph) -> np.ndarray:
    """A component label per node (0-based, in order of first appearance)."""
    indptr, nbr, _ = _adjacency(graph)
    labels = np.full(len(graph.nodes), -1, dtype=int)
    current = 0
    for seed in range(len(graph.nodes)):
        if labels[seed] >= 0:
            continue
        labels[seed] = current
        stack = [seed]
        while stack:
            u = stack.pop()
            for v in nbr[indptr[u] : indptr[u + 1]]:
                if labels[v] < 0:
                    labels[v] = current
                    stack.append(int(v))
        current += 1
    return labels


def distances_from(graph: RoadGraph, start, limit: float = math.inf) -> np.ndarray:
    """Road distance (m) from ``start`` to every node, ``inf`` beyond ``limit``.

    ``start`` joins its nearest node by a straight segment, which is counted, as in
    :func:`shortest_path`: the distance to a point ``p`` near node ``k`` is
    ``out[k] + |p - nodes[k]|``, what :func:`shortest_path` returns for it.
    """
    n = len(graph.nodes)
    out = np.full(n, math.inf)
    if n == 0:
        return out
    start = np.asarray(start, dtype=float)[:2]
    s = graph.nearest_node(start)
    indptr, nbr, wts = _adjacency_lists(graph)
    d0 = float(np.hypot(*(start - graph.nodes[s])))
    dist = out.tolist()
    dist[s] = d0
    heap = [(d0, s)]
    while heap:
        du, u = heapq.heappop(heap)
        if du > dist[u] or du > limit:
            continue
        for k in range(indptr[u], indptr[u + 1]):
            v = nbr[k]
            dv = du + wts[k]
            if dv < dist[v]:
                dist[v] = dv
                heapq.heappush(heap, (dv, v))
    out[:] = dist
    out[out > limit] = math.inf
    return out


def _adjacency_lists(graph: RoadGraph) -> tuple[list[int], list[int], list[float]]:
    """:func:`_adjacency` as Python lists (fast to index in a Python loop), cached."""
    cached = graph.__dict__.get("_csr_lists")
    if cached is not None and cached[0] == len(graph.edges):
        return cached[1]
    indptr, nbr, wts = _adjacency(graph)
    lists = (indptr.tolist(), nbr.tolist(), wts.tolist())
    graph.__dict__["_csr_lists"] = (len(graph.edges), lists)
    return lists


def shortest_path(graph: RoadGraph, start, goal) -> tuple[float, np.ndarray]:
    """Length (m) and polyline (N, 2) of the shortest route from ``start`` to ``goal``.

    Both points join their nearest graph nodes by straight segments, which are counted.
    Returns ``(inf, empty (0, 2) array)`` if the goal cannot be reached.
    """
    start = np.asarray(start, dtype=float)[:2]
    goal = np.asarray(goal, dtype=float)[:2]
    if len(graph.nodes) == 0:
        return math.inf, np.zeros((0, 2))
    s, g = graph.nearest_node(start), graph.nearest_node(goal)
    nodes = graph.nodes
    indptr, nbr, wts = _adjacency(graph)
    gx, gy = nodes[g]
    heur = np.hypot(nodes[:, 0] - gx, nodes[:, 1] - gy)
    dist = {s: 0.0}
    parent = {s: -1}
    done = set()
    heap = [(heur[s], 0.0, s)]
    while heap:
        _, du, u = heapq.heappop(heap)
        if u in done:
            continue
        if u == g:
            break
        done.add(u)
        lo, hi = indptr[u], indptr[u + 1]
        for v, w in zip(nbr[lo:hi].tolist(), wts[lo:hi].tolist(), strict=True):
            dv = du + w
            if dv < dist.get(v, math.inf):
                dist[v] = dv
                parent[v] = u
                heapq.heappush(heap, (dv + heur[v], dv, v))
    if g not in dist:
        return math.inf, np.zeros((0, 2))
    chain = [g]
    while chain[-1] != s:
        chain.append(parent[chain[-1]])
    pts = np.vstack([start, nodes[chain[::-1]], goal])
    length = dist[g] + float(np.hypot(*(start - nodes[s]))) + float(np.hypot(*(goal - nodes[g])))
    return length, pts
