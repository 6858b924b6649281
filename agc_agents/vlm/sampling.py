"""Sampling among scored candidate answers: temperature and the request's seed.

A VLM decoding at temperature ``T`` draws each token with probability proportional to
``p ** (1 / T)`` (a softmax over log-probabilities divided by ``T``). The offline
responder does the same over its candidate answers, with the candidate's score in the
role of ``p``: at the protocol's ``T = 0.1`` a candidate scoring 0.9 of the best is drawn
about ``0.9 ** 10 = 0.35`` times as often as the best, one scoring half of it almost
never; ``T = 0`` is greedy (always the best).

The generator comes from the request's ``seed`` (the OpenAI API's ``seed`` field), so
the same request with the same seed gets the same answer. A request without a seed is
drawn from a hash of its content (prompt and image bytes): still reproducible, the same
answer to the same request.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Sequence

import numpy as np


def request_rng(
    seed: int | None, task: str, prompt: str, images: Sequence[np.ndarray]
) -> np.random.Generator:
    """The generator a request samples from: its ``seed``, else a hash of its content."""
    if seed is not None:
        return np.random.default_rng(int(seed))
    h = hashlib.sha256(f"{task}|{prompt}".encode())
    for img in images:
        a = np.ascontiguousarray(img)
        h.update(f"|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return np.random.default_rng(int.from_bytes(h.digest()[:8], "big"))


def choice_probabilities(scores: Sequence[float], temperature: float) -> np.ndarray:
    """``score ** (1 / T)``, normalised; greedy (all mass on the best) at ``T <= 0``."""
    s = np.asarray(scores, dtype=float)
    if s.size == 0:
        raise ValueError("no candidates to choose from")
    p = np.zeros(s.size)
    if temperature <= 0 or s.size == 1 or not np.all(np.isfinite(s)):
        p[int(np.argmax(s))] = 1.0
        return p
    logp = np.log(np.maximum(s, 1e-12))
    z = (logp - logp.max()) / float(temperature)
    p = np.exp(z)
    return p / p.sum()


def sample_index(
    scores: Sequence[float], temperature: float, rng: np.random.Generator | None
) -> int:
    """The index drawn from :func:`choice_probabilities` (the best at ``T <= 0`` or
    without a generator)."""
    p = choice_probabilities(scores, temperature)
    if rng is None or p.max() >= 1.0 - 1e-12:
        return int(np.argmax(p))
    return int(rng.choice(len(p), p=p))


def softmax_choice(
    logits: Sequence[float], temperature: float, rng: np.random.Generator | None
) -> int:
    """A draw with probability ``exp(logit / T)`` (greedy at ``T <= 0``): for choices
    whose evidence is an additive score rather than a probability."""
    x = np.asarray(logits, dtype=float)
    if temperature <= 0 or rng is None or x.size == 1:
        return int(np.argmax(x))
    z = (x - x.max()) / float(temperature)
    p = np.exp(z)
    p /= p.sum()
    if not math.isfinite(p.sum()):
        return int(np.argmax(x))
    return int(rng.choice(len(p), p=p))
