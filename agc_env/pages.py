"""Large zero arrays whose memory is committed page by page, only where written.

A town-sized grid (a raster level, a height map) is mostly never written: the view
covers a corner, obstacles line the roads. ``np.zeros`` of a large array is lazy too, but
numpy asks the kernel for transparent huge pages, so the first write anywhere commits a
2 MB page, a band of many full rows. These arrays are anonymous mappings in small pages.
"""

from __future__ import annotations

import math
import mmap

import numpy as np

PAGE = mmap.PAGESIZE


def lazy_zeros(shape: tuple[int, ...], dtype=np.uint8, page_rows: bool = False) -> np.ndarray:
    """A zero array of ``shape`` and ``dtype`` backed by an anonymous mapping.

    ``page_rows``: each row (index of the first axis) starts on a page boundary, the rows
    padded to whole pages. A block written into a wide array then commits only the pages
    under its own bytes of each row, not a page shared with the row's neighbouring bytes
    (with tiles of half a page, every tile row would otherwise straddle two pages)."""
    dtype = np.dtype(dtype)
    shape = tuple(int(n) for n in shape)
    size = math.prod(shape) * dtype.itemsize
    if size == 0:
        return np.zeros(shape, dtype)
    row = size // shape[0]
    stride = -(-row // PAGE) * PAGE if page_rows else row
    inner = [dtype.itemsize]
    for n in reversed(shape[1:]):
        inner.insert(0, inner[0] * n)
    buffer = mmap.mmap(-1, shape[0] * stride)
    return np.ndarray(shape, dtype, buffer, strides=(stride, *inner[1:]))
