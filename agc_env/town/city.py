"""Scene dressing: buildings, trees, parks, parked cars and landmarks for a road network.

CARLA's OpenDRIVE maps (and procedural road networks) carry no buildings. The city
blocks are the holes the roads leave: the road surfaces are rasterised, the enclosed
components of the rest become blocks, each cut into lots by recursive splitting in the
block's own frame and built up after a setback from the sidewalk. Beyond the outermost
roads a band of lots follows the road edge. One or two blocks become parks (grass,
trees, a plaza with a fountain); trees line sidewalks and medians; a few cars park on
shoulders. Everything follows ``seed``; building footprints are convex and never touch
a road surface.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from agc_env.town.graph import pairs_within
from agc_env.town.model import (
    LANE_TYPES,
    Building,
    Landmark,
    Town,
    Tree,
    Vehicle,
    rasterize_polygons,
)

BORDER_MARGIN = 40.0
"""Metres of map around the outermost road surfaces: room for the building band."""


@dataclass(frozen=True)
class CityConfig:
    """How :func:`dress_town` dresses a town (lengths in metres)."""

    resolution: float = 0.5  # m per cell of the planning raster
    setback: tuple[float, float] = (1.0, 3.0)  # building line behind the road edge
    lot_side: tuple[float, float] = (14.0, 28.0)  # lots are split until below this
    alley: tuple[float, float] = (0.6, 2.5)  # gap between neighbouring buildings
    min_footprint: float = 40.0  # m2
    height: tuple[float, float] = (8.0, 40.0)
    band_depth: tuple[float, float] = (12.0, 22.0)  # lots outside the outer roads
    band_frontage: tuple[float, float] = (10.0, 22.0)
    courtyard_prob: float = 0.5  # interior lots left as green courtyards
    min_block_area: float = 150.0  # m2; smaller enclosed pieces become verges
    n_parks: int | None = None  # None: 1 park, 2 in towns with more than 6 blocks
    tree_spacing: float = 9.0  # minimum distance between street trees
    tree_radius: tuple[float, float] = (2.0, 3.5)
    tree_height: tuple[float, float] = (5.0, 10.0)
    n_parked: int = 10


ROOF_PALETTES: dict[str, list[tuple[int, int, int]]] = {
    "grey": [(128, 128, 128), (150, 150, 152), (108, 110, 114), (172, 170, 166)],
    "terracotta": [(176, 86, 62), (192, 104, 74), (158, 78, 58)],
    "slate": [(58, 66, 78), (72, 80, 92), (50, 56, 64)],
    "beige": [(212, 196, 164), (198, 182, 148), (224, 210, 182)],
    "green": [(98, 138, 82), (84, 124, 72)],
}
WALL_COLORS = [
    (222, 214, 200),
    (205, 196, 182),
    (186, 190, 196),
    (168, 112, 92),
    (230, 226, 218),
    (150, 150, 156),
]
# district: (height range, roof palette weights grey/terracotta/slate/beige/green)
DISTRICTS: dict[str, tuple[tuple[float, float], tuple[float, ...]]] = {
    "downtown": ((16.0, 36.0), (0.45, 0.0, 0.35, 0.1, 0.1)),
    "midrise": ((10.0, 24.0), (0.35, 0.2, 0.2, 0.15, 0.1)),
    "lowrise": ((8.0, 14.0), (0.15, 0.45, 0.1, 0.25, 0.05)),
}
CAR_COLORS: dict[str, tuple[int, int, int]] = {
    "white": (235, 235, 232),
    "black": (28, 28, 32),
    "silver": (182, 186, 190),
    "grey": (110, 112, 116),
    "red": (180, 30, 30),
    "blue": (36, 70, 160),
    "dark green": (30, 80, 50),
    "beige": (200, 184, 150),
}


# -- raster helpers -------------------------------------------------------------------------


@dataclass(frozen=True)
class _Grid:
    """A raster over the town: cell (row r, col c) covers x in [x0 + c res, ...)."""

    x0: float
    y1: float
    res: float
    w: int
    h: int

    @classmethod
    def cover(cls, bounds: tuple[float, float, float, float], res: float) -> _Grid:
        x0, y0, x1, y1 = bounds
        return cls(x0, y1, res, int(math.ceil((x1 - x0) / res)), int(math.ceil((y1 - y0) / res)))

    def to_px(self, xy: np.ndarray) -> np.ndarray:
        """Continuous pixel coordinates (col, row) with pixel centres at integers."""
        xy = np.asarray(xy, dtype=float)
        return np.column_stack(
            [(xy[:, 0] - self.x0) / self.res - 0.5, (self.y1 - xy[:, 1]) / self.res - 0.5]
        )

    def to_world(self, px: np.ndarray) -> np.ndarray:
        px = np.asarray(px, dtype=float).reshape(-1, 2)
        return np.column_stack(
            [self.x0 + (px[:, 0] + 0.5) * self.res, self.y1 - (px[:, 1] + 0.5) * self.res]
        )

    def window(self, r0: int, r1: int, c0: int, c1: int) -> tuple[_Grid, tuple[slice, slice]]:
        """The sub-grid of rows ``r0:r1`` and columns ``c0:c1`` (clipped to this grid) and
        the slices that cut it from this grid's arrays."""
        r0, c0 = max(int(r0), 0), max(int(c0), 0)
        r1, c1 = min(int(r1), self.h), min(int(c1), self.w)
        sub = _Grid(self.x0 + c0 * self.res, self.y1 - r0 * self.res, self.res, c1 - c0, r1 - r0)
        return sub, (slice(r0, r1), slice(c0, c1))

    def fill(self, polys: Sequence[np.ndarray], mask: np.ndarray | None = None) -> np.ndarray:
        """Cells whose centre lies in any of ``polys``, OR-ed into ``mask`` if given."""
        m = rasterize_polygons(polys, self.x0, self.y1, self.res, (self.h, self.w))
        if mask is None:
            return m.astype(np.uint8)
        mask |= m
        return mask


