"""The planning raster the scene dressing works on, and its helpers.

:class:`Grid` maps world points to cells (row 0 is the northern edge); masks are uint8
or bool arrays over it. :class:`Window` is a grid-sized mask that lives in a bounding
box; :func:`scatter` and :func:`poisson` pick cells spread at least a spacing apart.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from agc_env.town.graph import pairs_within
from agc_env.town.model import rasterize_polygons


@dataclass(frozen=True)
class Grid:
    """A raster over the town: cell (row r, col c) covers x in [x0 + c res, ...)."""

    x0: float
    y1: float
    res: float
    w: int
    h: int

    @classmethod
    def cover(cls, bounds: tuple[float, float, float, float], res: float) -> Grid:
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

    def window(self, r0: int, r1: int, c0: int, c1: int) -> tuple[Grid, tuple[slice, slice]]:
        """The sub-grid of rows ``r0:r1`` and columns ``c0:c1`` (clipped to this grid) and
        the slices that cut it from this grid's arrays."""
        r0, c0 = max(int(r0), 0), max(int(c0), 0)
        r1, c1 = min(int(r1), self.h), min(int(c1), self.w)
        sub = Grid(self.x0 + c0 * self.res, self.y1 - r0 * self.res, self.res, c1 - c0, r1 - r0)
        return sub, (slice(r0, r1), slice(c0, c1))

    def coarsen(self, factor: int) -> Grid:
        """The grid of ``factor`` x ``factor`` blocks of cells (same origin)."""
        return Grid(
            self.x0,
            self.y1,
            self.res * factor,
            int(math.ceil(self.w / factor)),
            int(math.ceil(self.h / factor)),
        )

    def fill(self, polys: Sequence[np.ndarray], mask: np.ndarray | None = None) -> np.ndarray:
        """Cells whose centre lies in any of ``polys``, OR-ed into ``mask`` if given."""
        m = rasterize_polygons(polys, self.x0, self.y1, self.res, (self.h, self.w))
        if mask is None:
            return m.astype(np.uint8)
        mask |= m
        return mask


@dataclass(frozen=True)
class Window:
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


def component(labels: np.ndarray, stats, k: int, margin: int = 0) -> tuple[np.ndarray, tuple]:
    """Component ``k`` of ``labels`` cut to its bounding box grown by ``margin`` cells:
    the local mask and the ``(rows, cols)`` slices of the box."""
    x, y, w, h = (int(v) for v in stats[k, :4])
    h_all, w_all = labels.shape
    sl = (
        slice(max(y - margin, 0), min(y + h + margin, h_all)),
        slice(max(x - margin, 0), min(x + w + margin, w_all)),
    )
    return labels[sl] == k, sl


def coverage(mask: np.ndarray, factor: int) -> np.ndarray:
    """The fraction of each ``factor`` x ``factor`` block of ``mask`` that is set (the
    cells of :meth:`Grid.coarsen`; blocks cut by the edge count the missing cells as 0)."""
    h, w = mask.shape
    hh, ww = -(-h // factor) * factor, -(-w // factor) * factor
    padded = np.zeros((hh, ww), np.uint8)
    padded[:h, :w] = mask
    if factor == 1:
        return padded.astype(np.float32)
    # block sums: each run of ``factor`` cells of a row, then ``factor`` rows
    rows = cv2.reduce(padded.reshape(-1, factor), 1, cv2.REDUCE_SUM, dtype=cv2.CV_32F)
    sums = rows.reshape(hh // factor, factor, ww // factor).sum(axis=1)
    return sums / float(factor * factor)


def distance(mask: np.ndarray, res: float) -> np.ndarray:
    """Metres from each cell of ``mask`` to the nearest cell outside it."""
    return cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, 5) * res


def contour_polys(grid: Grid, mask: np.ndarray, eps_px: float, min_area: float) -> list:
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    out = []
    for c in contours:
        if cv2.contourArea(c) * grid.res**2 < min_area:
            continue
        c = cv2.approxPolyDP(c, eps_px, True).reshape(-1, 2)
        if len(c) >= 3:
            out.append(ccw(grid.to_world(c)))
    return out


def ccw(p: np.ndarray) -> np.ndarray:
    """``p`` ordered counter-clockwise."""
    return p[::-1].copy() if signed_area(p) < 0 else p


def circle(x: float, y: float, r: float, n: int = 20) -> np.ndarray:
    a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([x + r * np.cos(a), y + r * np.sin(a)])


def centroid(p: np.ndarray) -> np.ndarray:
    """The area centroid of a simple polygon (the vertex mean if it is degenerate)."""
    x, y = p[:, 0], p[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    a = cross.sum() / 2
    if abs(a) < 1e-9:
        return p.mean(axis=0)
    return np.array([((x + xn) * cross).sum(), ((y + yn) * cross).sum()]) / (6 * a)


def signed_area(p: np.ndarray) -> float:
    """The polygon's area, positive if counter-clockwise (shoelace formula)."""
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(x[:-1] @ y[1:] - x[1:] @ y[:-1] + x[-1] * y[0] - x[0] * y[-1])


def cyclic_runs(flags: np.ndarray) -> list[np.ndarray]:
    """Index runs where ``flags`` holds, on a cyclic sequence (a closed contour)."""
    if flags.all():
        return [np.arange(len(flags))]
    shift = int(np.argmin(flags))  # start the sequence at a False
    f = np.roll(flags, -shift).astype(np.int8)
    edges = np.diff(np.concatenate([[0], f, [0]]))
    starts, stops = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]
    return [(np.arange(a, b) + shift) % len(flags) for a, b in zip(starts, stops, strict=True)]


def smooth(line: np.ndarray, k: int) -> np.ndarray:
    """A moving average over 2k + 1 points (removes the contour's pixel steps)."""
    if len(line) <= 2 * k:
        return line
    kern = np.ones(2 * k + 1) / (2 * k + 1)
    return np.column_stack(
        [np.convolve(np.pad(line[:, i], k, mode="edge"), kern, "valid") for i in (0, 1)]
    )


def poisson(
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


def scatter(rng: np.random.Generator, mask: np.ndarray, spacing_px: float) -> np.ndarray:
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
