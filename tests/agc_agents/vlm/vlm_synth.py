"""Synthetic top-down town images for the VLM tests (drawn with cv2, RGB).

A street grid of grey asphalt with light sidewalks, building blocks with roofs of mixed
colours (grey among them), tree crowns, parked cars, and trucks drawn as a cab plus a
longer cargo box. Used where simulator renders are not needed; the offline responder
sees nothing but the pixels.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

ASPHALT = (66, 68, 72)
SIDEWALK = (170, 165, 152)
ROOFS = [(150, 150, 150), (128, 96, 80), (170, 160, 140), (110, 112, 118), (160, 120, 100)]
PAINT = {
    "red": (196, 30, 32),
    "blue": (32, 72, 196),
    "green": (34, 136, 58),
    "yellow": (236, 198, 30),
    "white": (236, 236, 234),
    "orange": (240, 126, 22),
    "black": (28, 28, 30),
}


@dataclass
class SynthTown:
    image: np.ndarray
    road: np.ndarray  # bool (H, W): asphalt
    target: tuple[float, float]  # the target truck's centre, pixels
    trucks: list[tuple[float, float, str]] = field(default_factory=list)
    px_per_m: float = 8.0
    road_centres_u: list[float] = field(default_factory=list)
    road_centres_v: list[float] = field(default_factory=list)


def _box(img, cx, cy, length, width, angle_deg, color):
    rect = ((float(cx), float(cy)), (float(length), float(width)), float(angle_deg))
    pts = cv2.boxPoints(rect).astype(np.float32)
    cv2.fillConvexPoly(img, np.round(pts * 4).astype(np.int32), color, cv2.LINE_AA, shift=2)


def draw_truck(img, cx, cy, ppm, horizontal, color):
    """A 5.3 m x 2.3 m truck: a cab (1.5 m) and a cargo box, a dark seam between."""
    length, width = 5.3 * ppm, 2.3 * ppm
    dark = tuple(int(c * 0.7) for c in color)
    if horizontal:
        _box(img, cx, cy, length, width, 0, color)
        x = cx + length / 2 - 1.5 * ppm
        cv2.line(
            img,
            (int(x), int(cy - width / 2)),
            (int(x), int(cy + width / 2)),
            dark,
            max(1, int(0.15 * ppm)),
        )
    else:
        _box(img, cx, cy, width, length, 0, color)
        y = cy - length / 2 + 1.5 * ppm
        cv2.line(
            img,
            (int(cx - width / 2), int(y)),
            (int(cx + width / 2), int(y)),
            dark,
            max(1, int(0.15 * ppm)),
        )


def town(
    seed: int = 0,
    px_per_m: float = 8.0,
    size: tuple[int, int] = (1280, 960),
    target_color: str = "red",
    same_color_distractors: int = 0,
    other_trucks: int = 2,
    cars: int = 8,
    noise: float = 4.0,
) -> SynthTown:
    """A street grid with a target truck on a road, and distractors."""
    rng = np.random.default_rng(seed)
    w, h = size
    img = np.zeros((h, w, 3), np.uint8)
    img[:] = SIDEWALK
    road = np.zeros((h, w), bool)
    lane = 7.0 * px_per_m  # road width
    walk = 3.0 * px_per_m
    block = 45.0 * px_per_m
    off_u = rng.uniform(0, block)
    off_v = rng.uniform(0, block)
    us = [off_u + k * (block + lane) for k in range(-1, int(w / block) + 2)]
    vs = [off_v + k * (block + lane) for k in range(-1, int(h / block) + 2)]
    us = [u for u in us if -lane < u < w + lane]
    vs = [v for v in vs if -lane < v < h + lane]
    # Building blocks between roads.
    for i in range(len(us) - 1):
        for j in range(len(vs) - 1):
            x0, x1 = int(us[i] + lane / 2 + walk), int(us[i + 1] - lane / 2 - walk)
            y0, y1 = int(vs[j] + lane / 2 + walk), int(vs[j + 1] - lane / 2 - walk)
            if x1 - x0 < 4 or y1 - y0 < 4:
                continue
            if rng.random() < 0.25:  # a park with trees
                cv2.rectangle(img, (x0, y0), (x1, y1), (84, 128, 58), -1)
                for _ in range(6):
                    c = (int(rng.uniform(x0, x1)), int(rng.uniform(y0, y1)))
                    cv2.circle(img, c, int(rng.uniform(2.0, 3.5) * px_per_m), (58, 104, 46), -1)
                continue
            # Two buildings per block.
            xm = int(rng.uniform(0.35, 0.65) * (x1 - x0)) + x0
            for a, b in ((x0, xm - 2), (xm + 2, x1)):
                roof = ROOFS[int(rng.integers(len(ROOFS)))]
                cv2.rectangle(img, (a, y0), (b, y1), roof, -1)
    for u in us:
        cv2.rectangle(img, (int(u - lane / 2), 0), (int(u + lane / 2), h), ASPHALT, -1)
        road[:, max(0, int(u - lane / 2)) : max(0, int(u + lane / 2))] = True
    for v in vs:
        cv2.rectangle(img, (0, int(v - lane / 2)), (w, int(v + lane / 2)), ASPHALT, -1)
        road[max(0, int(v - lane / 2)) : max(0, int(v + lane / 2)), :] = True
    # Dashed centre lines.
    dash = int(3 * px_per_m)
    for u in us:
        for y in range(0, h, 2 * dash):
            cv2.line(
                img, (int(u), y), (int(u), y + dash), (232, 232, 226), max(1, int(0.15 * px_per_m))
            )
    for v in vs:
        for x in range(0, w, 2 * dash):
            cv2.line(
                img, (x, int(v)), (x + dash, int(v)), (232, 232, 226), max(1, int(0.15 * px_per_m))
            )

    def spot_on_road(margin: float = 60.0):
        for _ in range(200):
            if rng.random() < 0.5:
                u = us[int(rng.integers(len(us)))] + rng.choice([-1, 1]) * lane * 0.22
                v = rng.uniform(margin, h - margin)
                horizontal = False
            else:
                v = vs[int(rng.integers(len(vs)))] + rng.choice([-1, 1]) * lane * 0.22
                u = rng.uniform(margin, w - margin)
                horizontal = True
            if margin <= u <= w - margin and margin <= v <= h - margin:
                # Keep vehicles out of intersections.
                if min(abs(u - x) for x in us) < lane and min(abs(v - y) for y in vs) < lane:
                    continue
                return u, v, horizontal
        return w / 2, h / 2, True

    trucks = []
    tu, tv, th = spot_on_road()
    draw_truck(img, tu, tv, px_per_m, th, PAINT[target_color])
    trucks.append((tu, tv, target_color))
    others = [c for c in PAINT if c != target_color]
    for k in range(same_color_distractors + other_trucks):
        col = target_color if k < same_color_distractors else others[int(rng.integers(len(others)))]
        u, v, hz = spot_on_road()
        if min(np.hypot(u - a, v - b) for a, b, _ in trucks) < 8 * px_per_m:
            continue
        draw_truck(img, u, v, px_per_m, hz, PAINT[col])
        trucks.append((u, v, col))
    for _ in range(cars):
        u, v, hz = spot_on_road()
        if min(np.hypot(u - a, v - b) for a, b, _ in trucks) < 8 * px_per_m:
            continue
        col = PAINT[list(PAINT)[int(rng.integers(len(PAINT)))]]
        length, width = 4.2 * px_per_m, 1.8 * px_per_m
        _box(img, u, v, *((length, width) if hz else (width, length)), 0, col)
    if noise > 0:
        img = np.clip(img + rng.normal(0, noise, img.shape), 0, 255).astype(np.uint8)
    return SynthTown(img, road, (tu, tv), trucks, px_per_m, us, vs)
