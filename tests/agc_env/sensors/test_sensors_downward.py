"""Downward camera: geometry conventions, the rendered truck where world_to_pixel says,
shapes, determinism and noise."""

import math

import cv2
import numpy as np
import pytest

from agc_env.config import DownwardCameraConfig
from agc_env.sensors import DownwardCamera
from agc_env.sensors.batch import Scene
from agc_env.town.model import Vehicle

MAGENTA = (255, 0, 255)  # no other object or surface in the town has this colour


@pytest.fixture(scope="module")
def cam():
    return DownwardCamera()


def truck(x, y, yaw, color=MAGENTA):
    return Vehicle(x, y, yaw, 5.4, 2.3, 3.2, color, "magenta", "truck", "T")


def segment_centre(img, color=MAGENTA, tol=12):
    """Centre (u, v) of the rotated bounding box of the pixels of ``color`` (the painted
    tops of the truck: cargo box and cab), and their count."""
    d = np.abs(img.astype(int) - np.array(color)).sum(-1)
    ys, xs = np.nonzero(d <= tol)
    assert len(xs) > 20, "truck not found in the image"
    (cx, cy), _, _ = cv2.minAreaRect(np.column_stack([xs, ys]).astype(np.float32))
    return np.array([cx + 0.5, cy + 0.5]), len(xs)


def test_focal_length_and_image_axes(cam):
    assert cam.f == pytest.approx(640 / math.tan(math.radians(54)))
    pose = (10.0, 20.0, 50.0, math.radians(30))
    yaw = pose[3]
    ahead = [10 + 5 * math.cos(yaw), 20 + 5 * math.sin(yaw)]
    right = [10 + 5 * math.sin(yaw), 20 - 5 * math.cos(yaw)]
    (u0, v0), (ua, va), (ur, vr) = cam.world_to_pixel(pose, [[10, 20], ahead, right])
    assert (u0, v0) == pytest.approx((640, 480))
    assert va < 480 and ua == pytest.approx(640)  # image top = heading
    assert ur > 640 and vr == pytest.approx(480)  # image right = drone right
    # ground sampling distance: 5 m at 50 m altitude
    assert 480 - va == pytest.approx(5 * cam.f / 50)


def test_ground_round_trip_and_footprint(cam):
    rng = np.random.default_rng(0)
    for _ in range(20):
        pose = (*rng.uniform(-50, 50, 2), rng.uniform(5, 150), rng.uniform(-4, 4))
        uv = rng.uniform([0, 0], [1280, 960], (30, 2))
        xy = cam.pixel_to_world(pose, uv)
        assert np.allclose(cam.world_to_pixel(pose, xy), uv, atol=1e-6)
    pose = (0.0, 0.0, 60.0, 0.3)
    fp = cam.footprint(pose)
    assert np.allclose(cam.world_to_pixel(pose, fp), [[0, 0], [1280, 0], [1280, 960], [0, 960]])
    half_w = 60 * math.tan(math.radians(54))
    assert np.linalg.norm(fp[1] - fp[0]) == pytest.approx(2 * half_w)
    assert np.linalg.norm(fp[2] - fp[1]) == pytest.approx(2 * half_w * 960 / 1280)


def test_points_with_height_move_outward(cam):
    pose = (0.0, 0.0, 60.0, 0.0)
    ground, top = cam.world_to_pixel(pose, [[10.0, 5.0, 0.0], [10.0, 5.0, 30.0]])
    c = np.array([640, 480])
    assert np.linalg.norm(top - c) == pytest.approx(2 * np.linalg.norm(ground - c))
    assert not np.isfinite(cam.world_to_pixel(pose, [[0.0, 0.0, 61.0]])).any()


@pytest.mark.parametrize("altitude", [30.0, 60.0, 120.0])
@pytest.mark.parametrize("yaw_deg", [0.0, 37.0, 90.0, 200.0])
def test_rendered_truck_matches_world_to_pixel(town, raster, cam, altitude, yaw_deg):
    drone = (-60.0, 0.0, altitude, math.radians(yaw_deg))
    # offsets scale with altitude so the truck stays well inside the view
    for (ox, oy), tyaw in (((0.2, 0.03), 0.7), ((-0.25, -0.05), 2.5), ((0.05, 0.08), -1.2)):
        x, y = -60.0 + ox * altitude, oy * altitude
        img = cam.render(raster, town, [truck(x, y, tyaw)], drone)
        centre, n = segment_centre(img)
        expected = cam.world_to_pixel(drone, [[x, y, 3.2]])[0]
        assert np.linalg.norm(centre - expected) < 3.0, (x, y, tyaw, centre, expected)
        # the truck's painted top covers about its footprint area (scaled to its height)
        area = 5.4 * 2.3 * (cam.f / (altitude - 3.2)) ** 2
        assert 0.6 * area < n < 1.1 * area


