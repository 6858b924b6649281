"""The static town raster: geometry, surface colours, markings, cache and pyramid."""

import dataclasses

import numpy as np
import pytest
from sensors_town import synthetic_town

from agc_env.sensors import TownRaster, palette
from agc_env.sensors.raster import LABEL, town_key


def pixel(raster, x, y):
    col, row = np.floor(raster.world_to_px([[x, y]])[0]).astype(int)
    return raster.image[row, col].astype(int), raster.labels[row, col]


def test_shape_origin_and_coordinates(town, raster):
    x0, y0, x1, y1 = town.bounds
    h, w = raster.shape
    assert raster.image.dtype == np.uint8 and raster.image.shape == (h, w, 3)
    assert w * 0.1 >= x1 - x0 and h * 0.1 >= y1 - y0 and w % 16 == 0 and h % 16 == 0
    assert raster.origin == (x0, y1)
    assert raster.world_to_px([[x0, y1]])[0] == pytest.approx([0, 0])
    assert raster.world_to_px([[x0 + 1.0, y1 - 2.0]])[0] == pytest.approx([10, 20])
    xy = np.random.default_rng(0).uniform(-100, 100, (50, 2))
    assert np.allclose(raster.px_to_world(raster.world_to_px(xy)), xy)


def test_surfaces_have_their_colours(raster):
    asphalt, lab = pixel(raster, -60.0, -2.5)  # east-west road, between markings
    assert lab == LABEL["driving"]
    assert np.abs(asphalt - palette.DRIVING).max() < 25
    walk, lab = pixel(raster, -60.0, 9.1)  # north sidewalk
    assert lab == LABEL["sidewalk"] and walk.mean() > asphalt.mean() + 50
    grass, lab = pixel(raster, -60.0, -60.0)  # the park
    assert lab == LABEL["grass"] and grass[1] > grass[0] + 20 and grass[1] > grass[2] + 20
    _, lab = pixel(raster, -60.0, -7.45)  # the road's rim next to the curb
    assert lab in (LABEL["gutter"], LABEL["curb"])


def test_driving_texture_is_subtle(town):
    bare = dataclasses.replace(town, buildings=[], trees=[], parked=[], name="bare")
    r = TownRaster.build(bare, 0.1)
    c0, r0 = r.world_to_px([[-70.0, -2.0]])[0].astype(int)
    patch = r.image[r0 - 3 : r0 + 3, c0 : c0 + 100].astype(float)  # 10 m of one lane
    assert 1.0 < patch.std() < 10.0


def test_markings_are_painted(raster):
    yellow, _ = pixel(raster, -95.0, 0.14)  # double yellow centre line, y = +-0.14
    assert yellow[0] > 150 and yellow[1] > 120 and yellow[2] < 110
    # a dashed white lane line at y = 3.5: paint and gaps along it
    xs = np.arange(-95.0, -15.0, 0.1)
    px = raster.world_to_px(np.column_stack([xs, np.full_like(xs, 3.5)])).astype(int)
    lum = raster.image[px[:, 1], px[:, 0]].astype(float).mean(axis=1)
    painted = lum > 150
    assert 0.25 < painted.mean() < 0.5  # 3 m dashes, 5 m gaps


def test_zebra_stripes_run_along_the_traffic(raster):
    """On the east crosswalk (across the east-west road) the stripes are parallel to
    the road: along y the luminance alternates, along x it does not."""
    ys = np.arange(-6.5, 6.5, 0.05)
    px = raster.world_to_px(np.column_stack([np.full_like(ys, 6.35), ys])).astype(int)
    across = raster.image[px[:, 1], px[:, 0]].astype(float).mean(axis=1)
    assert 0.3 < (across > 180).mean() < 0.6
    assert np.sum(np.abs(np.diff(across > 180))) >= 16  # ~11 stripes: many edges
    xs = np.arange(4.9, 7.8, 0.05)
    y_stripe = ys[np.argmax(across)]
    px = raster.world_to_px(np.column_stack([xs, np.full_like(xs, y_stripe)])).astype(int)
    along = raster.image[px[:, 1], px[:, 0]].astype(float).mean(axis=1)
    assert (along > 180).mean() > 0.85


def test_building_shadow_darkens_the_ground(raster, town):
    """Sun in the south-south-east: the ground just north-north-west of a building is
    darker than the same surface just south of it."""
    b = town.buildings[0]
    x0, y0 = b.footprint.min(0)
    x1, y1 = b.footprint.max(0)
    cx = (x0 + x1) / 2
    shade, la = pixel(raster, cx, y1 + 1.0)
    sun, lb = pixel(raster, cx, y0 - 1.0)
    assert la == lb
    assert shade.mean() < 0.8 * sun.mean()


