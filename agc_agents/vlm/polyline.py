"""Polylines: reducing a dense route to the few waypoints a reply carries."""

from __future__ import annotations

import numpy as np


def _douglas_peucker(pts: np.ndarray, eps: float) -> list[int]:
    """Indices of the points Douglas-Peucker keeps at tolerance ``eps`` (ends included)."""
    keep = [0, len(pts) - 1]
    stack = [(0, len(pts) - 1)]
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            continue
        seg = pts[b] - pts[a]
        rel = pts[a + 1 : b] - pts[a]
        norm = float(np.hypot(*seg))
        if norm < 1e-9:
            dist = np.hypot(rel[:, 0], rel[:, 1])
        else:
            dist = np.abs(seg[0] * rel[:, 1] - seg[1] * rel[:, 0]) / norm
        k = int(np.argmax(dist))
        if dist[k] > eps:
            m = a + 1 + k
            keep.append(m)
            stack += [(a, m), (m, b)]
    return sorted(keep)


def simplify(points: np.ndarray, n: int) -> np.ndarray:
    """Exactly ``n`` points of a dense polyline: its corners (Douglas-Peucker with the
    smallest tolerance that leaves <= n) plus arc-length midpoints of the longest spans."""
    pts = np.asarray(points, float)
    if len(pts) < 2:
        pts = np.vstack([pts, pts])[:2] if len(pts) else np.zeros((2, 2))
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    lo, hi = 0.5, max(1.0, float(arc[-1]))
    keep = _douglas_peucker(pts, lo)
    if len(keep) > n:
        keep = _douglas_peucker(pts, hi)
        for _ in range(25):
            mid = 0.5 * (lo + hi)
            k = _douglas_peucker(pts, mid)
            if len(k) > n:
                lo = mid
            else:
                hi, keep = mid, k
    while len(keep) < n:
        spans = [arc[b] - arc[a] for a, b in zip(keep[:-1], keep[1:])]
        k = int(np.argmax(spans))
        a, b = keep[k], keep[k + 1]
        if b - a < 2:
            break
        target = 0.5 * (arc[a] + arc[b])
        keep.insert(k + 1, a + 1 + int(np.argmin(np.abs(arc[a + 1 : b] - target))))
    if len(keep) < n:  # too few dense points: interpolate along arc length
        t = np.linspace(0.0, arc[-1], n)
        return np.column_stack([np.interp(t, arc, pts[:, 0]), np.interp(t, arc, pts[:, 1])])
    return pts[keep]
