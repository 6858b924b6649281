"""Independent random streams for the sources of variation of one episode.

``env.reset(seed=s)`` fixes the episode's conditions. Each source of variation (camera
noise, appearance, traffic, pedestrians, ...) draws from its own generator,
``stream(s, name)``, so that switching one source on or off, or drawing more numbers
from it, never changes what another source draws: ``appearance="varied"`` with
``traffic=0`` sees the same light as with heavy traffic.

The streams are NumPy ``SeedSequence`` children keyed by the stream's name (a stable
CRC-32, not Python's salted ``hash``), so they are the same across processes, machines
and Python versions.
"""

from __future__ import annotations

import zlib

import numpy as np


def stream_key(name: str) -> int:
    """The stable 32-bit key of a stream's name."""
    return zlib.crc32(name.encode("utf-8"))


def stream(seed: int | None, name: str) -> np.random.Generator:
    """The generator of stream ``name`` for episode seed ``seed``.

    ``seed=None`` draws fresh entropy from the OS (a non-reproducible episode, as
    Gymnasium's ``reset(seed=None)`` on a new env).
    """
    if seed is not None and (isinstance(seed, bool) or int(seed) != seed or seed < 0):
        raise ValueError(f"seed must be a non-negative integer or None, got {seed!r}")
    ss = np.random.SeedSequence(
        entropy=None if seed is None else int(seed), spawn_key=(stream_key(name),)
    )
    return np.random.default_rng(ss)
