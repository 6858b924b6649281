"""What the camera itself adds: motion blur, vignetting, shot noise, JPEG compression.

Image-space effects (``effect(image, ctx) -> image``, :mod:`agc_env.sensors.effects`),
each costing a few passes over the frame at most. Random ones draw from ``ctx.rng``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np

from agc_env.sensors.effects import FrameContext, scratch

MIN_BLUR_PX = 1.0  # blur shorter than this is not drawn


def _line_kernel(length: float, angle: float) -> np.ndarray:
    """A normalised line kernel ``length`` px long (fractional ends) along image
    direction ``angle`` (radians, from +u towards +v)."""
    n = (int(math.ceil(length)) + 2) | 1
    c = (n - 1) / 2
    x = np.arange(n, dtype=np.float32) - c
    row = np.clip(length / 2 + 0.5 - np.abs(x), 0.0, 1.0)
    k = np.zeros((n, n), np.float32)
    k[int(c)] = row
    rot = cv2.getRotationMatrix2D((c, c), -math.degrees(angle), 1.0)
    k = cv2.warpAffine(k, rot, (n, n), flags=cv2.INTER_LINEAR)
    return k / k.sum()


@dataclass(frozen=True)
class MotionBlur:
    """Blur by the camera's motion during an exposure of ``exposure_ms``.

    Downward camera: the ground slides by ``speed * t * f / altitude`` pixels along the
    motion. Hood camera: the ground below the horizon streaks by ``v t (v - cy)^2 / (f h)``
    pixels per row (near rows most), and a turn smears the whole frame sideways."""

    exposure_ms: float
    mount_up: float = 1.3

    def __call__(self, image: np.ndarray, ctx: FrameContext) -> np.ndarray:
        if self.exposure_ms <= 0 or ctx.velocity is None:
            return image
        t = self.exposure_ms / 1000.0
        vx, vy, _, rate = (float(a) for a in ctx.velocity[:4])
        f = ctx.focal_px
        if ctx.camera == "downward":
            x, y, z, yaw = (float(a) for a in ctx.pose[:4])
            c, s = math.cos(yaw), math.sin(yaw)
            fwd, right = vx * c + vy * s, vx * s - vy * c
            k = t * f / max(z, 0.2)
            du, dv = right * k, -fwd * k
            length = math.hypot(du, dv)
            if length >= MIN_BLUR_PX:
                kernel = _line_kernel(length, math.atan2(dv, du))
                cv2.filter2D(image, -1, kernel, image, borderType=cv2.BORDER_REPLICATE)
            return image
        h, w = image.shape[:2]
        speed = math.hypot(vx, vy)
        cy = h / 2
        r = int(cy + 1)
        # rows in bands of equal blur length, each blurred vertically
        while r < h and speed > 0:
            length = speed * t * (r + 0.5 - cy) ** 2 / (f * self.mount_up)
            if length < MIN_BLUR_PX:
                r += max(1, int(0.1 * (h - r)) or 1)
                continue
            n = int(round(length)) | 1
            r1 = min(h, r + max(4, int((h - r) * 0.25)))
            pad = n // 2 + 1
            a0, a1 = max(0, r - pad), min(h, r1 + pad)
            band = cv2.blur(image[a0:a1], (1, n), borderType=cv2.BORDER_REPLICATE)
            image[r:r1] = band[r - a0 : r1 - a0]
            r = r1
        side = abs(rate) * t * f
        if side >= MIN_BLUR_PX:
            n = int(round(side)) | 1
            cv2.blur(image, (n, 1), image, borderType=cv2.BORDER_REPLICATE)
        return image


@functools.lru_cache(maxsize=8)
def _vignette_mask(h: int, w: int, strength: float) -> np.ndarray:
    """(h, w, 3) uint8 light kept: a cos^4-like falloff, ``1 - strength`` in the corners."""
    norm = (w / 2) ** 2 + (h / 2) ** 2
    du = ((np.arange(w, dtype=np.float32) + 0.5 - w / 2) ** 2 / norm)[None, :]
    dv = ((np.arange(h, dtype=np.float32) + 0.5 - h / 2) ** 2 / norm)[:, None]
    r2 = du + dv
    m = np.rint(255 * (1.0 - strength * r2 * np.sqrt(r2))).astype(np.uint8)
    return cv2.merge([m, m, m])


@dataclass(frozen=True)
class Vignetting:
    """Light falling off towards the corners, by ``strength`` (0..0.8) there."""

    strength: float

    def __call__(self, image: np.ndarray, ctx: FrameContext) -> np.ndarray:
        if self.strength <= 0:
            return image
        # (strength quantised: the masks of a few strengths are kept)
        mask = _vignette_mask(image.shape[0], image.shape[1], round(self.strength * 40) / 40)
        return cv2.multiply(image, mask, image, scale=1 / 255.0)


NOISE_SCALE = 32  # the noise bank holds standard normal values times this
NOISE_BLOCK = (240, 1280)  # rows, columns: a frame is noised in blocks of at most this
NOISE_PAD = 64  # the bank is this much larger than a block: blocks crop it at random


@functools.lru_cache(maxsize=1)
def _noise_bank() -> tuple[np.ndarray, np.ndarray]:
    """Standard normal noise times :data:`NOISE_SCALE` (clipped to +-4 sigma, so +-128),
    :data:`NOISE_PAD` larger than a :data:`NOISE_BLOCK`, as its positive and its negative
    part (each uint8, 0..128). The same in every process (seeded) and shared by every
    camera: 2 x 1.2 MB, where a bank of each camera's frame size held 23 MB. Its blocks
    are bands of whole rows of the frames of up to 1280 columns (a band of a frame is
    contiguous memory, which cv2 processes fastest)."""
    h, w = NOISE_BLOCK[0] + NOISE_PAD, NOISE_BLOCK[1] + NOISE_PAD
    z = np.random.default_rng(20261217).standard_normal((h, w, 3), dtype=np.float32)
    z = np.rint(np.clip(z, -4, 4) * NOISE_SCALE)
    return np.clip(z, 0, None).astype(np.uint8), np.clip(-z, 0, None).astype(np.uint8)


def noise_blocks(h: int, w: int, rng: np.random.Generator) -> list[tuple[int, int, int, int]]:
    """The blocks of an ``h`` x ``w`` frame and the bank offset of each, drawn from
    ``rng``: ``(row, column, bank row, bank column)`` of each block's first pixel. Every
    block of every frame crops the bank at its own offset (one of 4,096), so the noise
    neither repeats across a frame nor from frame to frame."""
    bh, bw = NOISE_BLOCK
    corners = [(r, c) for r in range(0, h, bh) for c in range(0, w, bw)]
    offsets = rng.integers(0, NOISE_PAD, (len(corners), 2)).tolist()
    return [(r, c, i, j) for (r, c), (i, j) in zip(corners, offsets)]


@dataclass(frozen=True)
class ShotNoise:
    """Photon (shot) noise: standard deviation ``std`` grey levels at mid-grey, growing
    as the square root of the signal. Drawn per frame from ``ctx.rng`` as random crops
    of a bank of normal noise made once (:func:`noise_blocks`), which costs a few
    passes instead of a fresh normal draw per pixel."""

    std: float

    @functools.cached_property
    def _sigma_table(self) -> np.ndarray:
        # 4 x sigma(I) per grey level, as uint8
        s = self.std * np.sqrt(np.arange(256) / 128.0)
        return np.clip(np.rint(4 * s), 0, 255).astype(np.uint8)

    def __call__(self, image: np.ndarray, ctx: FrameContext) -> np.ndarray:
        if self.std <= 0:
            return image
        up, down = _noise_bank()
        rng = ctx.rng if ctx.rng is not None else np.random.default_rng(0)
        h, w = image.shape[:2]
        sigma = cv2.LUT(image, self._sigma_table, dst=scratch(image.shape, "rgb"))
        scale = 1.0 / (4 * NOISE_SCALE)
        bh, bw = NOISE_BLOCK
        block = scratch((min(h, bh), min(w, bw), 3), "noise")
        # image + noise x sigma, saturated: the positive and the negative part of the
        # noise in two uint8 passes each (the same pixels as one int16 pass, at two thirds
        # of its cost; cv2 rounds a product half to even, symmetric in its sign)
        for r, c, i, j in noise_blocks(h, w, rng):
            part, s = image[r : r + bh, c : c + bw], sigma[r : r + bh, c : c + bw]
            ph, pw = part.shape[:2]
            n = block[:ph, :pw]
            cv2.add(part, cv2.multiply(up[i : i + ph, j : j + pw], s, n, scale=scale), part)
            cv2.subtract(part, cv2.multiply(down[i : i + ph, j : j + pw], s, n, scale=scale), part)
        return image


@dataclass(frozen=True)
class Jpeg:
    """JPEG compression at ``quality`` (1..100), as a camera that streams its frames."""

    quality: int

    def __call__(self, image: np.ndarray, ctx: FrameContext) -> np.ndarray:
        if self.quality <= 0:
            return image
        bgr = cv2.cvtColor(image, cv2.COLOR_RGB2BGR, scratch(image.shape, "rgb"))
        ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, int(self.quality)])
        if not ok:
            raise RuntimeError("JPEG encoding failed")
        return cv2.imdecode(buf, cv2.IMREAD_COLOR_RGB)  # (the same pixels as BGR, swapped)