def test_truck_ahead_is_in_the_top_half(town, raster, cam):
    drone = (-60.0, 0.0, 60.0, math.radians(90))  # heading north
    img = cam.render(raster, town, [truck(-60.0, 10.0, 0.0)], drone)
    (u, v), _ = segment_centre(img)
    assert v < 480 and abs(u - 640) < 3


def test_shapes_dtypes_and_sizes(town, raster):
    cam = DownwardCamera(DownwardCameraConfig(width=320, height=200, fov_deg=90))
    img = cam.render(raster, town, [], (0.0, 0.0, 40.0, 0.0))
    assert img.shape == (200, 320, 3) and img.dtype == np.uint8
    assert img.std() > 5  # a textured town, not a flat fill


def test_deterministic_and_seeded_noise(town, raster):
    v = [truck(5.0, 2.0, 0.4)]
    pose = (0.0, 0.0, 60.0, 0.5)
    cam = DownwardCamera()
    a = cam.render(raster, town, v, pose)
    assert np.array_equal(a, cam.render(raster, town, v, pose))
    noisy = DownwardCamera(DownwardCameraConfig(noise_std=6.0))
    n1 = noisy.render(raster, town, v, pose, rng=np.random.default_rng(3))
    n2 = noisy.render(raster, town, v, pose, rng=np.random.default_rng(3))
    n3 = noisy.render(raster, town, v, pose, rng=np.random.default_rng(4))
    assert np.array_equal(n1, n2) and not np.array_equal(n1, n3)
    diff = n1.astype(float) - a
    assert 4.5 < diff.std() < 7.0 and abs(diff.mean()) < 0.5


def test_tall_building_roof_is_drawn_in_perspective(town, raster, cam):
    """The 55 m L-shaped tower: its roof colour fills the roof polygon projected at the
    roof's height, displaced outwards from where its footprint is."""
    tower = max(town.buildings, key=lambda b: b.height)
    pose = (0.0, 0.0, 120.0, math.radians(90))
    img = cam.render(raster, town, [], pose)
    seen = np.abs(img.astype(int) - np.array(tower.roof_color)).sum(-1) <= 6
    roof_uv = cam.world_to_pixel(
        pose, np.column_stack([tower.footprint, np.full(len(tower.footprint), 55.0)])
    )
    foot_uv = cam.world_to_pixel(pose, tower.footprint)
    masks = []
    for uv in (roof_uv, foot_uv):
        m = np.zeros(img.shape[:2], np.uint8)
        cv2.fillPoly(m, [np.rint((uv - 0.5) * 16).astype(np.int32)], 1, cv2.LINE_8, 4)
        masks.append(m.astype(bool))
    roof, foot = masks
    assert seen.sum() > 2000
    assert (seen & roof).sum() / seen.sum() > 0.97  # roof colour only inside the roof
    assert (seen & roof).sum() / roof.sum() > 0.8  # (rim and roof units cover the rest)
    assert (seen & foot).sum() / seen.sum() < 0.75  # not where the footprint is


def test_camera_below_a_roof_sees_the_clipped_walls(town, raster, cam):
    """Drone at 20 m, 5 m south of the 55 m tower: the tower's south wall rises past the
    camera (crossing the near plane) and fills the image's left (north) side."""
    g = max(range(len(town.buildings)), key=lambda i: town.buildings[i].height)
    b = Scene.for_town(town).batch
    s0 = b.gstart[g]
    i0, i1 = b.start[s0], b.start[s0 + 1]
    colours = np.concatenate(
        [b.face_color[i0:i1], b.decal_color[(b.decal_face >= i0) & (b.decal_face < i1)]]
    )
    img = cam.render(raster, town, [], (25.0, 35.0, 20.0, 0.0))  # heading east
    patch = img[150:350, 20:300].reshape(-1, 3).astype(int)
    d = np.abs(patch[:, None, :] - colours[None].astype(int)).sum(-1).min(axis=1)
    assert (d <= 3).mean() > 0.9
    assert (
        np.abs(img[700:900, 900:1200].astype(int)[..., None, :] - colours.astype(int))
        .sum(-1)
        .min(-1)
        > 3
    ).mean() > 0.9  # the south-east stays ground


