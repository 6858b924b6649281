"""Scene dressing: buildings, trees, parks, farmland, parked cars and landmarks.

CARLA's OpenDRIVE maps (and procedural road networks) carry no buildings. The blocks
are the holes the roads leave: the road surfaces are rasterised and the enclosed
components of the rest become blocks. How each is dressed follows its land use
(:mod:`agc_env.town.landuse`): city blocks are cut into lots by recursive splitting in
the block's own frame and built up after a setback from the sidewalk, one or two become
parks (grass, trees, a plaza with a fountain); suburban blocks get houses along their
streets and gardens behind; farmland gets fields, meadows, woods, farm tracks and
farmsteads. Outside the outermost roads, the city's fringe gets a band of lots fronting
the road (a few of them car parks) and trees beyond; the rest is farmland. Trees line
sidewalks and medians; cars park at the kerb of streets (:mod:`agc_env.town.parking`)
and in the car parks. Everything follows ``seed``; building footprints are convex and
never touch a road surface.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from agc_env.town.landuse import (
    LandUseConfig,
    RoadSide,
    block_zone,
    farm_sites,
    farmland,
    fringe_mask,
    on_highway,
)
from agc_env.town.model import (
    LANE_TYPES,
    Building,
    Landmark,
    Town,
    Tree,
    Vehicle,
)
from agc_env.town.parking import KERB_SPACING, parking_slots
from agc_env.town.planning import (
    Grid,
    Window,
    ccw,
    centroid,
    circle,
    component,
    contour_polys,
    cyclic_runs,
    distance,
    poisson,
    scatter,
    signed_area,
    smooth,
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
    n_parked: int | None = None  # parked cars at most (None: one per parked_spacing of kerb)
    parked_spacing: float = 60.0  # m of kerb per parked car
    parking_lot_prob: float = 0.08  # a frontage lot of the city fringe becomes a car park
    house_frontage: tuple[float, float] = (12.0, 18.0)  # suburban houses along the street
    house_depth: tuple[float, float] = (9.0, 13.0)
    garden_gap: tuple[float, float] = (5.0, 12.0)
    land: LandUseConfig = field(default_factory=LandUseConfig)


ROOF_PALETTES: dict[str, list[tuple[int, int, int]]] = {
    "grey": [(128, 128, 128), (150, 150, 152), (108, 110, 114), (172, 170, 166)],
    "terracotta": [(176, 86, 62), (192, 104, 74), (158, 78, 58)],
    "slate": [(58, 66, 78), (72, 80, 92), (50, 56, 64)],
    "beige": [(212, 196, 164), (198, 182, 148), (224, 210, 182)],
    "green": [(98, 138, 82), (84, 124, 72)],
    "barn": [(142, 52, 42), (118, 44, 38), (96, 98, 100)],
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
    "house": ((6.0, 9.0), (0.1, 0.5, 0.2, 0.2, 0.0)),
    "farm": ((6.0, 8.5), (0.05, 0.55, 0.15, 0.25, 0.0)),
    "barn": ((6.5, 9.0), (0.0, 0.0, 0.0, 0.0, 0.0, 1.0)),
}
RURAL_STYLES = ("house", "farm", "barn")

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
            c = centroid(np.asarray(poly, dtype=float))
            name = _ARMS.get(n, f"{n}-way junction")
            out.append(Landmark("junction", float(c[0]), float(c[1]), f"the {name}"))
    return out


# -- dressing -------------------------------------------------------------------------------


@dataclass
class _Ctx:
    town: Town
    cfg: CityConfig
    rng: np.random.Generator
    grid: Grid
    road: np.ndarray  # any road surface, junction or crosswalk
    dist_road: np.ndarray  # m to the nearest road cell
    occupied: np.ndarray  # building cells so far
    buildings: list[Building]
    areas: dict[str, list[np.ndarray]]
    city_buildings: list[int] = field(default_factory=list)  # not houses, farms or barns


def dress_town(town: Town, seed: int = 0, config: CityConfig | None = None) -> Town:
    """A copy of ``town`` with buildings, trees, parks, parked cars and landmarks added.

    Deterministic in ``seed``. Existing dressing and landmarks of ``town`` are kept.
    """
    cfg = config or CityConfig()
    rng = np.random.default_rng(seed)
    grid = Grid.cover(town.bounds, cfg.resolution)
    surfaces = [p for kind in LANE_TYPES for p in town.lanes.get(kind, [])]
    surfaces += [d.polygon for d in town.decks]  # nothing is built under a bridge
    road = grid.fill([*surfaces, *town.junctions, *town.crosswalks])
    ctx = _Ctx(
        town=town,
        cfg=cfg,
        rng=rng,
        grid=grid,
        road=road,
        dist_road=distance(road == 0, grid.res),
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
        comp, sl = component(labels, stats, k)
        big = area >= cfg.min_block_area and ctx.dist_road[sl][comp].max() >= cfg.setback[1] + 4.0
        (blocks if big else verges).append(k)

    center = np.array(
        [(town.bounds[0] + town.bounds[2]) / 2, (town.bounds[1] + town.bounds[3]) / 2]
    )
    zone = {k: block_zone(stats[k, cv2.CC_STAT_AREA] * grid.res**2, cfg.land) for k in blocks}
    city = [k for k in blocks if zone[k] == "city"]
    parks = _choose_parks(ctx, city, stats)
    landmarks = list(town.landmarks)
    trees: list[Tree] = list(town.trees)
    for k in city:
        if k not in parks:
            _build_block(ctx, *component(labels, stats, k), center)
    for k in blocks:
        if zone[k] == "suburb":
            trees += _build_suburb(ctx, *component(labels, stats, k))
    is_outer = np.zeros(n_lab, bool)
    is_outer[border] = True
    is_outer[0] = False
    outer = is_outer[labels]
    # the city's fringe: outer land near city blocks or beside streets with sidewalks
    is_city = np.zeros(n_lab, bool)
    is_city[city] = True
    walk = grid.fill(town.lanes.get("sidewalk", []))
    near_city = fringe_mask(is_city[labels] | (walk > 0), grid.res, cfg.land.fringe)
    frontage = _build_band(ctx, outer & near_city)
    for k in parks:
        trees += _make_park(ctx, *component(labels, stats, k, margin=4), landmarks)
    for k in verges:
        comp, (rows, cols) = component(labels, stats, k, margin=2)
        sub, _ = grid.window(rows.start, rows.stop, cols.start, cols.stop)
        comp = cv2.dilate(comp.astype(np.uint8), np.ones((3, 3), np.uint8))
        comp &= road[rows, cols] == 0
        ctx.areas.setdefault("grass", []).extend(contour_polys(sub, comp, 0.7, 4.0))
    is_farm = np.zeros(n_lab, bool)
    is_farm[[k for k in blocks if zone[k] == "farmland"]] = True
    farm_region = (is_farm[labels] | (outer & ~near_city)) & ~frontage & (ctx.occupied == 0)
    if farm_region.any():
        trees += _build_farmland(ctx, farm_region, landmarks)
    trees += _street_trees(ctx)
    trees += _outskirt_trees(ctx, outer & near_city)
    parked = list(town.parked) + _parked_cars(ctx, trees, landmarks)
    landmarks += _boulevards(ctx, trees)
    if ctx.city_buildings:
        # the tallest city building is raised to the top of the range: a unique tower
        i = max(ctx.city_buildings, key=lambda j: ctx.buildings[j].height)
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


def _claim(ctx: _Ctx, corners: np.ndarray, region: Window) -> tuple[bool, np.ndarray | None]:
    """Claim the cells of ``corners`` (a rectangle) clipped to ``region`` for a building
    or a yard: ``(ok, footprint)``; footprint None if too little is left (not a failure),
    ok False if the clipped lot is not convex enough to build on."""
    grid, cfg = ctx.grid, ctx.cfg
    px = grid.to_px(corners)
    cols, rows = px[:, 0].tolist(), px[:, 1].tolist()
    c0, r0 = max(math.floor(min(cols)) - 1, 0), max(math.floor(min(rows)) - 1, 0)
    c1, r1 = min(math.ceil(max(cols)) + 2, grid.w), min(math.ceil(max(rows)) + 2, grid.h)
    if c1 - c0 < 2 or r1 - r0 < 2:
        return True, None
    rect = np.zeros((r1 - r0, c1 - c0), np.uint8)
    pts = np.round((px - [c0, r0]) * 8).astype(np.int32)
    cv2.fillPoly(rect, [pts], 1, lineType=cv2.LINE_8, shift=3)
    allowed = region.get(r0, r1, c0, c1) & (ctx.occupied[r0:r1, c0:c1] == 0)
    inter = rect & allowed
    n_rect, n_inter = cv2.countNonZero(rect), cv2.countNonZero(inter)
    if n_inter * grid.res**2 < cfg.min_footprint:
        return True, None  # nothing worth building here: not a failure
    if n_inter == n_rect:
        footprint = ccw(corners)
        mask = rect
    else:
        contours, _ = cv2.findContours(inter, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        hull = cv2.convexHull(max(contours, key=cv2.contourArea))
        hull = cv2.approxPolyDP(hull, 0.5, True).reshape(-1, 2)
        if len(hull) < 3:
            return True, None
        mask = np.zeros_like(rect)
        cv2.fillPoly(mask, [hull.astype(np.int32)], 1)
        # the hull may leave the lot's region, but never come near a road or a building
        hard = (ctx.dist_road[r0:r1, c0:c1] <= cfg.setback[0]) | (ctx.occupied[r0:r1, c0:c1] > 0)
        if (mask.astype(bool) & hard).any():
            return False, None
        footprint = ccw(grid.to_world(hull + [c0, r0]))
        if abs(signed_area(footprint)) < cfg.min_footprint:
            return True, None
    ctx.occupied[r0:r1, c0:c1] |= mask
    return True, footprint


def _place(ctx: _Ctx, corners: np.ndarray, region: Window, style: str, interior: bool) -> bool:
    """Put a building on ``corners`` (a rectangle) clipped to ``region``; False if it fails."""
    cfg, rng = ctx.cfg, ctx.rng
    ok, footprint = _claim(ctx, corners, region)
    if footprint is None:
        return ok
    if interior and rng.random() < cfg.courtyard_prob:
        ctx.areas.setdefault("grass", []).append(footprint)
        return True
    (lo, hi), weights = DISTRICTS[style]
    floor = lo if style in RURAL_STYLES else cfg.height[0]  # houses and barns stay low
    height = min(max(round(rng.uniform(lo, hi) * 2) / 2, floor), cfg.height[1])
    if interior:
        height = max(cfg.height[0], round(height * 0.6 * 2) / 2)
    roof = _roof(rng, weights if rng.random() > 0.06 or style == "barn" else (0, 0, 0, 0, 1))
    wall = WALL_COLORS[int(rng.integers(len(WALL_COLORS)))]
    if style not in RURAL_STYLES:
        ctx.city_buildings.append(len(ctx.buildings))
    ctx.buildings.append(Building(footprint, height, roof, wall))
    return True


def _build_block(ctx: _Ctx, comp: np.ndarray, box: tuple, center: np.ndarray) -> None:
    """Cut one enclosed block (``comp`` in its bounding ``box``) into lots by recursive
    splitting and build on them."""
    cfg, rng, grid = ctx.cfg, ctx.rng, ctx.grid
    setback = rng.uniform(*cfg.setback)
    local = (comp & (ctx.dist_road[box] > setback)).astype(np.uint8)
    region = Window(local, box[0].start, box[1].start)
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


@dataclass(frozen=True)
class _Frontage:
    """Lots along a street: their frontage, depth and the gaps between them (m)."""

    frontage: tuple[float, float]
    depth: tuple[float, float]
    gap: tuple[float, float]
    styles: tuple[str, ...]
    parking_prob: float = 0.0


def _build_band(ctx: _Ctx, where: np.ndarray) -> np.ndarray:
    """Lots along the road edge of the open land ``where``, fronting the road; returns
    the band they stand in."""
    cfg, grid = ctx.cfg, ctx.grid
    setback = float(np.mean(cfg.setback))
    base = (where & (ctx.dist_road > setback)).astype(np.uint8)
    region = base & (ctx.dist_road <= setback + cfg.band_depth[1])
    e = int(2.0 / grid.res)  # keep clear of the map border
    region[:e] = region[-e:] = 0
    region[:, :e] = region[:, -e:] = 0
    spec = _Frontage(
        cfg.band_frontage, cfg.band_depth, cfg.alley, ("lowrise", "midrise"), cfg.parking_lot_prob
    )
    _along_streets(ctx, base, setback, Window(region), spec)
    return region.astype(bool)


def _along_streets(ctx: _Ctx, base: np.ndarray, setback: float, region: Window, spec) -> None:
    """Frontage lots along every stretch of ``base``'s outline that follows a road."""
    grid = ctx.grid
    contours, _ = cv2.findContours(base, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
    for cnt in contours:
        p = cnt.reshape(-1, 2) + [region.c0, region.r0]
        near = ctx.dist_road[p[:, 1], p[:, 0]] <= setback + 2 * grid.res
        for run in cyclic_runs(near):
            if len(run) >= 10:
                _frontage_lots(ctx, smooth(grid.to_world(p[run]), 5), region, spec)


def _frontage_lots(ctx: _Ctx, line: np.ndarray, region: Window, spec: _Frontage) -> None:
    """Rectangular lots fronting ``line`` (the building line), reaching into ``region``;
    some become car parks."""
    rng, grid = ctx.rng, ctx.grid
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(line, axis=0).T))])

    def at(s: float) -> np.ndarray:
        return np.array([np.interp(s, cum, line[:, 0]), np.interp(s, cum, line[:, 1])])

    s = rng.uniform(0.0, 3.0)
    while s < cum[-1]:
        s_end = min(s + rng.uniform(*spec.frontage), cum[-1])
        if s_end - s < 8.0:
            break
        a, b = at(s), at(s_end)
        chord = float(np.hypot(*(b - a)))
        if chord > 0.6 * (s_end - s):  # skip tight bends of the road edge
            d = (b - a) / chord
            n = np.array([-d[1], d[0]])
            probe = np.round(grid.to_px(((a + b) / 2 + 4.0 * n)[None])[0]).astype(int)
            c, r = probe
            if not region.at(r, c):
                n = -n  # the lot reaches away from the road
            depth = rng.uniform(*spec.depth)
            corners = np.array([a, b, b + depth * n, a + depth * n])
            if chord >= 16.0 and depth >= 14.0 and rng.random() < spec.parking_prob:
                _, footprint = _claim(ctx, corners, region)
                if footprint is not None:
                    ctx.areas.setdefault("parking", []).append(footprint)
            else:
                style = spec.styles[int(rng.integers(len(spec.styles)))]
                _place(ctx, corners, region, style, False)
        s = s_end + rng.uniform(*spec.gap)