def test_cached_per_town_and_resolution(town, raster):
    assert TownRaster.for_town(town, 0.1) is raster
    coarse = TownRaster.for_town(town, 0.25)
    assert coarse is not raster and coarse.res == 0.25
    # an equal town (same content, another object) shares the raster
    twin = synthetic_town()
    assert twin is not town and town_key(twin) == town_key(town)
    assert TownRaster.for_town(twin, 0.1) is raster
    other = dataclasses.replace(town, buildings=town.buildings[:-1])
    assert town_key(other) != town_key(town)


def test_build_is_deterministic(town, raster):
    again = TownRaster.build(town, 0.1)
    assert np.array_equal(again.image, raster.image)


def test_pyramid_levels_are_exact_halvings(raster):
    assert np.array_equal(raster.levels[0][1][..., :3], raster.image)
    for (r0, a), (r1, b) in zip(raster.levels, raster.levels[1:]):
        assert r1 == pytest.approx(2 * r0)
        assert b.shape[0] * 2 == a.shape[0] and b.shape[1] * 2 == a.shape[1]
        # a 2x2 box average, aligned at the origin
        mean = a[:4, :4].reshape(2, 2, 2, 2, a.shape[2]).astype(float).mean(axis=(1, 3))
        assert np.abs(b[:2, :2] - mean).max() <= 1
    assert raster.level(0.05)[0] == pytest.approx(0.1)
    assert raster.level(0.13)[0] == pytest.approx(0.1)
    assert raster.level(0.26)[0] == pytest.approx(0.2)
    assert raster.level(100.0)[0] == raster.levels[-1][0]


def test_tiles_equal_a_whole_town_build(town):
    """Tiles are built from a window around them: they equal one whole-town build, up
    to the anti-aliasing of lines that a window clips (a few pixels, a few levels)."""
    tiled = TownRaster.build(town, 0.1, tile=256)
    whole = TownRaster.build(town, 0.1, tile=10**6)
    assert np.array_equal(tiled.labels, whole.labels)
    d = np.abs(tiled.image.astype(int) - whole.image).max(axis=2)
    assert d.max() <= 32 and (d > 0).mean() < 1e-4
    for (_, a), (_, b) in zip(tiled.levels, whole.levels):
        assert np.abs(a.astype(int) - b).max() <= 32


def test_only_the_tiles_a_view_needs_are_built(town):
    r = TownRaster.build(town, 0.1, tile=256)
    assert r.built_bytes() == 0
    res, level = r.region(0, 1000, 1010, 1000, 1010)
    assert res == 0.1 and level.shape[:2] == r.shape
    tile = 256 * 256 * 4
    assert r.built_bytes() == tile and r.ground.built_bytes() == tile  # one lit, one ground
    # a coarse tile is made from the fine ones under it, which are not kept
    _, coarse = r.region(2, 0, 10, 0, 10)
    assert r.built_bytes() == 2 * tile and r.ground.built_bytes() == tile
    whole = TownRaster.build(town, 0.1, tile=256)
    assert np.array_equal(coarse[:256, :256], whole.levels[2][1][:256, :256])


def test_ground_tiles_are_cached_on_disk(town, tmp_path, monkeypatch):
    from agc_env.sensors import raster as raster_module

    monkeypatch.setenv("AGC_VLN_CACHE", str(tmp_path))
    first = raster_module._Ground(town, 0.1, tile=256)
    a = first.region(0, 300, 0, 300)[:300, :300].copy()
    files = sorted(p.name for p in first._dir.iterdir())
    assert files == ["0_0.rgba", "0_1.rgba", "1_0.rgba", "1_1.rgba"]
    (first._dir / "1_1.rgba").write_bytes(b"truncated")  # a damaged entry is rebuilt
    second = raster_module._Ground(town, 0.1, tile=256)
    assert second._dir == first._dir
    assert np.array_equal(second.region(0, 300, 0, 300)[:300, :300], a)
    assert second._geometry is not None  # it had to rebuild the damaged tile
    third = raster_module._Ground(town, 0.1, tile=256)
    third.region(0, 300, 0, 300)
    assert third._geometry is None  # every tile read from disk


