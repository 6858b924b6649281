"""Object geometry: vehicles' and buildings' parts."""

import math

import numpy as np
import pytest

from agc_env.sensors import models, palette
from agc_env.town.model import Vehicle


def truck(yaw=0.3):
    return Vehicle(5.0, -2.0, yaw, 5.4, 2.3, 3.2, (200, 30, 30), "red", "truck", "T")


def test_truck_has_a_cab_in_front_and_a_longer_taller_cargo_box():
    v = truck()
    parts = [p for p in models.vehicle_parts(v) if p.top_color == v.color]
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
    parts = models.vehicle_parts(v)
    body = [p for p in parts if p.layer == 1][0]
    cabin = [p for p in parts if p.layer == 2][0]
    assert len(body.bottom) > 8  # rounded corners
    assert cabin.z1 == pytest.approx(v.height)
    assert tuple(np.asarray(cabin.face_colors)[0]) == palette.GLASS  # windscreen
    # the cabin tapers (raked windscreen): its top is smaller than its base
    size = [np.ptp(p, axis=0).prod() for p in (cabin.bottom, cabin.top)]
    assert size[1] < size[0]