def _build_suburb(ctx: _Ctx, comp: np.ndarray, box: tuple) -> list[Tree]:
    """A large block: houses along its streets, gardens and trees behind them."""
    cfg, grid, rng = ctx.cfg, ctx.grid, ctx.rng
    setback = float(cfg.setback[1]) + 1.0
    local = (comp & (ctx.dist_road[box] > setback)).astype(np.uint8)
    region = Window(local, box[0].start, box[1].start)
    spec = _Frontage(cfg.house_frontage, cfg.house_depth, cfg.garden_gap, ("house",))
    _along_streets(ctx, local, setback, region, spec)
    sub, _ = grid.window(box[0].start, box[0].stop, box[1].start, box[1].stop)
    garden = (local > 0) & (ctx.occupied[box] == 0)
    ctx.areas.setdefault("grass", []).extend(contour_polys(sub, garden.astype(np.uint8), 1.0, 50.0))
    chosen = scatter(
        rng, garden & (distance(ctx.occupied[box] == 0, grid.res) > 3.0), 14.0 / grid.res
    )
    keep = rng.random(len(chosen)) < 0.6
    return [_tree(rng, sub, rc, cfg, None) for rc in chosen[keep]]


def _build_farmland(ctx: _Ctx, region: np.ndarray, landmarks: list[Landmark]) -> list[Tree]:
    """Fields, meadows, woods and farm tracks on ``region``; farmsteads along rural roads."""
    cfg, grid, rng = ctx.cfg, ctx.grid, ctx.rng
    trees: list[Tree] = []
    window = Window(region.astype(np.uint8))
    for site in farm_sites(rng, grid, region, ctx.dist_road, ctx.town, cfg.land):
        trees += _farmstead(ctx, site, window, landmarks)
    land = farmland(rng, grid, region & (ctx.occupied == 0), ctx.dist_road, ctx.town, cfg.land)
    for kind, polys in land.areas.items():
        ctx.areas.setdefault(kind, []).extend(polys)
    landmarks += land.landmarks
    return trees + land.trees


