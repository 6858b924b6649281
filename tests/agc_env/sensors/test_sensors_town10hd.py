"""The sensors on the real map: Town10HD's raster, and both cameras over its roads."""

import math

import cv2
import numpy as np
import pytest

from agc_env.config import DownwardCameraConfig, ForwardCameraConfig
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


# Mean absolute difference (0-255, over pixels and channels) between an RL-size frame and
# the full-size frame of the same pose shrunk with cv2.INTER_AREA, over the poses of the
# test. Measured before the RL-size level of detail (d139b37): downward 64 px 12.6 mean /
# 18.3 worst pose, 84 px 11.0 / 14.9; forward 64 px 5.2 / 6.7, 84 px 4.6 / 5.7 (most of
# it is a small frame's sampling against an area average). The bounds are those plus 5 %.
RL_LOOK_BOUNDS = {  # (camera, size) -> (mean, worst pose)
    ("downward", 64): (13.3, 19.2),
    ("downward", 84): (11.6, 15.7),
    ("forward", 64): (5.5, 7.0),
    ("forward", 84): (4.9, 6.0),
}


@pytest.mark.parametrize("size", [64, 84])
def test_rl_size_frames_look_like_the_full_frame_shrunk(town, raster, size):
    """The cameras draw RL-size frames directly, with less detail where it is below a
    pixel; a frame must stay close to the full-size frame (ten times larger) shrunk."""
    big = 10 * size
    cams = {
        "downward": (
            DownwardCamera(DownwardCameraConfig(width=size, height=size)),
            DownwardCamera(DownwardCameraConfig(width=big, height=big)),
        ),
        "forward": (
            ForwardCamera(ForwardCameraConfig(width=size, height=size)),
            ForwardCamera(ForwardCameraConfig(width=big, height=big)),
        ),
    }
    poses = [lane_pose(town, k) for k in (0, 12, 30, 48)]
    diffs = {"downward": [], "forward": []}
    for x, y, yaw in poses:
        cases = [("downward", (x, y, z, yaw)) for z in (30.0, 60.0, 120.0)]
        for name, pose in [*cases, ("forward", (x, y, yaw))]:
            small, large = cams[name]
            a = small.render(raster, town, [], pose)
            b = cv2.resize(large.render(raster, town, [], pose), (size, size), cv2.INTER_AREA)
            diffs[name].append(float(np.abs(a.astype(float) - b).mean()))
    for name, d in diffs.items():
        mean, worst = RL_LOOK_BOUNDS[(name, size)]
        assert np.mean(d) <= mean and max(d) <= worst, (name, size, d)
