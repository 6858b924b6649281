"""Conversions between the simulator's world frame, CARLA's frame and AirSim's NED frame.

- world: right-handed, x east, y north, z up, yaw counter-clockwise from +x (OpenDRIVE's).
- CARLA: left-handed, z up: ``(x, y, z)_carla = (x, -y, z)_world``, yaw clockwise,
  ``yaw_carla = -yaw_world``.
- NED (AirSim): ``x_ned = o + diag(1, 1, -1) x_carla``; a vehicle's NED frame has its
  origin at its spawn point, so ``o = -diag(1, 1, -1) spawn_carla``. Yaw in NED equals
  yaw in CARLA.

Poses here are ``(x, y, z, yaw)`` with yaw in radians; arrays may have extra leading
dimensions. Velocities convert like positions without the offset.
"""

from __future__ import annotations

import math

import numpy as np

_FLIP_Y = np.array([1.0, -1.0, 1.0])
_FLIP_Z = np.array([1.0, 1.0, -1.0])


COMPASS_WORDS = (
    "east",
    "north-east",
    "north",
    "north-west",
    "west",
    "south-west",
    "south",
    "south-east",
)
"""The eight compass directions, counter-clockwise from east (world +x)."""


def compass(dx: float, dy: float) -> str:
    """The compass word for the world-frame direction (dx, dy)."""
    return COMPASS_WORDS[int(((math.degrees(math.atan2(dy, dx)) + 22.5) % 360) // 45)]


def wrap_angle(a):
    """Wrap an angle (or array of angles) to ``[-pi, pi)``."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def world_to_carla(xyz) -> np.ndarray:
    """World point(s) ``(..., 3)`` to CARLA's frame."""
    return np.asarray(xyz, dtype=float) * _FLIP_Y


def carla_to_world(xyz) -> np.ndarray:
    """CARLA point(s) ``(..., 3)`` to the world frame."""
    return np.asarray(xyz, dtype=float) * _FLIP_Y


def yaw_world_to_carla(yaw):
    return wrap_angle(-np.asarray(yaw, dtype=float))


yaw_carla_to_world = yaw_world_to_carla


def carla_to_ned(xyz, origin_carla) -> np.ndarray:
    """CARLA point(s) to NED relative to ``origin_carla`` (the NED frame's CARLA origin)."""
    return (np.asarray(xyz, dtype=float) - np.asarray(origin_carla, dtype=float)) * _FLIP_Z


def ned_to_carla(xyz, origin_carla) -> np.ndarray:
    return np.asarray(xyz, dtype=float) * _FLIP_Z + np.asarray(origin_carla, dtype=float)


def world_to_ned(xyz, origin_world) -> np.ndarray:
    """World point(s) to NED relative to a spawn point given in the world frame."""
    return carla_to_ned(world_to_carla(xyz), world_to_carla(origin_world))


def ned_to_world(xyz, origin_world) -> np.ndarray:
    return carla_to_world(ned_to_carla(xyz, world_to_carla(origin_world)))


def vector_world_to_carla(v) -> np.ndarray:
    """A free vector (velocity) from the world frame to CARLA's."""
    return np.asarray(v, dtype=float) * _FLIP_Y


vector_carla_to_world = vector_world_to_carla


def vector_world_to_ned(v) -> np.ndarray:
    return np.asarray(v, dtype=float) * _FLIP_Y * _FLIP_Z


vector_ned_to_world = vector_world_to_ned


def calibrate_ned_origin(pose_ned, pose_carla) -> np.ndarray:
    """The CARLA origin of a NED frame from one simultaneous pose pair (x, y, z).

    This is CARLA-Air's calibration step: with the UAV's NED position and its CARLA
    position at the same instant, every later NED reading maps to CARLA.
    """
    return np.asarray(pose_carla, dtype=float)[:3] - np.asarray(pose_ned, dtype=float)[:3] * _FLIP_Z
