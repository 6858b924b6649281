"""Frame conversions: world <-> CARLA <-> NED, calibration, compass words."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agc_env import frames

rng = np.random.default_rng(0)
POINTS = rng.uniform(-200, 200, (20, 3))


def test_carla_flips_y_and_is_its_own_inverse():
    c = frames.world_to_carla(POINTS)
    np.testing.assert_array_equal(c[:, 1], -POINTS[:, 1])
    np.testing.assert_allclose(frames.carla_to_world(c), POINTS)
    assert frames.yaw_world_to_carla(math.pi / 2) == pytest.approx(-math.pi / 2)


def test_ned_is_relative_to_the_spawn_with_z_down():
    spawn = np.array([10.0, -20.0, 60.0])
    ned = frames.world_to_ned(POINTS, spawn)
    np.testing.assert_allclose(frames.world_to_ned(spawn, spawn), 0.0, atol=1e-12)
    np.testing.assert_allclose(ned[:, 2], -(POINTS[:, 2] - spawn[2]))
    np.testing.assert_allclose(frames.ned_to_world(ned, spawn), POINTS)


def test_velocity_vectors_convert_without_offsets():
    v = np.array([1.0, 2.0, 3.0])
    np.testing.assert_allclose(frames.vector_world_to_ned(v), [1.0, -2.0, -3.0])
    np.testing.assert_allclose(frames.vector_ned_to_world(frames.vector_world_to_ned(v)), v)


def test_calibration_from_one_pose_pair_recovers_the_ned_origin():
    spawn = np.array([-33.6, 85.0, 60.0])  # CARLA
    ned = frames.carla_to_ned(POINTS[0], spawn)
    origin = frames.calibrate_ned_origin(ned, POINTS[0])
    np.testing.assert_allclose(origin, spawn)
    np.testing.assert_allclose(
        frames.ned_to_carla(frames.carla_to_ned(POINTS, spawn), origin), POINTS
    )


def test_wrap_angle():
    assert frames.wrap_angle(3 * math.pi) == pytest.approx(-math.pi)
    assert frames.wrap_angle(-0.5) == pytest.approx(-0.5)


def test_compass_words():
    assert frames.compass(1, 0) == "east" and frames.compass(0, 1) == "north"
    assert frames.compass(-1, -1) == "south-west" and frames.compass(1, -0.2) == "east"
    assert len(set(frames.COMPASS_WORDS)) == 8
