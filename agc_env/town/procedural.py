"""Procedural towns: a jittered street grid with T-junctions, dead ends and curved roads.

The grid's lines get a profile each (one or two lanes each way, some with a median,
some with parking shoulders, sidewalks of varying width). A random spanning tree keeps
the network connected while other segments are dropped (T-junctions, corners) or cut
to stubs (dead ends); some segments bow into arcs. Roads are trimmed back from each
node, whose junction surface is built from the arms' kerb lines with rounded corners;
sidewalk corners, crosswalks, markings and the lanes through each junction follow.
The result is dressed like a real map (:func:`~agc_env.town.city.dress_town`).
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from agc_env.town.city import BORDER_MARGIN, CityConfig, describe_junctions, dress_town
from agc_env.town.graph import build_road_graph, pairs_within
from agc_env.town.model import LaneCenterline, LoadReport, Marking, Town
from agc_env.town.opendrive import convex_hull, strip_polygons
from agc_env.town.planning import ccw


@dataclass(frozen=True)
class ProceduralTownConfig:
    """Parameters of :func:`generate_town` (lengths in metres, angles in radians)."""

    blocks: tuple[int, int] = (4, 3)  # blocks along x and y
    block_size: tuple[float, float] = (60.0, 100.0)  # range of block pitch
    jitter: float = 6.0  # node displacement
    drop_prob: float = 0.18  # chance a non-tree segment is dropped
    stub_prob: float = 0.4  # chance a dropped segment survives as a dead end
    curve_prob: float = 0.2  # chance a segment bows into an arc
    max_sagitta: float = 0.12  # of the segment length
    lane_width: float = 3.5
    avenue_prob: float = 0.35  # a grid line with two lanes each way
    median_prob: float = 0.5  # an avenue with a median (a boulevard)
    median_width: tuple[float, float] = (3.0, 5.0)
    shoulder_prob: float = 0.5  # a grid line with parking shoulders
    shoulder_width: float = 2.2
    sidewalk_width: tuple[float, float] = (3.0, 5.0)
    corner_radius: float = 6.0  # kerb radius at junctions
    crosswalk_length: float = 3.0
    margin: float = BORDER_MARGIN
    dress: bool = True
    city: CityConfig = field(default_factory=CityConfig)


@dataclass(frozen=True)
class _Profile:
    lanes: int  # per direction
    lane_width: float
    median: float
    shoulder: float
    sidewalk: float

    @property
    def kerb(self) -> float:
        """Half-width from the axis to the kerb (the outer edge of the carriageway)."""
        return self.median / 2 + self.lanes * self.lane_width + self.shoulder

    def marking_lines(self) -> list[tuple[float, str, str]]:
        """Lines as (t, style, colour) with t >= 0; mirrored to -t except the centre."""
        lines: list[tuple[float, str, str]] = []
        m = self.median / 2
        if self.median > 0:
            lines.append((m, "solid", "yellow"))
        else:
            lines.append((0.0, "double" if self.lanes > 1 else "dashed", "yellow"))
        for k in range(1, self.lanes):
            lines.append((m + k * self.lane_width, "dashed", "white"))
        if self.shoulder > 0:
            lines.append((m + self.lanes * self.lane_width, "solid", "white"))
        return lines


@dataclass
class _Edge:
    a: int
    b: int
    profile: _Profile
    sagitta: float = 0.0


@dataclass
class _Arm:
    edge: int
    end: np.ndarray  # trimmed end point on the axis
    out: np.ndarray  # unit direction away from the node
    profile: _Profile

    @property
    def left(self) -> np.ndarray:
        return np.array([-self.out[1], self.out[0]])

    @property
    def angle(self) -> float:
        return math.atan2(self.out[1], self.out[0])


def _curve(a: np.ndarray, b: np.ndarray, sagitta: float, step: float = 1.0) -> np.ndarray:
    """A straight segment or a minor circular arc from a to b bowing by ``sagitta``."""
    chord = b - a
    length = float(np.hypot(*chord))
    if abs(sagitta) < 1e-6:
        n = max(int(math.ceil(length / step)), 1)
        return a + np.linspace(0.0, 1.0, n + 1)[:, None] * chord
    nrm = np.array([-chord[1], chord[0]]) / length
    r = (length**2 / 4 + sagitta**2) / (2 * abs(sagitta))
    o = (a + b) / 2 - nrm * math.copysign(r - abs(sagitta), sagitta)
    ta = math.atan2(*(a - o)[::-1])
    tb = math.atan2(*(b - o)[::-1])
    sweep = (tb - ta + math.pi) % (2 * math.pi) - math.pi
    n = max(int(math.ceil(abs(sweep) * r / step)), 2)
    th = ta + sweep * np.linspace(0.0, 1.0, n + 1)
    pts = o + r * np.column_stack([np.cos(th), np.sin(th)])
    pts[0], pts[-1] = a, b
    return pts


def _arclength(p: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])


def _cut(p: np.ndarray, s0: float, s1: float, step: float = 1.0) -> np.ndarray:
    cum = _arclength(p)
    n = max(int(math.ceil((s1 - s0) / step)), 1)
    s = np.linspace(s0, s1, n + 1)
    return np.column_stack([np.interp(s, cum, p[:, 0]), np.interp(s, cum, p[:, 1])])


def _normals(p: np.ndarray) -> np.ndarray:
    d = np.gradient(p, axis=0)
    d /= np.maximum(np.hypot(*d.T), 1e-12)[:, None]
    return np.column_stack([-d[:, 1], d[:, 0]])


def _bezier(p0, p1, p2, p3=None, n: int = 10) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n)[:, None]
    if p3 is None:
        return (1 - t) ** 2 * p0 + 2 * (1 - t) * t * p1 + t**2 * p2
    return (1 - t) ** 3 * p0 + 3 * (1 - t) ** 2 * t * p1 + 3 * (1 - t) * t**2 * p2 + t**3 * p3


def _fillet(p0, d0, p2, d2, center, reach: float, n: int = 9) -> np.ndarray:
    """Points from p0 to p2 rounding the corner where lines p0 + u d0 and p2 + w d2 meet.

    The corner is used if it lies behind both ends (towards the node) and within
    ``reach`` of ``center``; otherwise the chord. End points are excluded.
    """
    cross = d0[0] * d2[1] - d0[1] * d2[0]
    if abs(cross) > 1e-6:
        rhs = p2 - p0
        u = (rhs[0] * d2[1] - rhs[1] * d2[0]) / cross
        w = (rhs[0] * d0[1] - rhs[1] * d0[0]) / cross
        k = p0 + u * d0
        if u <= 0.5 and w <= 0.5 and np.hypot(*(k - center)) < reach:
            return _bezier(p0, k, p2, n=n)[1:-1]
    return np.zeros((0, 2))


def _grid_network(rng: np.random.Generator, cfg: ProceduralTownConfig):
    nx, ny = cfg.blocks
    if nx < 1 or ny < 1:
        raise ValueError(f"blocks must be at least (1, 1), got {cfg.blocks}")
    xs = np.concatenate([[0.0], np.cumsum(rng.uniform(*cfg.block_size, nx))])
    ys = np.concatenate([[0.0], np.cumsum(rng.uniform(*cfg.block_size, ny))])
    xs -= xs[-1] / 2
    ys -= ys[-1] / 2

    def profile() -> _Profile:
        avenue = rng.random() < cfg.avenue_prob
        median = rng.uniform(*cfg.median_width) if avenue and rng.random() < cfg.median_prob else 0
        shoulder = cfg.shoulder_width if rng.random() < cfg.shoulder_prob else 0.0
        return _Profile(
            lanes=2 if avenue else 1,
            lane_width=cfg.lane_width,
            median=float(median),
            shoulder=shoulder,
            sidewalk=float(rng.uniform(*cfg.sidewalk_width)),
        )

    col_profiles = [profile() for _ in range(nx + 1)]
    row_profiles = [profile() for _ in range(ny + 1)]
    nodes = [np.array([x, y]) + rng.uniform(-cfg.jitter, cfg.jitter, 2) for x in xs for y in ys]

    def nid(i: int, j: int) -> int:
        return i * (ny + 1) + j

    edges = [(nid(i, j), nid(i + 1, j), row_profiles[j]) for i in range(nx) for j in range(ny + 1)]
    edges += [(nid(i, j), nid(i, j + 1), col_profiles[i]) for i in range(nx + 1) for j in range(ny)]
    # a random spanning tree stays; other segments may go (or shrink to dead-end stubs)
    parent = list(range(len(nodes)))

    def find(k: int) -> int:
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    keep = []
    for e in rng.permutation(len(edges)):
        a, b, prof = edges[e]
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[ra] = rb
            keep.append((a, b, prof, True))
        else:
            keep.append((a, b, prof, False))
    out: list[_Edge] = []
    for a, b, prof, in_tree in sorted(keep, key=lambda k: (k[0], k[1])):
        if in_tree or rng.random() >= cfg.drop_prob:
            sag = 0.0
            if rng.random() < cfg.curve_prob:
                length = float(np.hypot(*(nodes[b] - nodes[a])))
                sag = float(rng.uniform(0.5, 1.0) * cfg.max_sagitta * length)
                sag *= 1 if rng.random() < 0.5 else -1
            out.append(_Edge(a, b, prof, sag))
        elif rng.random() < cfg.stub_prob:
            src, dst = (a, b) if rng.random() < 0.5 else (b, a)
            nodes.append(nodes[src] + 0.45 * (nodes[dst] - nodes[src]))
            out.append(_Edge(src, len(nodes) - 1, prof))
    return nodes, out


def _trim_lengths(edges: list[_Edge], curves, cfg: ProceduralTownConfig):
    """Per (edge, end) the distance the road is cut back from its node."""
    arms: dict[int, list[tuple[int, bool, np.ndarray]]] = {}
    for k, (e, p) in enumerate(zip(edges, curves, strict=True)):
        d0 = p[min(3, len(p) - 1)] - p[0]
        d1 = p[max(len(p) - 4, 0)] - p[-1]
        arms.setdefault(e.a, []).append((k, True, d0 / np.hypot(*d0)))
        arms.setdefault(e.b, []).append((k, False, d1 / np.hypot(*d1)))
    trim: dict[tuple[int, bool], float] = {}
    for lst in arms.values():
        if len(lst) == 1:
            trim[(lst[0][0], lst[0][1])] = 0.0
            continue
        lst.sort(key=lambda a: math.atan2(a[2][1], a[2][0]))
        ang = [math.atan2(a[2][1], a[2][0]) for a in lst]
        radius = cfg.corner_radius * (2.0 if len(lst) == 2 else 1.0)
        for i, (k, start, _) in enumerate(lst):
            need = 2.0
            pa = edges[k].profile
            for j in (i - 1, (i + 1) % len(lst)):
                if j == i:
                    continue
                gap = abs((ang[j] - ang[i] + math.pi) % (2 * math.pi) - math.pi)
                if gap > math.radians(160):
                    continue
                pb = edges[lst[j][0]].profile
                s, t = math.sin(gap), math.tan(gap)
                kerb = pb.kerb / s + pa.kerb / t + radius
                outer = (pb.kerb + pb.sidewalk) / s + (pa.kerb + pa.sidewalk) / t + 1.0
                need = max(need, kerb, outer)
            trim[(k, start)] = need
    return trim, {n: len(v) for n, v in arms.items()}


@dataclass
class _Parts:
    """What a town is built from, collected road by road."""

    lanes: dict[str, list[np.ndarray]] = field(
        default_factory=lambda: {"driving": [], "shoulder": [], "sidewalk": [], "median": []}
    )
    centerlines: list[LaneCenterline] = field(default_factory=list)
    markings: list[Marking] = field(default_factory=list)
    crosswalks: list[np.ndarray] = field(default_factory=list)
    arms: dict[int, list[_Arm]] = field(default_factory=dict)
    kept: Counter = field(default_factory=Counter)  # lanes by surface type


def generate_town(
    seed: int = 0,
    size: tuple[int, int] | None = None,
    config: ProceduralTownConfig | None = None,
    *,
    extent: tuple[float, float] | None = None,
) -> Town:
    """A procedural :class:`Town`, the same for the same arguments.

    ``size`` is the number of blocks along x and y (default ``config.blocks``);
    ``extent`` (metres) instead picks the block counts that span about that much.
    """
    cfg = config or ProceduralTownConfig()
    if extent is not None:
        pitch = sum(cfg.block_size) / 2
        size = (max(1, round(extent[0] / pitch)), max(1, round(extent[1] / pitch)))
    if size is not None:
        cfg = dataclasses.replace(cfg, blocks=(int(size[0]), int(size[1])))
    rng = np.random.default_rng(seed)
    nodes, edges = _grid_network(rng, cfg)
    curves = [_curve(nodes[e.a], nodes[e.b], e.sagitta) for e in edges]
    trim, degree = _trim_lengths(edges, curves, cfg)
    parts = _Parts()
    for k, (e, p) in enumerate(zip(edges, curves, strict=True)):
        _build_road(k, e, p, (trim[(k, True)], trim[(k, False)]), degree, cfg, parts)

    junction_polys, junction_arms = [], []
    for node, arms in sorted(parts.arms.items()):
        if len(arms) < 2:
            continue
        poly, walks, links = _junction(node, nodes[node], arms)
        parts.lanes["driving"].append(poly)
        parts.lanes["sidewalk"].extend(walks)
        parts.centerlines.extend(links)
        if len(arms) >= 3:
            junction_polys.append(convex_hull(poly))
            junction_arms.append(len(arms))
        else:
            parts.markings.extend(_bend_markings(arms))

    centerlines = _link(parts.centerlines)
    all_pts = np.concatenate([p for polys in parts.lanes.values() for p in polys])
    lo, hi = all_pts.min(axis=0) - cfg.margin, all_pts.max(axis=0) + cfg.margin
    town = Town(
        name=f"procedural-{seed}",
        lanes=parts.lanes,
        centerlines=centerlines,
        graph=build_road_graph(centerlines),
        junctions=junction_polys,
        crosswalks=parts.crosswalks,
        markings=parts.markings,
        landmarks=describe_junctions(junction_polys, junction_arms),
        bounds=(float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])),
        source=f"procedural:{seed}",
    )
    town.report = LoadReport(
        source=town.source,
        roads=len(edges),
        junctions=len(junction_polys),
        lanes_kept=dict(parts.kept),
        lanes_dropped={},
        dropped_area=0.0,
        driving_area=town.surface_area("driving"),
        extent=(float(hi[0] - lo[0] - 2 * cfg.margin), float(hi[1] - lo[1] - 2 * cfg.margin)),
    )
    if cfg.dress:
        town = dress_town(town, seed, cfg.city)
    return town


def _build_road(
    k: int,
    e: _Edge,
    curve: np.ndarray,
    cuts: tuple[float, float],
    degree: dict[int, int],
    cfg: ProceduralTownConfig,
    parts: _Parts,
) -> None:
    """One segment: its surfaces, lanes and markings, and its arms at both nodes."""
    total = float(_arclength(curve)[-1])
    s0, s1 = cuts[0], total - cuts[1]
    if s1 - s0 < 4.0:  # crowded corner: shrink both cuts evenly
        scale = max(total - 4.0, 0.0) / max(s0 + total - s1, 1e-9)
        s0, s1 = s0 * scale, total - (total - s1) * scale
    axis = _cut(curve, s0, s1)
    nrm = _normals(axis)
    prof = e.profile

    def lateral(t: float) -> np.ndarray:
        return axis + nrm * t

    m = prof.median / 2
    bands: list[tuple[str, float, float]] = [("median", -m, m)] if prof.median > 0 else []
    for side in (1, -1):
        t = m
        for i in range(prof.lanes):
            bands.append(("driving", side * t, side * (t + prof.lane_width)))
            parts.centerlines.append(
                LaneCenterline(
                    id=f"e{k}:{side * (i + 1)}",
                    road=f"e{k}",
                    points=lateral(side * (t + prof.lane_width / 2)),
                    width=prof.lane_width,
                    direction=-1 if side > 0 else 1,  # right-hand traffic
                )
            )
            t += prof.lane_width
        if prof.shoulder > 0:
            bands.append(("shoulder", side * t, side * (t + prof.shoulder)))
            t += prof.shoulder
        bands.append(("sidewalk", side * t, side * (t + prof.sidewalk)))
    for kind, t0, t1 in bands:
        parts.lanes[kind].extend(strip_polygons(lateral(t0), lateral(t1)))
        parts.kept[kind] += 1

    # markings stop short of the crosswalks at junctions
    cum = _arclength(axis)
    cut0 = cfg.crosswalk_length + 1.0 if degree[e.a] >= 3 else 0.0
    cut1 = cfg.crosswalk_length + 1.0 if degree[e.b] >= 3 else 0.0
    keep = (cum >= cut0) & (cum <= cum[-1] - cut1)
    if keep.sum() >= 2:
        for t, style, color in prof.marking_lines():
            for sign in (1, -1) if t > 0 else (1,):
                parts.markings.append(Marking(lateral(sign * t)[keep], style, color))

    for start in (True, False):
        node = e.a if start else e.b
        end, nxt = (axis[0], axis[1]) if start else (axis[-1], axis[-2])
        out = (nxt - end) / np.hypot(*(nxt - end))
        arm = _Arm(k, end, out, prof)
        parts.arms.setdefault(node, []).append(arm)
        if degree[node] == 1:  # dead end: a sidewalk across the road's end
            w = prof.kerb + prof.sidewalk
            cap = [end + arm.left * w, end - arm.left * w]
            cap += [cap[1] - out * prof.sidewalk, cap[0] - out * prof.sidewalk]
            parts.lanes["sidewalk"].append(ccw(np.array(cap)))
        elif degree[node] >= 3:
            a0, a1, h = 0.5, 0.5 + cfg.crosswalk_length, prof.kerb
            cw = [end + out * a0 - arm.left * h, end + out * a1 - arm.left * h]
            cw += [end + out * a1 + arm.left * h, end + out * a0 + arm.left * h]
            parts.crosswalks.append(ccw(np.array(cw)))


def _junction(node: int, center: np.ndarray, arms: list[_Arm]):
    """The junction's driving polygon, its sidewalk corners and the lanes through it."""
    arms = sorted(arms, key=lambda a: a.angle)
    reach = 4.0 * max(np.hypot(*(a.end - center)) for a in arms) + 10.0
    ring: list[np.ndarray] = []
    walks = []
    for i, a in enumerate(arms):
        b = arms[(i + 1) % len(arms)]
        a_left = a.end + a.left * a.profile.kerb
        b_right = b.end - b.left * b.profile.kerb
        ring += [a.end - a.left * a.profile.kerb, a_left]
        kerb = _fillet(a_left, a.out, b_right, b.out, center, reach)
        ring.append(kerb)
        a_out = a.end + a.left * (a.profile.kerb + a.profile.sidewalk)
        b_out = b.end - b.left * (b.profile.kerb + b.profile.sidewalk)
        outer = _fillet(a_out, a.out, b_out, b.out, center, reach)
        walk = np.vstack([a_left, kerb, b_right, b_out, outer[::-1], a_out])
        walks.append(ccw(walk))
    poly = ccw(np.vstack([np.atleast_2d(r) for r in ring if len(r)]))

    links = []
    for ia, a in enumerate(arms):
        for ib, b in enumerate(arms):
            if ia == ib:
                continue
            m_a, m_b = a.profile.median / 2, b.profile.median / 2
            for lane in range(a.profile.lanes):
                lane_b = min(lane, b.profile.lanes - 1)
                # incoming lanes lie left of the outward direction, outgoing ones right
                p0 = a.end + a.left * (m_a + (lane + 0.5) * a.profile.lane_width)
                p3 = b.end - b.left * (m_b + (lane_b + 0.5) * b.profile.lane_width)
                span = float(np.hypot(*(p3 - p0)))
                pts = _bezier(p0, p0 - a.out * span / 3, p3 - b.out * span / 3, p3, n=12)
                links.append(
                    LaneCenterline(
                        id=f"n{node}:{a.edge}>{b.edge}:{lane + 1}",
                        road=f"n{node}:{a.edge}>{b.edge}",
                        points=pts,
                        width=a.profile.lane_width,
                        junction=True,
                        direction=1,
                    )
                )
    return poly, walks, links


