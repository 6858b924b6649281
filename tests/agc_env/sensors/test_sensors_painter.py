"""The shared painter: near-plane clipping, disc polygons, small and empty views."""

import dataclasses
import math

import cv2
import numpy as np
import pytest

from agc_env.config import DownwardCameraConfig, ForwardCameraConfig
from agc_env.sensors import DownwardCamera, ForwardCamera, painter, palette
from agc_env.sensors.batch import vehicles_batch
from agc_env.town.model import Vehicle


def vehicle(kind="car", x=3.0, y=-2.0, yaw=0.7, color=(200, 30, 30)):
    size = {"car": (4.2, 1.8, 1.5), "van": (4.8, 2.0, 2.0), "truck": (5.4, 2.3, 3.2)}[kind]
    return Vehicle(x, y, yaw, *size, color, "red", kind, kind)


def test_clip_quads_near_plane():
    q = np.array([[[-1, 0, -1], [1, 0, -1], [1, 0, 3], [-1, 0, 3]]], float)
    pts, valid = painter._clip_quads_near(q, 0.5)
    poly = pts[0][valid[0]]
    assert len(poly) == 4 and poly[:, 2].min() == pytest.approx(0.5)
    assert np.allclose(
        sorted(map(tuple, poly)), sorted([(1, 0, 0.5), (1, 0, 3), (-1, 0, 3), (-1, 0, 0.5)])
    )
    single = painter._clip_near(q[0], 0.5)
    assert np.allclose(sorted(map(tuple, single)), sorted(map(tuple, poly)))
    behind = q.copy()
    behind[..., 2] = -2
    assert not painter._clip_quads_near(behind, 0.5)[1].any()


@pytest.mark.parametrize("radius_px", [1.0, 2.5, 6.0, 12.0, 25.0, 45.0, 90.0])
def test_disc_polygons_cover_what_cv2_circle_covers(radius_px):
    centre = np.array([[100.3, 99.6]])
    c = np.rint((centre - 0.5) * 16).astype(np.int64)
    r = np.array([int(round(radius_px * 16))])
    ops = painter._Ops()
    white = np.array([[255, 255, 255]], np.uint8)
    painter._add_discs(ops, c[:, 0], c[:, 1], r, white, cv2.LINE_AA, np.zeros((1, 4), np.int64))
    ours = np.zeros((200, 200), np.uint8)
    ops.run(ours, np.zeros(1, np.int64))
    ref = np.zeros((200, 200), np.uint8)
    cv2.circle(ref, (int(c[0, 0]), int(c[0, 1])), int(r[0]), 255, cv2.FILLED, cv2.LINE_AA, 4)
    diff = np.abs(ours.astype(int) - ref.astype(int))
    assert diff.max() <= 96
    assert diff.sum() <= 0.02 * ref.astype(int).sum() + 255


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


def test_small_vehicles_seen_from_above_show_no_wheels():
    """Wheels and underbodies hide under a vehicle seen from above; they are skipped
    when it is small in the image, and drawn when it is large or seen from the side."""
    truck = vehicles_batch([vehicle("truck", -60.0, -4.0, 0.3)])

    def skipped(view) -> int:
        full = painter._Ops()
        painter._plan_batch(dataclasses.replace(view, underside_px=0.0), truck, full)
        lod = painter._Ops()
        painter._plan_batch(view, truck, lod)
        return len(full.kind) - len(lod.kind)

    assert skipped(DownwardCamera().view((-40.0, -4.0, 150.0, 0.0))) > 0  # wheels, chassis
    assert skipped(DownwardCamera().view((-52.0, -4.0, 12.0, 0.0))) == 0  # 200 px long
    assert skipped(ForwardCamera().view((-70.0, -4.0, 0.0))) == 0


def test_tiny_trees_are_drawn_as_discs(town, raster):
    cam = DownwardCamera(DownwardCameraConfig(width=64, height=48))
    img = cam.render(raster, town, [], (0.0, 0.0, 120.0, 0.0))
    dark = (np.abs(img.astype(int) - palette.TREE_DARK).sum(axis=2) <= 6).sum()
    assert dark >= 10  # about one pixel per tree in view
