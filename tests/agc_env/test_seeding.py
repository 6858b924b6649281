import numpy as np
import pytest

from agc_env.seeding import stream, stream_key


def test_same_seed_and_name_same_draws():
    assert np.array_equal(stream(7, "traffic").random(5), stream(7, "traffic").random(5))


def test_streams_are_independent_of_each_other_and_of_the_seed():
    a = stream(7, "traffic").random(5)
    assert not np.array_equal(a, stream(7, "appearance").random(5))
    assert not np.array_equal(a, stream(8, "traffic").random(5))


def test_stream_keys_are_stable_across_processes():
    # CRC-32 and SeedSequence, not Python's salted hash(): fixed values everywhere.
    assert stream_key("appearance") == 0xAAB38290
    assert stream(0, "appearance").integers(1 << 30) == 305064192


def test_no_seed_is_fresh_entropy():
    assert not np.array_equal(stream(None, "x").random(4), stream(None, "x").random(4))


@pytest.mark.parametrize("bad", [-1, 1.5, True])
def test_bad_seeds_are_rejected(bad):
    with pytest.raises(ValueError, match="seed"):
        stream(bad, "x")
