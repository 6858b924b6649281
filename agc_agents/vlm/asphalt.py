"""The road surface's look, estimated from the image itself: an asphalt model.

A town seen from above is mostly road, and asphalt is its darkest large near-neutral
surface (sidewalks, concrete, bare ground and light roofs are brighter; vegetation and
paint are coloured). :func:`estimate_asphalt` finds it as the darkest heavy peak of the
brightness histogram of the dark near-neutral pixels, then measures its chromaticity
(normalised r and b, which do not change when light dims) and spread there.
:func:`asphalt_mask` keeps the near-neutral pixels of its blue-red balance from about a
third of its brightness (asphalt in shadow, lit by the bluer sky: more blue allowed) to
1.6 times it (worn or wet patches). No colour of any renderer is built in: only that
asphalt is dark and grey.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from agc_agents.vlm.channels import channel_max, channel_min, channel_sum

MIN_SPREAD = 0.015
"""The least chromaticity tolerance: about what sensor noise and JPEG's coarse colour
planes scatter a grey pixel by."""

PEAK_SHARE = 0.5
"""A peak of the (brightness, blue-red balance) histogram is a candidate for asphalt if it
weighs at least this share of the heaviest peak."""

SHADE_RATIO = 0.55
"""...and is at least this share of the heaviest peak's brightness: a grey at about half
of it or less is the heaviest surface in shade (lit by the sky alone)."""


@dataclass(frozen=True)
class AsphaltModel:
    """Asphalt's brightness (max channel, grey levels) and chromaticity in an image.

    ``r``, ``b``: its normalised chromaticity ``R / (R + G + B)``, ``B / (R + G + B)``;
    ``spread``: the tolerance on them (three robust standard deviations, at least
    :data:`MIN_SPREAD`).
    ``found``: whether the image had enough dark grey pixels to measure (else a neutral
    default is returned).
    """

    value: float = 80.0
    r: float = 1.0 / 3.0
    b: float = 1.0 / 3.0
    spread: float = 0.02
    found: bool = False


def _chroma(f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    s = channel_sum(f) + 3.0
    return (f[..., 0] + 1.0) / s, (f[..., 2] + 1.0) / s


def estimate_asphalt(rgb: np.ndarray, max_value: float = 150.0) -> AsphaltModel:
    """The asphalt model of ``rgb`` (uint8, about 320 pixels wide).

    The vote: near-neutral pixels (saturation < 0.3: a colour cast moves grey that far;
    not greenish) of brightness 15-150,
    textured ones
    (local std >= 0.7 grey levels: asphalt is rough, flat paint is not) counting fully,
    untextured ones a sixth; the darkest heavy peak of the (brightness, blue-red balance)
    histogram (:data:`PEAK_SHARE`) is asphalt, measured over the pixels near it."""
    f = rgb.reshape(-1, 3).astype(np.float32)
    v = channel_max(f)
    sat = (v - channel_min(f)) / np.maximum(v, 1.0)
    green = f[:, 1] > np.maximum(f[:, 0], f[:, 2]) + 2.0  # vegetation, however dull
    prior = (sat < 0.3) & (v >= 15.0) & (v <= max_value) & ~green
    if prior.sum() < max(100, 0.03 * len(f)):
        return AsphaltModel()
    g = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY).astype(np.float32)
    m = cv2.blur(g, (3, 3))
    std = np.sqrt(np.maximum(cv2.blur(g * g, (3, 3)) - m * m, 0.0)).reshape(-1)
    weight = np.where(std >= 0.7, 1.0, 1.0 / 6.0)[prior]
    r, b = _chroma(f[prior])
    tilt = b - r
    hist, ve, te = np.histogram2d(
        v[prior],
        tilt,
        bins=(np.arange(15.0, max_value + 6.0, 6.0), np.arange(-0.2, 0.2001, 0.02)),
        weights=weight,
    )
    hist = cv2.GaussianBlur(hist.astype(np.float32), (3, 3), 0.7)
    # Asphalt is the darkest of the large grey surfaces: of the histogram's peaks with at
    # least PEAK_SHARE of the heaviest's weight, the darkest (bare ground, gravel and
    # paving can outweigh the road in a frame, and are lighter).
    peak = (hist >= cv2.dilate(hist, np.ones((3, 3), np.uint8))) & (hist >= PEAK_SHARE * hist.max())
    rows, cols = np.nonzero(peak)
    top = np.unravel_index(int(np.argmax(hist)), hist.shape)[0]
    lit = ve[rows] + 3.0 >= SHADE_RATIO * (ve[top] + 3.0)  # darker: the heaviest's shade
    rows, cols = rows[lit], cols[lit]
    k = int(np.lexsort((-hist[rows, cols], rows))[0])
    i, j = int(rows[k]), int(cols[k])
    mode_v, mode_t = ve[i] + 3.0, te[j] + 0.01
    near = (np.abs(v[prior] - mode_v) <= 0.25 * mode_v) & (np.abs(tilt - mode_t) <= 0.03)
    if near.sum() < 30:
        return AsphaltModel()
    rn, bn = r[near], b[near]
    rm, bm = float(np.median(rn)), float(np.median(bn))
    mad = float(np.median(np.abs(rn - rm)) + np.median(np.abs(bn - bm))) * 0.5
    return AsphaltModel(
        value=float(np.median(v[prior][near])),
        r=rm,
        b=bm,
        spread=max(MIN_SPREAD, 3.0 * 1.4826 * mad),
        found=True,
    )


def asphalt_mask(rgb: np.ndarray, model: AsphaltModel) -> np.ndarray:
    """uint8 0/1: asphalt as the model sees it, lit from full shadow to bright.

    Asphalt is a family of greys (worn, patched, wet, in shade), not one colour: the
    pixels kept are near-neutral (saturation under 0.18, or the model's own plus 0.1),
    of the model's brightness from a third of it (shadow) to 1.6 times (worn patches),
    and of its blue-red balance: no
    warmer than it by more than three tolerances (sidewalks, paving and shoulders are
    warmer), no cooler than two, with more blue allowed in shade (lit by the sky)."""
    f = rgb.astype(np.float32)
    v = channel_max(rgb).astype(np.float32)
    sat = (v - channel_min(rgb).astype(np.float32)) / np.maximum(v, 1.0)
    r, b = _chroma(f)
    tilt = (b - r) - (model.b - model.r)
    tol = model.spread
    shade = np.clip((0.75 * model.value - v) / (0.4 * model.value), 0.0, 1.0)
    ok_t = (tilt >= -3.0 * tol) & (tilt <= 2.0 * tol + 0.06 * shade)
    ok_v = (v >= 0.3 * model.value) & (v <= 1.6 * model.value)
    c = np.array([model.r, 1.0 - model.r - model.b, model.b])
    grey = max(0.18, float((c.max() - c.min()) / c.max()) + 0.1)  # a cast makes grey less so
    return (ok_t & ok_v & (sat < grey)).astype(np.uint8)


def local_light(
    rgb: np.ndarray, road: np.ndarray, reference: float, dead_band: float = 0.7
) -> np.ndarray:
    """How lit each pixel's neighbourhood is (0.3-1), read off the asphalt: the local
    brightness of road pixels (a Gaussian-weighted mean over about a twentieth of the
    frame) over ``reference``, the model's (sunlit) asphalt brightness. Vehicles stand
    on asphalt, so the road around one says whether it is in shadow. Values above
    ``dead_band`` count as fully lit (asphalt's own patchiness is not shade)."""
    h, w = road.shape[:2]
    if road.sum() < 0.02 * road.size or reference <= 0:
        return np.ones((h, w), np.float32)
    # Work at 160 px wide: illumination varies slowly.
    k = max(1, w // 160)
    size = (max(1, w // k), max(1, h // k))
    v = cv2.resize(channel_max(rgb).astype(np.float32), size, interpolation=cv2.INTER_AREA)
    m = cv2.resize(road.astype(np.float32), size, interpolation=cv2.INTER_AREA)
    sigma = max(1.0, size[0] / 40.0)
    num = cv2.GaussianBlur(v * m, (0, 0), sigma)
    den = cv2.GaussianBlur(m, (0, 0), sigma)
    light = np.clip(num / np.maximum(den, 1e-3) / reference, 0.3, 1.0)
    light[(light >= dead_band) | (den < 0.05)] = 1.0
    return cv2.resize(light.astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR)