def _farmstead(ctx: _Ctx, site: RoadSide, region: Window, landmarks: list[Landmark]) -> list[Tree]:
    """A farmhouse near the road, a barn behind it and a yard between, a few trees."""
    rng = ctx.rng
    out, along = np.array(site.out), np.array(site.along)
    base = np.array([site.x, site.y])

    def rect(offset: float, side: float, depth: float, width: float) -> np.ndarray:
        a = base + out * offset + along * side
        return np.array([a, a + along * width, a + along * width + out * depth, a + out * depth])

    house = rect(rng.uniform(6.0, 12.0), rng.uniform(-6.0, 0.0), rng.uniform(8.0, 10.0), 11.0)
    built = len(ctx.buildings)
    _place(ctx, house, region, "farm", False)
    if len(ctx.buildings) == built:
        return []
    yard = rect(18.0, -14.0, 16.0, 26.0)
    ok, footprint = _claim(ctx, yard, region)
    if footprint is not None:
        ctx.areas.setdefault("track", []).append(footprint)  # the yard: bare, trodden earth
    barn = rect(35.0, rng.uniform(-14.0, -4.0), rng.uniform(12.0, 16.0), rng.uniform(18.0, 24.0))
    _place(ctx, barn, region, "barn", False)
    c = ctx.buildings[-1].centroid
    landmarks.append(Landmark("farm", float(c[0]), float(c[1]), "the farm"))
    trees = []
    for _ in range(int(rng.integers(2, 6))):
        p = (
            base
            + out * rng.uniform(4.0, 50.0)
            + along * rng.choice([-1, 1]) * rng.uniform(12.0, 24.0)
        )
        r, col = (int(v) for v in np.round(ctx.grid.to_px(p[None])[0][::-1]))
        if region.at(r, col) and not ctx.occupied[r, col]:
            trees.append(_tree(rng, ctx.grid, (r, col), ctx.cfg, None))
    return trees


