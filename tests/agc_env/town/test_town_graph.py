"""The road graph and shortest paths: synthetic lanes and Town10HD's published pairs."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import agc_env.town
from agc_env.town import LaneCenterline, load_town
from agc_env.town.graph import build_road_graph, connected_components, shortest_path

SUITE = Path(agc_env.town.__file__).resolve().parents[1] / "data" / "suites" / "town10hd.json"


def _lane(id_, road, pts, width=3.5):
    return LaneCenterline(id=id_, road=road, points=np.asarray(pts, float), width=width)


def _pairs() -> list[tuple[np.ndarray, np.ndarray]]:
    pairs = json.loads(SUITE.read_text())["pairs"]
    return [(np.array(p["ugv_start"][:2]), np.array(p["goal"][:2])) for p in pairs]


def _densify(path: np.ndarray, step: float = 0.25) -> np.ndarray:
    out = [path[:1]]
    for a, b in zip(path[:-1], path[1:], strict=True):
        n = max(int(math.ceil(np.hypot(*(b - a)) / step)), 1)
        out.append(a + np.linspace(0, 1, n + 1)[1:, None] * (b - a))
    return np.concatenate(out)


def test_nodes_spaced_along_lanes_and_ends_joined():
    a = _lane("a", "r1", [[0, 0], [20, 0]])
    b = _lane("b", "r2", [[20.5, 0], [20.5, 30]])  # starts 0.5 m from a's end
    g = build_road_graph([a, b])
    assert len(g.nodes) == 11 + 16
    length, pts = shortest_path(g, [0, 0], [20.5, 30])
    assert length == pytest.approx(20 + 0.5 + 30)
    assert np.allclose(pts[0], [0, 0]) and np.allclose(pts[-1], [20.5, 30])


def test_sideways_links_only_between_neighbouring_lanes_of_one_road():
    lanes = [
        _lane("r:-1", "r", [[0, -1.75], [40, -1.75]]),
        _lane("r:1", "r", [[0, 1.75], [40, 1.75]]),
        _lane("q:1", "q", [[0, 5.25], [40, 5.25]]),  # adjacent, but another road
    ]
    g = build_road_graph(lanes)
    labels = connected_components(g)
    first = slice(0, 21)
    second = slice(21, 42)
    assert len(set(labels[first]) | set(labels[second])) == 1
    assert set(labels[42:]).isdisjoint(labels[:42])
    # crossing over costs a little more than the lateral distance
    length, _ = shortest_path(g, [20, -1.75], [24, 1.75])
    assert math.hypot(4, 3.5) <= length <= 4 + 3.5 + 1e-9


def test_unreachable_goal_gives_infinity():
    g = build_road_graph([_lane("a", "a", [[0, 0], [10, 0]]), _lane("b", "b", [[0, 50], [10, 50]])])
    length, pts = shortest_path(g, [0, 0], [10, 50])
    assert math.isinf(length) and pts.shape == (0, 2)


@pytest.fixture(scope="module")
def town():
    return load_town("town10hd")


def test_town10hd_graph_is_connected(town):
    assert connected_components(town.graph).max() == 0


@pytest.mark.parametrize("index", [0, 17, 41])
def test_published_pair_paths_stay_on_driving_lanes(town, index):
    start, goal = _pairs()[index]
    length, pts = shortest_path(town.graph, start, goal)
    assert length >= np.hypot(*(goal - start))
    assert length == pytest.approx(np.hypot(*np.diff(pts, axis=0).T).sum())
    on = town.on_surface(_densify(pts), "driving")
    assert on.mean() > 0.99
    back, _ = shortest_path(town.graph, goal, start)
    assert back == pytest.approx(length, abs=1e-6)


def test_every_published_pair_has_a_route(town):
    for start, goal in _pairs():
        length, _ = town.shortest_drivable_path(start, goal)
        assert np.hypot(*(goal - start)) <= length < 6 * np.hypot(*(goal - start)) + 50
