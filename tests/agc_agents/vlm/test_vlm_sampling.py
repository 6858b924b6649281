"""Sampling among scored candidates: temperature, request seeds, the offline responder."""

import numpy as np
import pytest
import vlm_synth

from agc_agents.vlm import OfflineVLM, prompts
from agc_agents.vlm.sampling import choice_probabilities, request_rng, sample_index


def test_probabilities_follow_the_temperature():
    p = choice_probabilities([1.0, 0.9, 0.5], 0.1)
    assert p[1] / p[0] == pytest.approx(0.9**10)
    assert p[2] / p[0] == pytest.approx(0.5**10)
    assert list(choice_probabilities([0.2, 0.9, 0.5], 0.0)) == [0.0, 1.0, 0.0]
    flat = choice_probabilities([1.0, 0.5], 100.0)
    assert flat[1] / flat[0] == pytest.approx(0.5**0.01)
    with pytest.raises(ValueError):
        choice_probabilities([], 0.1)


def test_draws_are_seeded():
    scores = [1.0, 0.95, 0.9]
    a = [sample_index(scores, 0.1, np.random.default_rng(s)) for s in range(200)]
    assert a == [sample_index(scores, 0.1, np.random.default_rng(s)) for s in range(200)]
    counts = np.bincount(a, minlength=3) / len(a)
    expected = choice_probabilities(scores, 0.1)
    assert np.abs(counts - expected).max() < 0.1
    assert sample_index(scores, 0.0, np.random.default_rng(0)) == 0
    assert sample_index(scores, 0.1, None) == 0


def test_seedless_requests_draw_from_their_content():
    img = np.zeros((4, 4, 3), np.uint8)
    one = request_rng(None, "locate", "p", [img]).integers(1 << 30)
    assert one == request_rng(None, "locate", "p", [img]).integers(1 << 30)
    assert one != request_rng(None, "locate", "q", [img]).integers(1 << 30)
    assert request_rng(5, "locate", "p", [img]).integers(1 << 30) == (
        np.random.default_rng(5).integers(1 << 30)
    )


@pytest.fixture(scope="module")
def twins():
    """Two blue trucks that look alike (scores within a few percent)."""
    return vlm_synth.town(
        seed=1, px_per_m=7.75, target_color="blue", same_color_distractors=1, other_trucks=2
    )


def test_offline_responder_samples_between_lookalikes(twins):
    p = prompts.locate("the blue truck", (1280, 960))
    vlm = OfflineVLM(temperature=0.1)

    def points(client, seeds):
        return [
            tuple(client.query("locate", p, [twins.image], seed=s).parsed["point"]) for s in seeds
        ]

    first = points(vlm, range(16))
    assert len(set(first)) == 2  # two runs can anchor on either truck
    assert points(vlm, range(16)) == first
    greedy = OfflineVLM(temperature=0.0)
    assert len(set(points(greedy, range(8)))) == 1
    # the request's temperature overrides the client's
    assert vlm.respond("locate", p, [twins.image], temperature=0.0, seed=3) == greedy.respond(
        "locate", p, [twins.image], seed=99
    )


def test_temperature_is_part_of_the_cache_params():
    assert OfflineVLM(temperature=0.1).cache_params() != OfflineVLM(temperature=0.0).cache_params()
    with pytest.raises(ValueError):
        OfflineVLM(temperature=-1.0)