def _make_park(ctx: _Ctx, comp: np.ndarray, box: tuple, landmarks: list[Landmark]) -> list[Tree]:
    """A park on block ``comp`` (in its bounding ``box``, grown to hold the dilation)."""
    cfg, rng = ctx.cfg, ctx.rng
    grid, _ = ctx.grid.window(box[0].start, box[0].stop, box[1].start, box[1].stop)
    park = cv2.dilate(comp.astype(np.uint8), np.ones((3, 3), np.uint8), iterations=3)
    park &= ctx.road[box] == 0
    ctx.areas.setdefault("grass", []).extend(contour_polys(grid, park, 0.7, 20.0))
    inner = distance(park, grid.res)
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
        plaza = circle(px, py, rp, 24)
        ctx.areas.setdefault("plaza", []).append(plaza)
        ctx.areas.setdefault("water", []).append(circle(px, py, 0.35 * rp, 20))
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
        ctx.areas["plaza"].extend(contour_polys(grid, pm, 0.5, 4.0))
        grid.fill([path, circle(px, py, rp + 1.5)], keep_out)
        landmarks.append(Landmark("plaza", float(px), float(py), f"the fountain in {name}"))
    ok = (inner >= 2.5) & (keep_out == 0)
    chosen = scatter(rng, ok, 7.0 / grid.res)
    return [_tree(rng, grid, rc, cfg, None) for rc in chosen]


