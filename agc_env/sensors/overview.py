"""A bird's-eye overview of the whole town (for ``env.render`` and the README picture).

:func:`render_overview` draws the town to fit ``size`` pixels: ground from the raster,
building roofs flat, trees, parked and scenario vehicles, the target truck ringed, both
agents (the car as its box, the drone as a marker with its altitude), their
trajectories and the drone camera's ground footprint. :func:`compose_frame` puts the
overview beside the two camera views.
"""

from __future__ import annotations

import collections
import math
import threading
from collections.abc import Mapping, Sequence

import cv2
import numpy as np

from agc_env.sensors import palette
from agc_env.sensors.content import town_key
from agc_env.sensors.raster import TownRaster
from agc_env.town.model import Town, Vehicle

SHIFT = 3
_SCALE = 1 << SHIFT
UGV_SIZE = (3.9, 1.8)  # length, width drawn for an agent given only as a pose
FONT = cv2.FONT_HERSHEY_SIMPLEX

_base_cache: collections.OrderedDict = collections.OrderedDict()
_base_lock = threading.Lock()


class _Map:
    """World <-> overview pixel mapping."""

    def __init__(self, raster: TownRaster, size: int):
        h, w = raster.shape
        ext_w, ext_h = w * raster.res, h * raster.res
        self.scale = size / max(ext_w, ext_h)  # px per metre
        # Even sizes: video encoders (yuv420) refuse odd frames.
        self.width = max(2, 2 * int(round(ext_w * self.scale / 2)))
        self.height = max(2, 2 * int(round(ext_h * self.scale / 2)))
        self.origin = raster.origin

    def uv(self, xy) -> np.ndarray:
        xy = np.atleast_2d(np.asarray(xy, dtype=float))
        return np.column_stack(
            [(xy[:, 0] - self.origin[0]) * self.scale, (self.origin[1] - xy[:, 1]) * self.scale]
        )

    def fx(self, xy) -> np.ndarray:
        """cv2 fixed-point pixel-index coordinates of world points."""
        return np.rint((self.uv(xy) - 0.5) * _SCALE).astype(np.int32)

    def pt(self, xy) -> tuple[int, int]:
        """Integer pixel of one world point (for text and markers)."""
        u, v = self.uv(xy)[0]
        return int(round(u)), int(round(v))


def _base(raster: TownRaster, town: Town, size: int) -> tuple[_Map, np.ndarray]:
    key = (town_key(town), raster.res, size)
    with _base_lock:
        hit = _base_cache.get(key)
        if hit is not None:
            _base_cache.move_to_end(key)
            return hit
    m = _Map(raster, size)
    _, level = raster.level(1.0 / m.scale)
    img = cv2.cvtColor(
        cv2.resize(level, (m.width, m.height), interpolation=cv2.INTER_AREA), cv2.COLOR_RGBA2RGB
    )
    for b in town.buildings:
        fp = m.fx(b.footprint)
        cv2.fillPoly(img, [fp], tuple(int(c) for c in b.roof_color), cv2.LINE_AA, SHIFT)
        rim = palette.mix(b.roof_color, (30, 30, 30), 0.45)
        cv2.polylines(img, [fp], True, rim, 1, cv2.LINE_AA, SHIFT)
    for t in town.trees:
        c = m.fx([[t.x, t.y]])[0]
        r = max(1, int(round(t.radius * m.scale * _SCALE)))
        cv2.circle(
            img, (int(c[0]), int(c[1])), r, palette.TREE_CROWN, cv2.FILLED, cv2.LINE_AA, SHIFT
        )
    for v in town.parked:
        _vehicle_box(img, m, v, tuple(int(c) for c in v.color))
    with _base_lock:
        _base_cache[(key)] = (m, img)
        while len(_base_cache) > 8:
            _base_cache.popitem(last=False)
    return m, img


def _vehicle_box(img, m: _Map, v: Vehicle, color, outline=(20, 20, 20)) -> None:
    pts = m.fx(v.corners())
    cv2.fillConvexPoly(img, pts, color, cv2.LINE_AA, SHIFT)
    cv2.polylines(img, [pts], True, outline, 1, cv2.LINE_AA, SHIFT)


def text(img: np.ndarray, s: str, org: tuple[int, int], color=palette.TEXT, scale=0.45) -> None:
    """Text with a dark outline, readable on any background."""
    cv2.putText(img, s, org, FONT, scale, palette.TEXT_OUTLINE, 3, cv2.LINE_AA)
    cv2.putText(img, s, org, FONT, scale, color, 1, cv2.LINE_AA)


