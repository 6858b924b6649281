"""Land use: where a town is city, suburb or countryside, and what its countryside holds.

The road network decides, as it does in real towns. The blocks the roads enclose are
city blocks up to :attr:`LandUseConfig.urban_block` m2, suburbs (houses along the
streets, gardens behind) up to :attr:`~LandUseConfig.rural_block`, and farmland beyond.
The open land outside the outer roads is city fringe within
:attr:`~LandUseConfig.fringe` m of a city block, farmland elsewhere. A dense grid of
streets is therefore all city, a highway or a country road runs through fields and woods.

Farmland is cut into parcels, a Voronoi partition of blue-noise seeds clipped at the
roads, with a strip of bare earth between them; each parcel is a field (green or ripe),
a meadow or a wood. Woods are dense with trees near the roads (where the cameras look)
and sparser further in. Farm tracks run from the rural roads into the fields; farmsteads
stand along rural roads that are not highways (:func:`farm_sites`; the dressing builds
them). Everything is drawn on a coarse raster of :attr:`~LandUseConfig.cell` m, so a
countryside of square kilometres costs little.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from agc_env.town.graph import nearest_points
from agc_env.town.model import Landmark, Town, Tree
from agc_env.town.planning import Grid, contour_polys, coverage, distance, poisson, scatter

HIGHWAY_LANES = 4
"""A road with at least this many driving lanes and no sidewalk is a highway: no farm
tracks, farmsteads or parked cars beside it."""


@dataclass(frozen=True)
class LandUseConfig:
    """How land is used (lengths in metres, areas in m2)."""

    urban_block: float = 30_000.0  # enclosed blocks up to this are city blocks
    rural_block: float = 150_000.0  # beyond this, farmland; in between, suburbs
    fringe: float = 60.0  # city fringe around the city blocks
    cell: float = 2.5  # the farmland raster
    parcel: float = 110.0  # spacing of the parcels' seeds
    uses: tuple[tuple[str, float], ...] = (
        ("field", 0.35),
        ("field_dry", 0.2),
        ("grass", 0.15),
        ("forest", 0.3),
    )
    verge: float = 4.0  # grass left along the roads
    wood_spacing: tuple[float, float] = (6.5, 13.0)  # trees near / far from roads
    wood_reach: float = 50.0  # "near" a road
    wood_tree_radius: tuple[float, float] = (2.5, 4.5)
    wood_tree_height: tuple[float, float] = (9.0, 17.0)
    farm_spacing: float = 280.0  # along rural roads
    farm_prob: float = 0.6
    track_spacing: float = 350.0  # metres of rural road per farm track
    track_width: float = 3.0


def block_zone(area: float, cfg: LandUseConfig) -> str:
    """``"city"``, ``"suburb"`` or ``"farmland"`` for an enclosed block of ``area`` m2."""
    if area <= cfg.urban_block:
        return "city"
    return "suburb" if area <= cfg.rural_block else "farmland"


@dataclass
class Farmland:
    """What :func:`farmland` lays out: ground areas by kind, trees, landmarks."""

    areas: dict[str, list[np.ndarray]] = field(default_factory=dict)
    trees: list[Tree] = field(default_factory=list)
    landmarks: list[Landmark] = field(default_factory=list)


def farmland(
    rng: np.random.Generator,
    grid: Grid,
    region: np.ndarray,
    dist_road: np.ndarray,
    town: Town,
    cfg: LandUseConfig,
) -> Farmland:
    """Parcels of fields, meadows and woods on ``region`` (a mask on ``grid``), farm
    tracks from the roads into them; ``dist_road`` is metres to the nearest road."""
    out = Farmland()
    factor = max(1, int(round(cfg.cell / grid.res)))
    coarse = grid.coarsen(factor)
    inside = coverage(region & (dist_road > cfg.verge), factor) >= 0.75
    if not inside.any():
        return out
    road_m = _coarse_distance(dist_road, factor)
    # farm tracks first: they split the parcels they cross
    tracks = _tracks(rng, coarse, inside, road_m, town, cfg)
    if tracks:
        out.areas["track"] = tracks
        inside &= ~coarse.fill(tracks).astype(bool)
    parcels = _parcels(rng, inside, cfg.parcel / coarse.res)
    uses, weights = zip(*cfg.uses, strict=True)
    p = np.asarray(weights, float) / sum(weights)
    for rows, cols in parcels:
        use = uses[int(rng.choice(len(uses), p=p))]
        r0, c0 = max(int(rows.min()) - 1, 0), max(int(cols.min()) - 1, 0)
        r1, c1 = min(int(rows.max()) + 2, coarse.h), min(int(cols.max()) + 2, coarse.w)
        sub, box = coarse.window(r0, r1, c0, c1)
        local = np.zeros((sub.h, sub.w), np.uint8)
        local[rows - r0, cols - c0] = 1
        local = cv2.erode(local, np.ones((3, 3), np.uint8))  # bare earth between parcels
        polys = contour_polys(sub, local, 1.0, 4 * coarse.res**2) if local.any() else []
        if not polys:
            continue
        out.areas.setdefault(use, []).extend(polys)
        mask = local.astype(bool)
        if use == "forest":
            near = road_m[box] <= cfg.wood_reach
            out.trees += _wood(rng, sub, mask & near, cfg.wood_spacing[0], cfg)
            out.trees += _wood(rng, sub, mask & ~near, cfg.wood_spacing[1], cfg)
            edge = _nearest_to_road(sub, mask, road_m[box])
            if edge is not None and edge[2] <= cfg.wood_reach:
                out.landmarks.append(Landmark("wood", edge[0], edge[1], "the wood"))
        elif use == "grass" and rng.random() < 0.6:  # a meadow with a few lone trees
            lone = scatter(rng, mask, 40.0 / coarse.res)
            out.trees += _trees(rng, sub, lone, (4.0, 6.0), (7.0, 12.0))
    return out


def _coarse_distance(dist_road: np.ndarray, factor: int) -> np.ndarray:
    """``dist_road`` sampled at the centre cell of each coarse block."""
    h, w = dist_road.shape
    r = np.minimum(np.arange(-(-h // factor)) * factor + factor // 2, h - 1)
    c = np.minimum(np.arange(-(-w // factor)) * factor + factor // 2, w - 1)
    return dist_road[np.ix_(r, c)]


def _parcels(rng, inside: np.ndarray, spacing: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """The cells of each parcel: nearest blue-noise seed, split at the roads."""
    seeds = scatter(rng, inside, spacing)
    if not len(seeds):
        return []
    src = np.full(inside.shape, 255, np.uint8)
    src[seeds[:, 0], seeds[:, 1]] = 0
    _, voronoi = cv2.distanceTransformWithLabels(
        src, cv2.DIST_L2, 5, labelType=cv2.DIST_LABEL_PIXEL
    )
    n_cc, cc = cv2.connectedComponents(inside.astype(np.uint8), connectivity=4)
    key = voronoi.astype(np.int64) * (n_cc + 1) + cc
    flat = np.nonzero(inside.ravel())[0]
    keys = key.ravel()[flat]
    order = np.argsort(keys, kind="stable")
    flat, keys = flat[order], keys[order]
    cuts = np.nonzero(np.diff(keys))[0] + 1
    out = []
    for part in np.split(flat, cuts):
        if len(part) >= 16:
            out.append(np.divmod(part, inside.shape[1]))
    return out


def _trees(rng, grid: Grid, cells: np.ndarray, radius, height) -> list[Tree]:
    """Trees at ``cells`` (row, col) of ``grid``, jittered within their cells."""
    if not len(cells):
        return []
    jitter = rng.uniform(-0.4, 0.4, (len(cells), 2))
    xy = grid.to_world(cells[:, ::-1] + jitter)
    r = np.round(rng.uniform(*radius, len(cells)), 2)
    h = np.round(rng.uniform(*height, len(cells)), 2)
    return [
        Tree(x, y, rr, hh, 0.3)
        for (x, y), rr, hh in zip(xy.tolist(), r.tolist(), h.tolist(), strict=True)
    ]


def _wood(rng, grid: Grid, mask: np.ndarray, spacing: float, cfg: LandUseConfig) -> list[Tree]:
    cells = scatter(rng, mask, spacing / grid.res)
    return _trees(rng, grid, cells, cfg.wood_tree_radius, cfg.wood_tree_height)


def _nearest_to_road(grid: Grid, mask: np.ndarray, road_m: np.ndarray):
    rows, cols = np.nonzero(mask)
    if not len(rows):
        return None
    k = int(np.argmin(road_m[rows, cols]))
    x, y = grid.to_world(np.array([[cols[k], rows[k]]]))[0]
    return float(x), float(y), float(road_m[rows[k], cols[k]])


# -- roads of the countryside -----------------------------------------------------------------


@dataclass(frozen=True)
class RoadSide:
    """A point beside a road: where it is, the unit vectors away from the road (``out``)
    and along it."""

    x: float
    y: float
    out: tuple[float, float]
    along: tuple[float, float]


def rural_road_sides(
    rng, coarse: Grid, inside: np.ndarray, road_m: np.ndarray, town: Town, cfg, spacing: float
) -> list[RoadSide]:
    """Points of ``inside`` just beyond the verge of a road that is not a highway, about
    ``spacing`` m apart, with the direction away from the road."""
    band = inside & (road_m <= cfg.verge + 2.5 * coarse.res)
    cells = np.column_stack(np.nonzero(band))
    if not len(cells):
        return []
    cells = cells[~_on_highway(_lane_index(town), coarse.to_world(cells[:, ::-1]))]
    cells = poisson(rng, cells, spacing / coarse.res, band.shape)
    gy, gx = np.gradient(road_m)
    out = []
    for (r, c), (x, y) in zip(cells, coarse.to_world(cells[:, ::-1]), strict=True):
        # away from the road in world axes: columns grow east, rows grow south
        ox, oy = float(gx[r, c]), float(-gy[r, c])
        n = math.hypot(ox, oy)
        if n < 1e-6:
            continue
        ox, oy = ox / n, oy / n
        out.append(RoadSide(float(x), float(y), (ox, oy), (-oy, ox)))
    return out


def _lane_index(town: Town):
    """Lane-centre points (non-junction) and whether their road is a highway: at least
    ``highway_lanes`` driving lanes and no sidewalk beside them (cached per town)."""
    cached = town.__dict__.get("_highway_index")
    if cached is not None:
        return cached
    by_road: dict[str, list] = {}
    for c in town.centerlines:
        if not c.junction:
            by_road.setdefault(c.road, []).append(c)
    pts, flags = [], []
    for lanes in by_road.values():
        p = np.concatenate([np.asarray(c.points)[::2] for c in lanes])
        flags.append(np.full(len(p), _is_highway(town, lanes)))
        pts.append(p)
    if not pts:
        out = (np.zeros((0, 2)), np.zeros(0, bool))
    else:
        out = (np.concatenate(pts), np.concatenate(flags))
    town.__dict__["_highway_index"] = out
    return out


def _is_highway(town: Town, lanes) -> bool:
    if len(lanes) < HIGHWAY_LANES:
        return False
    probes = []
    for c in lanes:
        p = np.asarray(c.points)
        if len(p) < 2:
            continue
        idx = np.linspace(0, len(p) - 2, min(len(p) - 1, 8)).astype(int)
        d = p[idx + 1] - p[idx]
        n = np.column_stack([-d[:, 1], d[:, 0]]) / np.maximum(np.hypot(*d.T), 1e-9)[:, None]
        for off in np.arange(c.width / 2 + 1.0, c.width / 2 + 9.0, 1.0):
            probes += [p[idx] + n * off, p[idx] - n * off]
    return not (probes and town.on_surface(np.concatenate(probes), "sidewalk").any())


def on_highway(town: Town, xy) -> np.ndarray:
    """Whether the road nearest each point (within 60 m) is a highway: at least
    :data:`HIGHWAY_LANES` driving lanes and no sidewalk beside them."""
    return _on_highway(_lane_index(town), np.atleast_2d(np.asarray(xy, float)))


def _on_highway(lanes, xy: np.ndarray) -> np.ndarray:
    pts, highway = lanes
    if not len(pts) or not len(xy):
        return np.zeros(len(xy), bool)
    idx, d = nearest_points(xy, pts)
    return highway[idx] & (d <= 60.0)


def _tracks(rng, coarse: Grid, inside, road_m, town: Town, cfg: LandUseConfig) -> list:
    """Straight farm tracks from rural roads (not highways) into the fields."""
    sides = rural_road_sides(rng, coarse, inside, road_m, town, cfg, cfg.track_spacing)
    polys = []
    for side in sides:
        if rng.random() < 0.3:
            continue
        length = float(rng.uniform(60.0, 250.0))
        # stop where the track would leave the farmland
        steps = np.arange(0.0, length, coarse.res)
        pts = np.array([side.x, side.y]) + np.outer(steps, side.out)
        rc = np.floor(coarse.to_px(pts) + 0.5).astype(int)[:, ::-1]
        ok = (rc[:, 0] >= 0) & (rc[:, 0] < coarse.h) & (rc[:, 1] >= 0) & (rc[:, 1] < coarse.w)
        ok[ok] = inside[rc[ok, 0], rc[ok, 1]]
        stop = int(np.argmin(ok)) if not ok.all() else len(ok)
        if stop * coarse.res < 40.0:
            continue
        a = np.array([side.x, side.y]) - np.array(side.out) * (cfg.verge + 1.0)
        b = np.array([side.x, side.y]) + np.array(side.out) * stop * coarse.res
        n = np.array(side.along) * cfg.track_width / 2
        polys.append(np.array([a - n, b - n, b + n, a + n]))
    return polys


def farm_sites(
    rng, grid: Grid, region: np.ndarray, dist_road: np.ndarray, town: Town, cfg: LandUseConfig
) -> list[RoadSide]:
    """Where farmsteads stand: beside rural roads of ``region``, not along highways."""
    factor = max(1, int(round(cfg.cell / grid.res)))
    coarse = grid.coarsen(factor)
    inside = coverage(region & (dist_road > cfg.verge), factor) >= 0.75
    road_m = _coarse_distance(dist_road, factor)
    sides = rural_road_sides(rng, coarse, inside, road_m, town, cfg, cfg.farm_spacing)
    return [s for s in sides if rng.random() < cfg.farm_prob]


def fringe_mask(urban: np.ndarray, res: float, reach: float) -> np.ndarray:
    """Cells within ``reach`` m of ``urban`` (computed on a coarse raster)."""
    factor = max(1, int(round(4.0 / res)))
    if not urban.any():
        return np.zeros(urban.shape, bool)
    near = distance(coverage(urban, factor) == 0, res * factor) <= reach
    return np.repeat(np.repeat(near, factor, axis=0), factor, axis=1)[
        : urban.shape[0], : urban.shape[1]
    ]
