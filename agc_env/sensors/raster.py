"""The static top-down raster of a town's ground, built lazily in tiles and cached.

Ground only: background earth, ``town.areas`` (grass, fields, woods, farm tracks, plaza,
parking), lane surfaces by type with a little texture, curbs, painted markings, zebra
crosswalks, and the static cast shadows of buildings, trees, parked vehicles and bridge
decks for a :class:`Lighting`. Buildings, trees
and vehicles themselves are 3D and drawn per view by the cameras. A pyramid of 2x coarser
copies lets high-altitude and far-field views sample without aliasing.

Two layers: the *ground* (surfaces and paint, lighting-independent, the town's class
labels in its alpha channel) and, per lighting, the *lit* pyramid the cameras sample
(the ground darkened by the static shadows, then halved level by level). Both are built
lazily in tiles of :data:`TILE` pixels, only where a camera looks: a level is one array
whose untouched tiles cost no memory (zero pages), so a camera warps it in one pass. A
tile is built from the window around it, so tiles equal the tiles of one whole-town
build exactly. Ground tiles are cached on disk (:mod:`agc_env.cache`), keyed by the
town's ground content, the resolution and the code that draws them: a machine builds
each tile once, and bench workers share them.

Pixel convention: pixel ``(col, row)`` covers ``[col, col+1) x [row, row+1)`` in
continuous raster coordinates; ``(0, 0)`` is the corner at ``origin = (x_min, y_max)``.
"""

from __future__ import annotations

import collections
import contextlib
import functools
import math
import threading
import weakref
from pathlib import Path

import cv2
import numpy as np

from agc_env import cache
from agc_env.memo import SharedCache
from agc_env.pages import lazy_zeros
from agc_env.sensors import palette
from agc_env.sensors.content import code_fingerprint, ground_key, town_key
from agc_env.sensors.lighting import DEFAULT, Lighting
from agc_env.sensors.shadows import TREE_SHADOW, StaticShadows
from agc_env.town.model import Town

SHIFT = 3  # sub-pixel bits for cv2 drawing (1/8 px)
_SCALE = 1 << SHIFT
PAD = 16  # raster sizes are multiples of PAD so that the first pyramid levels are exact 2x
MIN_LEVEL_PX = 64  # stop the pyramid when a side would drop below this
TILE = 512  # tile side, pixels, at every level
KEEP_TOWNS = 2  # grounds and rasters kept when no env holds them (see agc_env.memo)
KEEP_LIGHTINGS = 1  # lit pyramids kept per ground when no camera holds them
LEVEL_BUDGET = 32 * 2**20  # bytes of tiles a ground level holds at most (see TileBudget)
PYRAMID_BUDGET = 64 * 2**20  # bytes of tiles one lit pyramid and its turned copies hold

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


class TileBudget:
    """At most about ``limit`` bytes of tiles over a group of :class:`_Level` arrays: a
    lit raster's whole pyramid and its turned copies share one, a ground level has its
    own. Past the limit, before building more, the group keeps the tiles asked for most
    recently (half the limit, and all those of the request at hand, over all its levels)
    and lets the others go, so that a long flight over a large town does not keep every
    tile it saw, whichever levels its views read. Dropped tiles are rebuilt (or read from
    disk) equal when asked again. Call under the owner's lock."""

    def __init__(self, limit: int):
        self.limit = int(limit)
        self.requests = 0  # one clock for the group: the order tiles were last asked for
        # weakly: a level refers to its budget, and a cycle would keep a dropped pyramid
        # (tens of MB of tiles) until the cycle collector runs
        self._levels: list[weakref.ref[_Level]] = []
        self._since: int | None = None  # see request()

    @contextlib.contextmanager
    def request(self):
        """One request that builds tiles of a level from another's (a turned layer from
        the pyramid): every tile asked for inside it stays until it ends."""
        outer = self._since
        if outer is None:
            self._since = self.requests + 1
        try:
            yield
        finally:
            self._since = outer

    def add(self, level: _Level) -> None:
        self._levels.append(weakref.ref(level))

    @property
    def levels(self) -> list[_Level]:
        """The live levels of the group."""
        alive = [lv for lv in (ref() for ref in self._levels) if lv is not None]
        if len(alive) < len(self._levels):
            self._levels = [weakref.ref(lv) for lv in alive]
        return alive

    def built_bytes(self) -> int:
        return sum(lv.built_bytes() for lv in self.levels)

    def make_room(self, level: _Level, n_tiles: int) -> None:
        """Let tiles go if ``n_tiles`` more of ``level`` would pass the limit."""
        if self.built_bytes() + n_tiles * level.tile_bytes <= self.limit:
            return
        levels = self.levels
        built = []  # (last asked for, level index, flat tile index) of every built tile
        for k, lv in enumerate(levels):
            flat = np.flatnonzero(lv.done)
            built += zip(lv.used.ravel()[flat].tolist(), [k] * len(flat), flat.tolist())
        built.sort(key=lambda t: -t[0])
        keep: list[set[int]] = [set() for _ in levels]
        room = self.limit // 2
        first = self.requests if self._since is None else self._since
        for used, k, flat in built:
            lv = levels[k]
            if used >= first or room >= lv.tile_bytes:  # the request at hand stays
                keep[k].add(flat)
                room -= lv.tile_bytes
        for lv, kept in zip(levels, keep):
            if len(kept) < int(lv.done.sum()):
                lv.keep_only(kept)


