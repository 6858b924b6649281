"""Machinery shared by the cameras: the memo of the last clean frame, sensor noise."""

from __future__ import annotations

import numpy as np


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


def add_noise(img: np.ndarray, std: float, rng: np.random.Generator | None) -> np.ndarray:
    """Add gaussian sensor noise of ``std`` grey levels (a generator seeded 0 if ``rng``
    is None, so that results stay deterministic)."""
    if std <= 0:
        return img
    rng = rng if rng is not None else np.random.default_rng(0)
    noise = rng.standard_normal(img.shape, dtype=np.float32) * np.float32(std)
    return np.clip(img.astype(np.float32) + noise, 0, 255).astype(np.uint8)
