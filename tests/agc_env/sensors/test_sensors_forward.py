"""Forward camera: projection conventions, what lies ahead shows up where it should,
occlusion by buildings, the ego vehicle is not drawn, determinism."""

import dataclasses
import math

import numpy as np
import pytest

from agc_env.config import ForwardCameraConfig
from agc_env.sensors import ForwardCamera, TownRaster
from agc_env.sensors.forward import GROUND_RANGE
from agc_env.town.model import Vehicle

MAGENTA = (255, 0, 255)


@pytest.fixture(scope="module")
def cam():
    return ForwardCamera()


def magenta_mask(img):
    """Pixels of the magenta vehicle, lit or shaded, a little hazed (R ~ B >> G)."""
    r, g, b = (img[..., k].astype(int) for k in range(3))
    return (r > 60) & (np.abs(r - b) < 20) & (g < 0.45 * r)


def test_world_to_pixel_conventions(cam):
    car = (10.0, -5.0, math.radians(30))
    c, s = math.cos(car[2]), math.sin(car[2])
    cam_xy = np.array([10 + 1.8 * c, -5 + 1.8 * s])
    pts = [
        [*(cam_xy + 20 * np.array([c, s])), 1.3],  # straight ahead at camera height
        [*(cam_xy + 20 * np.array([c, s]) + 5 * np.array([s, -c])), 1.3],  # ahead-right
        [*(cam_xy + 20 * np.array([c, s])), 0.0],  # ahead on the ground
        [*(cam_xy - 5 * np.array([c, s])), 0.0],  # behind
    ]
    uv, front = cam.world_to_pixel(car, pts)
    assert front.tolist() == [True, True, True, False]
    assert uv[0] == pytest.approx([480, 270])  # horizon row = H/2, centre column
    assert uv[1, 0] > 480 and uv[1, 1] == pytest.approx(270)
    assert uv[2, 0] == pytest.approx(480) and uv[2, 1] == pytest.approx(270 + cam.f * 1.3 / 20)
    assert not np.isfinite(uv[3]).any()
    assert cam.f == pytest.approx(480 / math.tan(math.radians(55)))


def test_ground_distance_inverts_projection(cam):
    for d in (3.0, 10.0, 50.0):
        v = cam.world_to_pixel((0.0, 0.0, 0.0), [[1.8 + d, 0.0, 0.0]])[0][0, 1]
        assert cam.ground_distance(v) == pytest.approx(d)
    assert np.isinf(cam.ground_distance(200.0))


def test_vehicle_straight_ahead_is_centred_below_the_horizon(town, raster, cam):
    car = (-60.0, -1.75, 0.0)  # east-bound lane, looking east along the road
    target = Vehicle(-40.0, -1.75, 0.0, 5.4, 2.3, 3.2, MAGENTA, "magenta", "truck", "T")
    img = cam.render(raster, town, [target], car)
    m = magenta_mask(img)
    ys, xs = np.nonzero(m)
    assert len(xs) > 500
    assert abs(xs.mean() + 0.5 - 480) < 4  # centred
    assert ys.max() > 270  # its lower part is below the horizon
    base = cam.world_to_pixel(car, [[-40.0 - 2.7, -1.75, 0.75]])[0][0]  # rear face bottom
    assert abs(ys.max() + 1 - base[1]) < 4
    # the same truck to the right of the road appears right of centre
    right = Vehicle(-40.0, -6.0, 0.0, 5.4, 2.3, 3.2, MAGENTA, "magenta", "truck", "T")
    xs_r = np.nonzero(magenta_mask(cam.render(raster, town, [right], car)))[1]
    assert xs_r.mean() > 480 + 40


def test_building_occludes_what_is_behind_it(town, raster, cam):
    """A truck behind a building block is hidden; without the building it shows."""
    car = (-1.75, -40.0, 2.47)  # looking north-west into the SW block
    i = min(
        range(len(town.buildings)),
        key=lambda k: np.linalg.norm(town.buildings[k].footprint.mean(0) - [-22, -24]),
    )
    c = town.buildings[i].footprint.mean(axis=0)
    hidden = Vehicle(*(c + [-12.0, 0.0]), 0.0, 5.4, 2.3, 2.5, MAGENTA, "m", "truck", "H")
    uv, front = cam.world_to_pixel(car, [[hidden.x, hidden.y, 1.0]])
    assert front[0] and 0 <= uv[0, 0] < 960
    img = cam.render(raster, town, [hidden], car)
    assert magenta_mask(img).sum() == 0
    open_town = dataclasses.replace(
        town, buildings=[b for k, b in enumerate(town.buildings) if k != i], name="no-block"
    )
    img2 = cam.render(TownRaster.for_town(open_town), open_town, [hidden], car)
    assert magenta_mask(img2).sum() > 100
    # and the ground behind the building: wall pixels in one image, ground in the other
    u, v = np.floor(cam.world_to_pixel(car, [[*(c + [-9.0, 0.0]), 0.0]])[0][0]).astype(int)
    assert np.abs(img[v, u].astype(int) - img2[v, u].astype(int)).sum() > 20


def test_sky_above_ground_below(town, raster, cam):
    img = cam.render(raster, town, [], (-60.0, -1.75, 0.0))
    top = img[5].astype(float).mean(axis=0)
    assert top[2] > top[0] + 40  # blue sky
    bottom = img[-5, 430:530].astype(float).mean(axis=0)  # asphalt just ahead
    assert bottom.max() < 110 and np.ptp(bottom) < 20
    # rows just below the horizon fade into haze (nothing drawn beyond GROUND_RANGE)
    far_row = int(270 + cam.f * 1.3 / GROUND_RANGE) - 2
    assert 270 < far_row < 280


def test_ego_vehicle_is_not_drawn(town, raster, cam):
    car = (-60.0, -1.75, 0.0)
    ego = Vehicle(*car, 3.9, 1.8, 1.5, MAGENTA, "magenta", "car", "ugv")
    img = cam.render(raster, town, [ego], car)
    assert not magenta_mask(img).any()
    assert np.array_equal(img, cam.render(raster, town, [], car))


def test_near_vehicle_is_clipped_not_dropped(town, raster, cam):
    car = (-60.0, -1.75, 0.0)
    side = Vehicle(-57.0, -5.25, 0.0, 8.0, 2.3, 3.2, MAGENTA, "magenta", "truck", "S")
    img = cam.render(raster, town, [side], car)
    m = magenta_mask(img)
    assert m[:, 900:].sum() > 1000  # it reaches the right edge of the image


def test_shapes_determinism_and_noise(town, raster):
    cam = ForwardCamera(ForwardCameraConfig(width=480, height=270))
    car = (-60.0, -1.75, 0.2)
    a = cam.render(raster, town, [], car)
    assert a.shape == (270, 480, 3) and a.dtype == np.uint8
    assert np.array_equal(a, cam.render(raster, town, [], car))
    noisy = ForwardCamera(ForwardCameraConfig(width=480, height=270, noise_std=5.0))
    n1 = noisy.render(raster, town, [], car, rng=np.random.default_rng(1))
    n2 = noisy.render(raster, town, [], car, rng=np.random.default_rng(1))
    assert np.array_equal(n1, n2) and not np.array_equal(n1, a)
