"""Path-following geometry the UGV view is built on: resampling a path into waypoints,
the ground-truth road plan, progress along the path and the vector observation.

A policy trained on ``UGVNav-v0`` sees exactly these inputs when it drives inside the
team (``agc_agents.learned``), so they live here, apart from the env.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from agc_env.town import Town


def resample_path(points, spacing: float = 5.0) -> np.ndarray:
    """Points every ``spacing`` metres of arc length along polyline ``points`` (N, 2).

    The first point (where the vehicle stands) is dropped and the last point is always
    kept, so the result is the list of waypoints still to reach. Repeated points are
    ignored; a path of zero length gives its single end point.
    """
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(p) == 0:
        raise ValueError("resample_path: empty path")
    keep = np.concatenate([[True], np.hypot(*np.diff(p, axis=0).T) > 1e-6])
    p = p[keep]
    if len(p) == 1:
        return p.copy()
    seg = np.hypot(*np.diff(p, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(1, int(math.ceil(s[-1] / spacing - 1e-9)))
    targets = np.linspace(0.0, s[-1], n + 1)[1:]  # even spacing <= ``spacing``
    return np.column_stack([np.interp(targets, s, p[:, 0]), np.interp(targets, s, p[:, 1])])


def road_plan(town: Town, start, goal, spacing: float = 5.0) -> np.ndarray:
    """The ground-truth road plan from ``start`` to ``goal`` (world x, y): the town's
    shortest drivable path, resampled every ``spacing`` metres (ends at ``goal``; the
    straight line if the road graph does not connect them)."""
    start = np.asarray(start, dtype=float)[:2]
    goal = np.asarray(goal, dtype=float)[:2]
    _, poly = town.shortest_drivable_path(start, goal)
    return resample_path(np.vstack([start, np.asarray(poly, float).reshape(-1, 2), goal]), spacing)


class PathProgress:
    """How far a vehicle has come along a waypoint path, and which waypoint is next.

    The path is the polyline ``start -> waypoints[0] -> ... -> waypoints[-1]``. ``update``
    projects the position onto the segments around the next waypoint (a window, so a
    path that loops past itself is not short-cut) and advances the next-waypoint index
    past every waypoint that is within ``reach_radius`` or that the projection has passed
    while the vehicle is within ``2 * reach_radius`` of the path.

    Attributes:
        waypoints: ``(N, 2)`` world coordinates.
        index: the next waypoint (``N`` once all are reached).
        arc: the position's projection, metres of path from ``start``.
        cross_track: distance from the path at that projection, metres.
        length: the path's total length.
    """

    def __init__(self, waypoints, start, reach_radius: float = 2.5):
        self.waypoints = np.asarray(waypoints, dtype=float).reshape(-1, 2)
        if len(self.waypoints) == 0:
            raise ValueError("PathProgress: no waypoints")
        self.reach_radius = float(reach_radius)
        self._vertices = np.vstack([np.asarray(start, dtype=float)[:2], self.waypoints])
        seg = np.hypot(*np.diff(self._vertices, axis=0).T)
        self._seg_len = seg
        self._vertex_arc = np.concatenate([[0.0], np.cumsum(seg)])
        self.length = float(self._vertex_arc[-1])
        # the same as plain floats: the per-step projection handles three segments, for
        # which Python arithmetic is several times faster than numpy calls
        self._v = self._vertices.tolist()
        self._arcs = self._vertex_arc.tolist()
        self._lens = seg.tolist()
        self._wps = self.waypoints.tolist()
        self.index = 0
        self.arc = 0.0
        self.cross_track = 0.0

    @property
    def done(self) -> bool:
        return self.index >= len(self.waypoints)

    def _project(self, x: float, y: float) -> tuple[float, float]:
        """Arc length and distance of the nearest point of the segments around the
        next waypoint (the first of equally near ones)."""
        best = (math.inf, 0.0)
        v, arcs, lens = self._v, self._arcs, self._lens
        for i in range(max(0, self.index - 1), min(len(lens), self.index + 2)):
            (ax, ay), (bx, by) = v[i], v[i + 1]
            abx, aby = bx - ax, by - ay
            t = ((x - ax) * abx + (y - ay) * aby) / max(abx * abx + aby * aby, 1e-12)
            t = min(max(t, 0.0), 1.0)
            d = math.hypot(ax + abx * t - x, ay + aby * t - y)
            if d < best[0]:
                best = (d, arcs[i] + t * lens[i])
        return best[1], best[0]

    def update(self, xy) -> int:
        """Move to position ``xy``; returns how many waypoints were reached by this move."""
        x, y = (float(a) for a in np.asarray(xy, dtype=float)[:2])
        self.arc, self.cross_track = self._project(x, y)
        reached = 0
        while not self.done:
            wx, wy = self._wps[self.index]
            near = math.hypot(wx - x, wy - y) <= self.reach_radius
            passed = (
                self.arc >= self._arcs[self.index + 1] - 1e-9
                and self.cross_track <= 2 * self.reach_radius
            )
            if not (near or passed):
                break
            self.index += 1
            reached += 1
            self.arc, self.cross_track = self._project(x, y)
        return reached

    def skip(self) -> None:
        """Give up on the next waypoint (a tracker's timeout) and aim for the one after."""
        if not self.done:
            self.index += 1

    def upcoming(self, k: int) -> np.ndarray:
        """The next ``k`` waypoints ``(k, 2)``, padded with the last one."""
        idx = np.minimum(np.arange(self.index, self.index + k), len(self.waypoints) - 1)
        return self.waypoints[idx]


PATH_GOAL_SCALE = 100.0  # m: goal offsets and distance are divided by this (then clipped)
PATH_WAYPOINT_SCALE = 25.0  # m: waypoint offsets are divided by this (then clipped)
PATH_SPEED_SCALE = 12.0  # m/s: the car's top speed
PATH_YAW_RATE_SCALE = 2.0  # rad/s


def path_feature_size(k: int) -> int:
    """Length of :func:`path_features`' vector for ``k`` look-ahead waypoints."""
    return 9 + 2 * k


def path_features(pose, progress: PathProgress, k: int = 5) -> np.ndarray:
    """The UGV's vector observation, float32 in [-1, 1], length ``9 + 2k``.

    ``pose`` is the world pose ``(x, y, z, yaw, vx, vy, vz, yaw_rate)`` (an env
    observation's ``"pose"`` in the world frame). Body frame: x forward, y left.

    0-1: path end (the goal) in the body frame / 100 m; 2: its distance / 100 m;
    3-4: forward and leftward speed / 12 m/s; 5: yaw rate / 2 rad/s;
    6-7: sin and cos of the heading error to the next waypoint; 8: its distance / 25 m;
    9...: the next ``k`` waypoints in the body frame / 25 m (padded with the last).
    """
    x, y, _, yaw, vx, vy, _, wz = (float(v) for v in np.asarray(pose, dtype=float)[:8])
    c, s = math.cos(yaw), math.sin(yaw)
    wps = progress._wps
    last = len(wps) - 1

    def body(p) -> tuple[float, float]:
        dx, dy = p[0] - x, p[1] - y
        return dx * c + dy * s, -dx * s + dy * c

    gx, gy = body(wps[-1])
    ahead = [body(wps[min(i, last)]) for i in range(progress.index, progress.index + k)]
    nx, ny = ahead[0]
    err = math.atan2(ny, nx)
    out = [
        gx / PATH_GOAL_SCALE,
        gy / PATH_GOAL_SCALE,
        math.hypot(gx, gy) / PATH_GOAL_SCALE,
        (vx * c + vy * s) / PATH_SPEED_SCALE,
        (-vx * s + vy * c) / PATH_SPEED_SCALE,
        wz / PATH_YAW_RATE_SCALE,
        math.sin(err),
        math.cos(err),
        math.hypot(nx, ny) / PATH_WAYPOINT_SCALE,
    ]
    out += [a / PATH_WAYPOINT_SCALE for p in ahead for a in p]
    return np.clip(np.array(out), -1.0, 1.0).astype(np.float32)
