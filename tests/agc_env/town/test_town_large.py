"""Towns at CARLA's largest sizes: a 100,000 m2 procedural grid and a long highway."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agc_env.scenario import make_suite
from agc_env.tasks import measure_task
from agc_env.town import load_town
from agc_env.town.graph import connected_components
from agc_env.town.opendrive import parse_opendrive
from agc_env.town.parking import parking_slots
from agc_env.town.xodr_writer import highway_map


@pytest.fixture(scope="module")
def big():
    return load_town("procedural:11:8x7")


@pytest.mark.slow
def test_a_100000_m2_town_is_one_road_network_with_tasks(big):
    assert big.report.driving_area > 100_000
    labels = connected_components(big.graph)
    assert np.bincount(labels).max() > 0.95 * len(labels)
    assert len(parking_slots(big)) > 2000 and big.buildings and big.trees
    for s in make_suite(big, n=3, seed=1, difficulty="hard"):
        m = measure_task(big, s)
        assert 150 <= m["road_distance"] <= 300 and m["in_view"] is False


@pytest.mark.slow
def test_a_long_highway_imports_and_dresses(tmp_path):
    path = tmp_path / "Highway.xodr"
    path.write_text(highway_map(4400.0))
    town = load_town(path)
    assert town.report.driving_area == pytest.approx(4400 * 3 * 3.6 * 2 + 600 * 3.25 * 2, rel=0.05)
    assert town.report.extent[0] > 4000
    x0, y0, x1, y1 = town.bounds
    assert math.hypot(x1 - x0, y1 - y0) > 4000
    # the network holds together: one component spans the whole highway
    labels = connected_components(town.graph)
    main = np.bincount(labels).argmax()
    xs = town.graph.nodes[labels == main, 0]
    assert xs.max() - xs.min() > 4000


def test_highway_document_parses_without_dressing():
    town = parse_opendrive(highway_map(1000.0))
    assert town.report.roads == 3 and town.report.lanes_kept["driving"] == 3 * 2 * 2 + 2
