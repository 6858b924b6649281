"""Boolean grids of polygons: the exact cell-centre rasteriser and a tiled mask.

A town's surface masks cover its whole bounding box at :attr:`Town.MASK_RESOLUTION`. Dense,
one byte a cell, a long highway's box costs 55 MB per surface type while its roads fill a
few per cent of it: :class:`TiledMask` keeps only the tiles that hold any cell, and reads
like the dense grid for point queries.
"""

from __future__ import annotations

import numpy as np

TILE_BITS = 7  # tiles of 128 x 128 cells (32 m at the towns' 0.25 m cells)


def polygon_spans(polygons, x0: float, y1: float, res: float, shape):
    """The runs of cells whose centre lies in a polygon: ``(rows, c0, c1)`` int64 arrays,
    cells ``c0 <= col < c1`` of each row (runs of different polygons may overlap). See
    :func:`rasterize_polygons` for the grid and the rule."""
    h, w = shape
    empty = (np.zeros(0, np.int64),) * 3
    polys = [np.asarray(p, dtype=float) for p in polygons if len(p) >= 3]
    if not polys or h <= 0 or w <= 0:
        return empty
    sizes = np.array([len(p) for p in polys])
    pts = np.concatenate(polys)
    u = (pts[:, 0] - x0) / res - 0.5  # cell centres at integer (u, v)
    v = (y1 - pts[:, 1]) / res - 0.5
    ends = np.cumsum(sizes)
    nxt = np.arange(len(pts)) + 1
    nxt[ends - 1] = ends - sizes
    va, vb = v, v[nxt]
    # each edge crosses the rows r with min(va, vb) <= r < max(va, vb)
    r0 = np.clip(np.ceil(np.minimum(va, vb)), 0, h).astype(np.int64)
    r1 = np.clip(np.ceil(np.maximum(va, vb)), 0, h).astype(np.int64)
    cnt = np.maximum(r1 - r0, 0)
    total = int(cnt.sum())
    if total == 0:
        return empty
    edge = np.repeat(np.arange(len(pts)), cnt)
    rows = np.repeat(r0, cnt) + np.arange(total) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    t = (rows - va[edge]) / (vb[edge] - va[edge])
    xs = u[edge] + t * (u[nxt][edge] - u[edge])
    poly = np.repeat(np.arange(len(polys)), sizes)[edge]
    order = np.lexsort((xs, rows, poly))
    # every (polygon, row) group has an even count: consecutive pairs are spans
    xs, rows = xs[order], rows[order]
    c0 = np.clip(np.ceil(xs[0::2]), 0, w).astype(np.int64)
    c1 = np.clip(np.floor(xs[1::2]) + 1, 0, w).astype(np.int64)
    keep = c1 > c0
    return rows[0::2][keep], c0[keep], c1[keep]


def _fill(out: np.ndarray, rows, c0, c1) -> None:
    """Set the spans' cells of the 2D bool array ``out`` (work grows with the area)."""
    w = out.shape[1]
    start = rows * w + c0
    length = c1 - c0
    offsets = np.repeat(start - (np.cumsum(length) - length), length)
    out.reshape(-1)[offsets + np.arange(int(length.sum()))] = True


def rasterize_polygons(polygons, x0: float, y1: float, res: float, shape) -> np.ndarray:
    """Boolean ``shape`` (rows, cols) grid of the cells whose centre lies in any polygon.

    Cell (r, c) covers ``x in [x0 + c res, x0 + (c+1) res)`` and
    ``y in (y1 - (r+1) res, y1 - r res]``. Unlike ``cv2.fillPoly`` this is exact and
    unbiased (fillPoly also fills every cell an edge touches, growing areas by about
    half a cell along the outline, and fills overlaps of one call even-odd). Each
    polygon is even-odd filled on its own; the result is their union.
    """
    h, w = shape
    out = np.zeros((max(h, 0), max(w, 0)), bool)
    _fill(out, *polygon_spans(polygons, x0, y1, res, shape))
    return out


