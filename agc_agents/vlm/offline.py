"""The offline responder: answers every task from the image and the prompt text alone.

It is handed exactly what a remote model is handed (a prompt string and RGB images) and
answers with classical vision; it never reads simulator state. Each task:

- ``locate`` / ``locate_planar``: colour segmentation of the vehicle colour the
  instruction names (any saturated or very light/dark vehicle-like blob when the prompt
  carries no instruction), then shape checks: a vehicle seen from above is a filled
  rectangle about 2.3 times as long as wide, standing on asphalt; trucks are the largest
  such blobs (the cab / cargo-box split is not resolved at the altitudes flown). The
  best-scoring blob's centre is the point.

  Height rule (``locate`` only): 3D-SPF succeeds only when the drone gets within a few
  metres of the target in 3D, so it must descend onto a target it has found. Nothing
  found: ``+1`` (climb to see more). Found: ``-1`` (descend) until the target's length
  reaches :attr:`OfflineConfig.hold_fraction` of the image width (about 4 m above a
  5.3 m truck with a 108 deg lens, below the drone's altitude floor, so in practice
  "always descend when the truck is visible", as the released prompt asked), then
  ``0`` (hold). A small target gives ``-1`` even
  when other candidates look alike: coming closer resolves them.
- ``plan_path``: CAR (blue ring and dot) and GOAL (red ring) from the image, or from the
  pixels the prompt states; a road mask from asphalt colours (dark, unsaturated, not
  warm) and texture (flat-painted grey roofs excluded), drawn marks filled in from the
  road around them, restricted to the road region connected to CAR; a cost of
  ``1 + k / clearance`` (distance transform) so routes keep to road centres; the exact
  minimum-cost route on a downsampled grid; simplified to exactly ``n`` waypoints (first
  CAR, last GOAL, corners kept).
- ``drive_fpv``: the share of road-coloured pixels in the lower left, centre and right
  of the forward image, and the goal bearing the prompt states, pick a primitive.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import time
from dataclasses import dataclass

import cv2
import numpy as np

from agc_agents.vlm.asphalt import AsphaltModel, asphalt_mask, estimate_asphalt, local_light
from agc_agents.vlm.parsing import parse_reply
from agc_agents.vlm.patch_planner import PatchConfig, patch_route
from agc_agents.vlm.photometric import Photometric, PhotometricConfig, asphalt_gains, estimate
from agc_agents.vlm.polyline import simplify
from agc_agents.vlm.prompts import PromptInfo, parse_prompt
from agc_agents.vlm.sampling import request_rng, sample_index
from agc_agents.vlm.stats import estimate_prompt_tokens, estimate_text_tokens
from agc_agents.vlm.types import TASKS, VLMError, VLMReply

# Marker colours of the shared map (contracts), RGB.
_CAR_RGB = (30, 144, 255)
_GOAL_RGB = (255, 40, 40)


PLANNERS = ("exact", "patch")


@dataclass(frozen=True)
class OfflineConfig:
    """Tunables of the offline responder.

    Attributes:
        locate_width: images are downscaled to about this width for locating.
        plan_width: grid width of the route search.
        hold_fraction: target length / image width at which ``locate`` stops descending.
        clearance_gain: ``k`` in the route cost ``1 + k / clearance`` (grid cells).
        offroad_cost: cost per cell off the road mask (keeps a route possible when the
            mask is broken, but only as a last resort).
        diagonal: 8-connected routes (diagonal steps); False: 4-connected, faster.
        planner: how ``plan_path`` finds its route: ``exact`` (the minimum-cost route over
            the road mask, which no VLM computes) or ``patch`` (a VLM's limits: the map
            seen as patches, a route decoded patch by patch; :mod:`agc_agents.vlm.patch_planner`).
        patch: the ``patch`` planner's settings.
        normalize: undo the camera's condition (noise, haze, white balance, exposure)
            estimated from the image before reading colours
            (:mod:`agc_agents.vlm.photometric`); False reads the pixels as they come.
        photometric: the estimator's tolerances.
    """

    locate_width: int = 640
    plan_width: int = 256
    hold_fraction: float = 0.5
    clearance_gain: float = 4.0
    offroad_cost: float = 60.0
    diagonal: bool = False
    planner: str = "exact"
    patch: PatchConfig = dataclasses.field(default_factory=PatchConfig)
    normalize: bool = True
    photometric: PhotometricConfig = dataclasses.field(default_factory=PhotometricConfig)

    def __post_init__(self):
        if self.planner not in PLANNERS:
            raise ValueError(f"planner must be one of {PLANNERS}, got {self.planner!r}")

    def camera(self, image: np.ndarray) -> Photometric:
        """The correction this responder applies to ``image`` (identity if off)."""
        return estimate(image, self.photometric) if self.normalize else Photometric()


# -- colour words -> HSV masks ------------------------------------------------------------
# OpenCV HSV: H in [0, 180), S and V in [0, 255].
def color_mask(
    hsv: np.ndarray,
    color: str,
    rgb: np.ndarray | None = None,
    light: np.ndarray | float | None = None,
) -> np.ndarray:
    """Pixels whose colour a person would call ``color`` (canonical colour word).

    Silver is told from pale paving by its cool cast (blue above red), which needs
    ``rgb``. ``light`` (0-1, a map or one value: how lit the place is, see
    :func:`~agc_agents.vlm.asphalt.local_light`) makes the rules shadow-invariant:
    brightness is judged relative to it, and shade's bluer cast is tolerated. Black is
    judged on the brightness seen (it reflects almost nothing, lit or not; and a black
    vehicle darkens the road light is read from). Only the asked colour's mask is computed.
    """
    rule = _COLOR_RULES.get(color)
    if rule is None:
        raise ValueError(f"unknown colour {color!r}")
    h, s, v = hsv[..., 0], hsv[..., 1], hsv[..., 2]
    v_seen = v
    if light is not None:
        lit = np.clip(np.asarray(light, np.float32), 0.3, 1.0)
        v = np.minimum(v.astype(np.float32) / lit, 255.0)
        s = s.astype(np.float32) - 40.0 * (1.0 - lit)  # sky-lit shade is bluer
    return rule(h, s, v, v_seen, rgb)


def _cool(rgb: np.ndarray | None):
    return True if rgb is None else rgb[..., 2].astype(np.int16) >= rgb[..., 0] + 8


_COLOR_RULES = {
    "red": lambda h, s, v, v_seen, rgb: ((h <= 7) | (h >= 170)) & (s >= 150) & (v >= 80),
    "orange": lambda h, s, v, v_seen, rgb: (h >= 8) & (h <= 19) & (s >= 150) & (v >= 150),
    "brown": lambda h, s, v, v_seen, rgb: (h >= 5) & (h <= 22) & (s >= 90) & (v >= 45) & (v < 145),
    "yellow": lambda h, s, v, v_seen, rgb: (h >= 20) & (h <= 34) & (s >= 130) & (v >= 130),
    "green": lambda h, s, v, v_seen, rgb: (h >= 58) & (h <= 82) & (s >= 110) & (v >= 60),
    "cyan": lambda h, s, v, v_seen, rgb: (h >= 86) & (h <= 100) & (s >= 100) & (v >= 80),
    "blue": lambda h, s, v, v_seen, rgb: (h >= 100) & (h <= 128) & (s >= 130) & (v >= 60),
    "purple": lambda h, s, v, v_seen, rgb: (h >= 129) & (h <= 160) & (s >= 80) & (v >= 50),
    "pink": lambda h, s, v, v_seen, rgb: (
        (h >= 150) & (h <= 178) & (s >= 40) & (s < 150) & (v >= 150)
    ),
    "beige": lambda h, s, v, v_seen, rgb: (
        (h >= 12) & (h <= 30) & (s >= 30) & (s < 100) & (v >= 160)
    ),
    "white": lambda h, s, v, v_seen, rgb: (s <= 30) & (v >= 205),
    "silver": lambda h, s, v, v_seen, rgb: (s <= 40) & (v >= 140) & (v < 210) & _cool(rgb),
    "grey": lambda h, s, v, v_seen, rgb: (s <= 30) & (v >= 80) & (v < 140),
    "black": lambda h, s, v, v_seen, rgb: v_seen < 37,  # black in sun and shade alike
}
"""Each colour word's mask over the H, S, V planes (OpenCV ranges; S and V relative to the
light), V as seen, and the RGB image."""


_ANY_VEHICLE_COLORS = ("red", "orange", "yellow", "green", "blue", "purple", "white", "black")


@dataclass
class Candidate:
    """A vehicle-like blob: centre (full-resolution pixels), size, score."""

    u: float
    v: float
    length: float
    width: float
    score: float
    color: str
    shape: float = 1.0


def _resize(img: np.ndarray, width: int) -> tuple[np.ndarray, float]:
    h, w = img.shape[:2]
    if w <= width:
        return img, 1.0
    scale = w / width
    out = cv2.resize(img, (width, max(1, round(h / scale))), interpolation=cv2.INTER_AREA)
    return out, w / out.shape[1]


def _blobs(
    hsv: np.ndarray,
    rgb: np.ndarray,
    road: np.ndarray,
    color: str,
    scale: float,
    w_img: int,
    light: np.ndarray | None = None,
) -> list[Candidate]:
    """Vehicle-shaped blobs of one colour standing on asphalt (working-scale image)."""
    hs, ws = hsv.shape[:2]
    mask = color_mask(hsv, color, rgb, light).astype(np.uint8)
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((2, 2), np.uint8))
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
    n, labels, stats, cent = cv2.connectedComponentsWithStats(mask, connectivity=8)
    out = []
    for i in range(1, n):
        area = stats[i, cv2.CC_STAT_AREA]
        if area < 10:
            continue
        bw, bh = stats[i, cv2.CC_STAT_WIDTH], stats[i, cv2.CC_STAT_HEIGHT]
        if max(bw, bh) * scale > 0.6 * w_img:
            continue
        x0, y0 = stats[i, cv2.CC_STAT_LEFT], stats[i, cv2.CC_STAT_TOP]
        sub = (labels[y0 : y0 + bh, x0 : x0 + bw] == i).astype(np.uint8)
        (_, _), (rw, rh), _ = cv2.minAreaRect(cv2.findNonZero(sub))
        length, width = max(rw, rh) + 1.0, min(rw, rh) + 1.0
        aspect = length / width
        fill = area / (length * width)
        if fill < 0.45 or not 1.15 <= aspect <= 4.0:
            continue
        # The band around the blob: how much of it is road.
        pad = max(2, int(round(0.6 * width)))
        xa, ya = max(0, x0 - pad), max(0, y0 - pad)
        xb, yb = min(ws, x0 + bw + pad), min(hs, y0 + bh + pad)
        blob = np.zeros((yb - ya, xb - xa), np.uint8)
        blob[y0 - ya : y0 - ya + bh, x0 - xa : x0 - xa + bw] = sub
        ring = cv2.dilate(blob, np.ones((2 * pad + 1, 2 * pad + 1), np.uint8)) > blob
        on_road = float(road[ya:yb, xa:xb][ring].mean()) if ring.any() else 0.0
        if on_road < 0.25:
            continue
        # Oblique views show a side face too: trucks look wider, so a broad prior.
        shape = fill * math.exp(-((math.log(aspect / 2.3)) ** 2) / (2 * 0.45**2))
        out.append(
            Candidate(
                u=(cent[i, 0] + 0.5) * scale,
                v=(cent[i, 1] + 0.5) * scale,
                length=length * scale,
                width=width * scale,
                score=shape * min(1.0, on_road / 0.6),
                color=color,
                shape=shape,
            )
        )
    return out


@dataclass
class LocateView:
    """What ``locate`` reads an image as: the camera correction, the corrected image at
    the working scale (``scale`` full-resolution pixels per pixel) and its HSV planes,
    the asphalt model and road mask, and how lit each place is (None: nowhere in shade)."""

    photo: Photometric
    rgb: np.ndarray
    scale: float
    hsv: np.ndarray
    asphalt: AsphaltModel
    road: np.ndarray
    light: np.ndarray | None


def corrected(
    image: np.ndarray, width: int, cfg: OfflineConfig, by_road: bool = True
) -> tuple[Photometric, np.ndarray, float, AsphaltModel]:
    """``image`` as the colour rules read it: downscaled to about ``width`` (``scale``
    full-resolution pixels per pixel), the camera's condition undone, then (``by_road``)
    the road's own reading of the light (:func:`~agc_agents.vlm.photometric.asphalt_gains`).
    Returns the correction (for crops of ``image``), the corrected copy, ``scale`` and
    its asphalt model."""
    photo = cfg.camera(image)
    small, scale = _resize(image, width)
    small = photo.apply(small, scale)
    asphalt = estimate_asphalt(_resize(small, 320)[0])
    gains = None
    if by_road and cfg.normalize:
        gains = asphalt_gains(small, asphalt, photo.haze, cfg.photometric)
    if gains is not None:
        photo = photo.with_gains(gains)
        small = Photometric(gains=tuple(float(g) for g in gains)).apply(small)
        asphalt = estimate_asphalt(_resize(small, 320)[0])
    return photo, small, scale, asphalt


def locate_view(image: np.ndarray, cfg: OfflineConfig) -> LocateView:
    """The :class:`LocateView` of ``image`` (uint8 RGB, full resolution)."""
    photo, small, scale, asphalt = corrected(image, cfg.locate_width, cfg)
    hsv = cv2.cvtColor(small, cv2.COLOR_RGB2HSV)
    road = road_mask(small, model=asphalt)
    light = local_light(small, road, asphalt.value if asphalt.found else 0.0)
    if light.min() >= 1.0:
        light = None  # nowhere in shade: the plain rules
    return LocateView(photo, small, scale, hsv, asphalt, road, light)


def find_vehicles(
    image: np.ndarray, colors: tuple[str, ...], cfg: OfflineConfig
) -> list[Candidate]:
    """Vehicle-like blobs of ``colors`` (all vehicle colours if empty), best first.

    A blob must be a filled rectangle (aspect 1.15-4, fill >= 0.45) standing on asphalt
    (a band around it mostly road-coloured: this rejects roofs and walls of the same
    colour at any scale). The image's scale is unknown (the prompt need not state the
    altitude), so size is relative: larger vehicle-shaped blobs score higher, as trucks
    are the largest vehicles.
    """
    view = locate_view(image, cfg)
    scale, light = view.scale, view.light
    w_img = image.shape[1]
    wanted = colors or _ANY_VEHICLE_COLORS
    by_color = {c: _blobs(view.hsv, view.rgb, view.road, c, scale, w_img, light) for c in wanted}
    cands = [c for blobs in by_color.values() for c in blobs]
    if not cands:
        return []
    if scale > 1.0:
        for c in cands:
            if c.length / scale < 24:  # small at the working scale: measure at full size
                lit = None
                if light is not None:
                    row = min(int(c.v / scale), light.shape[0] - 1)
                    lit = float(light[row, min(int(c.u / scale), light.shape[1] - 1)])
                _refine(image, c, view.photo, lit)
    # Trucks are the largest vehicles: weigh by area relative to the largest clearly
    # vehicle-shaped blob (not a roof that slipped in), softly (a car is ~0.6 of a truck).
    shaped = [c.length * c.width for c in cands if c.shape >= 0.5] or [
        c.length * c.width for c in cands
    ]
    amax = max(shaped)
    for c in cands:
        c.score *= min(1.0, c.length * c.width / amax) ** 0.8
    cands.sort(key=lambda c: -c.score)
    return cands


def _refine(
    image: np.ndarray,
    c: Candidate,
    photo: Photometric | None = None,
    light: float | None = None,
) -> None:
    """Re-measure a small candidate's centre and size on the full-resolution image."""
    h, w = image.shape[:2]
    r = int(c.length) + 4
    x0, y0 = max(0, int(c.u) - r), max(0, int(c.v) - r)
    x1, y1 = min(w, int(c.u) + r + 1), min(h, int(c.v) + r + 1)
    crop = image[y0:y1, x0:x1]
    if photo is not None:
        crop = photo.apply(crop)
    hsv = cv2.cvtColor(crop, cv2.COLOR_RGB2HSV)
    mask = color_mask(hsv, c.color, crop, light).astype(np.uint8)
    n, labels, stats, cent = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if n < 2:
        return
    d = np.hypot(cent[1:, 0] + x0 - c.u, cent[1:, 1] + y0 - c.v)
    i = 1 + int(np.argmin(d - 0.05 * stats[1:, cv2.CC_STAT_AREA]))
    pts = cv2.findNonZero((labels == i).astype(np.uint8))
    (_, _), (rw, rh), _ = cv2.minAreaRect(pts)
    length, width = max(rw, rh) + 1.0, min(rw, rh) + 1.0
    if length < 0.5 * c.length or length > 2.0 * c.length:
        return
    c.u, c.v = float(cent[i, 0] + x0 + 0.5), float(cent[i, 1] + y0 + 0.5)
    c.length, c.width = float(length), float(width)