@dataclass(frozen=True)
class _Window:
    """A grid-sized mask that is zero outside a window: ``data`` at rows ``r0:``, columns
    ``c0:`` (blocks are small next to the town: their masks live in their bounding box)."""

    data: np.ndarray
    r0: int = 0
    c0: int = 0

    def get(self, r0: int, r1: int, c0: int, c1: int) -> np.ndarray:
        """The mask's ``[r0:r1, c0:c1]`` (grid coordinates)."""
        out = np.zeros((r1 - r0, c1 - c0), self.data.dtype)
        h, w = self.data.shape
        a0, a1 = max(r0, self.r0), min(r1, self.r0 + h)
        b0, b1 = max(c0, self.c0), min(c1, self.c0 + w)
        if a1 > a0 and b1 > b0:
            out[a0 - r0 : a1 - r0, b0 - c0 : b1 - c0] = self.data[
                a0 - self.r0 : a1 - self.r0, b0 - self.c0 : b1 - self.c0
            ]
        return out

    def at(self, r: int, c: int) -> bool:
        h, w = self.data.shape
        r, c = r - self.r0, c - self.c0
        return bool(0 <= r < h and 0 <= c < w and self.data[r, c])


def _component(labels: np.ndarray, stats, k: int, margin: int = 0) -> tuple[np.ndarray, tuple]:
    """Component ``k`` of ``labels`` cut to its bounding box grown by ``margin`` cells:
    the local mask and the ``(rows, cols)`` slices of the box."""
    x, y, w, h = (int(v) for v in stats[k, :4])
    h_all, w_all = labels.shape
    sl = (
        slice(max(y - margin, 0), min(y + h + margin, h_all)),
        slice(max(x - margin, 0), min(x + w + margin, w_all)),
    )
    return labels[sl] == k, sl


def _distance(mask: np.ndarray, res: float) -> np.ndarray:
    """Metres from each cell of ``mask`` to the nearest cell outside it."""
    return cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, 5) * res


def _contour_polys(grid: _Grid, mask: np.ndarray, eps_px: float, min_area: float) -> list:
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    out = []
    for c in contours:
        if cv2.contourArea(c) * grid.res**2 < min_area:
            continue
        c = cv2.approxPolyDP(c, eps_px, True).reshape(-1, 2)
        if len(c) >= 3:
            out.append(_ccw(grid.to_world(c)))
    return out


def _ccw(p: np.ndarray) -> np.ndarray:
    return p[::-1].copy() if _area(p) < 0 else p


def _circle(x: float, y: float, r: float, n: int = 20) -> np.ndarray:
    a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([x + r * np.cos(a), y + r * np.sin(a)])


