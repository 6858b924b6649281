"""EpisodeSelection: the one meaning of ``suite`` / ``episodes`` shared by every env."""

from __future__ import annotations

import numpy as np
import pytest

from agc_env import SuiteError, load_suite
from agc_env.episodes import EpisodeSelection


def test_int_list_and_none():
    suite = load_suite("town10hd")
    assert EpisodeSelection("town10hd", 4).indices == [4]
    assert EpisodeSelection("town10hd", 4).fixed
    assert EpisodeSelection("town10hd", [9, 2]).scenarios == [suite[9], suite[2]]
    assert EpisodeSelection("town10hd", range(3)).indices == [0, 1, 2]
    everything = EpisodeSelection("town10hd", None)
    assert everything.indices == list(range(len(suite))) and not everything.fixed


def test_several_suites_form_one_pool():
    sel = EpisodeSelection(["town10hd", "town10hd"], [0, 50])
    assert len(sel.pool) == 100
    assert sel.scenarios[0] is sel.scenarios[1]  # index 50 is the second copy's first


@pytest.mark.parametrize(
    "episodes, message",
    [
        (50, r"episode 50 out of range: 'town10hd' has 50 \(0-based\)"),
        ([0, -1], "episode -1 out of range"),
        ([], "episodes is empty"),
        (2.5, "must be an integer, got 2.5"),
        (True, "must be an integer, got True"),
    ],
)
def test_bad_selections_are_clear_errors(episodes, message):
    with pytest.raises(SuiteError, match=message):
        EpisodeSelection("town10hd", episodes)


def test_unknown_suite_and_empty_suite_list():
    with pytest.raises(SuiteError, match="unknown suite"):
        EpisodeSelection("nowhere", 0)
    with pytest.raises(SuiteError, match="suite is empty"):
        EpisodeSelection([], 0)


def test_draw_is_determined_by_the_generator_and_stays_in_the_selection():
    sel = EpisodeSelection("town10hd", [3, 7, 9])
    a = [sel.draw(np.random.default_rng(5)) for _ in range(3)]
    b = [sel.draw(np.random.default_rng(5)) for _ in range(3)]
    assert a == b
    rng = np.random.default_rng(0)
    drawn = {sel.draw(rng) for _ in range(60)}
    assert drawn == {3, 7, 9}
    assert sel.scenario(20).id == "town10hd_021"  # any pool index, selected or not