def _tree(rng, grid: Grid, rc, cfg: CityConfig, max_radius: float | None) -> Tree:
    x, y = grid.to_world(np.array([[rc[1], rc[0]]]))[0]
    radius = rng.uniform(*cfg.tree_radius)
    if max_radius is not None:
        radius = float(np.clip(radius, cfg.tree_radius[0] * 0.6, max(max_radius, 1.2)))
    height = rng.uniform(*cfg.tree_height)
    return Tree(float(x), float(y), round(float(radius), 2), round(float(height), 2), 0.25)


def _street_trees(ctx: _Ctx) -> list[Tree]:
    """Trees along the middle of sidewalks and medians, off driving lanes."""
    cfg, rng, grid, town = ctx.cfg, ctx.rng, ctx.grid, ctx.town
    if not (town.lanes.get("sidewalk") or town.lanes.get("median")):
        return []  # a highway: nothing to line
    driving = grid.fill(town.lanes.get("driving", []))
    grid.fill(town.junctions, driving)
    grid.fill(town.crosswalks, driving)
    clear = distance(driving == 0, grid.res)
    hot = grid.fill(town.junctions)
    grid.fill(town.crosswalks, hot)
    far_hot = distance(hot == 0, grid.res) > 4.0
    blocked = ctx.occupied.copy()
    trees = []
    for kind in ("sidewalk", "median"):
        surf = grid.fill(town.lanes.get(kind, []))
        if not surf.any():
            continue
        d = distance(surf, grid.res)
        ridge = d >= cv2.dilate(d, np.ones((3, 3), np.uint8)) - 1e-6
        ok = ridge & (d >= 1.0) & (clear >= 1.25) & far_hot & (ctx.occupied == 0)
        cand = np.column_stack(np.nonzero(ok))
        chosen = poisson(rng, cand, cfg.tree_spacing / grid.res, surf.shape, blocked)
        for rc in chosen:
            cv2.circle(blocked, (int(rc[1]), int(rc[0])), int(cfg.tree_spacing / grid.res), 1, -1)
            trees.append(_tree(rng, grid, rc, cfg, float(d[rc[0], rc[1]]) + 1.0))
    return trees


