"""Checking a user's action against its space, with an error that says what was expected.

Both the ParallelEnv and the Gymnasium views take actions through these, so a (2, 2)
array, a string or a scalar where a ``Box(4)`` action belongs is refused with the same
message everywhere, instead of being reshaped into a command nobody meant. Values are
not clipped here: NaN and out-of-range numbers are the env's business (NaN is no
command, out-of-range values are clipped to the space).
"""

from __future__ import annotations

import numbers
import reprlib
from typing import Any

import numpy as np
from gymnasium import spaces

_repr = reprlib.Repr()
_repr.maxstring = 40
_repr.maxother = 60


def box_action(action: Any, space: spaces.Box, who: str) -> np.ndarray:
    """``action`` as a float64 array of ``space.shape``; TypeError / ValueError otherwise.

    ``who`` names the action in the message (``"action for 'uav'"``).
    """
    if isinstance(action, (str, bytes, dict)) or action is None:
        raise TypeError(f"{who} must be {_expected(space)}, got {_repr.repr(action)}")
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{who} must be {_expected(space)}, got {_repr.repr(action)}") from None
    if a.shape != space.shape:
        raise ValueError(
            f"{who} must be {_expected(space)}, got shape {a.shape}: {_repr.repr(action)}"
        )
    return a


def discrete_action(action: Any, space: spaces.Discrete, who: str) -> int:
    """``action`` as an int in ``space``; TypeError / ValueError otherwise.

    Python and NumPy integers are accepted, and integer arrays of one element (what a
    vectorised policy hands one sub-env)."""
    lo, n = int(space.start), int(space.n)
    expected = f"an integer in [{lo}, {lo + n - 1}] (Discrete({n}))"
    value = action
    if isinstance(value, np.ndarray) and value.size == 1:
        value = value.reshape(()).item()
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{who} must be {expected}, got {_repr.repr(action)}")
    if not lo <= int(value) < lo + n:
        raise ValueError(f"{who} must be {expected}, got {int(value)}")
    return int(value)


def _expected(space: spaces.Box) -> str:
    n = int(np.prod(space.shape))
    return f"an array of shape {space.shape} ({n} numbers, see action_space)"
