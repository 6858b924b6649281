"""The shared bird's-eye map: the UAV's annotated downward image and the board it is posted on.

Annotation (all RGB, sizes given at 1280 px width and scaled by ``width / 1280``):

- CAR: ring radius 18, thickness 4, filled dot radius 6, colour (30, 144, 255), label "CAR".
- GOAL: ring radius 22, thickness 4, colour (255, 40, 40), label "GOAL".
- UAV: cross at the image centre, arm 14, thickness 3, colour (0, 230, 0).
- CAR->GOAL line: thickness 3, colour (255, 220, 0).
- Labels ``UAV->goal: N m`` and ``CAR->goal: N m``: white with a black outline, top-left.

Levels add marks in this order: ``none`` < ``goal`` < ``car_goal`` < ``car_goal_line`` <
``full`` (full adds the cross and the labels).

Off-image CAR or GOAL: the original clamps the marker to the image border. We clamp the
marker's centre to an inset border (so the whole ring stays visible) and record
``car_in_image`` / ``goal_in_image`` in the :class:`SharedMap`, so a planner can tell a
real position from a border stand-in (see docs/protocol.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from agc_agents.geometry import ground_to_pixel

LEVELS = ("none", "goal", "car_goal", "car_goal_line", "full")

CAR_COLOR = (30, 144, 255)
GOAL_COLOR = (255, 40, 40)
UAV_COLOR = (0, 230, 0)
LINE_COLOR = (255, 220, 0)
TEXT_COLOR = (255, 255, 255)
OUTLINE_COLOR = (0, 0, 0)

REFERENCE_WIDTH = 1280
CAR_RING_RADIUS, CAR_DOT_RADIUS, CAR_THICKNESS = 18, 6, 4
GOAL_RING_RADIUS, GOAL_THICKNESS = 22, 4
CROSS_ARM, CROSS_THICKNESS = 14, 3
LINE_THICKNESS = 3
_FONT = cv2.FONT_HERSHEY_SIMPLEX


def _scaled(value: float, scale: float) -> int:
    return max(1, int(round(value * scale)))


def marker_margin(width: int) -> float:
    """How far inside the border an off-image marker is drawn (the GOAL ring's outer edge)."""
    s = width / REFERENCE_WIDTH
    return float(_scaled(GOAL_RING_RADIUS, s) + _scaled(GOAL_THICKNESS, s))


def clamp_to_image(pixel, image_size, margin: float) -> tuple[tuple[float, float], bool]:
    """``pixel`` clamped to ``[margin, W - 1 - margin] x [margin, H - 1 - margin]``, and
    whether it was inside the image ``[0, W) x [0, H)`` before."""
    w, h = image_size
    u, v = float(pixel[0]), float(pixel[1])
    inside = 0.0 <= u < w and 0.0 <= v < h
    return (min(max(u, margin), w - 1 - margin), min(max(v, margin), h - 1 - margin)), inside


def _text(img: np.ndarray, text: str, org, scale: float, color, thickness: int) -> None:
    # OpenCV 5 draws Hershey text at one weight for every thickness >= 2, so the outline
    # is the text stamped at offsets around the glyphs rather than a thicker stroke.
    r = max(1, thickness)
    for dx in (-r, 0, r):
        for dy in (-r, 0, r):
            if dx or dy:
                o = (org[0] + dx, org[1] + dy)
                cv2.putText(img, text, o, _FONT, scale, OUTLINE_COLOR, thickness, cv2.LINE_AA)
    cv2.putText(img, text, org, _FONT, scale, color, thickness, cv2.LINE_AA)


def annotate(
    image: np.ndarray,
    level: str,
    car_px=None,
    goal_px=None,
    uav_to_goal_m: float | None = None,
    car_to_goal_m: float | None = None,
) -> np.ndarray:
    """A copy of ``image`` (RGB) with the marks of ``level`` drawn.

    ``car_px`` / ``goal_px`` are (u, v) pixels to draw at (already clamped if needed);
    ``None`` skips that mark. Distances label the ``full`` level (skipped when None).
    """
    if level not in LEVELS:
        raise ValueError(f"annotation level must be one of {LEVELS}, got {level!r}")
    out = np.ascontiguousarray(image, dtype=np.uint8).copy()
    if level == "none":
        return out
    h, w = out.shape[:2]
    s = w / REFERENCE_WIDTH
    draw_car = car_px is not None and level in ("car_goal", "car_goal_line", "full")
    draw_goal = goal_px is not None
    car = tuple(int(round(c)) for c in car_px) if car_px is not None else None
    goal = tuple(int(round(c)) for c in goal_px) if goal_px is not None else None
    if draw_car and draw_goal and level in ("car_goal_line", "full"):
        cv2.line(out, car, goal, LINE_COLOR, _scaled(LINE_THICKNESS, s), cv2.LINE_AA)
    if draw_goal:
        r = _scaled(GOAL_RING_RADIUS, s)
        cv2.circle(out, goal, r, GOAL_COLOR, _scaled(GOAL_THICKNESS, s), cv2.LINE_AA)
        _label(out, "GOAL", goal, r, s, GOAL_COLOR)
    if draw_car:
        r = _scaled(CAR_RING_RADIUS, s)
        cv2.circle(out, car, r, CAR_COLOR, _scaled(CAR_THICKNESS, s), cv2.LINE_AA)
        cv2.circle(out, car, _scaled(CAR_DOT_RADIUS, s), CAR_COLOR, -1, cv2.LINE_AA)
        _label(out, "CAR", car, r, s, CAR_COLOR)
    if level == "full":
        cx, cy = w // 2, h // 2
        arm, t = _scaled(CROSS_ARM, s), _scaled(CROSS_THICKNESS, s)
        cv2.line(out, (cx - arm, cy), (cx + arm, cy), UAV_COLOR, t)
        cv2.line(out, (cx, cy - arm), (cx, cy + arm), UAV_COLOR, t)
        lines = []
        if uav_to_goal_m is not None:
            lines.append(f"UAV->goal: {uav_to_goal_m:.0f} m")
        if car_to_goal_m is not None:
            lines.append(f"CAR->goal: {car_to_goal_m:.0f} m")
        fs, ft = 0.8 * s, _scaled(2, s)
        for i, line in enumerate(lines):
            _text(out, line, (_scaled(12, s), _scaled(34 + 32 * i, s)), fs, TEXT_COLOR, ft)
    return out


def _label(img: np.ndarray, text: str, at, radius: int, s: float, color) -> None:
    """The marker's label beside its ring, flipped inwards near the right/top border."""
    fs, ft = 0.8 * s, _scaled(2, s)
    (tw, th), _ = cv2.getTextSize(text, _FONT, fs, ft)
    h, w = img.shape[:2]
    x = at[0] + radius + _scaled(4, s)
    if x + tw >= w:
        x = at[0] - radius - _scaled(4, s) - tw
    y = at[1] - radius
    if y - th < 0:
        y = at[1] + radius + th
    _text(img, text, (int(x), int(y)), fs, color, ft)


@dataclass(frozen=True)
class SharedMap:
    """One map the UAV published.

    Attributes:
        image: the annotated downward image (RGB).
        uav_pose: the UAV's world pose ``(x, y, z, yaw)`` at capture (used to invert).
        capture_time: sim time the image was taken.
        time: sim time it was published.
        level: annotation level.
        car_px, goal_px: where CAR / GOAL are marked (clamped to the inset border when
            off-image); ``car_px`` is ``None`` when no UGV pose was reported.
        car_in_image, goal_in_image: whether the true projection lay inside the image.
        car_xy, goal_xy: the world points that were projected (UGV's report, the GOAL).
        fov_deg, projection: the camera model the pixels use.
    """

    image: np.ndarray
    uav_pose: tuple[float, float, float, float]
    capture_time: float
    time: float
    level: str
    car_px: tuple[float, float] | None
    goal_px: tuple[float, float]
    car_in_image: bool
    goal_in_image: bool
    car_xy: tuple[float, float] | None
    goal_xy: tuple[float, float]
    fov_deg: float
    projection: str

    @property
    def image_size(self) -> tuple[int, int]:
        return int(self.image.shape[1]), int(self.image.shape[0])

    def record(self) -> dict:
        """A JSON-serialisable summary (no image)."""
        return {
            "time": self.time,
            "capture_time": self.capture_time,
            "uav_pose": [float(a) for a in self.uav_pose],
            "car_px": None if self.car_px is None else [float(a) for a in self.car_px],
            "goal_px": [float(a) for a in self.goal_px],
            "car_in_image": self.car_in_image,
            "goal_in_image": self.goal_in_image,
        }


class MapBoard:
    """Where the UAV posts maps and the UGV reads the newest one (the team's shared state)."""

    def __init__(self, keep_images: bool = False):
        self.keep_images = keep_images
        self.latest: SharedMap | None = None
        self.history: list[SharedMap] = []
        self.records: list[dict] = []

    def reset(self) -> None:
        self.latest = None
        self.history = []
        self.records = []

    def publish(self, shared_map: SharedMap) -> None:
        self.latest = shared_map
        self.records.append(shared_map.record())
        if self.keep_images:
            self.history.append(shared_map)

    def newer_than(self, time: float) -> SharedMap | None:
        """The newest map if it was published after ``time``, else None."""
        if self.latest is not None and self.latest.time > time:
            return self.latest
        return None


GOAL_SOURCES = ("episode", "perceived")


class MapPublisher:
    """Annotates the UAV's frames and posts them on a :class:`MapBoard`.

    ``goal_source="episode"`` marks GOAL at the episode's goal coordinate (the original);
    ``"perceived"`` at the UAV's own latest localisation of the target, so nothing drawn
    comes from ground truth (no map is posted before the first localisation).
    """

    def __init__(
        self,
        board: MapBoard,
        level: str = "full",
        goal_source: str = "episode",
        projection: str = "original",
    ):
        if level not in LEVELS:
            raise ValueError(f"annotation level must be one of {LEVELS}, got {level!r}")
        if goal_source not in GOAL_SOURCES:
            raise ValueError(f"goal_source must be one of {GOAL_SOURCES}, got {goal_source!r}")
        self.board = board
        self.level = level
        self.goal_source = goal_source
        self.projection = projection
        self.skipped = 0

    def publish(
        self,
        image: np.ndarray,
        uav_pose,
        fov_deg: float,
        capture_time: float,
        time: float,
        car_xy,
        episode_goal_xy,
        perceived_goal_xy,
    ) -> SharedMap | None:
        """Annotate ``image`` (taken at ``uav_pose``) and post it; None if nothing to mark."""
        goal_xy = episode_goal_xy if self.goal_source == "episode" else perceived_goal_xy
        if goal_xy is None:
            self.skipped += 1
            return None
        size = (int(image.shape[1]), int(image.shape[0]))
        margin = marker_margin(size[0])
        pose = tuple(float(a) for a in uav_pose[:4])
        goal_raw = ground_to_pixel(goal_xy, pose, size, fov_deg, self.projection)[0]
        goal_px, goal_in = clamp_to_image(goal_raw, size, margin)
        car_px, car_in = None, False
        if car_xy is not None:
            car_raw = ground_to_pixel(car_xy, pose, size, fov_deg, self.projection)[0]
            car_px, car_in = clamp_to_image(car_raw, size, margin)
        uav_d = float(np.hypot(goal_xy[0] - pose[0], goal_xy[1] - pose[1]))
        car_d = (
            None
            if car_xy is None
            else float(np.hypot(goal_xy[0] - car_xy[0], goal_xy[1] - car_xy[1]))
        )
        shared = SharedMap(
            image=annotate(image, self.level, car_px, goal_px, uav_d, car_d),
            uav_pose=pose,
            capture_time=float(capture_time),
            time=float(time),
            level=self.level,
            car_px=car_px,
            goal_px=goal_px,
            car_in_image=car_in,
            goal_in_image=goal_in,
            car_xy=None if car_xy is None else (float(car_xy[0]), float(car_xy[1])),
            goal_xy=(float(goal_xy[0]), float(goal_xy[1])),
            fov_deg=float(fov_deg),
            projection=self.projection,
        )
        self.board.publish(shared)
        return shared