def _bend_markings(arms: list[_Arm]) -> list[Marking]:
    """Markings carried through a two-arm bend when both roads have the same profile."""
    a, b = arms
    if a.profile != b.profile:
        return []
    out = []
    for t, style, color in a.profile.marking_lines():
        for sign in (1, -1) if t > 0 else (1,):
            p0 = a.end + a.left * sign * t
            p3 = b.end - b.left * sign * t
            span = float(np.hypot(*(p3 - p0)))
            pts = _bezier(p0, p0 - a.out * span / 3, p3 - b.out * span / 3, p3, n=10)
            out.append(Marking(pts, style, color))
    return out


def _link(centerlines: list[LaneCenterline]) -> list[LaneCenterline]:
    """Successors/predecessors in the direction of traffic, from coinciding lane ends."""

    def ends(c: LaneCenterline) -> tuple[np.ndarray, np.ndarray]:
        p = c.points
        return (p[0], p[-1]) if c.direction > 0 else (p[-1], p[0])

    starts = np.array([ends(c)[0] for c in centerlines])
    stops = np.array([ends(c)[1] for c in centerlines])
    # stop i meets start j within 0.5 m: j succeeds i (and i precedes j)
    i_idx, j_idx = pairs_within(stops, starts, 0.5)
    order = np.lexsort((j_idx, i_idx))
    succ_of: dict[int, list[int]] = {}
    pred_of: dict[int, list[int]] = {}
    for i, j in zip(i_idx[order].tolist(), j_idx[order].tolist(), strict=True):
        succ_of.setdefault(i, []).append(j)
    for i, j in sorted(zip(j_idx.tolist(), i_idx.tolist(), strict=True)):
        pred_of.setdefault(i, []).append(j)
    out = []
    for i, c in enumerate(centerlines):
        succ, pred = succ_of.get(i, []), pred_of.get(i, [])
        out.append(
            LaneCenterline(
                id=c.id,
                road=c.road,
                points=c.points,
                width=c.width,
                junction=c.junction,
                direction=c.direction,
                successors=tuple(centerlines[j].id for j in succ if j != i),
                predecessors=tuple(centerlines[j].id for j in pred if j != i),
            )
        )
    return out