def _centroid(p: np.ndarray) -> np.ndarray:
    """The area centroid of a simple polygon (the vertex mean if it is degenerate)."""
    x, y = p[:, 0], p[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    a = cross.sum() / 2
    if abs(a) < 1e-9:
        return p.mean(axis=0)
    return np.array([((x + xn) * cross).sum(), ((y + yn) * cross).sum()]) / (6 * a)


# -- landmarks ------------------------------------------------------------------------------

_ARMS = {3: "T-junction", 4: "four-way junction", 5: "five-way junction", 6: "six-way junction"}


def describe_junctions(polygons: Sequence[np.ndarray], arms: Sequence[int]) -> list[Landmark]:
    """Junction landmarks named by their number of arms ("the T-junction").

    Names say what a junction is, not where it lies in the town: an instruction tells
    junctions apart by what is near the target (see :func:`agc_env.tasks.describe_place`).
    Junctions with fewer than 3 arms are bends and get no landmark.
    """
    out = []
    for poly, n in zip(polygons, arms, strict=True):
        if n >= 3:
            c = _centroid(np.asarray(poly, dtype=float))
            name = _ARMS.get(n, f"{n}-way junction")
            out.append(Landmark("junction", float(c[0]), float(c[1]), f"the {name}"))
    return out


# -- dressing -------------------------------------------------------------------------------


@dataclass
class _Ctx:
    town: Town
    cfg: CityConfig
    rng: np.random.Generator
    grid: _Grid
    road: np.ndarray  # any road surface, junction or crosswalk
    dist_road: np.ndarray  # m to the nearest road cell
    occupied: np.ndarray  # building cells so far
    buildings: list[Building]
    areas: dict[str, list[np.ndarray]]


def dress_town(town: Town, seed: int = 0, config: CityConfig | None = None) -> Town:
    """A copy of ``town`` with buildings, trees, parks, parked cars and landmarks added.

    Deterministic in ``seed``. Existing dressing and landmarks of ``town`` are kept.
    """
    cfg = config or CityConfig()
    rng = np.random.default_rng(seed)
    grid = _Grid.cover(town.bounds, cfg.resolution)
    surfaces = [p for kind in LANE_TYPES for p in town.lanes.get(kind, [])]
    road = grid.fill([*surfaces, *town.junctions, *town.crosswalks])
    ctx = _Ctx(
        town=town,
        cfg=cfg,
        rng=rng,
        grid=grid,
        road=road,
        dist_road=_distance(road == 0, grid.res),
        occupied=np.zeros_like(road),
        buildings=[],
        areas={k: [np.asarray(p) for p in v] for k, v in town.areas.items()},
    )
    free = (ctx.dist_road > cfg.setback[0]).astype(np.uint8)
    n_lab, labels, stats, _ = cv2.connectedComponentsWithStats(free, connectivity=4)
    border = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    blocks, verges = [], []
    for k in range(1, n_lab):
        if k in border:
            continue
        area = stats[k, cv2.CC_STAT_AREA] * grid.res**2
        comp, sl = _component(labels, stats, k)
        big = area >= cfg.min_block_area and ctx.dist_road[sl][comp].max() >= cfg.setback[1] + 4.0
        (blocks if big else verges).append(k)

    center = np.array(
        [(town.bounds[0] + town.bounds[2]) / 2, (town.bounds[1] + town.bounds[3]) / 2]
    )
    parks = _choose_parks(ctx, blocks, stats)
    landmarks = list(town.landmarks)
    trees: list[Tree] = list(town.trees)
    for k in blocks:
        if k in parks:
            continue
        _build_block(ctx, *_component(labels, stats, k), center)
    is_outer = np.zeros(n_lab, bool)
    is_outer[border] = True
    is_outer[0] = False
    outer = is_outer[labels]
    _build_band(ctx, outer)
    for k in parks:
        trees += _make_park(ctx, *_component(labels, stats, k, margin=4), landmarks)
    for k in verges:
        comp, (rows, cols) = _component(labels, stats, k, margin=2)
        sub, _ = grid.window(rows.start, rows.stop, cols.start, cols.stop)
        comp = cv2.dilate(comp.astype(np.uint8), np.ones((3, 3), np.uint8))
        comp &= road[rows, cols] == 0
        ctx.areas.setdefault("grass", []).extend(_contour_polys(sub, comp, 0.7, 4.0))
    trees += _street_trees(ctx)
    trees += _outskirt_trees(ctx, outer)
    parked = list(town.parked) + _parked_cars(ctx)
    landmarks += _boulevards(ctx, trees)
    if ctx.buildings:
        # the tallest building is raised to the top of the range: a unique tower
        i = max(range(len(ctx.buildings)), key=lambda j: ctx.buildings[j].height)
        tower = dataclasses.replace(ctx.buildings[i], height=float(cfg.height[1]))
        ctx.buildings[i] = tower
        c = tower.centroid
        landmarks.append(Landmark("tower", float(c[0]), float(c[1]), "the tallest tower"))
    return dataclasses.replace(
        town,
        buildings=list(town.buildings) + ctx.buildings,
        trees=trees,
        parked=parked,
        landmarks=landmarks,
        areas=ctx.areas,
    )


def _choose_parks(ctx: _Ctx, blocks: list[int], stats) -> list[int]:
    n = ctx.cfg.n_parks
    if n is None:
        n = 1 if len(blocks) <= 6 else 2
    res2 = ctx.grid.res**2
    if n <= 0 or not blocks:
        return []
    fit = [k for k in blocks if 600.0 <= stats[k, cv2.CC_STAT_AREA] * res2 <= 6000.0]
    chosen = [fit[int(i)] for i in ctx.rng.choice(len(fit), size=min(n, len(fit)), replace=False)]
    # too few park-sized blocks: take the smallest of the others
    rest = sorted((k for k in blocks if k not in fit), key=lambda k: stats[k, cv2.CC_STAT_AREA])
    return sorted(chosen + rest[: n - len(chosen)])


@functools.lru_cache(maxsize=64)
def _cdf(weights: tuple[float, ...]) -> np.ndarray:
    w = np.asarray(weights, dtype=float)
    cdf = (w / w.sum()).cumsum()
    return cdf / cdf[-1]


def _pick(rng: np.random.Generator, weights: tuple[float, ...]) -> int:
    """``rng.choice(len(weights), p=normalised weights)``, the same draw, without its checks."""
    return int(_cdf(tuple(weights)).searchsorted(rng.random(), side="right"))


def _roof(rng: np.random.Generator, weights: tuple[float, ...]) -> tuple[int, int, int]:
    names = list(ROOF_PALETTES)
    palette = ROOF_PALETTES[names[_pick(rng, weights)]]
    base = np.asarray(palette[int(rng.integers(len(palette)))])
    return tuple(int(v) for v in np.clip(base + rng.integers(-8, 9, size=3), 0, 255))


def _district(ctx: _Ctx, centroid: np.ndarray, center: np.ndarray) -> str:
    x0, y0, x1, y1 = ctx.town.bounds
    r = np.hypot(*(centroid - center)) / (0.5 * math.hypot(x1 - x0, y1 - y0))
    p_down = max(0.0, 0.7 - 1.4 * r)
    p_low = min(0.7, 0.15 + r)
    p = np.array([p_down, max(1.0 - p_down - p_low, 0.1), p_low])
    return ("downtown", "midrise", "lowrise")[_pick(ctx.rng, tuple(p.tolist()))]


def _place(ctx: _Ctx, corners: np.ndarray, region: _Window, style: str, interior: bool) -> bool:
    """Put a building on ``corners`` (a rectangle) clipped to ``region``; False if it fails."""
    grid, cfg, rng = ctx.grid, ctx.cfg, ctx.rng
    px = grid.to_px(corners)
    cols, rows = px[:, 0].tolist(), px[:, 1].tolist()
    c0, r0 = max(math.floor(min(cols)) - 1, 0), max(math.floor(min(rows)) - 1, 0)
    c1, r1 = min(math.ceil(max(cols)) + 2, grid.w), min(math.ceil(max(rows)) + 2, grid.h)
    if c1 - c0 < 2 or r1 - r0 < 2:
        return True
    rect = np.zeros((r1 - r0, c1 - c0), np.uint8)
    pts = np.round((px - [c0, r0]) * 8).astype(np.int32)
    cv2.fillPoly(rect, [pts], 1, lineType=cv2.LINE_8, shift=3)
    allowed = region.get(r0, r1, c0, c1) & (ctx.occupied[r0:r1, c0:c1] == 0)
    inter = rect & allowed
    n_rect, n_inter = cv2.countNonZero(rect), cv2.countNonZero(inter)
    if n_inter * grid.res**2 < cfg.min_footprint:
        return True  # nothing worth building here: not a failure
    if n_inter == n_rect:
        footprint = _ccw(corners)
        mask = rect
    else:
        contours, _ = cv2.findContours(inter, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        hull = cv2.convexHull(max(contours, key=cv2.contourArea))
        hull = cv2.approxPolyDP(hull, 0.5, True).reshape(-1, 2)
        if len(hull) < 3:
            return True
        mask = np.zeros_like(rect)
        cv2.fillPoly(mask, [hull.astype(np.int32)], 1)
        # the hull may leave the lot's region, but never come near a road or a building
        hard = (ctx.dist_road[r0:r1, c0:c1] <= cfg.setback[0]) | (ctx.occupied[r0:r1, c0:c1] > 0)
        if (mask.astype(bool) & hard).any():
            return False
        footprint = _ccw(grid.to_world(hull + [c0, r0]))
        if abs(_area(footprint)) < cfg.min_footprint:
            return True
    ctx.occupied[r0:r1, c0:c1] |= mask
    if interior and rng.random() < cfg.courtyard_prob:
        ctx.areas.setdefault("grass", []).append(footprint)
        return True
    (lo, hi), weights = DISTRICTS[style]
    height = min(max(round(rng.uniform(lo, hi) * 2) / 2, cfg.height[0]), cfg.height[1])
    if interior:
        height = max(cfg.height[0], round(height * 0.6 * 2) / 2)
    roof = _roof(rng, weights if rng.random() > 0.06 else (0, 0, 0, 0, 1))
    wall = WALL_COLORS[int(rng.integers(len(WALL_COLORS)))]
    ctx.buildings.append(Building(footprint, height, roof, wall))
    return True


def _area(p: np.ndarray) -> float:
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(x[:-1] @ y[1:] - x[1:] @ y[:-1] + x[-1] * y[0] - x[0] * y[-1])


def _build_block(ctx: _Ctx, comp: np.ndarray, box: tuple, center: np.ndarray) -> None:
    """Cut one enclosed block (``comp`` in its bounding ``box``) into lots by recursive
    splitting and build on them."""
    cfg, rng, grid = ctx.cfg, ctx.rng, ctx.grid
    setback = rng.uniform(*cfg.setback)
    local = (comp & (ctx.dist_road[box] > setback)).astype(np.uint8)
    region = _Window(local, box[0].start, box[1].start)
    rows, cols = np.nonzero(local)
    rows, cols = rows + region.r0, cols + region.c0
    if len(rows) < 4:
        return
    pts = grid.to_world(np.column_stack([cols, rows]))
    (cx, cy), _, ang = cv2.minAreaRect(pts.astype(np.float32))
    theta = math.radians(ang)
    eu = np.array([math.cos(theta), math.sin(theta)])
    ev = np.array([-eu[1], eu[0]])
    rel = pts - [cx, cy]
    u, v = rel @ eu, rel @ ev
    style = _district(ctx, np.array([cx, cy]), center)
    # lots as (u0, u1, v0, v1) in the block's frame, split depth, split even if small
    stack = [(u.min() - 1, u.max() + 1, v.min() - 1, v.max() + 1, 0, False)]
    while stack:
        u0, u1, v0, v1, depth, force = stack.pop()
        lu, lv = u1 - u0, v1 - v0
        if force or (max(lu, lv) > rng.uniform(*cfg.lot_side) and depth < 14):
            if max(lu, lv) < 6.0:
                continue
            f = rng.uniform(0.35, 0.65)
            if lu >= lv:
                um = u0 + f * lu
                stack += [(u0, um, v0, v1, depth + 1, False), (um, u1, v0, v1, depth + 1, False)]
            else:
                vm = v0 + f * lv
                stack += [(u0, u1, v0, vm, depth + 1, False), (u0, u1, vm, v1, depth + 1, False)]
            continue
        gap = rng.uniform(*cfg.alley) / 2
        a0, a1, b0, b1 = u0 + gap, u1 - gap, v0 + gap, v1 - gap
        if a1 - a0 < 3.0 or b1 - b0 < 3.0:
            continue
        local = np.array([[a0, b0], [a1, b0], [a1, b1], [a0, b1]])
        corners = local[:, :1] * eu + local[:, 1:] * ev + [cx, cy]
        mid = grid.to_px(corners.mean(axis=0, keepdims=True))[0]
        r, c = (
            int(np.clip(round(mid[1]), 0, grid.h - 1)),
            int(np.clip(round(mid[0]), 0, grid.w - 1)),
        )
        interior = ctx.dist_road[r, c] > setback + 0.75 * cfg.lot_side[1] and region.at(r, c)
        if not _place(ctx, corners, region, style, bool(interior)):
            # the clipped lot is not convex: split it and try the halves
            stack.append((u0, u1, v0, v1, depth + 1, True))


def _build_band(ctx: _Ctx, outer: np.ndarray) -> None:
    """Lots along the road edge outside the outermost roads, fronting the road."""
    cfg, grid = ctx.cfg, ctx.grid
    setback = float(np.mean(cfg.setback))
    base = (outer & (ctx.dist_road > setback)).astype(np.uint8)
    region = base & (ctx.dist_road <= setback + cfg.band_depth[1])
    e = int(2.0 / grid.res)  # keep clear of the map border
    region[:e] = region[-e:] = 0
    region[:, :e] = region[:, -e:] = 0
    contours, _ = cv2.findContours(base, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
    for cnt in contours:
        p = cnt.reshape(-1, 2)
        near = ctx.dist_road[p[:, 1], p[:, 0]] <= setback + 2 * grid.res
        for run in _cyclic_runs(near):
            if len(run) >= 10:
                _frontage_lots(ctx, _smooth(grid.to_world(p[run]), 5), base, _Window(region))


def _cyclic_runs(flags: np.ndarray) -> list[np.ndarray]:
    """Index runs where ``flags`` holds, on a cyclic sequence (a closed contour)."""
    if flags.all():
        return [np.arange(len(flags))]
    shift = int(np.argmin(flags))  # start the sequence at a False
    f = np.roll(flags, -shift).astype(np.int8)
    edges = np.diff(np.concatenate([[0], f, [0]]))
    starts, stops = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]
    return [(np.arange(a, b) + shift) % len(flags) for a, b in zip(starts, stops, strict=True)]


def _smooth(line: np.ndarray, k: int) -> np.ndarray:
    """A moving average over 2k + 1 points (removes the contour's pixel steps)."""
    if len(line) <= 2 * k:
        return line
    kern = np.ones(2 * k + 1) / (2 * k + 1)
    return np.column_stack(
        [np.convolve(np.pad(line[:, i], k, mode="edge"), kern, "valid") for i in (0, 1)]
    )


def _frontage_lots(ctx: _Ctx, line: np.ndarray, base: np.ndarray, region: _Window) -> None:
    """Rectangular lots fronting ``line`` (the building line), reaching into ``base``."""
    cfg, rng, grid = ctx.cfg, ctx.rng, ctx.grid
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(line, axis=0).T))])

    def at(s: float) -> np.ndarray:
        return np.array([np.interp(s, cum, line[:, 0]), np.interp(s, cum, line[:, 1])])

    s = rng.uniform(0.0, 3.0)
    while s < cum[-1]:
        s_end = min(s + rng.uniform(*cfg.band_frontage), cum[-1])
        if s_end - s < 8.0:
            break
        a, b = at(s), at(s_end)
        chord = float(np.hypot(*(b - a)))
        if chord > 0.6 * (s_end - s):  # skip tight bends of the road edge
            d = (b - a) / chord
            n = np.array([-d[1], d[0]])
            probe = np.round(grid.to_px(((a + b) / 2 + 4.0 * n)[None])[0]).astype(int)
            c, r = probe
            if not (0 <= r < grid.h and 0 <= c < grid.w and base[r, c]):
                n = -n  # the lot reaches away from the road
            depth = rng.uniform(*cfg.band_depth)
            corners = np.array([a, b, b + depth * n, a + depth * n])
            _place(ctx, corners, region, "lowrise" if rng.random() < 0.5 else "midrise", False)
        s = s_end + rng.uniform(*cfg.alley)