def _outskirt_trees(ctx: _Ctx, outer: np.ndarray) -> list[Tree]:
    """Loose groups of trees on the open land beyond the outer building band."""
    cfg, grid = ctx.cfg, ctx.grid
    e = int(3.0 / grid.res)
    ok = outer & (ctx.dist_road > cfg.setback[1] + cfg.band_depth[1] + 3.0)
    if not ok.any():
        return []
    ok &= distance(ctx.occupied == 0, grid.res) > 3.0
    ok[:e] = ok[-e:] = False
    ok[:, :e] = ok[:, -e:] = False
    chosen = scatter(ctx.rng, ok, 1.2 * cfg.tree_spacing / grid.res)
    keep = ctx.rng.random(len(chosen)) < 0.5
    return [_tree(ctx.rng, grid, rc, cfg, None) for rc in chosen[keep]]


def _parked_cars(ctx: _Ctx, trees: list[Tree], landmarks: list[Landmark]) -> list[Vehicle]:
    """Cars at the kerb of streets (beside a sidewalk or on a shoulder wide enough, never
    on highways), one per ``parked_spacing`` m of such kerb, and in car-park bays."""
    cfg, rng = ctx.cfg, ctx.rng
    if cfg.n_parked == 0:
        return []
    town = dataclasses.replace(ctx.town, areas=ctx.areas)  # with this dressing's car parks
    slots = parking_slots(town)
    if not len(slots):
        return []
    kerb = slots.kind == "kerb"
    walk = town.on_surface(slots.edge - slots.inward * 0.75, "sidewalk")  # beyond the kerb
    street = kerb & (walk | (slots.room >= 2.0)) & ~on_highway(town, slots.lane_xy)
    lots = ~kerb
    n_cars = int(street.sum() * KERB_SPACING / cfg.parked_spacing) + int(lots.sum() // 2)
    if cfg.n_parked is not None:
        n_cars = min(n_cars, cfg.n_parked)
    names = list(CAR_COLORS)
    trunks = np.array([[t.x, t.y, t.trunk_radius] for t in trees]).reshape(-1, 3)
    cars: list[Vehicle] = []
    for i in rng.permutation(np.nonzero(street | lots)[0]):
        if len(cars) >= n_cars:
            break
        length = round(float(rng.uniform(4.0, 4.7)), 2)
        x, y = slots.center(int(i), length, 1.8)
        gap = 3.5 if lots[i] else 9.0
        if any(math.hypot(x - c.x, y - c.y) < gap for c in cars):
            continue
        yaw = float(slots.yaw[i]) + (math.pi if kerb[i] and rng.random() < 0.2 else 0.0)
        color = names[int(rng.integers(len(names)))]
        car = Vehicle(
            x=float(x),
            y=float(y),
            yaw=float((yaw + math.pi) % (2 * math.pi) - math.pi),
            length=length,
            width=1.8,
            height=round(float(rng.uniform(1.4, 1.65)), 2),
            color=CAR_COLORS[color],
            color_name=color,
            kind="car",
            id=f"parked-{len(cars)}",
        )
        if _car_clear(ctx, car, trunks):
            cars.append(car)
    for lot in ctx.areas.get("parking", []):
        c = np.asarray(lot).mean(axis=0)
        landmarks.append(Landmark("car park", float(c[0]), float(c[1]), "the car park"))
    return cars


def _car_clear(ctx: _Ctx, car: Vehicle, trunks: np.ndarray) -> bool:
    """No sample of the car's footprint lies on a building or near a tree trunk."""
    c, s = math.cos(car.yaw), math.sin(car.yaw)
    u, v = np.meshgrid(
        np.linspace(-car.length / 2 + 0.1, car.length / 2 - 0.1, 9),
        np.linspace(-car.width / 2 + 0.1, car.width / 2 - 0.1, 4),
    )
    pts = np.column_stack(
        [car.x + u.ravel() * c - v.ravel() * s, car.y + u.ravel() * s + v.ravel() * c]
    )
    if len(trunks):
        near = np.hypot(trunks[:, 0] - car.x, trunks[:, 1] - car.y) < car.length
        for tx, ty, tr in trunks[near]:
            if np.hypot(pts[:, 0] - tx, pts[:, 1] - ty).min() < tr + 0.6:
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
