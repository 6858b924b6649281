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
import sys
from collections.abc import Sequence

import numpy as np

from agc_env.sensors.batch import Scene
from agc_env.sensors.effects import Effect, FrameContext, SensorNoise, apply
from agc_env.sensors.lighting import DEFAULT, Lighting
from agc_env.sensors.raster import TownRaster
from agc_env.town.model import Town

FRAME_POOL = 4  # earlier frames a camera keeps to reuse their memory once released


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
        self._buffers: dict[int, np.ndarray] = {}
        self._held: dict[str, tuple] = {}  # see _hold
        self._frames: list[np.ndarray] = []

    def _scratch(self, size: tuple[int, int], channels: int = 3) -> np.ndarray:
        """A reusable work array ``size`` (rows, columns) (never returned to the
        caller): a view of one buffer per channel count, grown to the largest size asked
        (the resize of an axis-aligned view changes size with the pose). A fresh array
        of a few MB costs about a thousand page faults, half as much as the resize that
        fills it."""
        h, w = int(size[0]), int(size[1])
        buf = self._buffers.get(channels)
        if buf is None or buf.shape[0] < h or buf.shape[1] < w:
            shape = (h, w) if buf is None else (max(h, buf.shape[0]), max(w, buf.shape[1]))
            buf = self._buffers[channels] = np.empty((*shape, channels), np.uint8)
        return buf[:h, :w]

    def _new_frame(self) -> np.ndarray:
        """An (H, W, 3) uint8 array for a frame this camera returns: the memory of one
        of its earlier frames that nothing refers to any more (nobody can see the
        reuse), else a new array (see :meth:`_scratch` for why)."""
        shape = (self.height, self.width, 3)
        for img in self._frames:
            # references: the list, the loop variable and getrefcount's argument; any
            # holder of the frame or of a view of it adds one
            if sys.getrefcount(img) <= 3:
                return img
        img = np.empty(shape, np.uint8)
        self._frames = [*self._frames[-(FRAME_POOL - 1) :], img]
        return img

    def forget(self) -> None:
        """Drop the memo of the last clean frame (the scene's look has changed)."""
        self._memo = FrameMemo()

    def _hold(self, name: str, source, make):
        """``make()`` for ``(source, self.lighting)``, held by this camera until either
        changes: the shared caches (:mod:`agc_env.memo`) keep what a camera holds and
        let go of what no camera does."""
        held = self._held.get(name)
        if held is None or held[0] is not source or held[1] != self.lighting:
            held = self._held[name] = (source, self.lighting, make())
        return held[2]

    def _lit(self, raster: TownRaster) -> TownRaster:
        return self._hold("raster", raster, lambda: raster.with_lighting(self.lighting))

    def _scene(self, town: Town) -> Scene:
        return self._hold("scene", town, lambda: Scene.for_town(town, self.lighting))

    def _finish(self, img: np.ndarray, pose, rng: np.random.Generator | None) -> np.ndarray:
        if not self.effects:
            return img
        pose = tuple(float(a) for a in pose)
        ctx = FrameContext(self.kind, pose, self.f, rng, self.time, self.velocity)
        return apply(self.effects, img, ctx)
