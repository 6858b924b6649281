"""Image-space effects: the post-processing stage after a camera has drawn its frame.

A camera draws a *clean* frame (ground, shadows, objects, in its
:class:`~agc_env.sensors.lighting.Lighting`), keeps it in its frame memo, and then
passes a copy through its ``effects`` in order:
each effect takes the image and a :class:`FrameContext` and returns an image of the same
shape (it may work in place). Effects are where exposure, white balance, haze by
altitude, rain on the lens, motion blur, vignetting, shot noise or JPEG artefacts
belong: they never touch the scene, and the camera's clean frame stays reusable for a
camera that has not moved. Random effects draw from ``ctx.rng`` only, so a frame is
reproducible from the episode's seed.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

SCRATCH_ARRAYS = 12  # work arrays kept per thread (a slot of each camera size or two)
_scratch = threading.local()


def scratch(shape: tuple[int, ...], slot: str) -> np.ndarray:
    """A reusable uint8 work array of ``shape`` for an effect's intermediate result, one
    per ``(shape, slot)`` and thread; its content is undefined, and it is never handed
    out of the effect (the frame an effect returns is its input or a fresh array).

    A fresh array the size of a frame costs about a thousand page faults on first
    write: with several per frame, the effects' intermediate arrays cost more than
    the passes that fill them. Effects run one after the other, so the ones that use
    the same slot never overlap."""
    pool: dict = _scratch.__dict__.setdefault("pool", {})
    key = (tuple(int(n) for n in shape), slot)
    buf = pool.pop(key, None)
    if buf is None:
        buf = np.empty(key[0], np.uint8)
        while len(pool) >= SCRATCH_ARRAYS:
            pool.pop(next(iter(pool)))  # the least recently used
    pool[key] = buf
    return buf


@dataclass(frozen=True)
class FrameContext:
    """What an effect may know about the frame it processes.

    Attributes:
        camera: ``"downward"`` or ``"forward"``.
        pose: the pose the frame was rendered from (the camera's ``render`` argument).
        focal_px: the camera's focal length in pixels.
        rng: the generator for random effects (None: the effect must be deterministic;
            :class:`SensorNoise` then uses a generator seeded 0).
        time: the capture time, simulated seconds (clouds drift with it).
        velocity: the camera's world velocity at capture ``(vx, vy, vz, yaw rate)``
            (m/s, rad/s; motion blur), or None when unknown (no blur).
    """

    camera: str
    pose: tuple
    focal_px: float
    rng: np.random.Generator | None = None
    time: float = 0.0
    velocity: tuple | None = None


class Effect(Protocol):
    """An image-space effect: ``(image, ctx) -> image`` (uint8 RGB, same shape)."""

    def __call__(self, image: np.ndarray, ctx: FrameContext) -> np.ndarray: ...


@dataclass(frozen=True)
class SensorNoise:
    """Additive gaussian noise of ``std`` grey levels (a camera's ``noise_std``)."""

    std: float

    def __call__(self, image: np.ndarray, ctx: FrameContext) -> np.ndarray:
        if self.std <= 0:
            return image
        rng = ctx.rng if ctx.rng is not None else np.random.default_rng(0)
        noise = rng.standard_normal(image.shape, dtype=np.float32) * np.float32(self.std)
        return np.clip(image.astype(np.float32) + noise, 0, 255).astype(np.uint8)


def apply(effects: Sequence[Effect], image: np.ndarray, ctx: FrameContext) -> np.ndarray:
    """``image`` through ``effects`` in order."""
    for effect in effects:
        image = effect(image, ctx)
        if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
            raise ValueError(f"effect {effect!r} returned {image.dtype} {image.shape}")
    return image
