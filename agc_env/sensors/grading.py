"""Colour grading: exposure, white balance, dusk light, wet darkening and haze by
altitude as one per-channel tone curve, applied in one pass per frame.

Every one of these maps a pixel's value per channel independently of its neighbours, so
they compose into a single 256-entry table per channel (:func:`tone_table`, one
``cv2.LUT``). Without rain the curve is affine per channel (haze and flat light blend
towards a constant, exposure and white balance are gains), and one ``cv2.transform``
with a diagonal 3x4 matrix (:func:`tone_affine`) applies it at 40 % of the table's
cost (cv2's per-channel LUT is not vectorised). The transform computes in float32, so
a value within float32 rounding of a half level can round the other way: at most 1
level from the table, in about one value in 100,000 (tested on every value). With
rain the wet darkening is a power: the table, as before (splitting it into a shared
table and the transform costs the same and rounds twice). The curve is rebuilt only
when its inputs change (the downward camera's haze depends on its altitude).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np

from agc_env.sensors import palette
from agc_env.sensors.effects import FrameContext

NEUTRAL_K = 6500.0
DUSK_K = 3300.0  # the light of a sun a few degrees up
FOG_EXTINCTION = 0.05  # per metre at fog = 1: about 60 m visibility (3 / beta)


def blackbody_rgb(kelvin: float) -> np.ndarray:
    """Approximate linear-ish RGB (0..1) of a black body at ``kelvin`` (Tanner Helland's
    fit of the CIE data, 1000-40000 K)."""
    t = min(max(kelvin, 1000.0), 40000.0) / 100.0
    r = 1.0 if t <= 66 else min(1.0, 1.292936 * (t - 60) ** -0.1332047592)
    if t <= 66:
        g = 0.39008158 * math.log(t) - 0.63184144
    else:
        g = 1.129890861 * (t - 60) ** -0.0755148492
    if t >= 66:
        b = 1.0
    elif t <= 19:
        b = 0.0
    else:
        b = 0.54320679 * math.log(t - 10) - 1.19625409
    return np.clip(np.array([r, g, b]), 0.0, 1.0)


def white_balance_gains(kelvin: float) -> np.ndarray:
    """Per-channel gains (3,) that tint a frame as light of ``kelvin`` rendered by a
    camera balanced for :data:`NEUTRAL_K`; the luminance is kept."""
    g = blackbody_rgb(kelvin) / blackbody_rgb(NEUTRAL_K)
    lum = np.array([0.2126, 0.7152, 0.0722])
    return g / float(g @ lum)


def haze_by_altitude(fog: float, altitude: float) -> float:
    """Blend factor towards the haze of the ground seen straight down through
    ``altitude`` m of air of fog density ``fog`` (Beer-Lambert)."""
    return 1.0 - math.exp(-FOG_EXTINCTION * fog * max(altitude, 0.0))


@functools.lru_cache(maxsize=64)
def tone_table(
    exposure: float, kelvin: float, dusk: float, wet: float, flat: float, haze: float
) -> np.ndarray:
    """The (256, 1, 3) uint8 table of :class:`ColorGrade` (see its attributes)."""
    x = np.arange(256, dtype=np.float64)[:, None] / 255.0
    x = np.repeat(x, 3, axis=1)
    if wet > 0:  # wet surfaces are darker, the dark ones most (less diffuse reflection)
        x = x ** (1.0 + 0.45 * wet) * (1.0 - 0.12 * wet)
    if haze > 0:
        x = x + (np.asarray(palette.HAZE, float) / 255.0 - x) * haze
    if flat > 0:  # overcast and rain: a flatter, lower-contrast light
        x = 0.42 + (x - 0.42) * (1.0 - 0.3 * flat)
    kelvin_eff = kelvin + (DUSK_K - kelvin) * dusk
    x = x * white_balance_gains(kelvin_eff)[None, :]
    x = x * 2.0 ** (exposure - 0.9 * dusk)
    x = np.clip(x, 0.0, 1.0)
    return np.rint(x * 255.0).astype(np.uint8).reshape(256, 1, 3)


@functools.lru_cache(maxsize=64)
def tone_affine(
    exposure: float, kelvin: float, dusk: float, flat: float, haze: float
) -> np.ndarray:
    """The (3, 4) float32 matrix of :func:`tone_table` without rain (``wet = 0``),
    ``y = a x + b`` per channel on 0..255, as ``cv2.transform`` takes it (saturated to
    0..255 as the table is clipped)."""
    a, b = np.ones(3), np.zeros(3)  # y / 255 = a x / 255 + b
    if haze > 0:
        a, b = a * (1.0 - haze), b * (1.0 - haze) + np.asarray(palette.HAZE, float) / 255.0 * haze
    if flat > 0:
        k = 1.0 - 0.3 * flat
        a, b = a * k, 0.42 + (b - 0.42) * k
    kelvin_eff = kelvin + (DUSK_K - kelvin) * dusk
    g = white_balance_gains(kelvin_eff) * 2.0 ** (exposure - 0.9 * dusk)
    a, b = a * g, b * g
    m = np.zeros((3, 4))
    m[[0, 1, 2], [0, 1, 2]] = a
    m[:, 3] = 255.0 * b
    return m.astype(np.float32)


@dataclass(frozen=True)
class ColorGrade:
    """Exposure, white balance, dusk, wet darkening, overcast contrast and (downward
    camera) haze by altitude, as one per-channel table.

    Attributes:
        exposure: stops (+1 doubles the light).
        kelvin: colour of the light as rendered (6500: neutral).
        dusk: 0..1, a warmer, darker light.
        wet: 0..1, rain-darkened surfaces.
        flat: 0..1, contrast lost to an overcast sky.
        fog: fog density; the downward camera blends towards the haze by its altitude
            (the hood camera's haze is by distance, drawn by the painter).
    """

    exposure: float = 0.0
    kelvin: float = NEUTRAL_K
    dusk: float = 0.0
    wet: float = 0.0
    flat: float = 0.0
    fog: float = 0.0

    def _args(self, ctx: FrameContext) -> tuple[float, ...]:
        """The curve's inputs, quantised (the cached curves are reused across frames):
        exposure, kelvin, dusk, wet, flat, haze."""
        haze = 0.0
        if self.fog > 0 and ctx.camera == "downward":
            haze = round(haze_by_altitude(self.fog, float(ctx.pose[2])), 3)
        return (
            round(self.exposure, 3),
            round(self.kelvin, 0),
            round(self.dusk, 3),
            round(self.wet, 3),
            round(self.flat, 3),
            haze,
        )

    def table(self, ctx: FrameContext) -> np.ndarray:
        """The (256, 1, 3) uint8 table of the frame's curve (:func:`tone_table`)."""
        return tone_table(*self._args(ctx))

    def __call__(self, image: np.ndarray, ctx: FrameContext) -> np.ndarray:
        exposure, kelvin, dusk, wet, flat, haze = self._args(ctx)
        if wet > 0:  # the wet darkening is a power: the table
            return cv2.LUT(image, tone_table(exposure, kelvin, dusk, wet, flat, haze), dst=image)
        return cv2.transform(image, tone_affine(exposure, kelvin, dusk, flat, haze), dst=image)