class _Level:
    """One pyramid level as one lazily filled array (see the module docstring), its tiles
    counted against a :class:`TileBudget` (its own of :data:`LEVEL_BUDGET` unless given
    one to share)."""

    def __init__(
        self,
        res: float,
        h: int,
        w: int,
        tile: int,
        channels: int = 4,
        budget: TileBudget | None = None,
    ):
        self.res = res
        self.array = lazy_zeros((h, w, channels), page_rows=True)
        self.tile = tile
        self.tile_bytes = tile * tile * channels
        self.done = np.zeros((-(-h // tile), -(-w // tile)), bool)
        self.used = np.zeros(self.done.shape, np.int64)  # the request that last met a tile
        self.budget = budget if budget is not None else TileBudget(LEVEL_BUDGET)
        self.budget.add(self)

    @property
    def shape(self) -> tuple[int, int]:
        return self.array.shape[:2]

    def box(self, i: int, j: int) -> tuple[int, int, int, int]:
        """``(r0, r1, c0, c1)`` of tile ``(i, j)``."""
        t = self.tile
        h, w = self.shape
        return i * t, min(h, (i + 1) * t), j * t, min(w, (j + 1) * t)

    def missing(self, r0: int, r1: int, c0: int, c1: int) -> list[tuple[int, int]]:
        """The tiles not yet built that meet rows ``[r0, r1)``, columns ``[c0, c1)``
        (a request: the tiles it meets are noted as just used)."""
        h, w = self.shape
        r0, r1 = max(0, r0), min(h, r1)
        c0, c1 = max(0, c0), min(w, c1)
        if r1 <= r0 or c1 <= c0:
            return []
        t = self.tile
        i0, i1, j0, j1 = r0 // t, (r1 - 1) // t + 1, c0 // t, (c1 - 1) // t + 1
        self.budget.requests += 1
        self.used[i0:i1, j0:j1] = self.budget.requests
        block = self.done[i0:i1, j0:j1]
        if block.all():
            return []
        return [(i0 + i, j0 + j) for i, j in zip(*np.nonzero(~block))]

    def claim(self, r0: int, r1: int, c0: int, c1: int) -> list[tuple[int, int]]:
        """:meth:`missing`, after making room for them within the budget (call under
        the owner's lock, then build them)."""
        todo = self.missing(r0, r1, c0, c1)
        if todo:
            self.budget.make_room(self, len(todo))
        return todo

    def keep_only(self, flats: set[int]) -> None:
        """Keep the built tiles of flat indices ``flats`` in a new array and let the old
        one go (a reader holding it keeps it, and its tiles, until it lets go)."""
        array = lazy_zeros(self.array.shape, page_rows=True)
        done = np.zeros_like(self.done)
        for flat in flats:
            i, j = divmod(flat, self.done.shape[1])
            a0, a1, b0, b1 = self.box(i, j)
            array[a0:a1, b0:b1] = self.array[a0:a1, b0:b1]
            done[i, j] = True
        self.array, self.done = array, done

    def built_bytes(self) -> int:
        return int(self.done.sum()) * self.tile_bytes


def _levels_shape(h: int, w: int) -> list[tuple[int, int]]:
    """Sizes of the pyramid levels: halve while both sides are even and at least twice
    :data:`MIN_LEVEL_PX`."""
    out = [(h, w)]
    while min(out[-1]) >= 2 * MIN_LEVEL_PX and out[-1][0] % 2 == 0 and out[-1][1] % 2 == 0:
        out.append((out[-1][0] // 2, out[-1][1] // 2))
    return out


class TownRaster:
    """The ground of a town, lit by a :class:`Lighting`, at ``res`` metres per pixel.

    Cameras read it through :meth:`pick` and :meth:`region` (tiles are built on demand);
    :attr:`levels`, :attr:`image` and :attr:`labels` build everything first.

    Attributes:
        res: metres per pixel of the finest level.
        origin: ``(x_min, y_max)``, the world point at pixel corner ``(0, 0)``.
        shape: ``(H, W)`` of the finest level.
        lighting: the light the static shadows are cast by.
    """

    _cache: SharedCache[TownRaster] = SharedCache(KEEP_TOWNS)

    def __init__(self, ground: _Ground, town: Town, lighting: Lighting = DEFAULT):
        self.ground = ground
        self.res = ground.res
        self.origin = ground.origin
        self.lighting = lighting
        self._town = town
        self._shadows: _ShadowWindows | None = None
        self._lock = threading.RLock()
        h, w = ground.level.shape
        self._budget = TileBudget(PYRAMID_BUDGET)
        self._levels = [
            _Level(self.res * 2**k, lh, lw, ground.tile, budget=self._budget)
            for k, (lh, lw) in enumerate(_levels_shape(h, w))
        ]
        self._image: np.ndarray | None = None
        self._turned: dict[int, _Turned] = {}
        # the fixed look's lit tiles are cached on disk too; a lighting drawn per episode
        # is composited in memory (it would fill the disk with one-off tiles)
        self._dir: Path | None = None
        if ground.disk and lighting == DEFAULT:
            fp = code_fingerprint("raster.py", "palette.py", "shadows.py", "lighting.py")
            key = cache.cache_key("lit", town_key(town), self.res, ground.tile, fp)
            self._dir = cache.cache_dir("raster", key)

    # -- construction and caches -------------------------------------------------------------

    @classmethod
    def for_town(cls, town: Town, res: float = 0.1, lighting: Lighting = DEFAULT) -> TownRaster:
        """The raster of ``town`` at ``res`` m/px lit by ``lighting``, cached (in memory
        per town content while an env holds it, and its ground tiles on disk)."""
        key = (town_key(town), float(res), lighting)
        return cls._cache.get(key, lambda: _Ground.for_town(town, float(res)).lit(town, lighting))

    @classmethod
    def build(
        cls, town: Town, res: float = 0.1, lighting: Lighting = DEFAULT, tile: int = TILE
    ) -> TownRaster:
        """A raster that shares nothing with the caches (built lazily all the same;
        ``tile`` sets the tile size)."""
        return _Ground(town, float(res), tile=int(tile), disk=False).lit(town, lighting)

    def with_lighting(self, lighting: Lighting) -> TownRaster:
        """The same ground lit by ``lighting`` (its shadows recast; the ground is
        shared, only the tiles a camera touches are composited)."""
        if lighting == self.lighting:
            return self
        return self.ground.lit(self._town, lighting)

    # -- geometry -----------------------------------------------------------------------------

    @property
    def shape(self) -> tuple[int, int]:
        return self._levels[0].shape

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

    # -- reading ------------------------------------------------------------------------------

    def pick(self, gsd: float) -> int:
        """Index of the coarsest pyramid level still finer than ``gsd`` m/px."""
        best = 0
        for k, lv in enumerate(self._levels[1:], 1):
            if lv.res <= gsd * 1.001:
                best = k
        return best

    def level_shape(self, index: int) -> tuple[int, int]:
        """``(H, W)`` of level ``index``."""
        return self._levels[index].shape

    def level_res(self, index: int) -> float:
        """Metres per pixel of level ``index``."""
        return self._levels[index].res

    def region(self, index: int, r0: int, r1: int, c0: int, c1: int) -> tuple[float, np.ndarray]:
        """``(res, rgba)`` of level ``index``, with (at least) rows ``[r0, r1)`` and
        columns ``[c0, c1)`` built. The array is the whole level: pixel indices are the
        level's own. RGBA (alpha unused): cv2 warps four channels faster than three."""
        lv = self._levels[index]
        if lv.missing(r0, r1, c0, c1):
            with self._lock:
                self._ensure(index, r0, r1, c0, c1)
        return lv.res, lv.array

    def level(self, gsd: float) -> tuple[float, np.ndarray]:
        """``(res, rgba)`` of the coarsest pyramid level still finer than ``gsd`` m/px,
        built whole."""
        k = self.pick(gsd)
        h, w = self._levels[k].shape
        return self.region(k, 0, h, 0, w)

    def turned(self, quarters: int) -> _Turned:
        """The pyramid turned by ``quarters`` quarter turns counter-clockwise, as RGB:
        what an axis-aligned view resizes (built lazily like the pyramid itself)."""
        q = quarters % 4
        with self._lock:
            if q not in self._turned:
                self._turned[q] = _Turned(self, q)
            return self._turned[q]

    @property
    def levels(self) -> list[tuple[float, np.ndarray]]:
        """``[(res, rgba), ...]`` the pyramid, finest first, each level an exact 2x2
        average of the previous one, sharing ``origin`` (built whole)."""
        out = []
        for k, lv in enumerate(self._levels):
            h, w = lv.shape
            out.append(self.region(k, 0, h, 0, w))
        return out

    @property
    def image(self) -> np.ndarray:
        """``(H, W, 3)`` uint8 RGB of the finest level; row 0 is the northern edge."""
        if self._image is None:
            self._image = cv2.cvtColor(self.levels[0][1], cv2.COLOR_RGBA2RGB)
        return self._image

    @property
    def labels(self) -> np.ndarray:
        """``(H, W)`` uint8 ground class ids (see :data:`LABEL`)."""
        h, w = self.shape
        return self.ground.region(0, h, 0, w)[..., 3]

    def built_bytes(self) -> int:
        """Bytes of this lighting's tiles built so far, turned copies included (the
        shared ground, whose level 0 costs as much again, is ``ground.built_bytes()``)."""
        turned = sum(t.built_bytes() for t in self._turned.values())
        return sum(lv.built_bytes() for lv in self._levels) + turned

    # -- building -----------------------------------------------------------------------------

    def _ensure(self, index: int, r0: int, r1: int, c0: int, c1: int) -> None:
        lv = self._levels[index]
        for i, j in lv.claim(r0, r1, c0, c1):
            a0, a1, b0, b1 = lv.box(i, j)
            lv.array[a0:a1, b0:b1] = self._tile(index, i, j, keep=True)
            lv.done[i, j] = True

    def _tile(self, index: int, i: int, j: int, keep: bool = False) -> np.ndarray:
        """Tile ``(i, j)`` of level ``index``: the level's own if built, else read from
        disk or made (a coarse tile from the four finer ones under it, which are kept
        only if built already: a far view at a coarse level does not fill the memory
        with the fine tiles of all the ground it covers). ``keep``: a finest-level tile
        kept in the pyramid keeps its ground tile too, for the next lighting, unless
        the ground is cached on disk (it is read back from there)."""
        lv = self._levels[index]
        a0, a1, b0, b1 = lv.box(i, j)
        if lv.done[i, j]:
            return lv.array[a0:a1, b0:b1]
        path = self._dir / f"{index}_{i}_{j}.rgba" if self._dir is not None else None
        tile = _read_tile(path, (a1 - a0, b1 - b0, 4)) if path is not None else None
        if tile is not None:
            return tile
        if index == 0:
            tile = self._composite(a0, a1, b0, b1, keep)
        else:
            fine = np.empty((2 * (a1 - a0), 2 * (b1 - b0), 4), np.uint8)
            t = lv.tile  # the same at every level: a coarse tile covers 2 x 2 fine ones
            n_i, n_j = self._levels[index - 1].done.shape
            for di in (0, 1):
                for dj in (0, 1):
                    if 2 * i + di < n_i and 2 * j + dj < n_j:
                        part = self._tile(index - 1, 2 * i + di, 2 * j + dj)
                        fine[di * t : di * t + part.shape[0], dj * t : dj * t + part.shape[1]] = (
                            part
                        )
            tile = cv2.resize(fine, (b1 - b0, a1 - a0), interpolation=cv2.INTER_AREA)
        if path is not None:
            cache.atomic_write(path, tile.tobytes())
        return tile

    def _composite(self, r0: int, r1: int, c0: int, c1: int, keep: bool) -> np.ndarray:
        """The finest level's window: the ground darkened by the static shadows."""
        if keep and not self.ground.on_disk:
            ground = self.ground.region(r0, r1, c0, c1)[r0:r1, c0:c1]
        else:
            ground = self.ground.block(r0, r1, c0, c1)
        if self._shadows is None:
            self._shadows = _ShadowWindows(self._town, self.lighting, self.ground)
        keep = self._shadows.keep(r0, r1, c0, c1)
        return ground.copy() if keep is None else cv2.multiply(ground, keep, scale=1 / 255.0)


_ROTATE = {1: cv2.ROTATE_90_COUNTERCLOCKWISE, 2: cv2.ROTATE_180, 3: cv2.ROTATE_90_CLOCKWISE}


class _Turned:
    """A lit pyramid turned by ``q`` quarter turns counter-clockwise (``np.rot90``), in
    RGB, filled tile by tile from the pyramid on demand. It lives with its raster, which
    it refers to weakly: a strong reference both ways would make every lit pyramid wait
    for the cycle collector, and a new light per episode would pile them up."""

    def __init__(self, raster: TownRaster, q: int):
        self.raster = weakref.proxy(raster)
        self.q = q
        self._levels = []
        for lv in raster._levels:
            h, w = lv.shape
            if q % 2:
                h, w = w, h
            self._levels.append(_Level(lv.res, h, w, lv.tile, channels=3, budget=lv.budget))

    def to_source(self, h: int, w: int, r0: int, r1: int, c0: int, c1: int) -> tuple:
        """The source rows and columns ``(r0, r1, c0, c1)`` under turned rows
        ``[r0, r1)``, columns ``[c0, c1)`` (``h``, ``w``: the source's size)."""
        q = self.q
        if q == 0:
            return r0, r1, c0, c1
        if q == 1:  # B[i, j] = A[j, w - 1 - i]
            return c0, c1, w - r1, w - r0
        if q == 2:  # B[i, j] = A[h - 1 - i, w - 1 - j]
            return h - r1, h - r0, w - c1, w - c0
        return h - c1, h - c0, r0, r1  # B[i, j] = A[h - 1 - j, i]

    def region(self, index: int, r0: int, r1: int, c0: int, c1: int) -> tuple[float, np.ndarray]:
        """``(res, rgb)`` of turned level ``index`` with rows ``[r0, r1)``, columns
        ``[c0, c1)`` built (see :meth:`TownRaster.region`)."""
        lv = self._levels[index]
        todo = lv.missing(r0, r1, c0, c1)
        if todo:
            src = self.raster._levels[index]
            h, w = src.shape
            with self.raster._lock, lv.budget.request():
                for i, j in lv.claim(r0, r1, c0, c1):
                    a0, a1, b0, b1 = lv.box(i, j)
                    s0, s1, t0, t1 = self.to_source(h, w, a0, a1, b0, b1)
                    _, rgba = self.raster.region(index, s0, s1, t0, t1)
                    part = cv2.cvtColor(rgba[s0:s1, t0:t1], cv2.COLOR_RGBA2RGB)
                    lv.array[a0:a1, b0:b1] = (
                        part if self.q == 0 else cv2.rotate(part, _ROTATE[self.q])
                    )
                    lv.done[i, j] = True
        return lv.res, lv.array

    def shape(self, index: int) -> tuple[int, int]:
        return self._levels[index].shape

    def built_bytes(self) -> int:
        return sum(lv.built_bytes() for lv in self._levels)


class _Ground:
    """Level 0 of a town's ground layer (no shadows), labels in alpha, built by tiles."""

    _cache: SharedCache[_Ground] = SharedCache(KEEP_TOWNS)

    def __init__(self, town: Town, res: float, tile: int = TILE, disk: bool = True):
        bx0, by0, bx1, by1 = town.bounds
        if not (bx1 > bx0 and by1 > by0):
            raise ValueError(f"town {town.name!r} has empty bounds {town.bounds}")
        self.res = res
        self.origin = (float(bx0), float(by1))
        w = int(math.ceil((bx1 - bx0) / res / PAD)) * PAD
        h = int(math.ceil((by1 - by0) / res / PAD)) * PAD
        self.tile = tile
        self.level = _Level(res, h, w, tile)
        self._town = town
        self._geometry: _GroundGeometry | None = None
        self._lock = threading.RLock()
        self._lit: SharedCache[TownRaster] = SharedCache(KEEP_LIGHTINGS)
        self._dir: Path | None = None
        self.disk = disk
        if disk:
            fp = code_fingerprint("raster.py", "palette.py")
            key = cache.cache_key("ground", ground_key(town), res, tile, fp)
            self._dir = cache.cache_dir("raster", key)

    @classmethod
    def for_town(cls, town: Town, res: float) -> _Ground:
        return cls._cache.get((ground_key(town), res), lambda: cls(town, res))

    def lit(self, town: Town, lighting: Lighting) -> TownRaster:
        """This ground lit by ``lighting``: one raster per lighting while a camera holds
        it (and the last one used)."""
        key = (town_key(town), lighting)
        return self._lit.get(key, lambda: TownRaster(self, town, lighting))

    def built_bytes(self) -> int:
        return self.level.built_bytes()

    @property
    def on_disk(self) -> bool:
        """Whether tiles are cached on disk (then a tile is read back, not kept)."""
        return self._dir is not None

    def region(self, r0: int, r1: int, c0: int, c1: int) -> np.ndarray:
        """The level-0 ground array with rows ``[r0, r1)``, columns ``[c0, c1)`` built."""
        lv = self.level
        if lv.missing(r0, r1, c0, c1):
            with self._lock:
                for i, j in lv.claim(r0, r1, c0, c1):
                    self._fill(i, j)
        return lv.array

    def _fill(self, i: int, j: int) -> None:
        lv = self.level
        r0, r1, c0, c1 = lv.box(i, j)
        lv.array[r0:r1, c0:c1] = self.block(r0, r1, c0, c1)
        lv.done[i, j] = True

    def block(self, r0: int, r1: int, c0: int, c1: int) -> np.ndarray:
        """The ground of one tile's rows ``[r0, r1)`` and columns ``[c0, c1)``: the
        level's own if built, else read from disk or drawn (and then not kept)."""
        lv = self.level
        i, j = r0 // lv.tile, c0 // lv.tile
        if lv.done[i, j]:
            return lv.array[r0:r1, c0:c1]
        path = self._dir / f"{i}_{j}.rgba" if self._dir is not None else None
        tile = _read_tile(path, (r1 - r0, c1 - c0, 4)) if path is not None else None
        if tile is None:
            with self._lock:
                if self._geometry is None:
                    self._geometry = _GroundGeometry(self._town, self.res, self.origin, lv.shape)
            tile = self._geometry.build(r0, r1, c0, c1)
            if path is not None:
                cache.atomic_write(path, tile.tobytes())
        return tile


def _read_tile(path: Path, shape: tuple[int, int, int]) -> np.ndarray | None:
    """A cached tile, or None if absent or not of the expected size (then rebuilt)."""
    try:
        data = path.read_bytes()
    except OSError:
        return None
    if len(data) != shape[0] * shape[1] * shape[2]:
        return None
    return np.frombuffer(data, np.uint8).reshape(shape)


# -- drawing the ground ---------------------------------------------------------------------


def _to_px(poly: np.ndarray, x0: float, y1: float, res: float) -> np.ndarray:
    """World polygon -> cv2 fixed-point pixel-centre coordinates (SHIFT bits)."""
    p = np.asarray(poly, float)
    col = (p[:, 0] - x0) / res - 0.5
    row = (y1 - p[:, 1]) / res - 0.5
    return np.rint(np.column_stack([col, row]) * _SCALE).astype(np.int32)


def _boxes(polys: list[np.ndarray], margin: float) -> np.ndarray:
    """Pixel bounding boxes ``(c0, r0, c1, r1)`` (N, 4) of fixed-point polygons, grown
    by ``margin`` pixels (anti-aliasing and line width)."""
    if not polys:
        return np.zeros((0, 4))
    lo = np.array([p.min(axis=0) for p in polys], float) / _SCALE - margin
    hi = np.array([p.max(axis=0) for p in polys], float) / _SCALE + margin + 1
    return np.column_stack([lo, hi])


def _meeting(boxes: np.ndarray, r0: int, r1: int, c0: int, c1: int) -> np.ndarray:
    """Indices (in order) of the boxes that meet rows ``[r0, r1)``, columns ``[c0, c1)``."""
    if not len(boxes):
        return np.zeros(0, int)
    return np.flatnonzero(
        (boxes[:, 0] < c1) & (boxes[:, 2] > c0) & (boxes[:, 1] < r1) & (boxes[:, 3] > r0)
    )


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


def _tiled(tile: np.ndarray, r0: int, c0: int, h: int, w: int) -> np.ndarray:
    """Rows ``[r0, r0+h)``, columns ``[c0, c0+w)`` of the plane tiled by ``tile``."""
    th, tw = tile.shape
    ro, co = r0 % th, c0 % tw
    return cv2.repeat(tile, -(-(h + ro) // th), -(-(w + co) // tw))[ro : ro + h, co : co + w]


class _GroundGeometry:
    """A town's ground in the finest level's fixed-point pixels, indexed by bounding box,
    so that a tile draws only what meets it."""

    def __init__(self, town: Town, res: float, origin: tuple[float, float], shape):
        x0, y1 = origin
        self.res = res
        self.shape = shape

        def px(poly):
            return _to_px(poly, x0, y1, res)

        # areas: known kinds in this order (a plaza and its fountain inside a park), other
        # kinds are drawn as paving; lanes: driving last, so that the shoulders and
        # medians of junction connectors never paint over the carriageway
        known = ("grass", "field", "field_dry", "forest", "track", "parking", "plaza", "water")
        layers = [(k, town.areas.get(k, [])) for k in known]
        layers += [("plaza", v) for k, v in sorted(town.areas.items()) if k not in known]
        lanes = ("shoulder", "sidewalk", "median", "driving")
        layers += [(k, town.lanes.get(k, [])) for k in lanes]
        self.layers = []
        for kind, polys in layers:
            fx = [px(p) for p in polys if len(p) >= 3]
            self.layers.append((LABEL[kind], fx, _boxes(fx, 1)))
        self.rim = max(1, int(round(0.2 / res)))
        # a tile is drawn from a window this much larger: curbs, edges and blur reach
        # this far, so that every tile equals its part of a whole-town build
        self.apron = self.rim + 4
        self.markings = _marking_groups(town, px, res)
        self.crosswalks = _crosswalk_alphas(town, px, shape)

    def build(self, r0: int, r1: int, c0: int, c1: int) -> np.ndarray:
        """The RGBA (labels in alpha) of rows ``[r0, r1)``, columns ``[c0, c1)``."""
        H, W = self.shape
        a = self.apron
        wr0, wr1, wc0, wc1 = max(0, r0 - a), min(H, r1 + a), max(0, c0 - a), min(W, c1 + a)
        h, w = wr1 - wr0, wc1 - wc0
        shift = np.array([wc0, wr0], np.int32) * _SCALE

        # 1. class labels, painted in order
        labels = np.zeros((h, w), np.uint8)
        for value, polys, boxes in self.layers:
            for k in _meeting(boxes, wr0, wr1, wc0, wc1).tolist():
                cv2.fillPoly(labels, [polys[k] - shift], value, cv2.LINE_8, SHIFT)
        # curbs: the sidewalk's rim next to the road; gutters: the road's rim next to a curb
        road = ((labels == LABEL["driving"]) | (labels == LABEL["shoulder"])).astype(np.uint8)
        walk = (labels == LABEL["sidewalk"]).astype(np.uint8)
        rim = self.rim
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
                cv2.copyTo(_tiled(tp, wr0, wc0, h, w), mask, pos)
                cv2.copyTo(_tiled(tn, wr0, wc0, h, w), mask, neg)
        cv2.add(image, cv2.cvtColor(pos, cv2.COLOR_GRAY2RGB), image)
        cv2.subtract(image, cv2.cvtColor(neg, cv2.COLOR_GRAY2RGB), image)
        # soften the staircase of the class boundaries (the painted layers below are smooth)
        edges = cv2.morphologyEx(labels, cv2.MORPH_GRADIENT, np.ones((2, 2), np.uint8))
        cv2.copyTo(cv2.blur(image, (3, 3)), edges, image)

        # 3. paint: crosswalks, then lines
        color = np.array(palette.CROSSWALK, np.float32)
        for (xr0, xr1, xc0, xc1), alpha in self.crosswalks:
            ir0, ir1, ic0, ic1 = max(xr0, wr0), min(xr1, wr1), max(xc0, wc0), min(xc1, wc1)
            if ir1 <= ir0 or ic1 <= ic0:
                continue
            al = alpha[ir0 - xr0 : ir1 - xr0, ic0 - xc0 : ic1 - xc0]
            win = image[ir0 - wr0 : ir1 - wr0, ic0 - wc0 : ic1 - wc0]
            win[:] = np.rint(win.astype(np.float32) * (1 - al) + color * al).astype(np.uint8)
        for rgb, thick, lines, boxes in self.markings:
            sel = _meeting(boxes, wr0, wr1, wc0, wc1).tolist()
            if sel:
                pts = [lines[k] - shift for k in sel]
                cv2.polylines(image, pts, False, rgb, thick, cv2.LINE_AA, SHIFT)
        out = np.dstack([image, labels])
        return out[r0 - wr0 : r1 - wr0, c0 - wc0 : c1 - wc0]


def _marking_groups(town: Town, px, res: float) -> list:
    """Painted lines grouped by colour and width (one cv2 call each, in town order):
    ``[(rgb, thickness px, fixed-point polylines, their boxes), ...]``."""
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
    out = []
    for (color, thick), lines in groups.items():
        rgb = palette.MARKING_COLORS.get(color, palette.MARKING_COLORS["white"])
        out.append((rgb, thick, lines, _boxes(lines, thick / 2 + 2)))
    return out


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


def _crosswalk_alphas(town: Town, px, shape) -> list:
    """Zebra stripes: bars parallel to the traffic, repeated across the road. Returns
    each crosswalk's window ``(r0, r1, c0, c1)`` and paint coverage (h, w, 1) float32."""
    if not town.crosswalks:
        return []
    cl_pts, cl_dirs = _road_directions(town)
    h, w = shape
    out = []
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
        for b in bars:
            cv2.fillPoly(m_bar, [px(b) - shift], 255, cv2.LINE_AA, SHIFT)
        alpha = (m_poly.astype(np.float32) * m_bar.astype(np.float32) / (255.0 * 255.0))[
            ..., None
        ] * 0.92
        out.append(((r0, r1, c0, c1), alpha))
    return out


class _ShadowWindows:
    """The static cast shadows of a town for one lighting, rasterised per window of the
    finest level: what a lit tile is darkened by."""

    def __init__(self, town: Town, lighting: Lighting, ground: _Ground):
        x0, y1 = ground.origin
        res = ground.res
        self.shape = ground.level.shape
        shadows = StaticShadows.of(town, lighting)
        self.polys = [_to_px(p, x0, y1, res) for p in shadows.polygons]
        self.boxes = _boxes(self.polys, 2)
        d = shadows.discs
        c = _to_px(d[:, :2], x0, y1, res) if len(d) else np.zeros((0, 2), np.int32)
        self.discs = [
            ((int(cc[0]), int(cc[1])), int(r / res * _SCALE)) for cc, r in zip(c, d[:, 2])
        ]
        rad = d[:, 2:3] / res + 2
        ctr = c / _SCALE
        self.disc_boxes = np.column_stack([ctr - rad, ctr + rad + 1]).reshape(-1, 4)
        self.k = max(3, int(round(0.6 / res)) | 1)
        self.apron = self.k // 2 + 2
        self.darken = int(lighting.shadow_darken * 255)

    def keep(self, r0: int, r1: int, c0: int, c1: int) -> np.ndarray | None:
        """Per-pixel brightness kept (RGBA, 255 = sunlit) of rows ``[r0, r1)``, columns
        ``[c0, c1)``, or None where no shadow falls."""
        H, W = self.shape
        a = self.apron
        wr0, wr1, wc0, wc1 = max(0, r0 - a), min(H, r1 + a), max(0, c0 - a), min(W, c1 + a)
        polys = _meeting(self.boxes, wr0, wr1, wc0, wc1).tolist()
        discs = _meeting(self.disc_boxes, wr0, wr1, wc0, wc1).tolist()
        if not polys and not discs:
            return None
        shift = np.array([wc0, wr0], np.int32) * _SCALE
        mask = np.zeros((wr1 - wr0, wc1 - wc0), np.uint8)
        for k in polys:
            cv2.fillPoly(mask, [self.polys[k] - shift], 255, cv2.LINE_AA, SHIFT)
        for k in discs:
            (u, v), r = self.discs[k]
            centre = (u - int(shift[0]), v - int(shift[1]))
            cv2.circle(mask, centre, r, TREE_SHADOW, cv2.FILLED, cv2.LINE_AA, SHIFT)
        if not cv2.countNonZero(mask):
            return None
        mask = cv2.GaussianBlur(mask, (self.k, self.k), 0)
        mask = mask[r0 - wr0 : r1 - wr0, c0 - wc0 : c1 - wc0]
        # keep = 1 - darken * mask / 255, in uint8 arithmetic
        keep = 255 - cv2.multiply(mask, np.full_like(mask, self.darken), scale=1 / 255.0)
        return cv2.merge([keep, keep, keep, np.full_like(keep, 255)])
