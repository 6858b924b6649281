"""Geometry the agents need: flat-ground ray casting, proportional flight, frame adapters.

Everything here works in the world frame (x east, y north, z up, yaw counter-clockwise
from +x). A downward camera at the drone, image top = drone forward, image right = drone
right, principal point at the image centre, continuous pixel coordinates (pixel ``(i, j)``
covers ``[i, i+1) x [j, j+1)``).

Two projection models:

- ``"original"`` (the released AGC-VLN code): the ground half-extent ``h tan(theta/2)``
  of the horizontal FOV ``theta`` is used on *both* image axes, so for a 4:3 image the
  forward axis is stretched by ``W/H`` compared to a square-pixel camera.
- ``"pinhole"``: each axis with its own FOV (square pixels, focal ``(W/2)/tan(theta/2)``),
  which is what the simulator's camera actually is.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from agc_env import frames

PROJECTIONS = ("original", "pinhole")


def _axis_scales(image_size, fov_deg: float, model: str) -> tuple[float, float]:
    """Half-extents per unit altitude of the ground footprint: (right axis, forward axis)."""
    if model not in PROJECTIONS:
        raise ValueError(f"projection must be one of {PROJECTIONS}, got {model!r}")
    w, h = image_size
    half = math.tan(math.radians(fov_deg) / 2)
    return half, (half if model == "original" else half * h / w)


def pixel_to_ground(
    pixels, pose, image_size, fov_deg: float, model: str = "original"
) -> np.ndarray:
    """Cast pixels ``(N, 2)`` (u, v) of a downward image to ground points ``(N, 2)`` (z = 0).

    ``pose`` is the drone's ``(x, y, z, yaw)`` at capture in the world frame; ``z`` is the
    height above the (flat) ground. Implements
    ``p = c + R(yaw) h [tan_f * -2(v/H - 1/2), tan_r * 2(u/W - 1/2)]`` (forward, right).
    """
    px = np.atleast_2d(np.asarray(pixels, dtype=float))
    x, y, z, yaw = (float(a) for a in pose[:4])
    w, h = image_size
    kr, kf = _axis_scales(image_size, fov_deg, model)
    right = z * kr * 2.0 * (px[:, 0] / w - 0.5)
    fwd = z * kf * -2.0 * (px[:, 1] / h - 0.5)
    c, s = math.cos(yaw), math.sin(yaw)
    # forward = (cos, sin), right = (sin, -cos) in a z-up, CCW-yaw frame
    return np.column_stack([x + fwd * c + right * s, y + fwd * s - right * c])


def ground_to_pixel(
    points, pose, image_size, fov_deg: float, model: str = "original"
) -> np.ndarray:
    """Inverse of :func:`pixel_to_ground`: ground points ``(N, 2)`` to pixels ``(N, 2)``.

    Not clipped: points outside the footprint give pixels outside ``[0, W) x [0, H)``.
    """
    pts = np.atleast_2d(np.asarray(points, dtype=float))[:, :2]
    x, y, z, yaw = (float(a) for a in pose[:4])
    w, h = image_size
    kr, kf = _axis_scales(image_size, fov_deg, model)
    z = max(z, 1e-6)
    dx, dy = pts[:, 0] - x, pts[:, 1] - y
    c, s = math.cos(yaw), math.sin(yaw)
    fwd = dx * c + dy * s
    right = dx * s - dy * c
    u = (right / (z * kr) / 2.0 + 0.5) * w
    v = (-fwd / (z * kf) / 2.0 + 0.5) * h
    return np.column_stack([u, v])


def in_image(pixels, image_size, margin: float = 0.0) -> np.ndarray:
    """Whether each pixel ``(N, 2)`` lies inside ``[margin, W - margin) x [margin, H - margin)``."""
    px = np.atleast_2d(np.asarray(pixels, dtype=float))
    w, h = image_size
    return (
        (px[:, 0] >= margin)
        & (px[:, 0] < w - margin)
        & (px[:, 1] >= margin)
        & (px[:, 1] < h - margin)
    )


def proportional_velocity(
    position_xy, target_xy, k_p: float = 1.0, v_max: float = 5.0
) -> tuple[np.ndarray, float]:
    """Horizontal velocity ``min(v_max, k_p d)`` towards ``target_xy``, and the distance d."""
    delta = np.asarray(target_xy, dtype=float)[:2] - np.asarray(position_xy, dtype=float)[:2]
    d = float(np.hypot(delta[0], delta[1]))
    if d < 1e-9:
        return np.zeros(2), 0.0
    return delta / d * min(v_max, k_p * d), d


def heading_error(pose, target_xy) -> float:
    """``wrap(atan2(target - p) - yaw)`` in radians (positive = target to the left)."""
    dx = float(target_xy[0]) - float(pose[0])
    dy = float(target_xy[1]) - float(pose[1])
    return float(frames.wrap_angle(math.atan2(dy, dx) - float(pose[3])))


@dataclass(frozen=True)
class FrameAdapter:
    """Converts what the env reports into the world frame, and commands back.

    In ``pose_frame="world"`` everything passes through. In ``"carla_air"`` the UGV reports
    in CARLA's frame and the UAV in NED relative to its spawn; :meth:`calibrate` recovers
    the NED frame's CARLA origin from one simultaneous pose pair (the UAV's NED position
    at reset and its CARLA spawn from ``info["scenario"]["uav_start_carla"]``), the way
    CARLA-Air's scripts do.
    """

    pose_frame: str = "world"
    ned_origin_carla: tuple[float, float, float] | None = None

    @classmethod
    def calibrate(cls, info: Mapping[str, Any], uav_pose_reported) -> FrameAdapter:
        """Build the adapter from a reset ``info`` and the UAV's reported pose at reset."""
        frame = info.get("pose_frame", "world")
        if frame == "world":
            return cls("world")
        if frame != "carla_air":
            raise ValueError(f"unknown pose_frame {frame!r}")
        start_carla = np.asarray(info["scenario"]["uav_start_carla"], dtype=float)[:3]
        origin = frames.calibrate_ned_origin(np.asarray(uav_pose_reported)[:3], start_carla)
        return cls("carla_air", tuple(float(a) for a in origin))

    def _check(self) -> None:
        if self.pose_frame == "carla_air" and self.ned_origin_carla is None:
            raise ValueError("carla_air adapter used before calibration")

    def pose_to_world(self, agent: str, pose) -> np.ndarray:
        """An agent's reported 8-vector ``(x, y, z, yaw, vx, vy, vz, yaw_rate)`` in world."""
        p = np.asarray(pose, dtype=float).copy()
        if self.pose_frame == "world":
            return p
        self._check()
        if agent == "uav":
            p[:3] = frames.ned_to_world(p[:3], frames.carla_to_world(self.ned_origin_carla))
            p[4:7] = frames.vector_ned_to_world(p[4:7])
        else:
            p[:3] = frames.carla_to_world(p[:3])
            p[4:7] = frames.vector_carla_to_world(p[4:7])
        p[3] = float(frames.yaw_carla_to_world(p[3]))  # NED yaw equals CARLA yaw
        p[7] = -p[7]
        return p

    def point_to_world(self, xyz) -> np.ndarray:
        """A point the env reports in CARLA's frame (the goal) to the world frame."""
        p = np.asarray(xyz, dtype=float)
        return p.copy() if self.pose_frame == "world" else frames.carla_to_world(p)

    def uav_velocity_from_world(self, velocity) -> np.ndarray:
        """A UAV command ``(vx, vy, vz, yaw_rate)`` from world to the env's action frame."""
        v = np.asarray(velocity, dtype=float).copy()
        if self.pose_frame == "world":
            return v
        v[:3] = frames.vector_world_to_ned(v[:3])
        v[3] = -v[3]
        return v