def test_unchanged_view_reuses_the_frame_and_a_changed_one_redraws(town, raster):
    cam = DownwardCamera()
    pose = (0.0, 0.0, 60.0, 0.5)
    a = cam.render(raster, town, [truck(5.0, 2.0, 0.4)], pose)
    a[:] = 0  # the caller owns the returned array
    b = cam.render(raster, town, [truck(5.0, 2.0, 0.4)], pose)
    assert b.any()
    fresh = DownwardCamera().render(raster, town, [truck(5.0, 2.0, 0.4)], pose)
    assert np.array_equal(b, fresh)
    moved = cam.render(raster, town, [truck(5.0, 2.5, 0.4)], pose)
    assert not np.array_equal(moved, b)
    assert not np.array_equal(
        cam.render(raster, town, [truck(5.0, 2.0, 0.4)], (0.0, 0.0, 60.0, 0.6)), b
    )


@pytest.mark.parametrize("altitude", [0.0, -0.5, 0.1])
def test_drone_on_the_ground_renders_like_the_minimum_altitude(town, raster, altitude):
    """Regression (a NaN crash in the shadow projection): at or below the camera's
    minimum altitude every projection uses that altitude, vehicle shadows included."""
    cam = DownwardCamera(DownwardCameraConfig(width=160, height=120))
    vehicles = [truck(0.5, 0.3, 0.4), truck(-1.0, 0.5, 2.0)]
    img = cam.render(raster, town, vehicles, (0.0, 0.0, altitude, 0.3))
    floor = DownwardCamera(DownwardCameraConfig(width=160, height=120))
    assert np.array_equal(img, floor.render(raster, town, vehicles, (0.0, 0.0, 0.2, 0.3)))


@pytest.mark.slow
def test_env_drone_descending_to_the_ground_keeps_rendering():
    """The reported reproduction, at a small image size: episode 2, the UAV flying down
    and sideways with its camera capturing every step, until it sits on the ground."""
    import agc_env

    env = agc_env.parallel_env(
        episode=2,
        config_overrides={
            "uav_camera.rate_hz": 20,
            "uav_camera.width": 64,
            "uav_camera.height": 48,
            "ugv_camera.rate_hz": 0,
        },
    )
    env.reset(seed=0)
    action = {"uav": np.array([0.3, 0.2, -1.0, 0.0], np.float32), "ugv": np.zeros(3, np.float32)}
    landed = 0
    for _ in range(400):
        obs, *_ = env.step(action)
        if env.sim.drone.position[2] <= 0.0:
            landed += 1
            if landed > 40:
                break
    assert landed > 40
    assert obs["uav"]["image"].shape == (48, 64, 3) and obs["uav"]["image"].std() > 1


@pytest.mark.parametrize("quarter", [0, 1, 2, 3])
@pytest.mark.parametrize("altitude", [30.0, 60.0, 120.0])
def test_axis_aligned_view_is_the_warp_as_a_crop_and_resize(raster, cam, quarter, altitude):
    """At yaw k * 90 deg the ground is a crop and a resize of the turned raster: the
    same samples as the general warp (cut at the offset that puts them where the warp
    puts them), up to interpolation rounding."""
    pose = (-40.3217, 12.0911, altitude, quarter * math.pi / 2)
    index = raster.pick(cam.gsd(altitude))
    fast = cam._aligned_ground(raster, index, pose)
    assert fast is not None
    warped = cam._warped_ground(raster, index, pose)
    d = np.abs(fast.astype(int) - warped).max(axis=2)
    assert (d > 2).mean() < 1e-3 and d.mean() < 0.5
    assert cam._aligned_ground(raster, index, (*pose[:3], quarter * math.pi / 2 + 0.01)) is None


def test_axis_aligned_view_past_the_town_edge_shows_bare_ground(raster, cam):
    pose = (108.0, -30.0, 60.0, 0.0)  # the image's lower half is outside the town
    index = raster.pick(cam.gsd(60.0))
    fast = cam._aligned_ground(raster, index, pose)
    warped = cam._warped_ground(raster, index, pose)
    assert np.abs(fast.astype(int) - warped).max(axis=2).mean() < 0.5


def test_parked_vehicles_passed_again_are_drawn_once(town, raster):
    """The simulator hands the cameras the town's parked vehicles with the scenario's:
    they are in the scene (and their shadows in the raster) already."""
    pose = (-36.0, 6.0, 40.0, 0.2)
    alone = DownwardCamera().render(raster, town, [], pose)
    again = DownwardCamera().render(raster, town, list(town.parked), pose)
    assert np.array_equal(alone, again)
