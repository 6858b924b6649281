"""Geometry checks shared by the traffic tests."""

import math

import numpy as np

from agc_env.town.model import rasterize_polygons
from agc_env.traffic.lanes import inside_polygon
from agc_env.traffic.walkways import bridged_crosswalks


def box_corners(x, y, yaw, length, width) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    local = np.array([[length / 2, -width / 2], [length / 2, width / 2],
                      [-length / 2, width / 2], [-length / 2, -width / 2]])  # fmt: skip
    return local @ np.array([[c, s], [-s, c]]) + (x, y)


def boxes_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Separating-axis test of two convex quads."""
    for poly in (a, b):
        for k in range(len(poly)):
            e = poly[(k + 1) % len(poly)] - poly[k]
            n = np.array([-e[1], e[0]])
            pa, pb = a @ n, b @ n
            if pa.max() < pb.min() - 1e-9 or pb.max() < pa.min() - 1e-9:
                return False
    return True


def any_overlap(quads: list[np.ndarray]) -> tuple[int, int] | None:
    """The first overlapping pair of quads, or None."""
    centres = np.array([q.mean(axis=0) for q in quads]).reshape(-1, 2)
    for i in range(len(quads)):
        near = np.nonzero(np.hypot(*(centres[i + 1 :] - centres[i]).T) < 8.0)[0] + i + 1
        for j in near.tolist():
            if boxes_overlap(quads[i], quads[j]):
                return i, j
    return None


def on_walkway(town, points: np.ndarray) -> np.ndarray:
    """Points on a sidewalk, a crosswalk, or a crosswalk's bridge to the sidewalk."""
    on = town.on_surface(points, "sidewalk")
    for poly in [*town.crosswalks, *bridged_crosswalks(town)]:
        on |= inside_polygon(points, np.asarray(poly, float))
    return on


class Footprints:
    """Point-in-obstacle lookups on a 0.25 m grid of a town's building footprints (and
    any extra polygons)."""

    def __init__(self, town, extra=()):
        self.x0, _, x1, self.y1 = town.bounds
        self.res = 0.25
        w = int(math.ceil((x1 - self.x0) / self.res)) + 1
        h = int(math.ceil((self.y1 - town.bounds[1]) / self.res)) + 1
        polys = [np.asarray(b.footprint, float) for b in town.buildings] + list(extra)
        self.mask = rasterize_polygons(polys, self.x0, self.y1, self.res, (h, w))

    def inside(self, points: np.ndarray) -> np.ndarray:
        col = np.floor((points[:, 0] - self.x0) / self.res).astype(int)
        row = np.floor((self.y1 - points[:, 1]) / self.res).astype(int)
        ok = (row >= 0) & (row < self.mask.shape[0]) & (col >= 0) & (col < self.mask.shape[1])
        out = np.zeros(len(points), bool)
        out[ok] = self.mask[row[ok], col[ok]]
        return out
