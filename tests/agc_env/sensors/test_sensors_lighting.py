"""Lighting: the sun moves the cast shadows and the shading, without rebuilding the
ground."""

import math

import numpy as np
import pytest

from agc_env.sensors import DownwardCamera, ForwardCamera, TownRaster
from agc_env.sensors.lighting import DEFAULT, Lighting


def test_default_is_the_fixed_look():
    assert Lighting() == DEFAULT
    off = DEFAULT.shadow_offset(10.0)
    # the sun stands south-south-east: shadows fall north-north-west, h / tan(56 deg) long
    assert off[1] > 0 and off[0] < 0
    assert np.linalg.norm(off) == pytest.approx(10.0 / math.tan(math.radians(56.0)))
    up, south, north = DEFAULT.lit((200, 100, 50), [[0, 0, 1], [0, -1, 0], [0, 1, 0]])
    assert tuple(up) == (200, 100, 50) and south.sum() > north.sum()


def test_from_sun_derives_the_shadow_darkness_and_a_set_sun_casts_none():
    low = Lighting.from_sun(90.0, 10.0, 0.5, 0.5)
    high = Lighting.from_sun(90.0, 80.0, 0.5, 0.5)
    assert 0 < low.shadow_darken < high.shadow_darken < 0.5
    night = Lighting.from_sun(0.0, -5.0, 0.6, 0.4)
    assert not night.casts_shadows and np.allclose(night.shadow_offset(30.0), 0)
    assert np.linalg.norm(low.shadow_offset(1.0)) > 5  # long evening shadows
    with pytest.raises(ValueError):
        Lighting(ambient=float("nan"))
    with pytest.raises(ValueError):
        Lighting(shadow_darken=1.5)


def test_another_sun_recasts_the_static_shadows(town, raster):
    west = raster.with_lighting(Lighting.from_sun(180.0, 30.0, 0.5, 0.5))  # sun in the west
    assert west is raster.with_lighting(Lighting.from_sun(180.0, 30.0, 0.5, 0.5))
    assert west.ground is raster.ground  # the ground is shared, not rebuilt
    b = town.buildings[0]
    (_, y0), (x1, y1) = b.footprint.min(0), b.footprint.max(0)
    cy = (y0 + y1) / 2

    def lum(r, x, y):
        c, row = np.floor(r.world_to_px([[x, y]])[0]).astype(int)
        _, img = r.region(0, row, row + 1, c, c + 1)
        return img[row, c, :3].astype(float).mean()

    # east of the building: sunlit at the default sun (SSE), in shadow at the western one
    assert lum(west, x1 + 2.0, cy) < 0.8 * lum(raster, x1 + 2.0, cy)
    # only the tiles asked for were composited
    assert 0 < west.built_bytes() <= 2 * 512 * 512 * 4


def test_cameras_shade_with_their_lighting(town, raster):
    pose = (0.0, 0.0, 60.0, 0.3)
    cam = DownwardCamera()
    a = cam.render(raster, town, [], pose)
    cam.lighting = Lighting.from_sun(120.0, 25.0, 0.45, 0.55)
    b = cam.render(raster, town, [], pose)
    assert (np.abs(a.astype(int) - b).max(axis=2) > 8).mean() > 0.02
    cam.lighting = DEFAULT
    assert np.array_equal(cam.render(raster, town, [], pose), a)
    fwd = ForwardCamera()
    car = (-60.0, -2.0, 0.0)
    c = fwd.render(raster, town, [], car)
    fwd.lighting = Lighting.from_sun(120.0, 25.0, 0.45, 0.55)
    assert not np.array_equal(fwd.render(raster, town, [], car), c)


def test_lit_rasters_are_cached_per_lighting(town):
    one = TownRaster.for_town(town, 0.1, Lighting.from_sun(10.0, 40.0, 0.5, 0.5))
    assert one is TownRaster.for_town(town, 0.1, Lighting.from_sun(10.0, 40.0, 0.5, 0.5))
    assert one.lighting.sun_azimuth_deg == 10.0