def height_command(cands: list[Candidate], image_width: int, cfg: OfflineConfig) -> int:
    """The height rule of the module docstring: +1 none, -1 small or ambiguous, 0 large."""
    if not cands:
        return 1
    best = cands[0]
    if best.length >= cfg.hold_fraction * image_width:
        return 0
    return -1


# -- road mask and route ------------------------------------------------------------------
def road_mask(
    rgb: np.ndarray, hsv: np.ndarray | None = None, model: AsphaltModel | None = None
) -> np.ndarray:
    """Asphalt, as uint8 0/1: the pixels of the asphalt model estimated from this image
    (``model``, else :func:`~agc_agents.vlm.asphalt.estimate_asphalt` of it: its
    chromaticity, from shadowed to bright). ``hsv`` is accepted and not needed."""
    if model is None:
        model = estimate_asphalt(_resize(rgb, 320)[0])
    return asphalt_mask(rgb, model)


def flat_mask(
    image: np.ndarray, size: tuple[int, int], photo: Photometric | None = None
) -> np.ndarray:
    """Untextured pixels (local grey-level std < 0.6 at half resolution), at ``size``;
    ``photo`` corrects the image first (its denoising keeps noise from passing for
    texture)."""
    half, k = _resize(image, max(2, image.shape[1] // 2))
    if photo is not None:
        half = photo.apply(half, k)
    g = cv2.cvtColor(half, cv2.COLOR_RGB2GRAY).astype(np.float32)
    m = cv2.blur(g, (5, 5))
    var = cv2.blur(g * g, (5, 5)) - m * m
    flat = (var < 0.36).astype(np.float32)
    return cv2.resize(flat, size, interpolation=cv2.INTER_AREA) > 0.5


def _marker_masks(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r = rgb[..., 0].astype(np.int16)
    g = rgb[..., 1].astype(np.int16)
    b = rgb[..., 2].astype(np.int16)
    car = (b >= 200) & (r <= 110) & (g >= 95) & (g <= 200)
    goal = (r >= 210) & (g <= 120) & (b <= 120) & (r - g >= 120)
    # Yellow line, green cross, white/black text: any strongly saturated bright mark.
    line = (r >= 200) & (g >= 170) & (b <= 90)
    cross = (g >= 190) & (r <= 90) & (b <= 90)
    marks = car | goal | line | cross
    return car.astype(np.uint8), goal.astype(np.uint8), marks.astype(np.uint8)


def find_car_marker(car_mask: np.ndarray) -> tuple[float, float] | None:
    """The CAR marker's centre: the thickest blue blob (the filled dot)."""
    if car_mask.sum() < 6:
        return None
    dist = cv2.distanceTransform(car_mask, cv2.DIST_L2, 3)
    _, dmax, _, loc = cv2.minMaxLoc(dist)
    if dmax < 1.5:
        return None
    # Centre of the dot: centroid of the pixels near the maximum.
    ys, xs = np.nonzero(dist >= 0.7 * dmax)
    near = (np.abs(xs - loc[0]) <= 3 * dmax) & (np.abs(ys - loc[1]) <= 3 * dmax)
    return float(xs[near].mean() + 0.5), float(ys[near].mean() + 0.5)


def find_goal_marker(goal_mask: np.ndarray, ring_radius: float) -> tuple[float, float] | None:
    """The GOAL ring's centre: the red component closest to a ring of ``ring_radius``."""
    n, labels, stats, cent = cv2.connectedComponentsWithStats(goal_mask, connectivity=8)
    best, best_err = None, 0.6
    for i in range(1, n):
        bw, bh = stats[i, cv2.CC_STAT_WIDTH], stats[i, cv2.CC_STAT_HEIGHT]
        if stats[i, cv2.CC_STAT_AREA] < 8:
            continue
        d = 0.5 * (bw + bh)
        err = abs(d / (2 * ring_radius) - 1.0) + abs(bw - bh) / max(bw, bh)
        if err < best_err:
            x0, y0 = stats[i, cv2.CC_STAT_LEFT], stats[i, cv2.CC_STAT_TOP]
            best, best_err = (x0 + bw / 2.0, y0 + bh / 2.0), err
    return best


def _sweep_min(d: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Exact 1-D relaxation along axis 1, left to right: d[i] = min_j (d[j] + sum c(j..i]).

    With S the running sum of c, d_new = S + running_min(d - S).
    """
    s = np.cumsum(c, axis=1)
    return np.minimum(d, s + np.minimum.accumulate(d - s, axis=1))


@functools.lru_cache(maxsize=8)
def _diagonals(h: int, w: int, anti: bool) -> tuple[np.ndarray, np.ndarray]:
    """Flat indices laying the (anti-)diagonals of an (h, w) grid out as columns of an
    (h, w + h - 1) array, and the mask of the entries that are real cells."""
    r = np.arange(h)[:, None]
    k = np.arange(w + h - 1)[None, :]
    cols = k - r if anti else k - (h - 1) + r
    valid = (cols >= 0) & (cols < w)
    return (r * w + np.clip(cols, 0, w - 1)).astype(np.intp), valid


def _sweep_diagonal(d: np.ndarray, cost: np.ndarray, anti: bool) -> np.ndarray:
    """Both directions of exact relaxation along every (anti-)diagonal; steps cost
    sqrt(2) x the entered cell."""
    h, w = d.shape
    idx, valid = _diagonals(h, w, anti)
    ds = np.where(valid, d.ravel()[idx], np.inf).T
    cs = np.where(valid, cost.ravel()[idx] * np.float32(math.sqrt(2.0)), 0.0).T
    ds = _sweep_min(ds, cs)
    ds = _sweep_min(ds[:, ::-1], cs[:, ::-1])[:, ::-1]
    out = d.copy().ravel()
    sel = valid.T
    flat = idx.T[sel]
    out[flat] = np.minimum(out[flat], ds[sel])
    return out.reshape(h, w)


def cost_to_go(
    cost: np.ndarray,
    target: tuple[int, int],
    start: tuple[int, int] | None = None,
    max_iter: int = 60,
    diagonal: bool = True,
) -> np.ndarray:
    """Minimum 8-connected path cost from ``target`` (row, col) to every cell, where
    entering a cell costs ``cost`` there (times sqrt(2) diagonally). Alternating exact
    sweeps along rows, columns and both diagonals; each pass adds one more change of
    direction, so a route with k turns is exact after k + 1 passes. With ``start`` given,
    stops once the value at ``start`` held for two passes (the field is then an upper
    bound elsewhere, and descending it still reaches ``target``).
    """
    cost = cost.astype(np.float32)
    d = np.full(cost.shape, np.inf, np.float32)
    d[target] = 0.0
    cost_t = np.ascontiguousarray(cost.T)
    last, same = np.inf, 0
    for _ in range(max_iter):
        prev = d
        d = _sweep_min(d, cost)
        d = _sweep_min(d[:, ::-1], cost[:, ::-1])[:, ::-1]
        dt = np.ascontiguousarray(d.T)
        dt = _sweep_min(dt, cost_t)
        dt = _sweep_min(dt[:, ::-1], cost_t[:, ::-1])[:, ::-1]
        d = np.ascontiguousarray(dt.T)
        if diagonal:
            d = _sweep_diagonal(d, cost, anti=False)
            d = _sweep_diagonal(d, cost, anti=True)
        if start is not None:
            cur = float(d[start])
            # Sums are formed in different orders each pass: compare with a tolerance.
            close = math.isfinite(cur) and abs(cur - last) <= 2e-3 * max(cur, 1.0)
            same = same + 1 if close else 0
            last = cur
            if same >= 2:
                break
        elif np.allclose(d, prev, rtol=1e-4, atol=1e-3):
            break
    return d


_STEPS8 = tuple((dr, dc, math.hypot(dr, dc)) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc)
_STEPS4 = tuple(s for s in _STEPS8 if 0 in s[:2])


def descend(
    d: np.ndarray, cost: np.ndarray, start: tuple[int, int], diagonal: bool = True
) -> list[tuple[int, int]]:
    """The cell path from ``start`` down the cost-to-go field to its zero: each step goes
    to the neighbour it was reached from (the one minimising ``d[nb] + step cost``);
    ``diagonal`` must match the field's connectivity."""
    h, w = d.shape
    r, c = start
    path = [(r, c)]
    steps = _STEPS8 if diagonal else _STEPS4
    for _ in range(h * w):
        if d[r, c] == 0.0:
            break
        best, nxt = math.inf, None
        for dr, dc, length in steps:
            rr, cc = r + dr, c + dc
            if 0 <= rr < h and 0 <= cc < w and d[rr, cc] < d[r, c]:
                val = d[rr, cc] + cost[r, c] * length
                if val < best:
                    best, nxt = val, (rr, cc)
        if nxt is None:
            break
        r, c = nxt
        path.append(nxt)
    return path


def map_road(
    image: np.ndarray, cfg: OfflineConfig, marks: np.ndarray | None = None
) -> tuple[np.ndarray, float]:
    """The road mask of a shared map at ``cfg.plan_width`` (uint8 0/1) and its scale
    (full-resolution pixels per cell): asphalt of the image's own model, untextured
    paint removed, drawn ``marks`` filled in from the road around them."""
    # The road's reading of the light is not applied here: the mask is relative to the
    # model already, and on the robustness frames the extra correction moved no route
    # onto the road (docs/vlm.md).
    photo, small, scale, asphalt = corrected(image, cfg.plan_width, cfg, by_road=False)
    h, w = small.shape[:2]
    road = road_mask(small, model=asphalt)
    # Roofs can be asphalt-grey, but they are flat paint; asphalt is textured.
    road[flat_mask(image, (w, h), photo)] = 0
    if marks is not None:
        mk = cv2.resize(marks, (w, h), interpolation=cv2.INTER_AREA) > 0
        mk = cv2.dilate(mk.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        road[mk] = 0
        # A mark covers whatever is under it: call it road where road surrounds it.
        closed = cv2.morphologyEx(road, cv2.MORPH_CLOSE, np.ones((7, 7), np.uint8))
        road[mk] = closed[mk]
    # Lane markings and crosswalk stripes are thin: close them into the road.
    road = cv2.morphologyEx(road, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
    road = cv2.morphologyEx(road, cv2.MORPH_OPEN, np.ones((2, 2), np.uint8))
    return road, scale


def plan_route(
    image: np.ndarray,
    car_px: tuple[float, float],
    goal_px: tuple[float, float],
    n: int,
    cfg: OfflineConfig,
    marks: np.ndarray | None = None,
) -> np.ndarray:
    """``n`` waypoints (full-resolution pixels) from ``car_px`` to ``goal_px`` on roads:
    the exact minimum-cost route over the road mask (``offline.planner=exact``)."""
    road, scale = map_road(image, cfg, marks)
    h, w = road.shape[:2]

    def cell(p: tuple[float, float]) -> tuple[int, int]:
        return (
            int(min(max(p[1] / scale, 0), h - 1)),
            int(min(max(p[0] / scale, 0), w - 1)),
        )

    def snap(rc: tuple[int, int], allowed: np.ndarray) -> tuple[int, int] | None:
        ys, xs = np.nonzero(allowed)
        if len(ys) == 0:
            return None
        k = int(np.argmin((ys - rc[0]) ** 2 + (xs - rc[1]) ** 2))
        return int(ys[k]), int(xs[k])

    car_c, goal_c = cell(car_px), cell(goal_px)
    n_lab, labels = cv2.connectedComponents(road, connectivity=8)
    start = snap(car_c, road > 0)
    if start is None:
        region = np.ones((h, w), bool)
        start, end = car_c, goal_c
    else:
        region = labels == labels[start]
        end = snap(goal_c, region)
    clearance = cv2.distanceTransform(region.astype(np.uint8), cv2.DIST_L2, 3)
    # Road centres are cheap, kerbs and narrow strips (grey fringes at building edges) dear.
    gain = cfg.clearance_gain / np.maximum(clearance, 0.5)
    cost = np.where(region, 1.0 + gain, cfg.offroad_cost)
    d = cost_to_go(cost, end, start, diagonal=cfg.diagonal)
    cells = descend(d, cost, start, diagonal=cfg.diagonal)
    dense = [(float(car_px[0]), float(car_px[1]))]
    dense += [((c + 0.5) * scale, (r + 0.5) * scale) for r, c in cells]
    dense.append((float(goal_px[0]), float(goal_px[1])))
    pts = np.asarray(dense)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-6])
    out = simplify(pts[keep], n)
    out[0], out[-1] = car_px, goal_px
    return out


# -- first-person driving -----------------------------------------------------------------
def free_space(image: np.ndarray) -> tuple[float, float, float]:
    """Shares of road-coloured pixels in the lower left, centre and right of a forward
    image (the band from 55 % to 95 % of the height)."""
    small, _ = _resize(image, 240)
    h, w = small.shape[:2]
    band = road_mask(small[int(0.55 * h) : int(0.95 * h)])
    thirds = np.array_split(band, 3, axis=1)
    return tuple(float(t.mean()) if t.size else 0.0 for t in thirds)  # type: ignore[return-value]


def drive_action(
    free: tuple[float, float, float], distance_m: float | None, bearing_deg: float | None
) -> str:
    """A primitive from free space and the goal bearing (positive = left)."""
    left, centre, right = free
    if distance_m is not None and distance_m < 2.0:
        return "stop"
    b = 0.0 if bearing_deg is None else (bearing_deg + 180.0) % 360.0 - 180.0
    if abs(b) > 150.0:
        want = "reverse"
    elif b >= 120.0:
        want = "reverse_left"
    elif b <= -120.0:
        want = "reverse_right"
    elif b >= 30.0:
        want = "forward_left"
    elif b <= -30.0:
        want = "forward_right"
    else:
        want = "forward"
    open_ = 0.35
    if want.startswith("reverse"):
        return want
    share = {"forward": centre, "forward_left": left, "forward_right": right}
    if share[want] >= open_ and centre >= 0.2:
        return want
    # Blocked: the freest forward option if any is open, else back off away from the goal.
    best = max(share, key=lambda k: share[k])
    if share[best] >= open_:
        return best
    return "reverse_right" if b >= 0 else "reverse_left"


# -- the responder ------------------------------------------------------------------------
class OfflineVLM:
    """The offline perception responder, a :class:`~agc_agents.vlm.types.VLMClient`.

    :meth:`respond` returns the reply text a model would send; :meth:`query` parses it
    like any other backend's reply. ``temperature`` (the protocol's 0.1) makes it sample
    among its scored candidate answers from the request's seed
    (:mod:`agc_agents.vlm.sampling`); 0 is greedy. ``planner`` and ``patch_px``
    override the config's (``--set vlm.planner=patch --set vlm.patch_px=14``).
    """

    def __init__(
        self,
        config: OfflineConfig | None = None,
        model: str = "agc-offline",
        temperature: float = 0.1,
        planner: str | None = None,
        patch_px: int | None = None,
    ):
        if not 0.0 <= float(temperature) <= 2.0:
            raise ValueError(f"temperature must be in [0, 2], got {temperature}")
        config = config or OfflineConfig()
        if planner is not None:
            config = dataclasses.replace(config, planner=str(planner))
        if patch_px is not None:
            patch = dataclasses.replace(config.patch, patch_px=int(patch_px))
            config = dataclasses.replace(config, patch=patch)
        self.config = config
        self.model = model
        self.temperature = float(temperature)

    def cache_params(self) -> dict:
        """The tunables and the temperature (they change the answers), for cache keys."""
        return {**dataclasses.asdict(self.config), "temperature": self.temperature}

    def respond(
        self,
        task: str,
        prompt: str,
        images: list[np.ndarray],
        temperature: float | None = None,
        seed: int | None = None,
    ) -> str:
        """The reply text (one JSON object) to ``prompt`` about ``images``, drawn at
        ``temperature`` (default: the client's) from ``seed`` (see the class doc)."""
        if task not in TASKS:
            raise ValueError(f"unknown task {task!r}; expected one of {TASKS}")
        if not images:
            return json.dumps({"error": "no image"})
        img = np.ascontiguousarray(images[0])
        if img.ndim == 2:
            img = cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
        info = parse_prompt(prompt)
        temp = self.temperature if temperature is None else float(temperature)
        rng = request_rng(seed, task, prompt, images) if temp > 0 else None
        if task in ("locate", "locate_planar"):
            return json.dumps(self._locate(task, img, info, temp, rng))
        if task == "plan_path":
            return json.dumps(self._plan(img, info, temp, rng))
        return json.dumps(
            {"action": drive_action(free_space(img), info.goal_distance_m, info.goal_bearing_deg)}
        )

    def _locate(
        self,
        task: str,
        img: np.ndarray,
        info: PromptInfo,
        temperature: float = 0.0,
        rng: np.random.Generator | None = None,
    ) -> dict:
        h, w = img.shape[:2]
        cands = find_vehicles(img, info.colors, self.config)
        if cands:
            k = sample_index([c.score for c in cands], temperature, rng)
            cands = [cands[k], *cands[:k], *cands[k + 1 :]]
            point = [round(cands[0].u, 1), round(cands[0].v, 1)]
        else:
            point = [round(w / 2.0, 1), round(h / 2.0, 1)]
        out: dict = {"point": point}
        if task == "locate":
            out["height"] = height_command(cands, w, self.config)
        return out

    def _plan(
        self,
        img: np.ndarray,
        info: PromptInfo,
        temperature: float = 0.0,
        rng: np.random.Generator | None = None,
    ) -> dict:
        h, w = img.shape[:2]
        n = info.n_waypoints or 10
        car_m, goal_m, marks = _marker_masks(img)
        car = info.car_px or find_car_marker(car_m)
        goal = info.goal_px or find_goal_marker(goal_m, 22.0 * w / 1280.0)
        if car is None or goal is None:
            missing = "CAR" if car is None else "GOAL"
            return {"waypoints": [], "note": f"cannot see the {missing} marker"}
        if self.config.planner == "patch":
            road, _ = map_road(img, self.config, marks)
            pts = patch_route(road, (w, h), car, goal, n, self.config.patch, temperature, rng)
        else:
            pts = plan_route(img, car, goal, n, self.config, marks)
        return {"waypoints": [[round(float(u), 1), round(float(v), 1)] for u, v in pts]}

    def query(
        self, task: str, prompt: str, images: list[np.ndarray], seed: int | None = None
    ) -> VLMReply:
        """Answer and parse, timing the call; never raises for perception failures."""
        t0 = time.perf_counter()
        raw = self.respond(task, prompt, images, seed=seed)
        reply = VLMReply(task=task, raw=raw, model=self.model)
        size = (images[0].shape[1], images[0].shape[0]) if images else None
        try:
            reply.parsed = parse_reply(task, raw, size, parse_prompt(prompt).n_waypoints)
        except VLMError as e:
            reply.error = e
        reply.prompt_tokens = estimate_prompt_tokens(prompt, images)
        reply.completion_tokens = estimate_text_tokens(raw)
        reply.latency_s = time.perf_counter() - t0
        return reply