def _poisson(
    rng: np.random.Generator, cand: np.ndarray, spacing_px: float, shape, blocked=None
) -> np.ndarray:
    """Greedy Poisson-disk selection of candidate cells (row, col), in a seeded order."""
    if len(cand) == 0:
        return cand
    taken = np.zeros(shape, np.uint8) if blocked is None else blocked.copy()
    order = rng.permutation(len(cand))
    # thin to one candidate per cell of half the spacing: the same spread, far fewer tries
    cell = np.floor(cand[order] / max(spacing_px / 2, 1.0)).astype(np.int64)
    _, first = np.unique(cell[:, 0] * 1_000_003 + cell[:, 1], return_index=True)
    order = order[np.sort(first)]
    keep = []
    r = int(round(spacing_px))
    for i in order:
        y, x = cand[i]
        if taken[y, x]:
            continue
        keep.append(i)
        cv2.circle(taken, (int(x), int(y)), r, 1, -1)
    return cand[np.sort(np.array(keep, dtype=int))]


def _scatter(rng: np.random.Generator, mask: np.ndarray, spacing_px: float) -> np.ndarray:
    """Cells (row, col) of ``mask`` scattered at least ``spacing_px`` apart (blue noise).

    One random cell per square of side ``spacing_px`` (kept where ``mask`` holds, so the
    density follows the mask's cover); the squares are taken in four interleaved
    classes, each point of a class dropped if a point of an earlier class is closer
    than the spacing. Linear in the number of squares: large areas cost no sort.
    """
    h, w = mask.shape
    side = max(float(spacing_px), 1.0)
    ni, nj = int(math.ceil(h / side)), int(math.ceil(w / side))
    if ni == 0 or nj == 0:
        return np.zeros((0, 2), int)
    ii, jj = np.meshgrid(np.arange(ni), np.arange(nj), indexing="ij")
    r = ((ii + rng.random(ii.shape)) * side).astype(int).ravel()
    c = ((jj + rng.random(jj.shape)) * side).astype(int).ravel()
    cls = ((ii % 2) * 2 + (jj % 2)).ravel()
    ok = (r < h) & (c < w)
    ok[ok] = mask[r[ok], c[ok]]
    r, c, cls = r[ok], c[ok], cls[ok]
    kept = np.zeros(len(r), bool)
    for k in rng.permutation(4):
        sel = np.nonzero(cls == k)[0]
        if kept.any() and len(sel):
            done = np.nonzero(kept)[0]
            a, _ = pairs_within(
                np.column_stack([r[sel], c[sel]]).astype(float),
                np.column_stack([r[done], c[done]]).astype(float),
                side,
            )
            sel = np.delete(sel, np.unique(a))
        kept[sel] = True
    order = np.lexsort((c[kept], r[kept]))
    return np.column_stack([r[kept], c[kept]])[order]