def render_overview(
    raster: TownRaster,
    town: Town,
    vehicles: Sequence[Vehicle],
    agents: Mapping[str, object],
    trajectories: Mapping[str, np.ndarray],
    footprint: np.ndarray | None,
    target: Vehicle | None,
    size: int = 860,
) -> np.ndarray:
    """The whole town from above, scaled so that its longer side is ``size`` px.

    Args:
        vehicles: scenario vehicles (distractors; the target may be among them).
        agents: name -> a drone pose ``(x, y, z, yaw)`` (drawn as a marker with its
            altitude), a car pose ``(x, y, yaw)`` or a :class:`Vehicle` (drawn as its box).
        trajectories: name -> ``(N, 2)`` or ``(N, 3)`` world points, drawn as polylines
            (colours from :data:`palette.TRAJECTORY` by name).
        footprint: ``(4, 2)`` ground polygon of the drone camera, or None.
        target: the target truck, ringed in red.
    Returns:
        ``(H, W, 3)`` uint8 RGB.
    """
    m, base = _base(raster, town, int(size))
    img = base.copy()
    for v in vehicles:
        _vehicle_box(img, m, v, tuple(int(c) for c in v.color))
    labels: list[tuple[str, tuple[int, int], tuple, tuple[int, int, int, int]]] = []
    if target is not None:
        _vehicle_box(img, m, target, tuple(int(c) for c in target.color))
        c = m.fx([[target.x, target.y]])[0]
        r = int(max(9.0, 4.0 * m.scale) * _SCALE)
        cv2.circle(img, (int(c[0]), int(c[1])), r, palette.TARGET_MARK, 2, cv2.LINE_AA, SHIFT)
        u, v = m.pt([[target.x, target.y]])
        ring = r // _SCALE + 2
        labels.append(
            ("target", (u, v), palette.TARGET_MARK, (u - ring, v - ring, u + ring, v + ring))
        )
    for name, traj in trajectories.items():
        pts = np.asarray(traj, dtype=float)
        if pts.ndim == 2 and len(pts) >= 2:
            col = palette.TRAJECTORY.get(name, palette.TEXT)
            cv2.polylines(img, [m.fx(pts[:, :2])], False, col, 2, cv2.LINE_AA, SHIFT)
    if footprint is not None:
        fp = np.asarray(footprint, dtype=float)[:, :2]
        cv2.polylines(img, [m.fx(fp)], True, palette.FOOTPRINT, 2, cv2.LINE_AA, SHIFT)
    labels = [_draw_agent(img, m, name, agent) for name, agent in agents.items()] + labels
    draw_labels(img, labels, [_bbox(m.fx(v.corners()) // _SCALE) for v in vehicles])
    _scale_bar(img, m)
    return img


def _draw_agent(img: np.ndarray, m: _Map, name: str, agent):
    """Draw the agent's marker; return its label ``(text, anchor, colour, marker box)``."""
    if isinstance(agent, Vehicle):
        car = agent
    else:
        pose = [float(a) for a in agent]
        if len(pose) >= 4:  # a drone
            x, y, z, yaw = pose[:4]
            u, v = m.pt([[x, y]])
            cv2.circle(img, (u, v), 7, palette.UAV_MARK, 2, cv2.LINE_AA)
            for a in (math.pi / 4, 3 * math.pi / 4):
                du, dv = int(round(10 * math.cos(a))), int(round(10 * math.sin(a)))
                cv2.line(img, (u - du, v - dv), (u + du, v + dv), palette.UAV_MARK, 2, cv2.LINE_AA)
            hu, hv = int(round(14 * math.cos(yaw))), int(round(-14 * math.sin(yaw)))
            cv2.line(img, (u, v), (u + hu, v + hv), palette.UAV_MARK, 2, cv2.LINE_AA)
            return (
                f"{name.upper()} {z:.0f} m",
                (u, v),
                palette.UAV_MARK,
                (u - 12, v - 12, u + 12, v + 12),
            )
        x, y, yaw = pose[:3]
        car = Vehicle(x, y, yaw, *UGV_SIZE, 1.5, palette.UGV_MARK, "blue", "car", name)
    _vehicle_box(img, m, car, palette.UGV_MARK, (255, 255, 255))
    u, v = m.pt([[car.x, car.y]])
    hu = int(round(max(8.0, car.length * m.scale) * math.cos(car.yaw)))
    hv = int(round(-max(8.0, car.length * m.scale) * math.sin(car.yaw)))
    cv2.line(img, (u, v), (u + hu, v + hv), (255, 255, 255), 1, cv2.LINE_AA)
    reach = max(abs(hu), abs(hv), 4) + 2
    return name.upper(), (u, v), palette.UGV_MARK, (u - reach, v - reach, u + reach, v + reach)


_LABEL_SCALE = 0.45
_LABEL_PAD = 2  # px of clear space around a label's text
# Where a label may go around its anchor, in order of preference: right, left, above,
# below, then the diagonals, at growing distances.
_LABEL_DIRECTIONS = ((1, 0), (-1, 0), (0, -1), (0, 1), (1, -1), (-1, -1), (1, 1), (-1, 1))
_LABEL_RADII = (14, 22, 32, 46, 64, 90, 128)


def place_labels(
    labels: Sequence[tuple[str, tuple[int, int]]],
    size: tuple[int, int],
    keep_clear: Sequence[tuple[int, int, int, int]] = (),
) -> list[tuple[int, int, int, int]]:
    """Boxes ``(x0, y0, x1, y1)`` (pixels, exclusive ends) for text labels beside their
    anchors, none overlapping another label or a ``keep_clear`` box.

    Labels are placed in order, each at the first free spot around its anchor (right,
    left, above, below, the diagonals, at growing distances) inside an image of
    ``size`` = (width, height), so agents that stand on one spot, like the drone above
    the car at the start of an episode, get their labels side by side. Only when every
    spot is taken does a label fall back to its first spot.
    """
    width, height = size
    taken = [tuple(int(a) for a in b) for b in keep_clear]
    boxes = []
    for label, (u, v) in labels:
        (tw, th), base = cv2.getTextSize(label, FONT, _LABEL_SCALE, 3)
        bw, bh = tw + 2 * _LABEL_PAD, th + base + 2 * _LABEL_PAD
        candidates = []
        for r in _LABEL_RADII:
            for dx, dy in _LABEL_DIRECTIONS:
                x0 = u + dx * r - (bw if dx < 0 else bw // 2 if dx == 0 else 0)
                y0 = v + dy * r - (bh if dy < 0 else bh // 2 if dy == 0 else 0)
                x0, y0 = min(max(x0, 0), max(0, width - bw)), min(max(y0, 0), max(0, height - bh))
                candidates.append((x0, y0, x0 + bw, y0 + bh))
        free = (b for b in candidates if not any(_overlap(b, t) for t in taken))
        box = next(free, candidates[0])
        taken.append(box)
        boxes.append(box)
    return boxes


def _overlap(a, b) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def _bbox(points: np.ndarray) -> tuple[int, int, int, int]:
    (x0, y0), (x1, y1) = points.min(axis=0), points.max(axis=0)
    return int(x0), int(y0), int(x1) + 1, int(y1) + 1


def draw_labels(img: np.ndarray, labels, keep_clear=()) -> None:
    """Draw ``(text, anchor, colour, marker box)`` labels where :func:`place_labels` puts
    them (clear of each other, of every marker box and of the ``keep_clear`` boxes), with
    a thin leader line to the anchor when a label had to move away from it."""
    boxes = place_labels(
        [(t, a) for t, a, _, _ in labels],
        img.shape[1::-1],
        [*(b for *_, b in labels), *keep_clear],
    )
    for (label, (u, v), color, _), (x0, y0, x1, y1) in zip(labels, boxes):
        near = (min(max(u, x0), x1 - 1), min(max(v, y0), y1 - 1))  # the box's closest point
        if math.dist(near, (u, v)) > _LABEL_RADII[1] + 2:
            cv2.line(img, (u, v), near, palette.TEXT_OUTLINE, 3, cv2.LINE_AA)
            cv2.line(img, (u, v), near, color, 1, cv2.LINE_AA)
        _, base = cv2.getTextSize(label, FONT, _LABEL_SCALE, 3)
        text(img, label, (x0 + _LABEL_PAD, y1 - _LABEL_PAD - base), color, _LABEL_SCALE)


def _scale_bar(img: np.ndarray, m: _Map) -> None:
    target_px = img.shape[1] / 6
    metres = [10, 20, 25, 50, 100, 200, 250, 500, 1000]
    length = min(metres, key=lambda L: abs(L * m.scale - target_px))
    px = int(round(length * m.scale))
    x0, y0 = 12, img.shape[0] - 14
    cv2.rectangle(img, (x0 - 1, y0 - 5), (x0 + px + 1, y0 + 1), palette.TEXT_OUTLINE, cv2.FILLED)
    cv2.rectangle(img, (x0, y0 - 4), (x0 + px, y0), palette.TEXT, cv2.FILLED)
    text(img, f"{length} m", (x0, y0 - 9))


def compose_frame(
    overview: np.ndarray,
    uav_image: np.ndarray | None,
    ugv_image: np.ndarray | None,
    labels: bool = True,
) -> np.ndarray:
    """The overview on the left, the UAV view above the UGV view on the right, the
    right column scaled to the overview's height. Missing views are drawn black (4:3
    and 16:9)."""
    h0 = overview.shape[0]
    a1 = uav_image.shape[0] / uav_image.shape[1] if uav_image is not None else 0.75
    a2 = ugv_image.shape[0] / ugv_image.shape[1] if ugv_image is not None else 9 / 16
    w = max(2, 2 * int(round(h0 / (a1 + a2) / 2)))  # even, as the overview's sides
    h1 = max(1, int(round(w * a1)))
    h2 = max(1, h0 - h1)

    def fit(img, hh):
        if img is None:
            return np.zeros((hh, w, 3), np.uint8)
        return cv2.resize(np.ascontiguousarray(img[..., :3]), (w, hh), interpolation=cv2.INTER_AREA)

    top, bottom = fit(uav_image, h1), fit(ugv_image, h2)
    if labels:
        text(top, "UAV downward camera", (8, 20))
        text(bottom, "UGV forward camera", (8, 20))
    column = np.vstack([top, bottom])
    return np.hstack([overview[..., :3], column])
