"""Vehicle paint that varies within its colour word: "red" is a family of reds.

A vehicle's paint is drawn from its own colour (the base paint of its colour word): a
shade (hue, saturation and
lightness jittered), a gloss (metallic paint is lighter and a little bluer where it
mirrors the sky) and road dirt (a mix towards dust). Whatever the draw, the colour word
stays true: among the words of a vocabulary (the scenario's colour words), the shade's
nearest base colour in CIELAB is still its own word, else the jitter is halved until it
is.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from agc_env.sensors import palette
from agc_env.town.model import Vehicle

DUST = (128, 118, 100)


def _lab(rgb: np.ndarray) -> np.ndarray:
    px = np.asarray(rgb, np.float32).reshape(-1, 1, 3) / 255.0
    return cv2.cvtColor(px, cv2.COLOR_RGB2Lab).reshape(-1, 3)


def nearest_word(rgb, words: dict[str, tuple] | None = None) -> str:
    """The word of ``words`` (name -> base RGB; default ``palette.VEHICLE_COLORS``) whose
    base colour is nearest to ``rgb`` (CIELAB distance)."""
    words = palette.VEHICLE_COLORS if words is None else words
    names = list(words)
    table = _lab(np.array([words[n] for n in names]))
    d = np.linalg.norm(table - _lab(np.asarray(rgb))[0], axis=1)
    return names[int(np.argmin(d))]


def shade(base, word: str, words: dict[str, tuple], rng: np.random.Generator) -> tuple:
    """A paint of the family of ``base`` (RGB, the paint of colour ``word``) drawn from
    ``rng``: a shade, maybe metallic, maybe dirty; its nearest word in ``words`` is
    ``word``."""
    base = np.array(base, np.float32)
    u = rng.random(6)  # always six numbers: the draw of one vehicle never shifts another's
    hsv = cv2.cvtColor(base.reshape(1, 1, 3) / 255.0, cv2.COLOR_RGB2HSV).reshape(3)
    neutral = hsv[1] < 0.15  # white, black, silver, grey, beige: no hue to jitter
    for scale in (1.0, 0.5, 0.25, 0.0):
        h = hsv[0] + (0.0 if neutral else 16.0 * (u[0] - 0.5) * scale)
        s = np.clip(hsv[1] * (1.0 + (0.0 if neutral else 0.35 * (u[1] - 0.6) * scale)), 0, 1)
        v = np.clip(hsv[2] * (1.0 + 0.3 * (u[2] - 0.55) * scale), 0, 1)
        rgb = cv2.cvtColor(np.array([[[h % 360, s, v]]], np.float32), cv2.COLOR_HSV2RGB) * 255
        rgb = rgb.reshape(3)
        if u[3] < 0.35:  # metallic: mirrors some sky
            rgb = rgb + (np.array(palette.SKY_HORIZON, np.float32) - rgb) * 0.12 * scale
        rgb = rgb + (np.array(DUST, np.float32) - rgb) * 0.25 * u[4] ** 2 * scale  # dirt
        out = tuple(int(c) for c in np.clip(np.rint(rgb), 0, 255))
        if nearest_word(out, words) == word:
            return out
    return tuple(int(c) for c in base)


def repaint(vehicles, words: dict[str, tuple], rng: np.random.Generator) -> list[Vehicle]:
    """``vehicles`` with paints drawn from ``rng`` within their colour word among
    ``words`` (a vehicle whose word is not there, such as the UGV's teal, keeps its
    paint)."""
    out = []
    for v in vehicles:
        u = rng.integers(2**31)
        if v.color_name in words:
            v = dataclasses.replace(
                v, color=shade(v.color, v.color_name, words, np.random.default_rng(u))
            )
        out.append(v)
    return out