def _make_park(ctx: _Ctx, comp: np.ndarray, box: tuple, landmarks: list[Landmark]) -> list[Tree]:
    """A park on block ``comp`` (in its bounding ``box``, grown to hold the dilation)."""
    cfg, rng = ctx.cfg, ctx.rng
    grid, _ = ctx.grid.window(box[0].start, box[0].stop, box[1].start, box[1].stop)
    park = cv2.dilate(comp.astype(np.uint8), np.ones((3, 3), np.uint8), iterations=3)
    park &= ctx.road[box] == 0
    ctx.areas.setdefault("grass", []).extend(_contour_polys(grid, park, 0.7, 20.0))
    inner = _distance(park, grid.res)
    # the plaza: the most central of the points deepest inside the park
    rows, cols = np.nonzero(inner >= 0.9 * inner.max())
    mid = np.argwhere(park).mean(axis=0)
    i = int(np.argmin(np.hypot(rows - mid[0], cols - mid[1])))
    r, c = rows[i], cols[i]
    px, py = grid.to_world(np.array([[c, r]]))[0]
    keep_out = np.zeros_like(park)
    name = "the park"
    landmarks.append(Landmark("park", float(px), float(py), name))
    if inner[r, c] >= 8.0:
        rp = min(8.0, 0.45 * float(inner[r, c]))
        plaza = _circle(px, py, rp, 24)
        ctx.areas.setdefault("plaza", []).append(plaza)
        ctx.areas.setdefault("water", []).append(_circle(px, py, 0.35 * rp, 20))
        # a footpath along the park's long axis through the plaza
        rows, cols = np.nonzero(park)
        pts = grid.to_world(np.column_stack([cols, rows])).astype(np.float32)
        (_, _), (w, h), ang = cv2.minAreaRect(pts)
        theta = math.radians(ang if w >= h else ang + 90.0)
        e = np.array([math.cos(theta), math.sin(theta)])
        n = np.array([-e[1], e[0]])
        half = max(w, h)
        path = np.array(
            [
                [px, py] + s * half * e + q * 1.25 * n
                for s, q in ((-1, -1), (1, -1), (1, 1), (-1, 1))
            ]
        )
        pm = grid.fill([path]) & cv2.erode(park, np.ones((3, 3), np.uint8))
        ctx.areas["plaza"].extend(_contour_polys(grid, pm, 0.5, 4.0))
        grid.fill([path, _circle(px, py, rp + 1.5)], keep_out)
        landmarks.append(Landmark("plaza", float(px), float(py), f"the fountain in {name}"))
    ok = (inner >= 2.5) & (keep_out == 0)
    chosen = _scatter(rng, ok, 7.0 / grid.res)
    return [_tree(rng, grid, rc, cfg, None) for rc in chosen]


