"""Cast shadows of vehicles."""

import cv2
import numpy as np
import pytest

from agc_env.sensors import shadows
from agc_env.town.model import Vehicle


def vehicle(kind="car", x=3.0, y=-2.0, yaw=0.7, color=(200, 30, 30)):
    size = {"car": (4.2, 1.8, 1.5), "van": (4.8, 2.0, 2.0), "truck": (5.4, 2.3, 3.2)}[kind]
    return Vehicle(x, y, yaw, *size, color, "red", kind, kind)


def rasterise(polys, shape=(200, 200), scale=8.0, offset=(100.0, 100.0)):
    mask = np.zeros(shape, np.uint8)
    for p in polys:
        pts = np.rint((np.asarray(p) * scale + offset) * 16).astype(np.int32)
        cv2.fillPoly(mask, [pts], 1, cv2.LINE_8, 4)
    return mask.astype(bool)


@pytest.mark.parametrize("yaw", [0.0, 0.4, 1.3, 2.2, -0.9])
def test_shadow_outline_is_the_union_of_the_shadow_polygons(yaw):
    v = vehicle("truck", 0.0, 0.0, yaw)
    union = rasterise(shadows.vehicle_shadow(v))
    hull = shadows.shadow_outline(v)
    assert 4 <= len(hull) <= 8
    one = rasterise([hull])
    assert union.sum() > 500
    # only pixels on the outline may differ (rasterisation of shared edges)
    assert (union ^ one).sum() < 0.02 * union.sum()


def test_the_traffics_outlines_at_once_are_each_vehicles_outline():
    """The vectorised hulls have the same vertices in the same order (cv2's anti-aliased
    fill depends on it), so the traffic's frames do not change."""
    import dataclasses

    from agc_env.sensors.lighting import DEFAULT

    rng = np.random.default_rng(3)
    low_sun = dataclasses.replace(DEFAULT, sun_azimuth_deg=205.0, sun_elevation_deg=18.0)
    kinds = ["car", "van", "truck"]
    vs = [vehicle(kinds[k % 3], *rng.uniform(-90, 90, 2), rng.uniform(-4, 4)) for k in range(300)]
    for light in (DEFAULT, low_sun):
        pts, counts = shadows.shadow_outlines(vs, light)
        assert counts.sum() == len(pts)
        k = 0
        for v, n in zip(vs, counts.tolist()):
            one = shadows.shadow_outline(v, light)
            assert one.shape == (n, 2)
            np.testing.assert_allclose(pts[k : k + n], one, rtol=0, atol=1e-9)
            k += n
    assert shadows.shadow_outlines([], DEFAULT)[0].shape == (0, 2)
