"""The exact cell-centre polygon rasteriser behind Town's surface masks."""

from __future__ import annotations

import cv2
import numpy as np

from agc_env.town.model import rasterize_polygons


def _brute(polys, x0, y1, res, shape):
    h, w = shape
    rows, cols = np.mgrid[0:h, 0:w]
    xs, ys = x0 + (cols + 0.5) * res, y1 - (rows + 0.5) * res
    out = np.zeros(shape, bool)
    for p in polys:
        c = p.astype(np.float32).reshape(-1, 1, 2)
        centres = zip(xs.ravel(), ys.ravel(), strict=True)
        inside = [cv2.pointPolygonTest(c, (float(x), float(y)), True) for x, y in centres]
        out |= (np.array(inside) > 0).reshape(shape)
    return out


def test_matches_a_point_in_polygon_test_for_overlapping_and_concave_polygons():
    rng = np.random.default_rng(1)
    polys = []
    for _ in range(6):
        n = int(rng.integers(3, 9))
        ang = np.sort(rng.uniform(0, 2 * np.pi, n))
        rad = rng.uniform(1.0, 4.0, n)  # star-shaped, often concave
        c = rng.uniform(2, 10, 2)
        polys.append(c + np.column_stack([rad * np.cos(ang), rad * np.sin(ang)]))
    shape = (45, 50)
    got = rasterize_polygons(polys, 0.0, 11.0, 0.25, shape)
    want = _brute(polys, 0.0, 11.0, 0.25, shape)
    # cells whose centre lies exactly on an edge may go either way
    assert (got != want).sum() <= 2
    assert got.sum() > 100


def test_area_is_unbiased_and_clipping_is_safe():
    rng = np.random.default_rng(2)
    errors = []
    for _ in range(100):
        c, a = rng.uniform(4, 6, 2), rng.uniform(0, np.pi)
        e, n = np.array([np.cos(a), np.sin(a)]), np.array([-np.sin(a), np.cos(a)])
        rect = np.array([c + 3 * e + n, c - 3 * e + n, c - 3 * e - n, c + 3 * e - n])
        m = rasterize_polygons([rect], 0.0, 10.0, 0.25, (40, 40))
        errors.append(m.sum() * 0.25**2 / 12.0 - 1.0)
    assert abs(np.mean(errors)) < 0.005  # cv2.fillPoly is ~+16% here
    square = np.array([[0.3, 0.3], [10.3, 0.3], [10.3, 10.3], [0.3, 10.3]])
    m = rasterize_polygons([square], 0.0, 10.0, 0.5, (20, 20))
    assert m[:-1, -1].all() and not m[:, 0].any() and not m[-1].any()
    assert not rasterize_polygons([], 0, 0, 1.0, (3, 3)).any()
    assert not rasterize_polygons([square + 100], 0.0, 10.0, 0.5, (20, 20)).any()