class TiledMask:
    """A boolean grid stored as the tiles (``2**TILE_BITS`` cells a side) that hold any
    cell; the others cost nothing. Index it like the dense grid with in-range rows and
    columns (ints or integer arrays); :meth:`dense` gives the full array.

    Attributes:
        shape: ``(rows, cols)`` of the grid.
    """

    def __init__(self, shape: tuple[int, int], index: np.ndarray, tiles: np.ndarray):
        self.shape = (int(shape[0]), int(shape[1]))
        self._index = index  # (tile rows, tile cols) int32 into tiles; 0 = the empty tile
        self._tiles = tiles  # (k + 1, T, T) bool, tiles[0] all False

    @classmethod
    def rasterize(cls, polygons, x0: float, y1: float, res: float, shape) -> TiledMask:
        """The cells of :func:`rasterize_polygons`, tiled (no dense grid is built)."""
        h, w = max(int(shape[0]), 0), max(int(shape[1]), 0)
        rows, c0, c1 = polygon_spans(polygons, x0, y1, res, (h, w))
        return cls.from_spans((h, w), rows, c0, c1)

    @classmethod
    def from_dense(cls, grid: np.ndarray) -> TiledMask:
        """The tiles of a dense boolean grid."""
        grid = np.asarray(grid, bool)
        h, w = grid.shape
        rows, cols = np.nonzero(grid)
        return cls.from_spans((h, w), rows, cols, cols + 1)

    @classmethod
    def from_spans(cls, shape: tuple[int, int], rows, c0, c1) -> TiledMask:
        """The grid of the runs ``(rows, c0, c1)`` (see :func:`polygon_spans`), filled one
        band of tile rows at a time."""
        h, w = shape
        t = 1 << TILE_BITS
        n_i, n_j = -(-h // t), -(-w // t)
        index = np.zeros((n_i, n_j), np.int32)
        tiles = [np.zeros((t, t), bool)]
        band_of = np.asarray(rows, np.int64) >> TILE_BITS
        order = np.argsort(band_of, kind="stable")
        bands = band_of[order]
        cuts = np.searchsorted(bands, np.arange(n_i + 1))
        band = np.zeros((t, n_j * t), bool)
        for i in range(n_i):
            sel = order[cuts[i] : cuts[i + 1]]
            if not len(sel):
                continue
            band[:] = False
            _fill(band, np.asarray(rows)[sel] - i * t, np.asarray(c0)[sel], np.asarray(c1)[sel])
            blocks = band.reshape(t, n_j, t).transpose(1, 0, 2)
            for j in np.flatnonzero(blocks.any(axis=(1, 2))):
                index[i, j] = len(tiles)
                tiles.append(blocks[j].copy())
        return cls((h, w), index, np.stack(tiles))

    def __getitem__(self, key):
        r, c = key
        r, c = np.asarray(r), np.asarray(c)
        m = (1 << TILE_BITS) - 1
        return self._tiles[self._index[r >> TILE_BITS, c >> TILE_BITS], r & m, c & m]

    def dense(self) -> np.ndarray:
        """The full ``shape`` bool array (a new one; costs a byte a cell)."""
        t = 1 << TILE_BITS
        n_i, n_j = self._index.shape
        full = self._tiles[self._index].transpose(0, 2, 1, 3).reshape(n_i * t, n_j * t)
        return np.ascontiguousarray(full[: self.shape[0], : self.shape[1]])

    def __array__(self, dtype=None, copy=None):
        return self.dense() if dtype is None else self.dense().astype(dtype)

    def sum(self) -> int:
        """Number of cells set."""
        return int(np.count_nonzero(self._tiles))

    def any(self) -> bool:
        return len(self._tiles) > 1

    @property
    def nbytes(self) -> int:
        """Bytes held (the tiles and their index)."""
        return self._tiles.nbytes + self._index.nbytes
