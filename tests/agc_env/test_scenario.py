"""Scenarios and suites: the published pairs, dressing, instructions, JSON round trips."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from agc_env import load_suite, load_town
from agc_env.scenario import Scenario, SuiteError, builtin_suites, save_suite

SHARED = Path(__file__).resolve().parents[3] / "shared" / "maps" / "agc_vln"


@pytest.fixture(scope="module")
def suite():
    return load_suite("town10hd")


@pytest.fixture(scope="module")
def town():
    return load_town("town10hd")


def test_town10hd_suite_has_the_50_published_pairs(suite):
    assert len(suite) == 50
    assert suite[0].id == "town10hd_001" and suite[-1].id == "town10hd_050"


def test_every_start_and_goal_lands_on_a_driving_lane(suite, town):
    starts = np.array([s.ugv_start[:2] for s in suite])
    goals = np.array([s.goal[:2] for s in suite])
    assert town.on_surface(starts, "driving").all()
    assert town.on_surface(goals, "driving").all()


def test_pairs_match_the_published_coordinates_in_carla_frame(suite):
    path = SHARED / "town10hd_templates.json"
    if not path.is_file():
        pytest.skip("shared map data not beside the repo")
    published = json.loads(path.read_text())["episodes"]
    for s, p in zip(suite, published):
        assert s.goal[0] == pytest.approx(p["goal"]["x"])
        assert s.goal[1] == pytest.approx(-p["goal"]["y"])  # OpenDRIVE y = -CARLA y
        assert s.ugv_start[1] == pytest.approx(-p["ugv_spawn"]["y"])
        assert math.degrees(-s.ugv_start[2]) == pytest.approx(p["ugv_spawn"]["yaw"], abs=1e-3)
        d = math.hypot(s.goal[0] - s.ugv_start[0], s.goal[1] - s.ugv_start[1])
        assert d == pytest.approx(p["distance_m"], abs=0.1)
        # Our own instructions, never the published sentences.
        assert s.instruction != p["instruction"]


def test_uav_starts_60m_above_the_ugv(suite):
    for s in suite:
        assert s.uav_start[:2] == s.ugv_start[:2] and s.uav_start[2] == 60.0


def test_target_truck_sits_on_the_goal_and_instruction_names_it(suite):
    for s in suite:
        assert (s.target.x, s.target.y) == pytest.approx(s.goal[:2])
        assert s.target.kind == "truck" and s.target.id == "target"
        assert s.target.color_name in s.instruction
        assert "truck" in s.instruction


def test_distractors_make_mis_anchoring_possible(suite, town):
    same_colour = sum(
        any(d.kind == "truck" and d.color_name == s.target.color_name for d in s.distractors)
        for s in suite
    )
    assert 15 <= same_colour <= 45  # about 60 % of the episodes
    for s in suite:
        trucks = [d for d in s.distractors if d.kind == "truck"]
        assert len(trucks) >= 1
        for d in s.distractors:
            assert town.is_drivable(d.x, d.y)
            assert math.hypot(d.x - s.goal[0], d.y - s.goal[1]) > 5.0
            # The UGV's start is kept clear.
            assert math.hypot(d.x - s.ugv_start[0], d.y - s.ugv_start[1]) > 8.0


def test_instructions_vary(suite):
    assert len({s.instruction for s in suite}) >= 45


def test_published_suite_keeps_the_published_pairs(suite):
    data = json.loads(builtin_suites()["town10hd"].read_text())
    for s, p in zip(suite, data["pairs"], strict=True):
        assert s.id == p["id"]
        assert s.ugv_start == pytest.approx(p["ugv_start"]) and s.goal == pytest.approx(p["goal"])
        assert s.properties["road_distance"] > s.properties["straight_distance"] - 1e-6


def test_json_round_trip(suite, tmp_path):
    s = suite[3]
    assert Scenario.from_json(s.to_json()).to_dict() == s.to_dict()
    save_suite(suite[:5], tmp_path / "mine.json")
    back = load_suite(str(tmp_path / "mine.json"))
    assert [b.to_dict() for b in back] == [s.to_dict() for s in suite[:5]]


def test_bad_suite_file_is_a_clear_error(tmp_path):
    p = tmp_path / "broken.json"
    p.write_text("{not json")
    with pytest.raises(SuiteError, match="unreadable suite file"):
        load_suite(str(p))
    with pytest.raises(SuiteError, match="invalid scenario"):
        Scenario.from_dict({"id": "x"})
    with pytest.raises(SuiteError, match="unknown suite.*town10hd-hard"):
        load_suite("town99-hard")
