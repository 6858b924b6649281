"""agc_env.memo: values live while held, and the few most recent ones."""

from __future__ import annotations

import gc

import pytest

from agc_env.memo import SharedCache


class Value:
    def __init__(self, name: str):
        self.name = name


def test_a_held_value_is_shared_and_an_unheld_one_goes_past_the_recent_ones():
    cache: SharedCache[Value] = SharedCache(keep=1)
    built = []

    def make(name):
        built.append(name)
        return Value(name)

    a = cache.get("a", lambda: make("a"))
    assert cache.get("a", lambda: make("a2")) is a  # held: shared, not rebuilt
    cache.get("b", lambda: make("b"))  # unheld, but the most recent
    assert cache.get("b", lambda: make("b2")).name == "b"
    cache.get("c", lambda: make("c"))  # now b is neither held nor recent
    gc.collect()
    assert cache.get("b", lambda: make("b3")).name == "b3"
    assert cache.get("a", lambda: make("a3")) is a  # still held by this test
    assert built == ["a", "b", "c", "b3"]


def test_keep_zero_keeps_only_what_is_held():
    cache: SharedCache[Value] = SharedCache(keep=0)
    v = cache.get(1, lambda: Value("x"))
    assert len(cache) == 1 and cache.values() == [v]
    del v
    gc.collect()
    assert len(cache) == 0


def test_a_negative_keep_is_refused():
    with pytest.raises(ValueError):
        SharedCache(keep=-1)
