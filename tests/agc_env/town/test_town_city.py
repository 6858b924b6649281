"""Scene dressing: buildings, trees, parks, parked cars and landmarks on Town10HD."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

import agc_env.town
from agc_env.town import load_town
from agc_env.town.city import CityConfig, describe_junctions, dress_town
from agc_env.town.model import rasterize_polygons

SUITE = Path(agc_env.town.__file__).resolve().parents[1] / "data" / "suites" / "town10hd.json"


@pytest.fixture(scope="module")
def town():
    return load_town("town10hd")


def _samples(poly: np.ndarray, step: float = 0.5) -> np.ndarray:
    """Points filling a polygon (a grid clipped to it) plus its outline."""
    lo, hi = poly.min(axis=0), poly.max(axis=0)
    xs, ys = np.meshgrid(np.arange(lo[0], hi[0], step), np.arange(lo[1], hi[1], step))
    grid = np.column_stack([xs.ravel(), ys.ravel()])
    c = poly.astype(np.float32)
    inside = [cv2.pointPolygonTest(c, (float(x), float(y)), False) >= 0 for x, y in grid]
    edges = [
        a + t * (b - a) for a, b in zip(poly, np.roll(poly, -1, 0), strict=True) for t in (0, 0.5)
    ]
    return np.vstack([grid[np.array(inside, bool)], np.array(edges)])


def _area(p):
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def test_town10hd_is_dressed(town):
    assert len(town.buildings) >= 60
    assert len(town.trees) >= 100
    assert 10 <= len(town.parked) <= 40  # about one per 60 m of kerb
    assert town.areas["grass"] and town.areas["plaza"]
    heights = np.array([b.height for b in town.buildings])
    assert heights.min() >= 8.0 and heights.max() <= 40.0
    assert (heights == heights.max()).sum() == 1  # one tallest tower
    roofs = {b.roof_color for b in town.buildings}
    assert len(roofs) > 20


def test_building_footprints_are_convex_ccw_and_off_the_roads(town):
    for b in town.buildings:
        fp = b.footprint
        assert fp.shape[1] == 2 and len(fp) >= 3
        assert _area(fp) > 30.0
        hull = cv2.convexHull(fp.astype(np.float32)).reshape(-1, 2)
        assert abs(_area(hull.astype(float))) == pytest.approx(_area(fp), rel=1e-3)
        pts = _samples(fp)
        for kind in ("driving", "sidewalk", "shoulder", "median"):
            assert not town.on_surface(pts, kind).any(), kind


def test_buildings_do_not_overlap_each_other(town):
    x0, y0, x1, y1 = town.bounds
    res = 0.25
    h, w = int((y1 - y0) / res) + 1, int((x1 - x0) / res) + 1
    count = np.zeros((h, w), np.int32)
    for b in town.buildings:
        lo, hi = b.footprint.min(axis=0), b.footprint.max(axis=0)
        c0, r0 = int((lo[0] - x0) / res), int((y1 - hi[1]) / res)
        c1, r1 = int((hi[0] - x0) / res) + 2, int((y1 - lo[1]) / res) + 2
        origin = (x0 + c0 * res, y1 - r0 * res)
        count[r0:r1, c0:c1] += rasterize_polygons([b.footprint], *origin, res, (r1 - r0, c1 - c0))
    assert count.max() <= 1


def test_published_points_are_clear_of_buildings_trees_and_cars(town):
    pairs = json.loads(SUITE.read_text())["pairs"]
    pts = np.array([p[k][:2] for p in pairs for k in ("ugv_start", "goal")])
    for b in town.buildings:
        c = b.footprint.astype(np.float32)
        assert all(cv2.pointPolygonTest(c, (float(x), float(y)), True) < -1.0 for x, y in pts)
    trunks = np.array([[t.x, t.y] for t in town.trees])
    d = np.hypot(trunks[:, None, 0] - pts[None, :, 0], trunks[:, None, 1] - pts[None, :, 1])
    assert d.min() > 1.0
    for car in town.parked:
        assert np.hypot(*(pts - [car.x, car.y]).T).min() > 2.0


def test_trees_and_parked_cars_are_off_driving_lanes(town):
    trunks = np.array([[t.x, t.y] for t in town.trees])
    assert not town.on_surface(trunks, "driving").any()
    for t in town.trees:
        assert 1.2 <= t.radius <= 3.5 and 5.0 <= t.height <= 10.0
    for car in town.parked:
        assert car.kind == "car" and car.color_name
        assert not town.on_surface(_samples(car.corners(), 0.3), "driving").any()
        assert town.on_surface([[car.x, car.y]], "shoulder").all()


def test_landmarks(town):
    kinds = [lm.kind for lm in town.landmarks]
    assert kinds.count("junction") == 9
    assert "park" in kinds and "tower" in kinds and "boulevard" in kinds
    # names say what a landmark is; instructions tell equal names apart by what is near
    assert {lm.description for lm in town.landmarks if lm.kind == "junction"} == {
        "the T-junction",
        "the four-way junction",
    }
    tower = next(lm for lm in town.landmarks if lm.kind == "tower")
    tallest = max(town.buildings, key=lambda b: b.height)
    assert np.allclose([tower.x, tower.y], tallest.centroid)
    park = next(lm for lm in town.landmarks if lm.kind == "park")
    grass = [g.astype(np.float32) for g in town.areas["grass"]]
    assert any(cv2.pointPolygonTest(g, (park.x, park.y), False) >= 0 for g in grass)


def test_dressing_is_deterministic_and_follows_the_seed(town):
    base = type(town)(
        name=town.name,
        lanes=town.lanes,
        centerlines=town.centerlines,
        graph=town.graph,
        junctions=town.junctions,
        crosswalks=town.crosswalks,
        markings=town.markings,
        bounds=town.bounds,
    )
    a, b, c = dress_town(base, 0), dress_town(base, 0), dress_town(base, 1)
    fa = [bl.footprint for bl in a.buildings]
    assert len(fa) == len(b.buildings)
    assert all(np.array_equal(p, q.footprint) for p, q in zip(fa, b.buildings, strict=True))
    assert [t.x for t in a.trees] == [t.x for t in b.trees]
    assert [bl.height for bl in a.buildings] == [bl.height for bl in town.buildings]
    assert [bl.height for bl in c.buildings] != [bl.height for bl in a.buildings]


def test_config_switches_dressing_parts(town):
    base = type(town)(
        name=town.name,
        lanes=town.lanes,
        centerlines=town.centerlines,
        graph=town.graph,
        junctions=town.junctions,
        bounds=town.bounds,
    )
    cfg = CityConfig(n_parks=0, n_parked=0, height=(10.0, 12.0))
    out = dress_town(base, 3, cfg)
    assert not out.parked
    assert all(lm.kind != "park" for lm in out.landmarks)
    assert all(10.0 <= b.height <= 12.0 for b in out.buildings)


def test_junctions_are_named_by_their_arms():
    square = np.array([[-5, -5], [5, -5], [5, 5], [-5, 5]], float)
    polys = [square + [x, y] for x, y in [(0, 100), (100, 0), (-100, 0), (0, -100), (3, 0)]]
    lms = describe_junctions(polys, [3, 3, 5, 4, 2])
    assert [lm.description for lm in lms] == [
        "the T-junction",
        "the T-junction",
        "the five-way junction",
        "the four-way junction",
    ]
    assert (lms[0].x, lms[0].y) == pytest.approx((0, 100))
    assert describe_junctions(polys[:1], [2]) == []