def _tree(rng, grid: _Grid, rc, cfg: CityConfig, max_radius: float | None) -> Tree:
    x, y = grid.to_world(np.array([[rc[1], rc[0]]]))[0]
    radius = rng.uniform(*cfg.tree_radius)
    if max_radius is not None:
        radius = float(np.clip(radius, cfg.tree_radius[0] * 0.6, max(max_radius, 1.2)))
    height = rng.uniform(*cfg.tree_height)
    return Tree(float(x), float(y), round(float(radius), 2), round(float(height), 2), 0.25)


def _street_trees(ctx: _Ctx) -> list[Tree]:
    """Trees along the middle of sidewalks and medians, off driving lanes."""
    cfg, rng, grid, town = ctx.cfg, ctx.rng, ctx.grid, ctx.town
    driving = grid.fill(town.lanes.get("driving", []))
    grid.fill(town.junctions, driving)
    grid.fill(town.crosswalks, driving)
    clear = _distance(driving == 0, grid.res)
    hot = grid.fill(town.junctions)
    grid.fill(town.crosswalks, hot)
    far_hot = _distance(hot == 0, grid.res) > 4.0
    blocked = ctx.occupied.copy()
    trees = []
    for kind in ("sidewalk", "median"):
        surf = grid.fill(town.lanes.get(kind, []))
        if not surf.any():
            continue
        d = _distance(surf, grid.res)
        ridge = d >= cv2.dilate(d, np.ones((3, 3), np.uint8)) - 1e-6
        ok = ridge & (d >= 1.0) & (clear >= 1.25) & far_hot & (ctx.occupied == 0)
        cand = np.column_stack(np.nonzero(ok))
        chosen = _poisson(rng, cand, cfg.tree_spacing / grid.res, surf.shape, blocked)
        for rc in chosen:
            cv2.circle(blocked, (int(rc[1]), int(rc[0])), int(cfg.tree_spacing / grid.res), 1, -1)
            trees.append(_tree(rng, grid, rc, cfg, float(d[rc[0], rc[1]]) + 1.0))
    return trees


