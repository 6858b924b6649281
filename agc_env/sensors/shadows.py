"""Cast shadows: their ground geometry for a :class:`~agc_env.sensors.lighting.Lighting`
and the soft darkening of an image inside them.

A prism (a building, a vehicle's box) casts the union of its footprint swept along the
sun's ground offset; a bridge deck its outline shifted by its height; a tree crown casts a
disc. The static ones (buildings, decks, trees, parked vehicles) are rasterised into the
ground layer per lighting (:meth:`agc_env.sensors.raster.TownRaster.with_lighting`);
vehicles that move with the episode are darkened into each frame at output resolution.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np

from agc_env.sensors.lighting import DEFAULT, Lighting
from agc_env.sensors.painter import SHIFT, _fx
from agc_env.town.model import Town, Vehicle

VEHICLE_SHADOW_HEIGHT = 0.8  # of a moving vehicle's height: its box, not its roof line
PARKED_SHADOW_HEIGHT = 0.85  # of a parked vehicle's height, on the ground layer
TREE_SHADOW = 200  # mask value of a crown's shadow (255: solid): light through leaves


def prism_shadow(footprint: np.ndarray, height: float, lighting: Lighting = DEFAULT) -> list:
    """Polygons (world, z = 0) whose union is the ground shadow of a vertical prism: the
    footprint, its copy shifted along the shadow offset and one quad per edge."""
    fp = np.asarray(footprint, float)
    top = fp + lighting.shadow_offset(height)
    nxt = np.roll(np.arange(len(fp)), -1)
    return [fp, top, *np.stack([fp, fp[nxt], top[nxt], top], axis=1)]


def vehicle_shadow(v: Vehicle, lighting: Lighting = DEFAULT) -> list[np.ndarray]:
    """Ground polygons (world, z = 0) whose union is the cast shadow of a vehicle's box."""
    return prism_shadow(v.corners(), VEHICLE_SHADOW_HEIGHT * v.height, lighting)


@dataclass
class StaticShadows:
    """The cast shadows of a town's buildings, parked vehicles, bridge decks and trees
    (world coordinates): ``polygons`` filled solid, then ``discs`` ``(x, y, radius)`` (N, 3) of
    the tree crowns' shadows, in this order."""

    polygons: list[np.ndarray]
    discs: np.ndarray

    @classmethod
    def of(cls, town: Town, lighting: Lighting = DEFAULT) -> StaticShadows:
        if not lighting.casts_shadows:
            return cls([], np.zeros((0, 3)))
        polys: list[np.ndarray] = []
        for b in town.buildings:
            polys.extend(prism_shadow(b.footprint, b.height, lighting))
        for v in town.parked:
            polys.extend(prism_shadow(v.corners(), v.height * PARKED_SHADOW_HEIGHT, lighting))
        polys.extend(np.asarray(d.polygon, float) + lighting.shadow_offset(d.z) for d in town.decks)
        discs = [
            (*(np.array([t.x, t.y]) + lighting.shadow_offset(t.height - t.radius)), t.radius)
            for t in town.trees
        ]
        return cls(polys, np.array(discs, float).reshape(-1, 3))


def _convex_hull(pts: np.ndarray) -> np.ndarray:
    """Convex hull (CCW) of a few 2D points (Andrew's monotone chain)."""
    p = sorted(map(tuple, pts.tolist()))

    def half(seq):
        out: list = []
        for q in seq:
            while (
                len(out) >= 2
                and (
                    (out[-1][0] - out[-2][0]) * (q[1] - out[-2][1])
                    - (out[-1][1] - out[-2][1]) * (q[0] - out[-2][0])
                )
                <= 0
            ):
                out.pop()
            out.append(q)
        return out[:-1]

    return np.array(half(p) + half(p[::-1]), float)


@functools.lru_cache(maxsize=512)
def _shadow_hull(v: Vehicle, lighting: Lighting) -> np.ndarray:
    return _convex_hull(np.concatenate(vehicle_shadow(v, lighting)[:2]))


def shadow_outline(v: Vehicle, lighting: Lighting = DEFAULT) -> np.ndarray:
    """The cast shadow of a vehicle's box as one convex ground polygon (world, z = 0):
    the union of :func:`vehicle_shadow` (a box swept along the sun is convex)."""
    try:
        return _shadow_hull(v, lighting)
    except TypeError:  # an unhashable field
        return _convex_hull(np.concatenate(vehicle_shadow(v, lighting)[:2]))


