"""Cast shadows of vehicles drawn into a frame: their ground polygons and the soft
darkening of an image inside them."""

from __future__ import annotations

import functools
import math

import cv2
import numpy as np

from agc_env.sensors import palette
from agc_env.sensors.painter import SHIFT, _fx
from agc_env.town.model import Vehicle


def vehicle_shadow(v: Vehicle) -> list[np.ndarray]:
    """Ground polygons (world, z = 0) whose union is the cast shadow of a vehicle's box."""
    fp = v.corners()
    top = fp + palette.shadow_offset(0.8 * v.height)
    nxt = [1, 2, 3, 0]
    return [fp, top, *np.stack([fp, fp[nxt], top[nxt], top], axis=1)]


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


@functools.lru_cache(maxsize=256)
def _shadow_hull(v: Vehicle) -> np.ndarray:
    return _convex_hull(np.concatenate(vehicle_shadow(v)[:2]))


def shadow_outline(v: Vehicle) -> np.ndarray:
    """The cast shadow of a vehicle's box as one convex ground polygon (world, z = 0):
    the union of :func:`vehicle_shadow` (a box swept along the sun is convex)."""
    try:
        return _shadow_hull(v)
    except TypeError:  # an unhashable field
        return _convex_hull(np.concatenate(vehicle_shadow(v)[:2]))


@functools.lru_cache(maxsize=8)
def _keep_lut(amount: float) -> np.ndarray:
    m = np.arange(256, dtype=np.uint8)
    return (255 - cv2.multiply(m, np.full_like(m, int(amount * 255)), scale=1 / 255.0)).ravel()


def darken_convex(img: np.ndarray, poly_uv: np.ndarray, amount: float) -> None:
    """Darken ``img`` inside one convex polygon (continuous pixel coords) by ``amount``
    (0..1), with soft edges: :func:`darken_polygons` for a single convex polygon."""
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


def darken_polygons(img: np.ndarray, polys_uv: list[np.ndarray], amount: float) -> None:
    """Darken ``img`` inside the union of polygons given in continuous pixel coords,
    by ``amount`` (0..1), with soft edges; works on the polygons' bounding box only."""
    polys_uv = [p for p in polys_uv if len(p) >= 3]
    if not polys_uv:
        return
    h, w = img.shape[:2]
    allp = np.concatenate(polys_uv)
    u0 = max(0, int(math.floor(allp[:, 0].min())) - 2)
    v0 = max(0, int(math.floor(allp[:, 1].min())) - 2)
    u1 = min(w, int(math.ceil(allp[:, 0].max())) + 2)
    v1 = min(h, int(math.ceil(allp[:, 1].max())) + 2)
    if u1 <= u0 or v1 <= v0:
        return
    mask = np.zeros((v1 - v0, u1 - u0), np.uint8)
    off = np.array([u0, v0], float)
    for p in polys_uv:
        cv2.fillPoly(mask, [_fx(p - off)], 255, cv2.LINE_AA, SHIFT)
    keep = cv2.LUT(mask, _keep_lut(amount))
    roi = img[v0:v1, u0:u1]
    cv2.multiply(roi, cv2.merge([keep, keep, keep]), roi, scale=1 / 255.0)
