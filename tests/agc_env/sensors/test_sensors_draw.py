"""Shapes and the shared painter: vehicles' parts, compiled batches, near-plane clipping."""

import math

import numpy as np
import pytest

from agc_env.sensors import draw, palette
from agc_env.town.model import Building, Vehicle


def truck(yaw=0.3):
    return Vehicle(5.0, -2.0, yaw, 5.4, 2.3, 3.2, (200, 30, 30), "red", "truck", "T")


def test_truck_has_a_cab_in_front_and_a_longer_taller_cargo_box():
    v = truck()
    parts = [p for p in draw.vehicle_parts(v) if p.top_color == v.color]
    assert len(parts) == 2
    fwd = np.array([math.cos(v.yaw), math.sin(v.yaw)])

    def extent(p):
        s = (p.bottom - [v.x, v.y]) @ fwd
        return s.min(), s.max()

    cab, cargo = sorted(parts, key=lambda p: -extent(p)[1])
    assert extent(cab)[1] == pytest.approx(v.length / 2)  # the cab is at the front
    assert extent(cargo)[0] == pytest.approx(-v.length / 2)
    assert np.ptp(extent(cargo)) > 1.8 * np.ptp(extent(cab))
    assert cargo.z1 == pytest.approx(v.height) and cab.z1 < cargo.z1 - 0.4
    # a windscreen on the cab's front face
    assert any(face == 0 and col == palette.GLASS for face, _, col in cab.decals)


def test_car_is_a_rounded_body_with_a_glass_cabin():
    v = Vehicle(0.0, 0.0, 1.0, 4.2, 1.8, 1.5, (30, 144, 255), "blue", "car", "c")
    parts = draw.vehicle_parts(v)
    body = [p for p in parts if p.layer == 1][0]
    cabin = [p for p in parts if p.layer == 2][0]
    assert len(body.bottom) > 8  # rounded corners
    assert cabin.z1 == pytest.approx(v.height)
    assert tuple(np.asarray(cabin.face_colors)[0]) == palette.GLASS  # windscreen
    # the cabin tapers (raked windscreen): its top is smaller than its base
    size = [np.ptp(p, axis=0).prod() for p in (cabin.bottom, cabin.top)]
    assert size[1] < size[0]


def test_compiled_batch_normals_point_outwards():
    b = Building(np.array([[0, 0], [20, 0], [20, 12], [0, 12]], float), 12.0)
    batch = draw.compile_parts([draw.building_parts(b)])
    n = batch.normal[: len(b.footprint)]
    assert np.allclose(n, [[0, -1, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0]])
    # windows were made for the walls, and roof furniture for the large roof
    assert set(batch.decal_face.tolist()) == {0, 1, 2, 3}  # every wall
    assert batch.detail.any()
    # a clockwise footprint is normalised to counter-clockwise
    cw = Building(b.footprint[::-1].copy(), 12.0)
    assert np.allclose(draw.compile_parts([draw.building_parts(cw)]).normal[:4].sum(0), 0)
    assert (
        draw.compile_parts([draw.building_parts(cw)]).normal[:4, :2] @ [0, -1]
    ).max() == pytest.approx(1)


def test_lit_keeps_flat_tops_true_and_shades_walls():
    up, south, north = draw.lit((200, 100, 50), [[0, 0, 1], [0, -1, 0], [0, 1, 0]])
    assert tuple(up) == (200, 100, 50)
    assert south.sum() > north.sum()  # the sun is in the south


def test_clip_quads_near_plane():
    q = np.array([[[-1, 0, -1], [1, 0, -1], [1, 0, 3], [-1, 0, 3]]], float)
    pts, valid = draw._clip_quads_near(q, 0.5)
    poly = pts[0][valid[0]]
    assert len(poly) == 4 and poly[:, 2].min() == pytest.approx(0.5)
    assert np.allclose(
        sorted(map(tuple, poly)), sorted([(1, 0, 0.5), (1, 0, 3), (-1, 0, 3), (-1, 0, 0.5)])
    )
    single = draw._clip_near(q[0], 0.5)
    assert np.allclose(sorted(map(tuple, single)), sorted(map(tuple, poly)))
    behind = q.copy()
    behind[..., 2] = -2
    assert not draw._clip_quads_near(behind, 0.5)[1].any()


def test_vehicle_batches_are_cached_and_concatenated():
    a, b = truck(0.1), truck(1.4)
    one = draw.vehicles_batch([a])
    assert draw.vehicles_batch([a]) is one
    both = draw.vehicles_batch([a, b])
    assert both.n_groups == 2 and len(both.bottom) == 2 * len(one.bottom)
    assert both.nxt.max() == len(both.bottom) - 1
    assert draw.vehicles_batch([]) is None
