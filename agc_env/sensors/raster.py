"""The static top-down raster of a town's ground, built once per (town, resolution).

Ground only: background earth, ``town.areas`` (grass, fields, woods, farm tracks, plaza,
parking), lane surfaces by type with a little texture, curbs, painted markings, zebra
crosswalks and the static cast shadows of buildings, trees and parked vehicles.
Buildings, trees and vehicles themselves are 3D and drawn per view by the cameras. A
pyramid of 2x coarser copies lets high-altitude and far-field views sample without aliasing.

Pixel convention: pixel ``(col, row)`` covers ``[col, col+1) x [row, row+1)`` in
continuous raster coordinates; ``(0, 0)`` is the corner at ``origin = (x_min, y_max)``.
"""

from __future__ import annotations

import collections
import functools
import math
import threading
import weakref

import cv2
import numpy as np

from agc_env.sensors import palette
from agc_env.town.model import Town

SHIFT = 3  # sub-pixel bits for cv2 drawing (1/8 px)
_SCALE = 1 << SHIFT
PAD = 16  # raster sizes are multiples of PAD so that every pyramid level is an exact 2x
MIN_LEVEL_PX = 64  # stop the pyramid when a side would drop below this
CACHE_SIZE = 6

# label ids of the ground classes, in drawing order (later overwrites earlier)
_CLASSES = (
    "ground",
    "grass",
    "field",
    "field_dry",
    "forest",
    "track",
    "parking",
    "plaza",
    "water",
    "driving",
    "shoulder",
    "sidewalk",
    "median",
    "curb",
    "gutter",
)
LABEL = {name: i for i, name in enumerate(_CLASSES)}

DASH = 3.0  # dashed markings: paint length and gap, metres
GAP = 5.0
STRIPE = 0.5  # zebra crosswalks: stripe width and gap, metres
STRIPE_GAP = 0.6


_KEYS: dict[int, tuple[weakref.ref, tuple]] = {}


def town_key(town: Town) -> tuple:
    """A cache key for a town's content: towns are immutable once built, so name, source,
    bounds, sizes and a coordinate checksum tell two towns apart; two loads of the same
    map share one key (and one raster). Memoised per town object."""
    hit = _KEYS.get(id(town))
    if hit is not None and hit[0]() is town:
        return hit[1]
    key = _content_key(town)
    if len(_KEYS) > 64:
        for k in [k for k, (ref, _) in _KEYS.items() if ref() is None]:
            del _KEYS[k]
    _KEYS[id(town)] = (weakref.ref(town), key)
    return key


def _content_key(town: Town) -> tuple:
    lane_sum = sum(float(np.asarray(p).sum()) for v in town.lanes.values() for p in v)
    dressing = sum(b.height + float(b.footprint[0, 0]) for b in town.buildings)
    dressing += sum(t.x + 2 * t.y + t.height for t in town.trees)
    dressing += sum(v.x + 2 * v.y for v in town.parked)
    return (
        town.name,
        town.source,
        tuple(round(b, 3) for b in town.bounds),
        sum(len(v) for v in town.lanes.values()),
        len(town.buildings),
        len(town.trees),
        len(town.parked),
        len(town.markings),
        len(town.crosswalks),
        round(lane_sum, 3),
        round(dressing, 3),
    )


