import math

import numpy as np
import pytest

from agc_agents.geometry import (
    FrameAdapter,
    ground_to_pixel,
    heading_error,
    in_image,
    pixel_to_ground,
    proportional_velocity,
)
from agc_env import frames

SIZE = (1280, 960)
FOV = 108.0


@pytest.mark.parametrize("model", ["original", "pinhole"])
@pytest.mark.parametrize("altitude", [10.0, 30.0, 60.0, 120.0])
@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.5, math.pi])
def test_round_trip(model, altitude, yaw):
    rng = np.random.default_rng(0)
    pose = (12.0, -40.0, altitude, yaw)
    px = rng.uniform([0, 0], SIZE, size=(50, 2))
    ground = pixel_to_ground(px, pose, SIZE, FOV, model)
    np.testing.assert_allclose(ground_to_pixel(ground, pose, SIZE, FOV, model), px, atol=1e-7)


def test_original_formula_uses_one_half_width_on_both_axes():
    h = 60.0
    half = h * math.tan(math.radians(FOV / 2))
    pose = (0.0, 0.0, h, 0.0)  # facing +x (east): image top = east, image right = south
    top, right = pixel_to_ground([[640, 0], [1280, 480]], pose, SIZE, FOV, "original")
    np.testing.assert_allclose(top, [half, 0.0], atol=1e-9)
    np.testing.assert_allclose(right, [0.0, -half], atol=1e-9)
    top_pinhole = pixel_to_ground([[640, 0]], pose, SIZE, FOV, "pinhole")[0]
    np.testing.assert_allclose(top_pinhole, [half * 960 / 1280, 0.0], atol=1e-9)


def test_yaw_rotates_the_footprint():
    pose = (5.0, 5.0, 20.0, math.pi / 2)  # facing north: image right = east
    right = pixel_to_ground([[1280, 480]], pose, SIZE, FOV)[0]
    assert right[0] > 5.0 + 20 and abs(right[1] - 5.0) < 1e-9
    centre = pixel_to_ground([[640, 480]], pose, SIZE, FOV)[0]
    np.testing.assert_allclose(centre, [5.0, 5.0], atol=1e-9)


def test_in_image_and_off_image_projection():
    pose = (0.0, 0.0, 60.0, 0.0)
    px = ground_to_pixel([[0, 0], [500, 0], [0, 500]], pose, SIZE, FOV)
    assert in_image(px, SIZE).tolist() == [True, False, False]
    assert px[1, 1] < 0 and px[2, 0] < 0  # far east = above the top, far north = left


def test_proportional_velocity():
    v, d = proportional_velocity([0, 0], [30, 40], k_p=1.0, v_max=5.0)
    assert d == pytest.approx(50.0)
    np.testing.assert_allclose(v, [3.0, 4.0])
    v, d = proportional_velocity([0, 0], [0.6, 0.8], k_p=1.0, v_max=5.0)
    np.testing.assert_allclose(v, [0.6, 0.8])
    v, d = proportional_velocity([1, 1], [1, 1])
    assert d == 0.0 and not v.any()


def test_heading_error_sign():
    assert heading_error((0, 0, 0, 0.0), (1, 1)) == pytest.approx(math.pi / 4)
    assert heading_error((0, 0, 0, math.pi), (1, -0.0001)) == pytest.approx(math.pi, abs=1e-3)


def test_carla_air_adapter_recovers_world_poses():
    spawn = np.array([-20.0, 35.0, 60.0])
    info = {
        "pose_frame": "carla_air",
        "scenario": {"uav_start_carla": [*frames.world_to_carla(spawn), 0.0]},
    }
    uav_world = np.array([-20.0, 35.0, 60.0, 0.3, 1.0, -2.0, 0.5, 0.1])

    def report_uav(p):  # what the env reports: NED relative to the spawn
        out = p.copy()
        out[:3] = frames.world_to_ned(p[:3], spawn)
        out[4:7] = frames.vector_world_to_ned(p[4:7])
        out[3], out[7] = -p[3], -p[7]
        return out

    adapter = FrameAdapter.calibrate(info, report_uav(uav_world))
    np.testing.assert_allclose(adapter.pose_to_world("uav", report_uav(uav_world)), uav_world)
    later = np.array([10.0, -5.0, 25.0, -1.0, 0.0, 3.0, -1.0, 0.0])
    np.testing.assert_allclose(adapter.pose_to_world("uav", report_uav(later)), later)
    ugv = np.array([3.0, 4.0, 0.0, 2.0, 1.0, 1.0, 0.0, 0.2])
    carla = ugv.copy()
    carla[:3] = frames.world_to_carla(ugv[:3])
    carla[4:7] = frames.vector_world_to_carla(ugv[4:7])
    carla[3], carla[7] = -ugv[3], -ugv[7]
    np.testing.assert_allclose(adapter.pose_to_world("ugv", carla), ugv)
    np.testing.assert_allclose(
        adapter.point_to_world(frames.world_to_carla([1, 2, 0.6])), [1, 2, 0.6]
    )
    cmd = np.array([1.0, -2.0, 0.5, 0.3])
    ned = adapter.uav_velocity_from_world(cmd)
    np.testing.assert_allclose(frames.vector_ned_to_world(ned[:3]), cmd[:3])
    assert ned[3] == pytest.approx(-0.3)


def test_world_adapter_passes_through():
    adapter = FrameAdapter.calibrate({"pose_frame": "world"}, np.zeros(8))
    p = np.arange(8.0)
    np.testing.assert_array_equal(adapter.pose_to_world("uav", p), p)
    np.testing.assert_array_equal(adapter.uav_velocity_from_world(p[:4]), p[:4])


@pytest.mark.parametrize("altitude", [5.0, 30.0, 60.0, 120.0])
@pytest.mark.parametrize("yaw", [0.0, 1.1, -2.0])
def test_against_the_simulators_downward_camera(altitude, yaw):
    from agc_env.config import DownwardCameraConfig
    from agc_env.sensors.downward import DownwardCamera

    cam = DownwardCamera(DownwardCameraConfig())
    size = (cam.width, cam.height)
    pose = (-30.0, 12.0, altitude, yaw)
    rng = np.random.default_rng(1)
    px = rng.uniform([0, 0], size, size=(40, 2))
    truth = cam.pixel_to_world(pose, px)
    np.testing.assert_allclose(pixel_to_ground(px, pose, size, 108.0, "pinhole"), truth, atol=1e-7)
    np.testing.assert_allclose(ground_to_pixel(truth, pose, size, 108.0, "pinhole"), px, atol=1e-6)
    np.testing.assert_allclose(cam.world_to_pixel(pose, truth), px, atol=1e-6)
    # The original model: the same across the image, stretched by W/H along it.
    orig = ground_to_pixel(truth, pose, size, 108.0, "original")
    np.testing.assert_allclose(orig[:, 0], px[:, 0], atol=1e-6)
    np.testing.assert_allclose(orig[:, 1] - 480, (px[:, 1] - 480) * 960 / 1280, atol=1e-6)
