"""Dressing by land use: city where the streets are dense, countryside elsewhere."""

from __future__ import annotations

import numpy as np
import pytest

from agc_env.town import load_town
from agc_env.town.city import dress_town
from agc_env.town.opendrive import parse_opendrive
from agc_env.town.procedural import ProceduralTownConfig, generate_town
from agc_env.town.xodr_writer import highway_map

RURAL = ("field", "field_dry", "forest")


@pytest.fixture(scope="module")
def highway():
    return dress_town(parse_opendrive(highway_map(800.0)), seed=3)


def _distance_to_driving(town, pts: np.ndarray) -> np.ndarray:
    lanes = np.concatenate([np.asarray(c.points) for c in town.centerlines])
    return np.array([np.hypot(*(lanes - p).T).min() for p in pts])


def test_a_dense_street_grid_is_all_city():
    town = load_town("procedural:3")
    assert not any(town.areas.get(k) for k in RURAL)
    assert min(b.height for b in town.buildings) >= 8.0  # city heights, no farms


def test_a_highway_runs_through_fields_and_woods(highway):
    assert all(highway.areas.get(k) for k in RURAL)
    assert len(highway.trees) > 200  # the woods
    # no city buildings: only farmsteads, beside the rural road, never the highway
    assert all(b.height <= 9.0 for b in highway.buildings)
    for b in highway.buildings:
        assert abs(b.centroid[1]) > 40.0 or abs(b.centroid[0]) < 60.0
    assert not highway.parked  # nobody parks on a highway
    kinds = {lm.kind for lm in highway.landmarks}
    assert "wood" in kinds and "tower" not in kinds


def test_woods_are_dense_near_roads_and_sparse_inside(highway):
    trees = np.array([[t.x, t.y] for t in highway.trees])
    d = _distance_to_driving(highway, trees[::5])
    assert (d < 55).sum() > (d > 55).sum() * 0.5


def test_large_blocks_become_suburbs_and_farmland():
    cfg = ProceduralTownConfig(block_size=(230.0, 260.0), jitter=4.0)
    town = generate_town(5, size=(2, 2), config=cfg)
    heights = np.array([b.height for b in town.buildings])
    assert (heights <= 9.0).mean() > 0.5  # houses, not downtown
    assert town.areas.get("grass")


def test_kerbside_towns_get_parked_cars():
    for spec in ("town10hd", "town01", "procedural:3"):
        town = load_town(spec)
        assert len(town.parked) >= 10, spec
        for car in town.parked:
            assert (
                town.on_surface([[car.x, car.y]], "driving").any()
                or town.on_surface([[car.x, car.y]], "shoulder").any()
            )


def test_fringe_car_parks_hold_target_bays():
    from agc_env.town.parking import parking_slots

    town = load_town("town10hd")
    lots = town.areas.get("parking", [])
    assert lots
    slots = parking_slots(town)
    assert (slots.kind == "lot").sum() >= 4
