"""The channel reductions give numpy's axis reductions' values, dtype and shape."""

import numpy as np
import pytest

from agc_agents.vlm.channels import channel_max, channel_min, channel_sum


@pytest.mark.parametrize("shape", [(7, 5, 3), (40, 3), (1, 1, 3)])
@pytest.mark.parametrize("dtype", [np.uint8, np.float32, np.float64])
def test_each_reduction_equals_numpys_over_the_last_axis(shape, dtype):
    rng = np.random.default_rng(0)
    a = (rng.random(shape) * 255).astype(dtype)
    for ours, theirs in (
        (channel_max(a), a.max(axis=-1)),
        (channel_min(a), a.min(axis=-1)),
        (channel_sum(a), a.sum(axis=-1, dtype=a.dtype)),
    ):
        assert ours.shape == shape[:-1]
        assert ours.dtype == a.dtype
        np.testing.assert_array_equal(ours, theirs)


def test_a_float_sum_adds_in_numpys_order_bit_for_bit():
    # values whose sum rounds differently in another order
    a = np.array([[1e8, 1.0, -1e8], [0.1, 0.2, 0.3]], np.float32)
    np.testing.assert_array_equal(channel_sum(a), a.sum(axis=-1))


def test_the_input_is_left_unchanged():
    a = np.arange(24, dtype=np.float32).reshape(2, 4, 3)
    before = a.copy()
    channel_max(a), channel_min(a), channel_sum(a)
    np.testing.assert_array_equal(a, before)
