"""Many polylines with arc length, for vectorised pose lookups and point projections.

Lanes (:mod:`agc_env.traffic.lanes`) and walkways (:mod:`agc_env.traffic.walkways`) are
both sets of polylines that agents move along by arc length ``s`` with a lateral offset
``d`` (positive to the left of the direction of the points). :meth:`PathSet.pose` turns
arrays ``(path, s, d)`` of many agents into world poses in a fixed number of numpy
operations, whatever the number of agents.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

_GAP = 1.0  # m between consecutive paths on the global arc-length axis
_CELL = 5.0  # m: cell of the segment grid used by projections


class PathSet:
    """Polylines ``(n_i, 2)`` (at least two points each) on one arc-length axis.

    Attributes:
        length: ``(P,)`` arc length of each path, metres.
        points: the polylines as given.
    """

    def __init__(self, polylines: Sequence[np.ndarray]):
        pts = [np.asarray(p, dtype=float) for p in polylines]
        if any(len(p) < 2 for p in pts):
            raise ValueError("every path needs at least two points")
        self.points = pts
        seg = [np.hypot(*np.diff(p, axis=0).T) for p in pts]
        self.length = np.array([float(s.sum()) for s in seg])
        sizes = np.array([len(p) for p in pts], dtype=np.int64)
        self.offset = np.concatenate([[0], np.cumsum(sizes)])  # first point of each path
        self.base = np.concatenate([[0.0], np.cumsum(self.length + _GAP)[:-1]])
        xy = np.concatenate(pts) if pts else np.zeros((0, 2))
        local_s = [np.concatenate([[0.0], np.cumsum(s)]) for s in seg]
        local_s = np.concatenate(local_s) if pts else []
        path_of = np.repeat(np.arange(len(pts)), sizes)
        self.path_of_point = path_of
        self.local_s = np.asarray(local_s, dtype=float)
        self.cum = self.base[path_of] + self.local_s if pts else np.zeros(0)
        # per point: the step to the next point of the same path (zero at a path's end),
        # and the tangent heading at the point, unwrapped along the path
        nxt = np.arange(len(xy)) + 1
        last = self.offset[1:] - 1
        nxt[last] = last
        self.x, self.y = xy[:, 0].copy(), xy[:, 1].copy()
        self.dx, self.dy = xy[nxt, 0] - self.x, xy[nxt, 1] - self.y
        step = np.hypot(self.dx, self.dy)
        self.inv_step = np.where(step > 1e-9, 1.0 / np.maximum(step, 1e-9), 0.0)
        heading = np.empty(len(xy))
        for k, p in enumerate(pts):
            a, b = self.offset[k], self.offset[k + 1]
            tangent = np.gradient(p, axis=0)
            heading[a:b] = np.unwrap(np.arctan2(tangent[:, 1], tangent[:, 0]))
        self.heading = heading
        self.dheading = heading[nxt] - heading
        # the same, interleaved, so that a lookup is one gather and one multiply-add
        self._xyh = np.column_stack([self.x, self.y, self.heading])
        self._dxyh = np.column_stack([self.dx, self.dy, self.dheading])
        self._grid: dict[tuple[int, int], np.ndarray] | None = None

    def __len__(self) -> int:
        return len(self.points)

    # -- poses ------------------------------------------------------------------------------

    def locate(self, path, s) -> tuple[np.ndarray, np.ndarray]:
        """The point index ``k`` starting the segment holding arc length ``s`` on ``path``
        (arrays; ``s`` clamped to the path) and the fraction ``t`` along it."""
        g = self.base[path] + np.minimum(np.maximum(s, 0.0), self.length[path])
        k = np.searchsorted(self.cum, g, side="right") - 1
        return k, (g - self.cum[k]) * self.inv_step[k]

    def pose(self, path, s, d=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World ``(x, y, heading)`` of arc lengths ``s`` on ``path`` (arrays), shifted
        ``d`` to the left; ``s`` is clamped to the path."""
        k, t = self.locate(path, s)
        return self.pose_at(k, t, d)

    def pose_at(self, k, t, d=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`pose` from :meth:`locate`'s ``(k, t)``."""
        x, y, h = (self._xyh[k] + t[:, None] * self._dxyh[k]).T
        if d is not None:
            x = x - d * np.sin(h)
            y = y + d * np.cos(h)
        return x, y, h

    def sample(self, path: int, spacing: float) -> tuple[np.ndarray, np.ndarray]:
        """Points ``(n, 2)`` every ``spacing`` metres along ``path`` and their arc lengths."""
        n = max(int(math.ceil(self.length[path] / spacing)), 1)
        s = np.linspace(0.0, self.length[path], n + 1)
        x, y, _ = self.pose(np.full(len(s), path), s)
        return np.column_stack([x, y]), s

    # -- projections ------------------------------------------------------------------------

    def _segments(self) -> dict[tuple[int, int], np.ndarray]:
        """A grid of :data:`_CELL` m cells listing the segments that pass near each."""
        if self._grid is None:
            seg = np.nonzero(self.inv_step > 0)[0]
            x0, x1 = self.x[seg], self.x[seg] + self.dx[seg]
            y0, y1 = self.y[seg], self.y[seg] + self.dy[seg]
            reach = _CELL  # a query radius up to one cell is served by the 3x3 neighbours
            c0 = np.floor((np.minimum(x0, x1) - reach) / _CELL).astype(int)
            c1 = np.floor((np.maximum(x0, x1) + reach) / _CELL).astype(int)
            r0 = np.floor((np.minimum(y0, y1) - reach) / _CELL).astype(int)
            r1 = np.floor((np.maximum(y0, y1) + reach) / _CELL).astype(int)
            cells: dict[tuple[int, int], list[int]] = {}
            for k, a, b, c, e in zip(seg.tolist(), c0.tolist(), c1.tolist(), r0, r1):
                for i in range(a, b + 1):
                    for j in range(int(c), int(e) + 1):
                        cells.setdefault((i, j), []).append(k)
            self._grid = {key: np.array(v, dtype=np.int64) for key, v in cells.items()}
        return self._grid

    def near_segments(self, x: float, y: float) -> np.ndarray:
        """Indices of the segments (by first point) passing within about one grid cell
        (5 m) of ``(x, y)``."""
        key = (int(math.floor(x / _CELL)), int(math.floor(y / _CELL)))
        return self._segments().get(key, np.zeros(0, dtype=np.int64))

    def project(self, xy, segments: np.ndarray | None = None):
        """For each of ``segments`` (all if None), the projection of point ``xy``:
        ``(path, s, lateral (left +), heading, segment)`` arrays, one entry per segment."""
        if segments is None:
            segments = np.nonzero(self.inv_step > 0)[0]
        px, py = float(xy[0]), float(xy[1])
        k = segments
        ax, ay, dx, dy, inv = self.x[k], self.y[k], self.dx[k], self.dy[k], self.inv_step[k]
        t = np.clip(((px - ax) * dx + (py - ay) * dy) * inv * inv, 0.0, 1.0)
        fx, fy = ax + t * dx, ay + t * dy
        side = (py - fy) * dx - (px - fx) * dy
        dist = np.hypot(px - fx, py - fy)
        lateral = np.where(side >= 0.0, dist, -dist)  # signed distance, left positive
        path = self.path_of_point[k]
        s = self.local_s[k] + t / np.maximum(inv, 1e-12)
        return path, s, lateral, np.arctan2(dy, dx), k

    def nearest(self, xy) -> tuple[int, float, float, float]:
        """``(path, s, lateral, heading)`` of the closest point of any path to ``xy``."""
        path, s, lateral, heading, _ = self.project(xy)
        i = int(np.argmin(np.abs(lateral)))
        return int(path[i]), float(s[i]), float(lateral[i]), float(heading[i])
