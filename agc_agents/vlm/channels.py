"""Per-pixel reductions over the colour channels of an image (``(..., 3)`` arrays).

``a.max(axis=-1)`` reduces a 3-long axis one pixel at a time and costs about ten times two
elementwise passes over the channel planes, which give the same values (the sum adds in
the same order). The responder's colour statistics run these over every frame it reads.
"""

from __future__ import annotations

import numpy as np


def channel_max(a: np.ndarray) -> np.ndarray:
    """The largest channel of each pixel (HSV value for RGB), shape ``a.shape[:-1]``."""
    out = np.maximum(a[..., 0], a[..., 1])
    return np.maximum(out, a[..., 2], out=out)


def channel_min(a: np.ndarray) -> np.ndarray:
    """The smallest channel of each pixel (the dark channel), shape ``a.shape[:-1]``."""
    out = np.minimum(a[..., 0], a[..., 1])
    return np.minimum(out, a[..., 2], out=out)


def channel_sum(a: np.ndarray) -> np.ndarray:
    """The channels' sum of each pixel, in ``a``'s dtype, shape ``a.shape[:-1]``."""
    out = a[..., 0] + a[..., 1]
    out += a[..., 2]
    return out
