"""Weather in the frame: haze by distance, drifting cloud shadows, wet ground with
puddles that mirror the sky, and rain drops on the hood camera's lens.

Haze by distance (:class:`Haze`) is handed to the hood camera, whose painter and ground
blend by depth (``ForwardCamera.set_weather``); the rest are image-space effects
(``effect(image, ctx) -> image``, :mod:`agc_env.sensors.effects`). Ground-attached
patterns (clouds, puddles) are periodic world-space textures sampled through the
camera's ground mapping, so they stay put on the ground (clouds drift with the wind)
as the camera moves. Both are soft (a texture pixel covers 2-60 frame pixels), so they
are sampled on a coarser grid of the frame (:func:`_ground_layer`) and interpolated up:
a single-channel warp of a quarter (puddles) or a sixty-fourth (clouds) of the frame.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from agc_env.sensors import palette
from agc_env.sensors.effects import FrameContext, scratch
from agc_env.sensors.forward import fog_factor
from agc_env.sensors.grading import FOG_EXTINCTION

TEXTURE_PX = 256  # side of the periodic world textures


@dataclass(frozen=True)
class Haze:
    """The hood camera's haze for fog density ``fog``: the clear-air haze
    (:func:`~agc_env.sensors.forward.fog_factor`) and Beer-Lambert extinction by
    distance, combined."""

    fog: float

    def __call__(self, d):
        clear = fog_factor(d)
        if self.fog <= 0:
            return clear
        t = np.exp(-FOG_EXTINCTION * self.fog * np.maximum(np.asarray(d, float), 0.0))
        return np.clip(1.0 - (1.0 - clear) * t, 0.0, 0.97)


@functools.lru_cache(maxsize=16)
def _field(seed: int, sigma: float) -> np.ndarray:
    """A periodic smooth noise field (TEXTURE_PX square, float32, mean 0, std 1)."""
    g = np.random.default_rng(seed).standard_normal((TEXTURE_PX, TEXTURE_PX))
    f = np.fft.fftfreq(TEXTURE_PX)
    k2 = f[:, None] ** 2 + f[None, :] ** 2
    out = np.real(np.fft.ifft2(np.fft.fft2(g) * np.exp(-2 * (np.pi * sigma) ** 2 * k2)))
    return ((out - out.mean()) / out.std()).astype(np.float32)


def _coverage_mask(seed: int, sigma: float, cover: float, soft: float) -> np.ndarray:
    """uint8 (TEXTURE_PX square): 255 where the field is in its top ``cover`` fraction,
    with soft edges ``soft`` std wide."""
    fld = _field(seed, sigma)
    thr = float(np.quantile(fld, 1.0 - cover)) if 0 < cover < 1 else (-9 if cover >= 1 else 9)
    m = np.clip((fld - thr) / soft + 0.5, 0.0, 1.0)
    return np.rint(m * 255).astype(np.uint8)


def _ground_to_texture(ctx: FrameContext, size: tuple[int, int], metres_per_px: float, shift):
    """The 2x3 map from output pixel indices of a downward frame to texture pixels
    (world ``(x - shift_x, y - shift_y) / metres_per_px``, wrapped by the warp)."""
    x, y, z, yaw = (float(a) for a in ctx.pose[:4])
    h, w = size
    k = max(z, 0.2) / ctx.focal_px  # ground metres per image pixel
    c, s = math.cos(yaw), math.sin(yaw)
    # world = C + fwd * (-(v - h/2) k) + right * ((u - w/2) k); right = (s, -c), fwd = (c, s)
    a = np.array([[k * s, -k * c], [-k * c, -k * s]]) / metres_per_px
    centre = np.array([0.5 - w / 2, 0.5 - h / 2])
    base = (np.array([x, y]) - np.asarray(shift, float)) / metres_per_px
    return np.column_stack([a, base + a @ centre])


TILES = 3  # a texture is warped from this many copies a side: a view within them never wraps


def _warp(tiled: np.ndarray, m: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """A periodic texture sampled at the texture coordinates ``m`` maps the output pixels
    to, read from ``tiled`` (:data:`TILES` copies a side). The map's offset is taken
    modulo the period, so that a view stays inside the copies: cv2 warps with a wrapping
    border many times slower."""
    m = m.copy()
    h, w = size
    corners = np.array([[0, 0, 1], [w, 0, 1], [0, h, 1], [w, h, 1]], float) @ m.T
    shift = np.floor(corners.min(axis=0) / TEXTURE_PX) * TEXTURE_PX
    m[:, 2] -= shift
    corners -= shift
    inside = corners.min() >= 0 and corners.max() < TILES * TEXTURE_PX - 1
    border = cv2.BORDER_REPLICATE if inside else cv2.BORDER_WRAP
    return cv2.warpAffine(
        tiled, m, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=border
    )


def _ground_layer(
    tiled: np.ndarray, ctx: FrameContext, size, metres_per_px: float, shift, step: int
) -> np.ndarray:
    """A ground-attached periodic texture (``tiled``, :data:`TILES` copies a side, of
    ``metres_per_px``, shifted by ``shift`` m) as the downward frame of ``size`` sees it,
    sampled every ``step`` frame pixels: the (ceil(h / step), ceil(w / step)) uint8 grid
    that ``cv2.resize(..., (w, h), interpolation=cv2.INTER_LINEAR)`` brings to the frame
    (its pixel centres are where that resize puts them)."""
    h, w = size
    sh, sw = -(-h // step), -(-w // step)
    fx, fy = w / sw, h / sh
    # small pixel (u', v') -> frame pixel ((u' + 0.5) fx - 0.5, (v' + 0.5) fy - 0.5)
    up = np.array([[fx, 0.0, 0.5 * fx - 0.5], [0.0, fy, 0.5 * fy - 0.5], [0.0, 0.0, 1.0]])
    m = _ground_to_texture(ctx, (h, w), metres_per_px, shift) @ up
    return _warp(tiled, m, (sh, sw))


CLOUD_STEP = 8  # frame pixels per sample of the cloud shadows (a texture pixel is 15-60)
PUDDLE_STEP = 2  # and of the puddles (a texture pixel is 2-8)


@functools.lru_cache(maxsize=256)
def _scalar_lut(k: float) -> np.ndarray:
    """The 256-entry table of ``cv2.multiply(x, (k, k, k))`` on uint8: the same values
    as that product, in one ``cv2.LUT`` pass at less than half its cost."""
    x = np.arange(256, dtype=np.uint8).reshape(256, 1, 1).repeat(3, axis=2)
    return cv2.multiply(x, (k, k, k))[:, 0, 0].copy()


def _multiply_rows(image: np.ndarray, r0: int, keep: np.ndarray) -> None:
    """``image[r0:] *= keep / 255`` with ``keep`` one value per row or per pixel."""
    part = image[r0:]
    if keep.ndim == 1:
        keep = np.repeat(keep[:, None], part.shape[1], axis=1)
    keep3 = cv2.merge([keep, keep, keep], scratch(part.shape, "rgb"))
    cv2.multiply(part, keep3, part, scale=1 / 255.0)


@dataclass(frozen=True)
class CloudShadows:
    """Shadows of broken cloud drifting with the wind: ``cover`` of the ground
    (0..1) darkened by ``darken`` (the sunlight a cloud removes), cloud cells of about
    ``scale`` metres, moving at ``wind`` (m/s, world x and y).

    The downward camera sees the pattern on the ground; the hood camera is lit (ground
    and all below the horizon) by the cloud over it."""

    cover: float
    darken: float
    seed: int
    wind: tuple[float, float] = (4.0, 1.5)
    scale: float = 90.0

    @property
    def _metres_per_px(self) -> float:
        return self.scale / 24.0  # the field's cells are ~24 texture pixels across

    @functools.cached_property
    def texture(self) -> np.ndarray:
        shade = _coverage_mask(self.seed, 6.0, self.cover, 0.35)
        return (255 - np.rint(shade * self.darken)).astype(np.uint8)

    @functools.cached_property
    def tiled(self) -> np.ndarray:
        return cv2.repeat(self.texture, TILES, TILES)

    def _shift(self, t: float) -> tuple[float, float]:
        return self.wind[0] * t, self.wind[1] * t

    def keep_at(self, x: float, y: float, t: float) -> int:
        """The light kept (0..255) at world point ``(x, y)`` at time ``t``."""
        sx, sy = self._shift(t)
        m = self._metres_per_px
        j, i = int((x - sx) / m) % TEXTURE_PX, int((y - sy) / m) % TEXTURE_PX
        return int(self.texture[i, j])

    def __call__(self, image: np.ndarray, ctx: FrameContext) -> np.ndarray:
        if self.cover <= 0 or self.darken <= 0:
            return image
        h, w = image.shape[:2]
        if ctx.camera == "downward":
            small = _ground_layer(
                self.tiled, ctx, (h, w), self._metres_per_px, self._shift(ctx.time), CLOUD_STEP
            )
            keep = cv2.resize(
                small, (w, h), scratch((h, w), "mask"), interpolation=cv2.INTER_LINEAR
            )
            _multiply_rows(image, 0, keep)
        else:
            keep = self.keep_at(float(ctx.pose[0]), float(ctx.pose[1]), ctx.time)
            if keep < 255:
                part = image[h // 2 :]
                cv2.LUT(part, _scalar_lut(keep / 255.0), dst=part)
        return image


@dataclass(frozen=True)
class WetGround:
    """Rain on the ground, ``rain`` in 0..1 (the overall darkening is in the colour
    grade). Downward: puddles on dark, flat ground (asphalt, roofs) mirror the sky,
    in patches of a few metres. Hood: the road ahead gets a sheen of the sky that grows
    towards the horizon (wet asphalt reflects more at grazing angles)."""

    rain: float
    seed: int
    sky: tuple = palette.SKY_HORIZON

    @functools.cached_property
    def texture(self) -> np.ndarray:
        return _coverage_mask(self.seed + 1, 3.0, 0.04 + 0.12 * self.rain, 0.6)

    @functools.cached_property
    def tiled(self) -> np.ndarray:
        return cv2.repeat(self.texture, TILES, TILES)

    @functools.cached_property
    def _blend_tables(self) -> tuple[np.ndarray, np.ndarray]:
        """The puddles' light kept ``255 (1 - a)`` (256,) and sky added ``a sky``
        (256, 1, 3) per puddle value, ``a = k alpha / 255`` (uint8 tables)."""
        a = np.arange(256) * (0.45 * min(1.0, 0.4 + self.rain) / 255.0)
        keep = np.rint(255.0 * (1.0 - a)).astype(np.uint8)
        add = np.rint(a[:, None] * np.asarray(self.sky, float)[None]).astype(np.uint8)
        return keep, add.reshape(256, 1, 3)

    @functools.lru_cache(maxsize=4)  # noqa: B019 (a handful of frame sizes per camera)
    def _sheen(self, h: int, w: int, f: float) -> tuple[np.ndarray, np.ndarray]:
        rows = np.arange(h // 2, h) + 0.5
        dv = np.maximum(rows - h / 2, 1e-3)
        grazing = np.clip(1.0 - dv / (0.35 * h), 0.0, 1.0) ** 2  # 1 at the horizon
        a = 0.45 * self.rain * grazing
        keep = np.rint(255 * (1 - a)).astype(np.uint8)
        add = np.rint(np.asarray(self.sky, float)[None] * a[:, None]).astype(np.uint8)
        return keep, np.repeat(add[:, None, :], w, axis=1)

    def __call__(self, image: np.ndarray, ctx: FrameContext) -> np.ndarray:
        if self.rain <= 0:
            return image
        h, w = image.shape[:2]
        if ctx.camera == "forward":
            keep, add = self._sheen(h, w, ctx.focal_px)
            _multiply_rows(image, h // 2, keep)
            part = image[h // 2 :]
            cv2.add(part, add, part)
            return image
        puddle = _ground_layer(self.tiled, ctx, (h, w), 0.5, (0.0, 0.0), PUDDLE_STEP)
        sh, sw = puddle.shape
        # puddles lie on dark, grey ground (asphalt, flat roofs), not on grass or trees:
        # that mask from a quarter of the resolution (it is as soft as the puddles; sampled,
        # not averaged: an area average costs 8 times as much)
        small = cv2.resize(image, (-(-w // 4), -(-h // 4)), interpolation=cv2.INTER_AREA)
        r, g, b = cv2.split(small)
        hi, lo = cv2.max(cv2.max(r, g), b), cv2.min(cv2.min(r, g), b)
        ground = cv2.min(
            cv2.compare(cv2.subtract(hi, lo), 24, cv2.CMP_LT), cv2.compare(hi, 125, cv2.CMP_LT)
        )
        ground = cv2.resize(ground, (sw, sh), interpolation=cv2.INTER_LINEAR)
        # image + a (sky - image) = image (1 - a) + a sky, a = k alpha / 255: both terms on
        # the coarse grid (by table), brought up to the frame, one product and one sum
        alpha = cv2.min(puddle, ground)
        keep_lut, add_lut = self._blend_tables
        keep = cv2.LUT(alpha, keep_lut)
        add = cv2.LUT(cv2.merge([alpha, alpha, alpha]), add_lut)
        keep = cv2.resize(keep, (w, h), scratch((h, w), "mask"), interpolation=cv2.INTER_LINEAR)
        _multiply_rows(image, 0, keep)
        add = cv2.resize(add, (w, h), scratch(image.shape, "rgb"), interpolation=cv2.INTER_LINEAR)
        return cv2.add(image, add, image)


@dataclass(frozen=True)
class RainDrops:
    """Drops of rain on the hood camera's lens: ``count`` blurred, slightly bright discs
    (positions and sizes from ``seed``; the downward camera looks down under the
    drone's body and gets none)."""

    count: int
    seed: int
    _masks: dict = field(default_factory=dict, compare=False, repr=False)

    def mask(self, h: int, w: int) -> np.ndarray:
        key = (h, w)
        if key not in self._masks:
            rng = np.random.default_rng(self.seed)
            m = np.zeros((h, w), np.uint8)
            for _ in range(self.count):
                r = max(1.0, w * rng.uniform(0.008, 0.03))
                u, v = rng.uniform(0, w), rng.uniform(0, h)
                axes = (max(1, int(r)), max(1, int(r * rng.uniform(0.75, 1.1))))
                cv2.ellipse(m, (int(u), int(v)), axes, rng.uniform(0, 180), 0, 360, 255, -1)
            self._masks[key] = m
        return self._masks[key]

    def __call__(self, image: np.ndarray, ctx: FrameContext) -> np.ndarray:
        if self.count <= 0 or ctx.camera != "forward":
            return image
        h, w = image.shape[:2]
        small = cv2.resize(image, (max(1, w // 12), max(1, h // 12)), interpolation=cv2.INTER_AREA)
        blurred = cv2.resize(
            small, (w, h), scratch(image.shape, "rgb"), interpolation=cv2.INTER_LINEAR
        )
        cv2.add(blurred, (14, 14, 14, 0), blurred)  # a drop gathers light from around it
        cv2.copyTo(blurred, self.mask(h, w), image)
        return image
