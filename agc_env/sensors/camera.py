"""Machinery shared by the cameras: light, post-processing and the memo of the last
clean frame.

A camera's frame is made in three stages (see ``docs/rendering.md``):

1. the *lit static layer*: the town raster lit by the camera's :attr:`Camera.lighting`
   (:meth:`TownRaster.with_lighting`, composited once per lighting, tile by tile), warped
   to the view in one resampling pass;
2. the *dynamic and 3D objects* drawn into the output at output resolution: the
   vehicles' cast shadows, then buildings, trees and vehicles shaded by the same
   lighting (:mod:`agc_env.sensors.painter`);
3. the *effects*: image-space post-processing (:mod:`agc_env.sensors.effects`) applied to
   a copy of the clean frame, which the :class:`FrameMemo` keeps for a camera that has
   not moved.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from agc_env.sensors.effects import Effect, FrameContext, SensorNoise, apply
from agc_env.sensors.lighting import DEFAULT, Lighting
from agc_env.sensors.raster import TownRaster


class FrameMemo:
    """A camera's last clean frame and what it was drawn from. A camera that has not
    moved in an unchanged scene (a hovering drone, a stopped car) gets a copy instead of
    a redraw; sensor noise is added afterwards, so it still differs frame to frame.

    The frame is kept (copied) only once a view repeats: a moving camera, which never
    hits the memo, then pays no copy per frame, and a still one one redraw."""

    def __init__(self):
        self._refs: tuple | None = None
        self._key: tuple | None = None
        self._img: np.ndarray | None = None

    @staticmethod
    def _make_key(pose, vehicles) -> tuple:
        return tuple(float(a) for a in pose), tuple(vehicles)

    def _same(self, raster, town, vehicles, pose) -> bool:
        if self._refs is None or self._refs[0] is not raster or self._refs[1] is not town:
            return False
        try:
            return self._make_key(pose, vehicles) == self._key
        except (TypeError, ValueError):  # a vehicle with array fields: no memo
            return False

    def get(self, raster, town, vehicles, pose) -> np.ndarray | None:
        if self._img is None or not self._same(raster, town, vehicles, pose):
            return None
        return self._img.copy()

    def put(self, raster, town, vehicles, pose, img: np.ndarray) -> None:
        repeat = self._same(raster, town, vehicles, pose)
        self._refs = (raster, town)
        self._key = self._make_key(pose, vehicles)
        self._img = img.copy() if repeat else None


class Camera:
    """What both cameras share: image size and focal length from the config, the
    lighting of their scene and their post-processing ``effects``.

    Attributes:
        lighting: the :class:`Lighting` frames are drawn in; set it per episode (a
            change recasts the static shadows once per lighting, not per frame).
        effects: image-space effects applied in order to every returned frame; by
            default the config's gaussian ``noise_std``, if any.
        time, velocity: the capture time and the camera's world velocity handed to the
            effects (:class:`FrameContext`); set before a render by the simulation.
    """

    kind = "camera"

    def __init__(self, config):
        self.config = config
        self.width = int(config.width)
        self.height = int(config.height)
        self.fov = math.radians(config.fov_deg)
        self.f = (self.width / 2) / math.tan(self.fov / 2)
        self.lighting: Lighting = DEFAULT
        self.effects: Sequence[Effect] = (
            (SensorNoise(float(config.noise_std)),) if config.noise_std > 0 else ()
        )
        self.time: float = 0.0
        self.velocity: tuple | None = None
        self._memo = FrameMemo()
        self._buffers: dict[tuple[int, int, int], np.ndarray] = {}

    def _scratch(self, size: tuple[int, int], channels: int = 3) -> np.ndarray:
        """A reusable work array (never returned to the caller): fresh large arrays
        cost page faults on every frame."""
        key = (int(size[0]), int(size[1]), channels)
        buf = self._buffers.get(key)
        if buf is None:
            if len(self._buffers) > 4:
                self._buffers.clear()
            buf = self._buffers[key] = np.empty(key, np.uint8)
        return buf

    def forget(self) -> None:
        """Drop the memo of the last clean frame (the scene's look has changed)."""
        self._memo = FrameMemo()

    def _lit(self, raster: TownRaster) -> TownRaster:
        return raster.with_lighting(self.lighting)

    def _finish(self, img: np.ndarray, pose, rng: np.random.Generator | None) -> np.ndarray:
        if not self.effects:
            return img
        pose = tuple(float(a) for a in pose)
        ctx = FrameContext(self.kind, pose, self.f, rng, self.time, self.velocity)
        return apply(self.effects, img, ctx)
