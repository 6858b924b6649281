"""Pedestrians: the walkway network, a long run on sidewalks and crosswalks, crossings,
cars yielding, determinism."""

import numpy as np
import pytest
from traffic_checks import Footprints, box_corners, on_walkway

from agc_env.seeding import stream
from agc_env.traffic import Crowd, Fleet
from agc_env.traffic.pedestrians import BODY_RADIUS, CROSS
from agc_env.traffic.traffic import crossing_lanes


def test_walkways_lie_on_sidewalks_and_crosswalks(town, walkways):
    p = walkways.paths
    pts = np.column_stack([p.x, p.y])
    assert on_walkway(town, pts).all()
    assert not Footprints(town).inside(pts).any()
    found = {c.crosswalk for c in walkways.crossings if c is not None}
    assert found == set(range(len(town.crosswalks)))  # every crosswalk is walked over
    for c in walkways.crossings:
        if c is not None:
            assert 0.0 < c.road_in < c.road_out


@pytest.fixture(scope="module")
def run(town, lanes, walkways, scenario, ugv_start):
    """30 cars and 60 pedestrians for 150 s at 1 Hz; pedestrian and car poses."""
    fleet = Fleet(lanes, stream(3, "traffic"), 30, statics=list(scenario.vehicles),
                  avoid=ugv_start)  # fmt: skip
    crowd = Crowd(walkways, stream(3, "pedestrians"), 60, crossing_lanes(town), ugv_start)
    frames = []
    for _ in range(150):
        fleet.update(1.0, ugv_start, crowd.stops())
        crowd.update(1.0, ugv_start, fleet)
        cars = [box_corners(fleet.x[i], fleet.y[i], fleet.yaw[i], fleet.length[i],
                            fleet.width[i]) for i in range(fleet.n)]  # fmt: skip
        frames.append((np.column_stack([crowd.x, crowd.y]), crowd.state.copy(), cars))
    return crowd, frames


def test_pedestrians_stay_on_walkways_and_out_of_buildings(town, run):
    _, frames = run
    solid = Footprints(town)
    for pts, _, _ in frames:
        assert on_walkway(town, pts).all()
        assert not solid.inside(pts).any()


def test_pedestrians_walk_and_cross(run):
    crowd, frames = run
    first, last = frames[0][0], frames[-1][0]
    assert np.median(np.hypot(*(last - first).T)) > 5.0
    crossers = np.array([state == CROSS for _, state, _ in frames]).any(axis=0)
    assert crossers.sum() >= 5


def test_cars_never_run_into_pedestrians(run):
    _, frames = run
    for pts, _, cars in frames:
        for q in cars:
            c, u = q.mean(axis=0), q[0] - q[3]  # centre, front-right minus rear-right
            length = float(np.hypot(*u))
            u = u / length
            v = np.array([-u[1], u[0]])
            d = pts - c
            inside = (np.abs(d @ u) < length / 2 + BODY_RADIUS) & (
                np.abs(d @ v) < 0.9 + BODY_RADIUS
            )
            assert not inside.any()


def test_same_seed_same_pedestrians(town, walkways, ugv_start):
    def poses(seed):
        crowd = Crowd(walkways, stream(seed, "pedestrians"), 20, avoid=ugv_start)
        for _ in range(20):
            crowd.update(1.0, ugv_start)
        return np.column_stack([crowd.x, crowd.y])

    assert np.array_equal(poses(4), poses(4))
    assert not np.allclose(poses(4), poses(5))
