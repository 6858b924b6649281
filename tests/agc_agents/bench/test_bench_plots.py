"""The trajectory plot's view: the episode, not the whole town."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import agc_env
from agc_agents.bench.plots import episode_extent


@pytest.fixture(scope="module")
def scene():
    scenario = agc_env.load_suite("town10hd")[0]
    return scenario, agc_env.load_town(scenario.town)


def test_extent_frames_start_goal_and_both_trajectories(scene, make_record, make_agent):
    scenario, town = scene
    r = make_record()
    r.agents["ugv"].trajectory = [[0.0, -15.1, -69.7, 0.0], [30.0, -48.0, -98.0, 0.0]]
    r.agents["uav"].trajectory = [[0.0, -15.1, -69.7, 60.0], [60.0, -20.0, -137.0, 20.0]]
    r.planned_paths = [{"world_points": [[-15.0, -70.0], [-60.0, -75.0]], "accepted": True}]
    x0, y0, x1, y1 = episode_extent(r, scenario, town.bounds, margin=15.0)
    points = np.array([scenario.ugv_start[:2], scenario.goal[:2], [-20.0, -137.0], [-60.0, -75]])
    assert (points[:, 0] >= x0 + 15 - 1e-9).all() and (points[:, 0] <= x1 - 15 + 1e-9).all()
    assert (points[:, 1] >= y0 + 15 - 1e-9).all() and (points[:, 1] <= y1 - 15 + 1e-9).all()
    tx0, ty0, tx1, ty1 = town.bounds
    assert (x1 - x0) < 0.4 * (tx1 - tx0) and (y1 - y0) < 0.4 * (ty1 - ty0)  # zoomed in


def test_extent_keeps_a_minimum_size_and_stays_inside_the_town(scene, make_record):
    scenario, town = scene
    r = make_record()  # no trajectories: start and goal only
    x0, y0, x1, y1 = episode_extent(r, scenario, None, margin=0.0, min_size=200.0)
    assert x1 - x0 == pytest.approx(200.0) and y1 - y0 == pytest.approx(200.0)
    tx0, ty0, tx1, ty1 = town.bounds
    corner = dataclasses.replace(scenario, ugv_start=(tx0 + 1, ty0 + 1, 0.0))
    x0, y0, x1, y1 = episode_extent(r, corner, town.bounds, margin=20.0)
    assert x0 >= tx0 - 1e-9 and y0 >= ty0 - 1e-9  # slid inside, not cut
    assert x0 <= tx0 + 1 and y0 <= ty0 + 1  # the start is still in view
