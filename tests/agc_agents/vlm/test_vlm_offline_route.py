"""The offline responder's route search: exact against Dijkstra, and the simplifier."""

import heapq
import math

import numpy as np
import pytest

from agc_agents.vlm.offline import cost_to_go, descend, simplify


def _dijkstra(cost, target, diagonal):
    h, w = cost.shape
    steps = [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if (dr or dc)]
    if not diagonal:
        steps = [s for s in steps if 0 in s]
    ref = np.full((h, w), np.inf)
    ref[target] = 0.0
    pq = [(0.0, target)]
    while pq:
        dv, (r, c) = heapq.heappop(pq)
        if dv > ref[r, c]:
            continue
        for dr, dc in steps:
            rr, cc = r + dr, c + dc
            if 0 <= rr < h and 0 <= cc < w:
                nv = dv + cost[rr, cc] * math.hypot(dr, dc)
                if nv < ref[rr, cc]:
                    ref[rr, cc] = nv
                    heapq.heappush(pq, (nv, (rr, cc)))
    return ref


@pytest.mark.parametrize("diagonal", [False, True])
@pytest.mark.parametrize("seed", range(3))
def test_sweeps_equal_dijkstra(seed, diagonal):
    rng = np.random.default_rng(seed)
    cost = rng.uniform(1, 5, (23, 31)).astype(np.float32)
    cost[rng.random(cost.shape) < 0.25] = 60.0  # walls to go around
    target = (int(rng.integers(23)), int(rng.integers(31)))
    d = cost_to_go(cost, target, diagonal=diagonal)
    ref = _dijkstra(cost, target, diagonal)
    assert np.allclose(d, ref, rtol=1e-5, atol=1e-3)
    start = (0, 0) if target != (0, 0) else (22, 30)
    path = descend(d, cost, start, diagonal=diagonal)
    assert path[0] == start and path[-1] == target
    steps = np.abs(np.diff(np.asarray(path), axis=0))
    assert steps.max() <= 1 and (diagonal or steps.sum(axis=1).max() == 1)


def test_simplify_keeps_corners_and_count():
    # An L-shaped dense path: the corner must survive, the count must be exact.
    leg1 = np.column_stack([np.arange(0, 100), np.zeros(100)])
    leg2 = np.column_stack([np.full(60, 100.0), np.arange(0, 60)])
    pts = np.vstack([leg1, leg2])
    for n in (2, 3, 10, 25):
        out = simplify(pts, n)
        assert len(out) == n
        assert np.allclose(out[0], pts[0]) and np.allclose(out[-1], pts[-1])
        if n >= 3:
            assert any(np.allclose(p, (100.0, 0.0), atol=1.5) for p in out)
    assert len(simplify(pts[:2], 10)) == 10  # too few points: interpolated
