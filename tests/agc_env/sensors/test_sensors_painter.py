"""The fast paths of the painter draw what the straightforward ones would: posed vehicle
batches, one-polygon shadows, disc polygons, the cached scene-and-vehicles batch, and
views where nothing (or only a little) is in sight."""

import math

import cv2
import numpy as np
import pytest

from agc_env.config import DownwardCameraConfig, ForwardCameraConfig
from agc_env.sensors import DownwardCamera, ForwardCamera, draw, palette
from agc_env.town.model import Vehicle


def vehicle(kind="car", x=3.0, y=-2.0, yaw=0.7, color=(200, 30, 30)):
    size = {"car": (4.2, 1.8, 1.5), "van": (4.8, 2.0, 2.0), "truck": (5.4, 2.3, 3.2)}[kind]
    return Vehicle(x, y, yaw, *size, color, "red", kind, kind)


@pytest.mark.parametrize("kind", ["car", "van", "truck"])
@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.9])
def test_posed_vehicle_batch_equals_compiling_its_parts(kind, yaw):
    v = vehicle(kind, 12.3, -45.6, yaw)
    fast = draw._vehicle_batch(v)
    slow = draw.compile_parts([draw.vehicle_parts(v)])
    for name in draw.Batch.__dataclass_fields__:
        a, b = getattr(fast, name), getattr(slow, name)
        if a.dtype.kind == "f":
            np.testing.assert_allclose(a, b, atol=1e-9, err_msg=name)
        else:
            np.testing.assert_array_equal(a, b, err_msg=name)


def rasterise(polys, shape=(200, 200), scale=8.0, offset=(100.0, 100.0)):
    mask = np.zeros(shape, np.uint8)
    for p in polys:
        pts = np.rint((np.asarray(p) * scale + offset) * 16).astype(np.int32)
        cv2.fillPoly(mask, [pts], 1, cv2.LINE_8, 4)
    return mask.astype(bool)


@pytest.mark.parametrize("yaw", [0.0, 0.4, 1.3, 2.2, -0.9])
def test_shadow_outline_is_the_union_of_the_shadow_polygons(yaw):
    v = vehicle("truck", 0.0, 0.0, yaw)
    union = rasterise(draw.vehicle_shadow(v))
    hull = draw.shadow_outline(v)
    assert 4 <= len(hull) <= 8
    one = rasterise([hull])
    assert union.sum() > 500
    # only pixels on the outline may differ (rasterisation of shared edges)
    assert (union ^ one).sum() < 0.02 * union.sum()


@pytest.mark.parametrize("radius_px", [1.0, 2.5, 6.0, 12.0, 25.0, 45.0, 90.0])
def test_disc_polygons_cover_what_cv2_circle_covers(radius_px):
    centre = np.array([[100.3, 99.6]])
    c = np.rint((centre - 0.5) * 16).astype(np.int64)
    r = np.array([int(round(radius_px * 16))])
    ops = draw._Ops()
    white = np.array([[255, 255, 255]], np.uint8)
    draw._add_discs(ops, c[:, 0], c[:, 1], r, white, cv2.LINE_AA, np.zeros((1, 4), np.int64))
    ours = np.zeros((200, 200), np.uint8)
    ops.run(ours, np.zeros(1, np.int64))
    ref = np.zeros((200, 200), np.uint8)
    cv2.circle(ref, (int(c[0, 0]), int(c[0, 1])), int(r[0]), 255, cv2.FILLED, cv2.LINE_AA, 4)
    diff = np.abs(ours.astype(int) - ref.astype(int))
    assert diff.max() <= 96
    assert diff.sum() <= 0.02 * ref.astype(int).sum() + 255


def test_cached_scene_batch_draws_like_a_fresh_concatenation(town, raster):
    scene = draw.Scene.for_town(town)
    cam = DownwardCamera()
    pose = (-60.0, 0.0, 60.0, 0.3)
    view = cam.view(pose)
    a, b, c = vehicle("truck", -55, 2, 0.1), vehicle("car", -62, -3, 1.0), vehicle("van", -58, 6)
    for vehicles in ([a, b], [a, c], [c, a, b], [b]):  # hits, partial hits, misses
        batch = scene.with_vehicles(vehicles)
        assert batch.n_groups == scene.batch.n_groups + len(vehicles)
        cached = np.zeros((cam.height, cam.width, 3), np.uint8)
        draw.paint_batch(cached, view, batch, scene.trees)
        fresh = np.zeros_like(cached)
        draw.paint_objects(fresh, view, scene, draw.vehicles_batch(vehicles))
        assert (cached != fresh).any(axis=2).mean() < 1e-4
    assert scene.with_vehicles([a, b]) is scene.with_vehicles([a, b])


@pytest.mark.parametrize(
    "pose",
    [
        (0.0, 0.0, 40.0, 0.0),  # the crossing
        (5000.0, 5000.0, 60.0, 1.0),  # far outside the town: ground colour only
        (0.0, 0.0, 0.1, 2.0),  # below the minimum altitude
        (80.0, -60.0, 300.0, -2.5),
    ],
)
@pytest.mark.parametrize("size", [(96, 72), (33, 17)])
def test_small_and_empty_downward_views(town, raster, pose, size):
    cam = DownwardCamera(DownwardCameraConfig(width=size[0], height=size[1]))
    img = cam.render(raster, town, [vehicle("truck", 1.0, 1.0)], pose)
    assert img.shape == (size[1], size[0], 3) and img.dtype == np.uint8
    again = DownwardCamera(DownwardCameraConfig(width=size[0], height=size[1]))
    assert np.array_equal(img, again.render(raster, town, [vehicle("truck", 1.0, 1.0)], pose))
    if pose[0] > 1000:
        assert (np.abs(img.astype(int) - palette.GROUND).max(axis=2) <= 1).all()


@pytest.mark.parametrize("yaw", [0.0, math.pi / 2, math.pi, 2.5])
def test_small_forward_views(town, raster, yaw):
    cam = ForwardCamera(ForwardCameraConfig(width=96, height=54))
    img = cam.render(raster, town, [vehicle("truck", 10.0, 0.0)], (0.0, 0.0, yaw))
    assert img.shape == (54, 96, 3) and img.std() > 3


def test_repeated_view_is_copied_from_the_memo(town, raster, monkeypatch):
    cam = DownwardCamera()
    pose = (0.0, 0.0, 60.0, 0.5)
    first = cam.render(raster, town, [], pose)
    second = cam.render(raster, town, [], pose)  # the view repeats: drawn and kept
    calls = []
    monkeypatch.setattr(cam, "_draw", lambda *a: calls.append(a))
    third = cam.render(raster, town, [], pose)
    assert not calls and np.array_equal(first, third) and np.array_equal(second, third)
    third[:] = 0  # the caller owns its copy
    assert cam.render(raster, town, [], pose).any()


def test_joined_painter_arrays_equal_recomputed_ones(town):
    scene = draw.Scene.for_town(town)
    parts = [
        scene.batch,
        *(draw._batch_of(vehicle(k, 5.0 * i, 0.0)) for i, k in enumerate(["car", "truck", "van"])),
    ]
    joined = draw._concat_fixed(parts).fixed
    fresh = draw._Fixed(draw.concat_batches(parts))
    for name, value in vars(fresh).items():
        got = getattr(joined, name)
        if isinstance(value, np.ndarray):
            assert got.dtype == value.dtype and np.array_equal(got, value), name
        else:
            assert got == value, name
