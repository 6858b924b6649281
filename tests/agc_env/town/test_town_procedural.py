"""Procedural towns: determinism, connectivity, junction variety, clean dressing."""

from __future__ import annotations

import numpy as np
import pytest

from agc_env.town import load_town
from agc_env.town.graph import connected_components, shortest_path
from agc_env.town.procedural import ProceduralTownConfig, generate_town


@pytest.fixture(scope="module")
def town():
    return load_town("procedural:3")


def test_same_seed_same_town(town):
    again = generate_town(3)
    assert again is not town
    assert len(again.buildings) == len(town.buildings)
    assert all(
        np.array_equal(a.footprint, b.footprint)
        for a, b in zip(again.buildings, town.buildings, strict=True)
    )
    assert np.array_equal(again.graph.nodes, town.graph.nodes)
    assert [t.x for t in again.trees] == [t.x for t in town.trees]
    other = generate_town(4)
    assert not np.array_equal(other.graph.nodes[:50], town.graph.nodes[:50])


def test_structure(town):
    assert town.name == "procedural-3" and town.source == "procedural:3"
    for kind in ("driving", "sidewalk"):
        assert town.lanes[kind]
    assert len(town.junctions) > 0 and len(town.crosswalks) >= 3 * len(town.junctions)
    assert town.markings and any(m.color == "yellow" for m in town.markings)
    assert connected_components(town.graph).max() == 0
    assert any(c.junction for c in town.centerlines)
    assert all(c.direction in (1, -1) for c in town.centerlines)
    linked = [c for c in town.centerlines if c.successors]
    assert len(linked) > 0.9 * len(town.centerlines)
    assert town.buildings and town.trees
    kinds = {lm.kind for lm in town.landmarks}
    assert {"junction", "park", "tower"} <= kinds


def test_network_has_t_junctions_dead_ends_curves_and_medians():
    seen = {"t": 0, "dead": 0, "median": 0}
    for seed in range(4):
        t = generate_town(seed, config=ProceduralTownConfig(dress=False))
        seen["t"] += sum("T-junction" in lm.description for lm in t.landmarks)
        seen["median"] += len(t.lanes["median"])
        # a dead end: a lane end that no other lane continues from
        ends = sum(not c.successors for c in t.centerlines if not c.junction)
        seen["dead"] += ends
    assert all(v > 0 for v in seen.values()), seen


def test_curved_roads():
    cfg = ProceduralTownConfig(curve_prob=1.0, dress=False)
    t = generate_town(0, config=cfg)
    bends = []
    for c in t.centerlines:
        if c.junction or len(c.points) < 3:
            continue
        d = np.diff(c.points, axis=0)
        h = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
        bends.append(abs(h[-1] - h[0]))
    assert max(bends) > 0.2


def test_buildings_clear_of_roads(town):
    for b in town.buildings:
        lo, hi = b.footprint.min(axis=0), b.footprint.max(axis=0)
        c = (lo + hi) / 2
        pts = np.vstack([b.footprint, b.footprint * 0.5 + c * 0.5, [b.centroid]])
        for kind in ("driving", "sidewalk", "shoulder", "median"):
            assert not town.on_surface(pts, kind).any()


def test_paths_stay_on_driving_surface(town):
    rng = np.random.default_rng(0)
    nodes = town.graph.nodes
    for _ in range(5):
        a, b = nodes[rng.integers(len(nodes), size=2)]
        length, pts = shortest_path(town.graph, a, b)
        assert length >= np.hypot(*(b - a))
        seg = np.diff(pts, axis=0)
        n = np.maximum(np.ceil(np.hypot(*seg.T) / 0.25), 1).astype(int)
        dense = np.concatenate(
            [
                p + np.linspace(0, 1, k, endpoint=False)[:, None] * s
                for p, s, k in zip(pts[:-1], seg, n, strict=True)
            ]
        )
        assert town.on_surface(dense, "driving").mean() > 0.99


def _width(town) -> float:
    return town.bounds[2] - town.bounds[0]


def test_size_and_extent():
    small = generate_town(1, size=(2, 2), config=ProceduralTownConfig(dress=False))
    big = generate_town(1, size=(5, 4), config=ProceduralTownConfig(dress=False))
    assert _width(big) > _width(small) + 150
    by_extent = generate_town(1, extent=(400.0, 300.0), config=ProceduralTownConfig(dress=False))
    assert 300 < _width(by_extent) - 2 * ProceduralTownConfig().margin < 520
    with pytest.raises(ValueError):
        generate_town(0, size=(0, 2))
