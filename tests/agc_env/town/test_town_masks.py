"""TiledMask: the town's surface masks, only where there is surface."""

from __future__ import annotations

import numpy as np
import pytest

from agc_env.town import load_town
from agc_env.town.masks import TILE_BITS, TiledMask, rasterize_polygons

T = 1 << TILE_BITS


def _polygons(rng, n, extent):
    out = []
    for _ in range(n):
        k = int(rng.integers(3, 9))
        ang = np.sort(rng.uniform(0, 2 * np.pi, k))
        rad = rng.uniform(2.0, 40.0, k)  # star-shaped, often concave, across tile edges
        out.append(
            rng.uniform(0, extent, 2) + np.column_stack([np.cos(ang), np.sin(ang)]) * rad[:, None]
        )
    return out


def test_tiled_mask_holds_the_cells_of_the_dense_rasteriser():
    rng = np.random.default_rng(3)
    polys = _polygons(rng, 12, 120.0)
    shape = (2 * T + 37, 3 * T + 5)  # partial tiles at the far edges
    dense = rasterize_polygons(polys, 0.0, 120.0, 0.25, shape)
    tiled = TiledMask.rasterize(polys, 0.0, 120.0, 0.25, shape)
    assert tiled.shape == shape and dense.sum() > 10_000
    assert np.array_equal(tiled.dense(), dense) and np.array_equal(np.asarray(tiled), dense)
    assert tiled.sum() == dense.sum() and tiled.any()
    rows = rng.integers(0, shape[0], 5000)
    cols = rng.integers(0, shape[1], 5000)
    assert np.array_equal(tiled[rows, cols], dense[rows, cols])
    assert bool(tiled[int(rows[0]), int(cols[0])]) == bool(dense[rows[0], cols[0]])
    assert np.array_equal(TiledMask.from_dense(dense).dense(), dense)


def test_empty_and_outside_polygons_cost_no_tiles():
    empty = TiledMask.rasterize([], 0.0, 10.0, 0.25, (300, 300))
    assert not empty.any() and empty.sum() == 0 and not empty.dense().any()
    far = np.array([[500.0, 500.0], [510.0, 500.0], [510.0, 510.0]])
    assert TiledMask.rasterize([far], 0.0, 10.0, 0.25, (300, 300)).nbytes < 2 * T * T


def test_a_long_road_costs_its_tiles_not_its_bounding_box():
    # a 4 km road, 10 m wide, on the diagonal of a 4 x 1 km box
    strip = np.array([[0.0, 0.0], [4000.0, 1000.0], [4000.0, 1010.0], [0.0, 10.0]])
    shape = (int(1010 / 0.25), int(4000 / 0.25))
    mask = TiledMask.rasterize([strip], 0.0, 1010.0, 0.25, shape)
    assert mask.sum() * 0.25**2 == pytest.approx(4000 * 10, rel=0.01)
    assert mask.nbytes < shape[0] * shape[1] / 8  # dense would be a byte a cell


def test_town_point_queries_read_the_tiles():
    town = load_town("town10hd")
    mask = town.surface_mask("driving")
    assert mask.dtype == bool and mask.shape == town.surface_tiles("driving").shape
    rows, cols = np.nonzero(mask)
    x0, _, _, y1 = town.bounds
    res = town.MASK_RESOLUTION
    pick = np.linspace(0, len(rows) - 1, 200).astype(int)
    xy = np.column_stack([x0 + (cols[pick] + 0.5) * res, y1 - (rows[pick] + 0.5) * res])
    assert town.on_surface(xy, "driving").all()
    assert town.surface_area("driving") == pytest.approx(mask.sum() * res**2)