def _outskirt_trees(ctx: _Ctx, outer: np.ndarray) -> list[Tree]:
    """Loose groups of trees on the open land beyond the outer building band."""
    cfg, grid = ctx.cfg, ctx.grid
    e = int(3.0 / grid.res)
    ok = outer & (ctx.dist_road > cfg.setback[1] + cfg.band_depth[1] + 3.0)
    ok &= _distance(ctx.occupied == 0, grid.res) > 3.0
    ok[:e] = ok[-e:] = False
    ok[:, :e] = ok[:, -e:] = False
    chosen = _scatter(ctx.rng, ok, 1.2 * cfg.tree_spacing / grid.res)
    keep = ctx.rng.random(len(chosen)) < 0.5
    return [_tree(ctx.rng, grid, rc, cfg, None) for rc in chosen[keep]]


def _lane_segments(town: Town) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    a, b, direction = [], [], []
    for lane in town.centerlines:
        p = np.asarray(lane.points)
        if len(p) >= 2:
            a.append(p[:-1])
            b.append(p[1:])
            direction.append(np.full(len(p) - 1, lane.direction))
    if not a:
        return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0)
    return np.concatenate(a), np.concatenate(b), np.concatenate(direction)


def _parked_cars(ctx: _Ctx) -> list[Vehicle]:
    """A few cars on shoulders wide enough for one, clear of junctions and driving lanes."""
    cfg, rng, grid, town = ctx.cfg, ctx.rng, ctx.grid, ctx.town
    if cfg.n_parked <= 0:
        return []
    shoulder = grid.fill(town.lanes.get("shoulder", []))
    if not shoulder.any():
        return []
    d = _distance(shoulder, grid.res)
    hot = grid.fill(town.junctions)
    grid.fill(town.crosswalks, hot)
    far_hot = _distance(hot == 0, grid.res) > 8.0
    ridge = d >= cv2.dilate(d, np.ones((3, 3), np.uint8)) - 1e-6
    cand = np.column_stack(np.nonzero(ridge & (d >= 0.95) & far_hot))
    if len(cand) == 0:
        return []
    a, b, direction = _lane_segments(town)
    if len(a) == 0:
        return []
    ab = b - a
    lab2 = np.maximum((ab**2).sum(axis=1), 1e-9)
    names = list(CAR_COLORS)
    cars: list[Vehicle] = []
    for i in rng.permutation(len(cand)):
        if len(cars) >= cfg.n_parked:
            break
        x, y = grid.to_world(cand[i][::-1][None])[0]
        if any(math.hypot(x - c.x, y - c.y) < 12.0 for c in cars):
            continue
        t = np.clip(((np.array([x, y]) - a) * ab).sum(axis=1) / lab2, 0.0, 1.0)
        k = int(np.argmin(np.hypot(*(a + ab * t[:, None] - [x, y]).T)))
        yaw = math.atan2(ab[k, 1], ab[k, 0]) + (0.0 if direction[k] > 0 else math.pi)
        color = names[int(rng.integers(len(names)))]
        car = Vehicle(
            x=float(x),
            y=float(y),
            yaw=float((yaw + math.pi) % (2 * math.pi) - math.pi),
            length=round(float(rng.uniform(4.0, 4.7)), 2),
            width=1.8,
            height=round(float(rng.uniform(1.4, 1.65)), 2),
            color=CAR_COLORS[color],
            color_name=color,
            kind="car",
            id=f"parked-{len(cars)}",
        )
        if _car_clear(ctx, car):
            cars.append(car)
    return cars