class TownRaster:
    """The ground of a town as an RGB image at ``res`` metres per pixel.

    Attributes:
        image: ``(H, W, 3)`` uint8 RGB; row 0 is the northern edge (made on first use
            from the finest level).
        res: metres per pixel.
        origin: ``(x_min, y_max)``, the world point at pixel corner ``(0, 0)``.
        labels: ``(H, W)`` uint8 ground class ids (see :data:`LABEL`).
        levels: ``[(res, rgba), ...]`` the pyramid, finest first, each level an exact
            2x2 average of the previous one, sharing ``origin``. Levels are RGBA (alpha
            unused): cv2 warps four-channel images markedly faster than three-channel.
    """

    _cache: collections.OrderedDict = collections.OrderedDict()
    _lock = threading.Lock()

    def __init__(self, image: np.ndarray, res: float, origin: tuple[float, float], labels):
        self.res = float(res)
        self.origin = (float(origin[0]), float(origin[1]))
        self.labels = labels
        self._image: np.ndarray | None = None
        levels = [(self.res, cv2.cvtColor(image, cv2.COLOR_RGB2RGBA))]
        while min(levels[-1][1].shape[:2]) >= 2 * MIN_LEVEL_PX and levels[-1][1].shape[0] % 2 == 0:
            r, img = levels[-1]
            h, w = img.shape[:2]
            levels.append((2 * r, cv2.resize(img, (w // 2, h // 2), interpolation=cv2.INTER_AREA)))
        self.levels = levels

    @property
    def image(self) -> np.ndarray:
        if self._image is None:
            self._image = cv2.cvtColor(self.levels[0][1], cv2.COLOR_RGBA2RGB)
        return self._image

    @classmethod
    def for_town(cls, town: Town, res: float = 0.1) -> TownRaster:
        """The raster of ``town`` at ``res`` m/px, built on first use and cached."""
        key = (town_key(town), float(res))
        with cls._lock:
            hit = cls._cache.get(key)
            if hit is not None:
                cls._cache.move_to_end(key)
                return hit
        raster = cls.build(town, res)
        with cls._lock:
            cls._cache[key] = raster
            while len(cls._cache) > CACHE_SIZE:
                cls._cache.popitem(last=False)
        return raster

    @classmethod
    def build(cls, town: Town, res: float = 0.1) -> TownRaster:
        """Build the raster (no cache)."""
        return _build(town, float(res))

    @property
    def shape(self) -> tuple[int, int]:
        return self.levels[0][1].shape[:2]

    def world_to_px(self, xy) -> np.ndarray:
        """Continuous raster coordinates ``(col, row)`` of world points ``xy`` (N, 2)."""
        xy = np.atleast_2d(np.asarray(xy, dtype=float))
        return np.column_stack(
            [(xy[:, 0] - self.origin[0]) / self.res, (self.origin[1] - xy[:, 1]) / self.res]
        )

    def px_to_world(self, px) -> np.ndarray:
        """World points (N, 2) of continuous raster coordinates ``(col, row)``."""
        px = np.atleast_2d(np.asarray(px, dtype=float))
        return np.column_stack(
            [self.origin[0] + px[:, 0] * self.res, self.origin[1] - px[:, 1] * self.res]
        )

    def level(self, gsd: float) -> tuple[float, np.ndarray]:
        """``(res, rgba)`` of the coarsest pyramid level still finer than ``gsd`` m/px."""
        best = self.levels[0]
        for lv in self.levels[1:]:
            if lv[0] <= gsd * 1.001:
                best = lv
        return best


# -- building ------------------------------------------------------------------------------


def _to_px(poly: np.ndarray, x0: float, y1: float, res: float) -> np.ndarray:
    """World polygon -> cv2 fixed-point pixel-centre coordinates (SHIFT bits)."""
    p = np.asarray(poly, float)
    col = (p[:, 0] - x0) / res - 0.5
    row = (y1 - p[:, 1]) / res - 0.5
    return np.rint(np.column_stack([col, row]) * _SCALE).astype(np.int32)


@functools.lru_cache(maxsize=4)
def _textures(tile: int = 512) -> dict[str, np.ndarray]:
    """Periodic luminance textures (int16 deltas), one per ground class, ``tile`` px."""
    rng = np.random.default_rng(12345)
    fine = rng.standard_normal((tile, tile)).astype(np.float32)

    def lowpass(sigma_px: float, seed: int) -> np.ndarray:
        # periodic low-frequency noise: filter white noise in the Fourier domain
        g = np.random.default_rng(seed).standard_normal((tile, tile))
        f = np.fft.fftfreq(tile)
        k2 = f[:, None] ** 2 + f[None, :] ** 2
        out = np.real(np.fft.ifft2(np.fft.fft2(g) * np.exp(-2 * (np.pi * sigma_px) ** 2 * k2)))
        return (out / out.std()).astype(np.float32)

    low = lowpass(14.0, 1)
    mid = lowpass(3.0, 2)
    idx = np.arange(tile)

    def rows(period: int) -> np.ndarray:  # crop rows (fields)
        return np.repeat((((idx % period) < period // 2) * 2.0 - 1.0)[:, None], tile, axis=1)

    def grid(period: int, offset: int = 0) -> np.ndarray:
        lines = ((idx + offset) % period) == 0
        return (lines[:, None] | lines[None, :]).astype(np.float32)

    tex = {
        "ground": 7 * low + 4 * mid + 3 * fine,
        "parking": 3 * low + 3 * fine,
        "plaza": 3 * low + 3 * fine - 14 * grid(16),
        "water": 6 * low + 3 * mid + 1.5 * fine,
        "grass": 9 * low + 7 * mid + 5 * fine,
        "field": 8 * low + 4 * fine + 9 * rows(5),
        "field_dry": 7 * low + 4 * fine + 8 * rows(4),
        "forest": 10 * low + 9 * mid + 6 * fine,
        "track": 6 * low + 4 * mid + 4 * fine,
        "driving": 3.5 * low + 2 * mid + 3.5 * fine,
        "shoulder": 3 * low + 4 * fine,
        "sidewalk": 2 * low + 2.5 * fine - 10 * grid(8, 3),
        "median": 8 * low + 6 * mid + 5 * fine,
        "curb": 2 * fine,
        "gutter": 2 * fine,
    }
    return {k: np.rint(v).astype(np.int16) for k, v in tex.items()}


@functools.lru_cache(maxsize=16)
def _signed_tiles(name: str) -> tuple[np.ndarray, np.ndarray]:
    """The texture of class ``name`` split into its positive and negative parts."""
    t = _textures()[name]
    return np.clip(t, 0, 255).astype(np.uint8), np.clip(-t, 0, 255).astype(np.uint8)


def _tiled(tile: np.ndarray, h: int, w: int) -> np.ndarray:
    th, tw = tile.shape
    return cv2.repeat(tile, -(-h // th), -(-w // tw))[:h, :w]


def _build(town: Town, res: float) -> TownRaster:
    bx0, by0, bx1, by1 = town.bounds
    if not (bx1 > bx0 and by1 > by0):
        raise ValueError(f"town {town.name!r} has empty bounds {town.bounds}")
    w = int(math.ceil((bx1 - bx0) / res / PAD)) * PAD
    h = int(math.ceil((by1 - by0) / res / PAD)) * PAD
    x0, y1 = bx0, by1

    def px(poly):
        return _to_px(poly, x0, y1, res)

    # 1. class labels, painted in order
    labels = np.zeros((h, w), np.uint8)
    # areas: known kinds in this order (a plaza and its fountain inside a park), other
    # kinds are drawn as paving
    known = ("grass", "field", "field_dry", "forest", "track", "parking", "plaza", "water")
    layers = [(k, town.areas.get(k, [])) for k in known]
    layers += [("plaza", v) for k, v in sorted(town.areas.items()) if k not in known]
    # lanes: driving last, so that the shoulders and medians of junction connectors
    # never paint over the carriageway
    layers += [(k, town.lanes.get(k, [])) for k in ("shoulder", "sidewalk", "median", "driving")]
    for kind, polys in layers:
        _fill_each(labels, [px(p) for p in polys if len(p) >= 3], LABEL[kind], cv2.LINE_8)
    # curbs: the sidewalk's rim next to the road; gutters: the road's rim next to a curb
    road = ((labels == LABEL["driving"]) | (labels == LABEL["shoulder"])).astype(np.uint8)
    walk = (labels == LABEL["sidewalk"]).astype(np.uint8)
    rim = max(1, int(round(0.2 / res)))
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * rim + 1, 2 * rim + 1))
    curb = walk & cv2.dilate(road, kernel)
    gutter = road & cv2.dilate(walk, kernel)
    labels[curb.astype(bool)] = LABEL["curb"]
    labels[gutter.astype(bool)] = LABEL["gutter"]

    # 2. base colours through a lookup table, then per-class texture
    lut = np.zeros((256, 1, 3), np.uint8)
    for name, i in LABEL.items():
        lut[i, 0] = palette.SURFACE_COLORS[name]
    image = cv2.LUT(cv2.cvtColor(labels, cv2.COLOR_GRAY2RGB), lut)
    # texture as a signed luminance delta, applied as two saturating uint8 passes
    pos = np.zeros((h, w), np.uint8)
    neg = np.zeros((h, w), np.uint8)
    for name, i in LABEL.items():
        mask = cv2.compare(labels, i, cv2.CMP_EQ)
        if cv2.countNonZero(mask):
            tp, tn = _signed_tiles(name)
            cv2.copyTo(_tiled(tp, h, w), mask, pos)
            cv2.copyTo(_tiled(tn, h, w), mask, neg)
    cv2.add(image, cv2.cvtColor(pos, cv2.COLOR_GRAY2RGB), image)
    cv2.subtract(image, cv2.cvtColor(neg, cv2.COLOR_GRAY2RGB), image)
    # soften the staircase of the class boundaries (the painted layers below are smooth)
    edges = cv2.morphologyEx(labels, cv2.MORPH_GRADIENT, np.ones((2, 2), np.uint8))
    cv2.copyTo(cv2.blur(image, (3, 3)), edges, image)

    # 3. paint: crosswalks, then lines
    _draw_crosswalks(image, town, px, res)
    _draw_markings(image, town, px, res)

    # 4. static cast shadows of buildings, trees and parked vehicles
    _darken_shadows(image, town, px, res)
    return TownRaster(image, res, (x0, y1), labels)


def _fill_each(img: np.ndarray, polys: list[np.ndarray], value, line_type: int) -> None:
    """Fill polygons one by one: a single cv2.fillPoly call with several polygons uses
    the even-odd rule, which would leave their overlaps empty."""
    for p in polys:
        cv2.fillPoly(img, [p], value, line_type, SHIFT)


def _draw_markings(image: np.ndarray, town: Town, px, res: float) -> None:
    groups: dict[tuple[str, int], list[np.ndarray]] = collections.defaultdict(list)
    for m in town.markings:
        pts = np.asarray(m.points, float)
        if len(pts) < 2:
            continue
        thick = max(1, int(round(m.width / res)))
        if m.style == "double":
            off = m.width / 2 + 0.08
            lines = [_offset(pts, off), _offset(pts, -off)]
        elif m.style in ("dashed", "broken"):
            lines = _dashes(pts, DASH, GAP)
        else:
            lines = [pts]
        groups[(m.color, thick)].extend(px(ln) for ln in lines if len(ln) >= 2)
    for (color, thick), lines in groups.items():
        rgb = palette.MARKING_COLORS.get(color, palette.MARKING_COLORS["white"])
        cv2.polylines(image, lines, False, rgb, thick, cv2.LINE_AA, SHIFT)


def _offset(pts: np.ndarray, d: float) -> np.ndarray:
    """Polyline offset by ``d`` metres to its left."""
    t = np.gradient(pts, axis=0)
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-9)
    return pts + d * np.column_stack([-t[:, 1], t[:, 0]])


def _dashes(pts: np.ndarray, dash: float, gap: float) -> list[np.ndarray]:
    """Cut a polyline into dash pieces ``dash`` long, ``gap`` apart."""
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    total = s[-1]
    out = []
    start = 0.0
    while start < total:
        end = min(start + dash, total)
        inner = (s > start) & (s < end)
        ss = np.concatenate([[start], s[inner], [end]])
        piece = np.column_stack([np.interp(ss, s, pts[:, 0]), np.interp(ss, s, pts[:, 1])])
        out.append(piece)
        start += dash + gap
    return out


def _road_directions(town: Town) -> tuple[np.ndarray, np.ndarray]:
    pts, dirs = [], []
    for c in town.centerlines:
        p = np.asarray(c.points, float)
        if len(p) < 2:
            continue
        t = np.gradient(p, axis=0)
        t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-9)
        pts.append(p)
        dirs.append(t)
    if not pts:
        return np.zeros((0, 2)), np.zeros((0, 2))
    return np.concatenate(pts), np.concatenate(dirs)


def _draw_crosswalks(image: np.ndarray, town: Town, px, res: float) -> None:
    """Zebra stripes: bars parallel to the traffic, repeated across the road."""
    if not town.crosswalks:
        return
    cl_pts, cl_dirs = _road_directions(town)
    h, w = image.shape[:2]
    color = np.array(palette.CROSSWALK, np.float32)
    for poly in town.crosswalks:
        poly = np.asarray(poly, float)
        if len(poly) < 3:
            continue
        (cx, cy), (ew, eh), ang = cv2.minAreaRect(poly.astype(np.float32))
        a = math.radians(ang)
        ax1 = np.array([math.cos(a), math.sin(a)])
        ax2 = np.array([-ax1[1], ax1[0]])
        centre = np.array([cx, cy])
        # bars run along the road: pick the rectangle axis closest to the traffic direction
        if len(cl_pts):
            road_dir = cl_dirs[np.argmin(((cl_pts - centre) ** 2).sum(1))]
            along_first = abs(road_dir @ ax1) >= abs(road_dir @ ax2)
        else:
            along_first = ew <= eh
        if along_first:
            u, wv, lu, lw = ax1, ax2, ew, eh
        else:
            u, wv, lu, lw = ax2, ax1, eh, ew
        period = STRIPE + STRIPE_GAP
        n = max(1, int((lw + STRIPE_GAP) // period))
        first = -(n * period - STRIPE_GAP) / 2
        bars = []
        for k in range(n):
            t0 = first + k * period
            t1 = t0 + STRIPE
            hl = lu / 2 - 0.1
            bars.append(
                centre + np.array([[-hl, t0], [hl, t0], [hl, t1], [-hl, t1]]) @ np.stack([u, wv])
            )
        # local window so the masks stay small
        ppx = px(poly) / _SCALE
        c0 = max(0, int(ppx[:, 0].min()) - 2)
        c1 = min(w, int(ppx[:, 0].max()) + 3)
        r0 = max(0, int(ppx[:, 1].min()) - 2)
        r1 = min(h, int(ppx[:, 1].max()) + 3)
        if c1 <= c0 or r1 <= r0:
            continue
        shift = np.array([c0, r0]) * _SCALE
        m_poly = np.zeros((r1 - r0, c1 - c0), np.uint8)
        m_bar = np.zeros_like(m_poly)
        cv2.fillPoly(m_poly, [px(poly) - shift], 255, cv2.LINE_AA, SHIFT)
        _fill_each(m_bar, [px(b) - shift for b in bars], 255, cv2.LINE_AA)
        alpha = (m_poly.astype(np.float32) * m_bar.astype(np.float32) / (255.0 * 255.0))[
            ..., None
        ] * 0.92
        win = image[r0:r1, c0:c1].astype(np.float32)
        image[r0:r1, c0:c1] = np.rint(win * (1 - alpha) + color * alpha).astype(np.uint8)


def _darken_shadows(image: np.ndarray, town: Town, px, res: float) -> None:
    h, w = image.shape[:2]
    mask = np.zeros((h, w), np.uint8)
    polys = []
    for b in town.buildings:
        polys.extend(_extruded_shadow(np.asarray(b.footprint, float), b.height))
    for v in town.parked:
        polys.extend(_extruded_shadow(v.corners(), v.height * 0.85))
    polys.extend(d.polygon + palette.shadow_offset(d.z) for d in town.decks)  # bridges
    _fill_each(mask, [px(p) for p in polys], 255, cv2.LINE_AA)
    for t in town.trees:
        c = np.array([t.x, t.y]) + palette.shadow_offset(t.height - t.radius)
        cc = _to_px(c[None], town.bounds[0], town.bounds[3], res)[0]
        cv2.circle(
            mask,
            (int(cc[0]), int(cc[1])),
            int(t.radius / res * _SCALE),
            200,
            cv2.FILLED,
            cv2.LINE_AA,
            SHIFT,
        )
    if not cv2.countNonZero(mask):
        return
    k = max(3, int(round(0.6 / res)) | 1)
    mask = cv2.GaussianBlur(mask, (k, k), 0)
    # image *= 1 - SHADOW_DARKEN * mask / 255, in uint8 arithmetic
    keep = 255 - cv2.multiply(
        mask, np.full_like(mask, int(palette.SHADOW_DARKEN * 255)), scale=1 / 255.0
    )
    cv2.multiply(image, cv2.cvtColor(keep, cv2.COLOR_GRAY2RGB), image, scale=1 / 255.0)


def _extruded_shadow(footprint: np.ndarray, height: float) -> list[np.ndarray]:
    """Polygons whose union is the ground shadow of a vertical prism (footprint swept
    along the shadow offset): the footprint, its shifted copy and one quad per edge."""
    off = palette.shadow_offset(height)
    top = footprint + off
    nxt = np.roll(np.arange(len(footprint)), -1)
    quads = np.stack([footprint, footprint[nxt], top[nxt], top], axis=1)
    return [footprint, top, *quads]
