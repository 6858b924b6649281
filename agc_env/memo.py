"""An in-memory cache of values shared by the objects that use them (rasters, scenes).

A value lives while anything holds it (an env's camera, a simulation) and the ``keep``
most recently asked for stay even when nothing does, so that the next env with the same
town or the same light finds them. Nothing else is kept: a process that resets with a
new seed (a new light) every episode holds the light of its live envs and the last few,
not one per seed it ever saw. Values must support weak references (plain classes do).
"""

from __future__ import annotations

import collections
import threading
import weakref
from collections.abc import Callable, Hashable
from typing import Generic, TypeVar

V = TypeVar("V")


class SharedCache(Generic[V]):
    """Values by key: held weakly, the ``keep`` most recently used also strongly."""

    def __init__(self, keep: int):
        if keep < 0:
            raise ValueError(f"keep must be >= 0, got {keep}")
        self.keep = int(keep)
        self._live: weakref.WeakValueDictionary = weakref.WeakValueDictionary()
        self._recent: collections.OrderedDict = collections.OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: Hashable, build: Callable[[], V]) -> V:
        """The value of ``key``, built by ``build()`` (outside the lock) when no one holds
        one; two threads building the same key at once keep the first to finish."""
        with self._lock:
            hit = self._live.get(key)
            if hit is not None:
                self._touch(key, hit)
                return hit
        value = build()
        with self._lock:
            hit = self._live.get(key)
            if hit is None:
                self._live[key] = hit = value
            self._touch(key, hit)
            return hit

    def _touch(self, key: Hashable, value: V) -> None:
        if self.keep == 0:
            return
        self._recent[key] = value
        self._recent.move_to_end(key)
        while len(self._recent) > self.keep:
            self._recent.popitem(last=False)

    def values(self) -> list[V]:
        """The values alive now."""
        with self._lock:
            return list(self._live.values())

    def __len__(self) -> int:
        """How many values are alive (held by a user or kept as recent)."""
        with self._lock:
            return len(self._live)