def _car_clear(ctx: _Ctx, car: Vehicle) -> bool:
    """No sample of the car's footprint lies on a driving lane or a building."""
    c, s = math.cos(car.yaw), math.sin(car.yaw)
    u, v = np.meshgrid(
        np.linspace(-car.length / 2 + 0.1, car.length / 2 - 0.1, 9),
        np.linspace(-car.width / 2 + 0.1, car.width / 2 - 0.1, 4),
    )
    pts = np.column_stack(
        [car.x + u.ravel() * c - v.ravel() * s, car.y + u.ravel() * s + v.ravel() * c]
    )
    if ctx.town.on_surface(pts, "driving").any():
        return False
    px = np.round(ctx.grid.to_px(pts)).astype(int)
    inside = (px[:, 0] >= 0) & (px[:, 0] < ctx.grid.w) & (px[:, 1] >= 0) & (px[:, 1] < ctx.grid.h)
    return bool(inside.all() and not ctx.occupied[px[:, 1], px[:, 0]].any())


def _boulevards(ctx: _Ctx, trees: list[Tree]) -> list[Landmark]:
    """A landmark on the longest median, if the town has one."""
    medians = ctx.town.lanes.get("median", [])
    if not medians:
        return []
    grid = ctx.grid
    mask = cv2.dilate(grid.fill(medians), np.ones((5, 5), np.uint8))
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if n <= 1:
        return []
    k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    rows, cols = np.nonzero(labels == k)
    pts = grid.to_world(np.column_stack([cols, rows]))
    mid = pts.mean(axis=0)
    pts_near = pts[np.argmin(np.hypot(*(pts - mid).T))]
    tree_px = np.round(grid.to_px(np.array([[t.x, t.y] for t in trees]).reshape(-1, 2))).astype(int)
    on = [
        labels[r, c] == k
        for c, r in tree_px
        if 0 <= r < labels.shape[0] and 0 <= c < labels.shape[1]
    ]
    desc = "the tree-lined boulevard" if sum(on) >= 3 else "the boulevard with the green median"
    return [Landmark("boulevard", float(pts_near[0]), float(pts_near[1]), desc)]
