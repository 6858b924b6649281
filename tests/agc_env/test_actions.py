"""Checking actions against their spaces: what passes, and the messages for what does not."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium import spaces

from agc_env.actions import box_action, discrete_action

BOX = spaces.Box(-1.0, 1.0, (4,), np.float32)


@pytest.mark.parametrize(
    "action", [[0.1, 0.2, 0.3, 0.4], (1, 0, 0, 0), np.zeros(4, np.float32), np.arange(4)]
)
def test_box_accepts_sequences_of_the_right_length(action):
    out = box_action(action, BOX, "action")
    assert out.shape == (4,) and out.dtype == np.float64


def test_box_keeps_nan_and_out_of_range_values_for_the_env():
    out = box_action([np.nan, 5.0, -5.0, 0.0], BOX, "action")
    assert np.isnan(out[0]) and out[1] == 5.0  # the env decides: NaN is no command, clip


@pytest.mark.parametrize(
    "action, error, message",
    [
        (np.zeros((2, 2)), ValueError, r"action must be an array of shape \(4,\) \(4 numbers"),
        (np.zeros((1, 4)), ValueError, r"got shape \(1, 4\)"),
        (0.5, ValueError, r"got shape \(\)"),
        ("1 2 3 4", TypeError, r"got '1 2 3 4'"),
        (b"abcd", TypeError, "must be an array"),
        (None, TypeError, "got None"),
        ({"vx": 1}, TypeError, "must be an array"),
        ([1, 2, "x", 4], TypeError, "must be an array"),
        ([[1, 2], [3]], TypeError, "must be an array"),
    ],
)
def test_box_refuses_everything_else(action, error, message):
    with pytest.raises(error, match=message):
        box_action(action, BOX, "action")


def test_box_message_is_short_for_huge_input():
    with pytest.raises(ValueError) as e:
        box_action(np.zeros(100_000), BOX, "action for 'uav'")
    assert len(str(e.value)) < 300 and "action for 'uav'" in str(e.value)


def test_discrete():
    d = spaces.Discrete(7)
    assert [discrete_action(a, d, "a") for a in (0, np.int64(6), np.array(3), np.array([2]))] == [
        0,
        6,
        3,
        2,
    ]
    for bad, error in (
        (7, ValueError),
        (-1, ValueError),
        (2.0, TypeError),
        (True, TypeError),
        ("1", TypeError),
        (np.array([1, 2]), TypeError),
    ):
        with pytest.raises(error, match=r"an integer in \[0, 6\] \(Discrete\(7\)\)"):
            discrete_action(bad, d, "a")
    assert discrete_action(12, spaces.Discrete(3, start=10), "a") == 12