_CORNERS = np.array([[1.0, -1.0], [1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0]])  # Vehicle.corners


def shadow_outlines(vehicles, lighting: Lighting = DEFAULT) -> tuple[np.ndarray, np.ndarray]:
    """:func:`shadow_outline` of many vehicles at once (the traffic moves dozens of them
    every frame, so the per-vehicle cache never hits): their vertices one after the
    other ``(M, 2)`` and the count of each ``(N,)``. A box swept along the sun's offset
    ``d`` is its corners where an edge facing away from ``d`` meets one facing ``d``
    twice (at the corner and at the corner plus ``d``), the others once (plus ``d`` on
    the side facing it); each hull starts at its lowest x (then y), counter-clockwise,
    as :func:`_convex_hull` orders it, so the frames are the same."""
    a = np.array([(v.x, v.y, v.yaw, v.length, v.width, v.height) for v in vehicles], float)
    a = a.reshape(-1, 6)
    n = len(a)
    c, s = np.cos(a[:, 2])[:, None], np.sin(a[:, 2])[:, None]
    lx, ly = _CORNERS[:, 0] * (a[:, 3:4] / 2), _CORNERS[:, 1] * (a[:, 4:5] / 2)
    fp = np.stack([lx * c - ly * s + a[:, 0:1], lx * s + ly * c + a[:, 1:2]], axis=-1)
    d = lighting.shadow_offset((VEHICLE_SHADOW_HEIGHT * a[:, 5])[:, None])  # (N, 2)
    top = fp + d[:, None, :]
    edge = np.roll(fp, -1, axis=1) - fp  # edge k: corner k -> k + 1
    facing = (edge[..., 1] * d[:, None, 0] - edge[..., 0] * d[:, None, 1]) > 0  # normal . d
    arrive = np.roll(facing, 1, axis=1)  # the edge into corner k
    # per corner up to two points: (corner or corner + d, then the other one)
    first = np.where(arrive[..., None], top, fp)
    second = np.where(arrive[..., None], fp, top)
    both = arrive != facing
    pts = np.stack([first, second], axis=2).reshape(n, 8, 2)
    keep = np.stack([np.ones_like(both), both], axis=2).reshape(n, 8)
    # start at the lexicographically smallest vertex (x, then y)
    key = np.where(keep, pts[..., 0], np.inf)
    lo = key.min(axis=1, keepdims=True)
    key2 = np.where(keep & (key == lo), pts[..., 1], np.inf)
    start = np.argmin(key2, axis=1)
    order = (start[:, None] + np.arange(8)) % 8
    pts = np.take_along_axis(pts, order[..., None], axis=1)
    keep = np.take_along_axis(keep, order, axis=1)
    return pts[keep], keep.sum(axis=1)


@functools.lru_cache(maxsize=8)
def _keep_lut(amount: float) -> np.ndarray:
    m = np.arange(256, dtype=np.uint8)
    return (255 - cv2.multiply(m, np.full_like(m, int(amount * 255)), scale=1 / 255.0)).ravel()


def darken_convex(img: np.ndarray, poly_uv: np.ndarray, amount: float) -> None:
    """Darken ``img`` inside one convex polygon (continuous pixel coords) by ``amount``
    (0..1), with soft edges; works on the polygon's bounding box only."""
    h, w = img.shape[:2]
    u0 = max(0, int(math.floor(poly_uv[:, 0].min())) - 2)
    v0 = max(0, int(math.floor(poly_uv[:, 1].min())) - 2)
    u1 = min(w, int(math.ceil(poly_uv[:, 0].max())) + 2)
    v1 = min(h, int(math.ceil(poly_uv[:, 1].max())) + 2)
    if u1 <= u0 or v1 <= v0:
        return
    mask = np.zeros((v1 - v0, u1 - u0), np.uint8)
    cv2.fillConvexPoly(mask, _fx(poly_uv - (u0, v0)), 255, cv2.LINE_AA, SHIFT)
    keep = cv2.LUT(mask, _keep_lut(amount))
    roi = img[v0:v1, u0:u1]
    cv2.multiply(roi, cv2.merge([keep, keep, keep]), roi, scale=1 / 255.0)