@pytest.mark.parametrize("quarters", [0, 1, 2, 3])
def test_turned_layers_are_the_pyramid_rotated(raster, quarters):
    turned = raster.turned(quarters)
    for index in (0, 2):
        _, lit = raster.region(index, 0, 10**6, 0, 10**6)
        h, w = turned.shape(index)
        _, layer = turned.region(index, 0, h, 0, w)
        assert np.array_equal(layer, np.rot90(lit, quarters)[..., :3])


def test_page_aligned_levels_draw_the_frames_of_a_contiguous_layout(town, monkeypatch):
    """The levels' rows start on pages (a tile commits its own bytes only); the cameras
    see exactly what they saw in one contiguous array."""
    from agc_env import pages
    from agc_env.config import ForwardCameraConfig
    from agc_env.sensors import DownwardCamera, ForwardCamera
    from agc_env.sensors import raster as raster_module

    def frames(raster):
        down, fwd = DownwardCamera(), ForwardCamera(ForwardCameraConfig(width=320, height=180))
        views = [(0.0, 0.0, 40.0, 0.3), (20.0, -10.0, 120.0, 0.0), (5.0, 5.0, 60.0, 1.5708)]
        out = [down.render(raster, town, [], pose) for pose in views]
        return out + [fwd.render(raster, town, [], (0.0, 0.0, 0.7))]

    aligned = TownRaster.build(town, 0.1)
    assert aligned.region(0, 0, 1, 0, 1)[1].strides[0] % pages.PAGE == 0
    want = frames(aligned)
    monkeypatch.setattr(
        raster_module, "lazy_zeros", lambda shape, page_rows=False: pages.lazy_zeros(shape)
    )
    plain = TownRaster.build(town, 0.1)
    h, w = plain.shape
    assert plain.region(0, 0, 1, 0, 1)[1].strides[0] == 4 * w
    for a, b in zip(frames(plain), want, strict=True):
        assert np.array_equal(a, b)


def test_a_pyramid_past_its_budget_keeps_its_recent_tiles_and_the_same_frames(town, monkeypatch):
    """A long flight does not keep every tile it saw, over all the levels and turned
    copies of a lit pyramid together; the frames do not change."""
    from agc_env.config import DownwardCameraConfig
    from agc_env.sensors import DownwardCamera
    from agc_env.sensors import raster as raster_module

    # every other pose axis-aligned (yaw 0: the turned layers), the others turned a little
    path = [
        (x, 0.6 * x, 20.0 + 0.2 * k, 0.0 if k % 2 else 0.02 * x)
        for k, x in enumerate(np.linspace(-90.0, 90.0, 16))
    ]

    def fly(raster):
        cam = DownwardCamera(DownwardCameraConfig(width=320, height=240, fov_deg=90))
        return [cam.render(raster, town, [], pose) for pose in path]

    whole = TownRaster.build(town, 0.1, tile=256)
    want = fly(whole)
    tile = 256 * 256 * 4
    monkeypatch.setattr(raster_module, "LEVEL_BUDGET", 8 * tile)
    monkeypatch.setattr(raster_module, "PYRAMID_BUDGET", 8 * tile)
    bounded = TownRaster.build(town, 0.1, tile=256)
    for a, b in zip(fly(bounded), want, strict=True):
        assert np.array_equal(a, b)
    assert whole._turned and bounded._turned  # the aligned poses read turned layers
    assert whole.built_bytes() > 2 * 8 * tile  # the flight saw more than the budget
    # at most the budget, and the tiles of the view at hand (pyramid and turned) over it
    assert bounded.built_bytes() <= 2 * 8 * tile < whole.built_bytes()
    assert bounded.ground.built_bytes() <= 12 * tile < whole.ground.built_bytes()


def test_a_lit_raster_with_turned_layers_is_freed_without_the_cycle_collector(town):
    """Every episode of the varied look is a new light: its pyramid (and the turned copies
    an axis-aligned view reads) must go as soon as nothing holds it, not wait for gc."""
    import gc
    import weakref

    from agc_env.sensors.lighting import Lighting

    plain = TownRaster.build(town, 0.1)
    raster = plain.with_lighting(Lighting(sun_elevation_deg=30.0))
    for q in range(4):
        h, w = raster.turned(q).shape(0)
        raster.turned(q).region(0, 0, h, 0, w)
    # the raster, a pyramid level and a turned level: their tiles go with them
    refs = [weakref.ref(x) for x in (raster, raster._levels[0], raster.turned(1)._levels[0])]
    gc.disable()
    try:
        del raster
        plain.with_lighting(Lighting(sun_elevation_deg=40.0))  # the last light used now
        assert [r() for r in refs] == [None, None, None]
    finally:
        gc.enable()
