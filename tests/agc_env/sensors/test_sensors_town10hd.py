"""The sensors on the real map: Town10HD's raster, and both cameras over its roads."""

import math

import cv2
import numpy as np
import pytest

from agc_env.sensors import DownwardCamera, ForwardCamera, TownRaster
from agc_env.sensors.raster import LABEL
from agc_env.town import load_town
from agc_env.town.model import Vehicle

MAGENTA = (255, 0, 255)


@pytest.fixture(scope="module")
def town():
    return load_town("town10hd")


@pytest.fixture(scope="module")
def raster(town):
    return TownRaster.for_town(town, 0.1)


def lane_pose(town, k=5):
    """A point in the middle of a driving lane and the lane's heading."""
    pts = town.centerlines[k].points
    i = len(pts) // 2
    d = pts[i + 1] - pts[i - 1]
    return float(pts[i, 0]), float(pts[i, 1]), math.atan2(d[1], d[0])


def test_raster_covers_the_map_with_its_surfaces(town, raster):
    x0, y0, x1, y1 = town.bounds
    h, w = raster.shape
    assert w * 0.1 >= x1 - x0 and h * 0.1 >= y1 - y0
    area = {k: float((raster.labels == LABEL[k]).sum()) * 0.01 for k in LABEL}
    # the labelled driving area matches the town's own driving mask within 5 %
    drivable = town.surface_area("driving")
    assert abs(area["driving"] + area["gutter"] * 0.5 - drivable) < 0.05 * drivable
    assert area["sidewalk"] > 5000 and area["grass"] > 1000
    # lanes read as asphalt: dark grey, nearly neutral
    px = raster.image[raster.labels == LABEL["driving"]][::97].astype(float)
    assert 35 < px.mean() < 90 and np.abs(px.mean(0) - px.mean()).max() < 6


def test_truck_on_a_town10hd_lane_is_where_the_camera_model_says(town, raster):
    cam = DownwardCamera()
    x, y, yaw = lane_pose(town)
    t = Vehicle(x, y, yaw, 5.4, 2.3, 3.2, MAGENTA, "magenta", "truck", "T")
    for z, dx in ((30.0, 4.0), (60.0, 9.0), (120.0, -15.0)):
        drone = (x + dx, y - 0.5 * dx, z, 0.6)
        img = cam.render(raster, town, [t], drone)
        d = np.abs(img.astype(int) - np.array(MAGENTA)).sum(-1)
        ys, xs = np.nonzero(d <= 12)
        assert len(xs) > 50
        (cu, cv), _, _ = cv2.minAreaRect(np.column_stack([xs, ys]).astype(np.float32))
        expected = cam.world_to_pixel(drone, [[x, y, 3.2]])[0]
        assert np.hypot(cu + 0.5 - expected[0], cv + 0.5 - expected[1]) < 3.0


def test_forward_view_along_a_lane(town, raster):
    cam = ForwardCamera()
    x, y, yaw = lane_pose(town)
    img = cam.render(raster, town, [], (x, y, yaw))
    assert img.shape == (540, 960, 3)
    sky = img[:20].reshape(-1, 3).astype(float).mean(0)
    road = img[-40:, 400:560].reshape(-1, 3).astype(float).mean(0)
    assert sky[2] > sky[0] + 30  # blue above
    assert road.max() < 110 and np.ptp(road) < 15  # grey asphalt just ahead
