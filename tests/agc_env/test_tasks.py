"""The task generator: knobs met and measured from the geometry, suites, instructions."""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pytest

from agc_env import load_suite, load_town
from agc_env.frames import COMPASS_WORDS
from agc_env.scenario import SuiteError, builtin_suites, make_suite, save_suite
from agc_env.tasks import (
    DIFFICULTIES,
    LANDMARK_RANGE,
    TaskError,
    TaskKnobs,
    describe_place,
    knobs_for,
    measure_task,
    place_landmarks,
)
from agc_env.town.loader import packaged_path
from agc_env.town.parking import Occupancy, footprints_overlap
from agc_env.town.procedural import ProceduralTownConfig, generate_town


@pytest.fixture(scope="module")
def t10():
    return load_town("town10hd")


@pytest.fixture(scope="module")
def medium(t10):
    return make_suite("town10hd", n=6, seed=4, difficulty="medium")


@pytest.fixture(scope="module")
def hard(t10):
    return make_suite("town10hd", n=4, seed=2, difficulty="hard")


def _check_knobs(town, scenarios, knobs: TaskKnobs):
    for s in scenarios:
        m = measure_task(town, s)  # recomputed from the geometry, not read from the file
        assert math.isfinite(m["road_distance"])  # reachable by road
        assert m["road_distance"] == pytest.approx(s.properties["road_distance"], abs=0.01)
        if knobs.road_distance:
            lo, hi = knobs.road_distance
            assert lo <= m["road_distance"] <= hi
        if knobs.straight_distance:
            lo, hi = knobs.straight_distance
            assert lo <= m["straight_distance"] <= hi
        if knobs.in_view is not None:
            assert m["in_view"] is knobs.in_view
        assert knobs.same_color[0] <= m["same_color"] <= knobs.same_color[1]
        assert knobs.same_kind[0] <= m["same_kind"] <= knobs.same_kind[1]
        if knobs.occlusion is not None:
            assert m["occlusion"] in knobs.occlusion
        t = s.target
        for d in s.distractors:
            same = d.kind == "truck" and (d.color_name == t.color_name or d.length == t.length)
            lo, hi = knobs.confuser_distance if same else knobs.distractor_distance
            assert lo - 1e-6 <= math.hypot(d.x - t.x, d.y - t.y) <= hi + 1e-6
        assert s.uav_start[2] == knobs.uav_altitude and s.time_budget == knobs.time_budget


def _check_clear(town, s):
    """No vehicle of the task overlaps another, a building, a trunk or a parked car."""
    vehicles = s.vehicles
    occ = Occupancy(town)
    for i, v in enumerate(vehicles):
        assert occ.is_free(v, 0.3), (s.id, v.id)
        for w in vehicles[i + 1 :]:
            assert not footprints_overlap(v.corners(), w.corners()), (s.id, v.id, w.id)


def test_medium_tasks_meet_their_knobs(t10, medium):
    _check_knobs(t10, medium, DIFFICULTIES["medium"])
    for s in medium:
        _check_clear(t10, s)
        assert s.properties["difficulty"] == "medium"


def test_hard_tasks_are_far_out_of_view_with_confusers_and_cover(t10, hard):
    _check_knobs(t10, hard, DIFFICULTIES["hard"])
    for s in hard:
        assert s.properties["in_view"] is False and s.properties["same_color"] >= 2
        assert s.properties["occlusion"] in ("canopy", "shadow")


def test_targets_park_at_the_kerb_facing_along_the_lane(t10, medium):
    from agc_env.scenario import lane_heading_at

    at_kerb = [s for s in medium if s.properties["placement"] in ("kerb", "shoulder")]
    assert at_kerb
    for s in at_kerb:
        t = s.target
        heading, off = lane_heading_at(t10, t.x, t.y)
        assert 0.5 < off < 4.5  # beside a lane centre, not on it
        assert abs(math.sin(t.yaw - heading)) < 0.2  # along the lane


def test_knob_overrides_and_in_view(t10):
    knobs = knobs_for("easy", in_view=True, same_color=[0, 0], same_kind=[2, 2], cars=[0, 0])
    scenarios = make_suite(t10, n=3, seed=9, knobs=knobs)
    _check_knobs(t10, scenarios, knobs)
    for s in scenarios:
        assert not [d for d in s.distractors if d.kind == "car"]
        assert s.properties["difficulty"] == "easy+custom"


@pytest.mark.parametrize("in_view", [True, False])
def test_the_target_is_in_or_out_of_the_start_view_as_asked(t10, in_view):
    # at 80-150 m by road a target may be either: the knob decides, the image agrees
    knobs = knobs_for("medium", in_view=in_view)
    scenarios = make_suite(t10, n=3, seed=3, knobs=knobs)
    _check_knobs(t10, scenarios, knobs)


def test_a_short_suite_is_the_start_of_a_long_one(t10):
    a = make_suite("town10hd", n=2, seed=5, difficulty="easy")
    b = make_suite("town10hd", n=3, seed=5, difficulty="easy")
    assert [s.to_dict() for s in a] == [s.to_dict() for s in b[:2]]
    c = make_suite("town10hd", n=2, seed=6, difficulty="easy")
    assert [s.goal for s in a] != [s.goal for s in c]


def test_impossible_or_invalid_knobs_are_clear_errors(t10, monkeypatch):
    import agc_env.tasks

    monkeypatch.setattr(agc_env.tasks, "MAX_ATTEMPTS", 60)
    with pytest.raises(SuiteError, match="no draw met the knobs"):
        make_suite(t10, n=1, seed=0, road_distance=[40, 60], straight_distance=[200, 210])
    with pytest.raises(SuiteError, match="longer than the whole road network"):
        make_suite(t10, n=1, seed=0, road_distance=[50_000, 60_000], straight_distance=None)
    bare = generate_town(1, size=(2, 2), config=ProceduralTownConfig(dress=False))
    with pytest.raises(SuiteError, match="no parking of kind"):
        make_suite(bare, n=1, placement=["lot"])
    with pytest.raises(TaskError, match="unknown task knobs"):
        knobs_for("easy", road_distnce=[1, 2])
    with pytest.raises(TaskError, match="same_color"):
        TaskKnobs(same_color=(3, 1))
    with pytest.raises(SuiteError, match="unknown difficulty"):
        make_suite(t10, n=1, difficulty="extreme")


def test_instructions_stay_short_on_towns_of_every_size():
    words = set(COMPASS_WORDS)
    for blocks in ((2, 2), (10, 8)):
        # the large ones undressed (junction landmarks only), to keep the test quick
        config = ProceduralTownConfig(dress=blocks == (2, 2))
        town = generate_town(3, size=blocks, config=config)
        rng = np.random.default_rng(0)
        lo, hi = np.array(town.bounds[:2]), np.array(town.bounds[2:])
        for x, y in rng.uniform(lo + 40, hi - 40, size=(40, 2)):
            text = describe_place(town, float(x), float(y))
            assert len(text.split()) <= 14, text
            assert sum(w.strip(",.") in words for w in text.split()) <= 1, text
            chosen = place_landmarks(town, float(x), float(y))
            assert len(chosen) <= 2
            for lm, name in chosen:
                assert math.hypot(lm.x - x, lm.y - y) <= LANDMARK_RANGE
                assert name in text
            if not chosen:
                assert text == "by the road"


def test_suites_round_trip_from_another_folder(tmp_path, monkeypatch):
    src = tmp_path / "mine"
    (src / "maps").mkdir(parents=True)
    text = packaged_path("Town01.xodr").read_text()
    # not byte-identical to the packaged map, so it is stored by path and hash
    (src / "maps" / "MyTown.xodr").write_text(text.replace("<header", "<!-- mine -->\n<header", 1))
    scenarios = make_suite(src / "maps" / "MyTown.xodr", n=2, seed=1)
    save_suite(scenarios, src / "suites" / "mine.json")
    data = json.loads((src / "suites" / "mine.json").read_text())
    assert data["towns"]["MyTown"]["path"] == "../maps/MyTown.xodr"
    assert all(sc["town"] == "MyTown" for sc in data["scenarios"])
    moved = tmp_path / "elsewhere" / "copy"
    shutil.copytree(src, moved)
    shutil.rmtree(src)
    monkeypatch.chdir(tmp_path)
    back = load_suite(str(moved / "suites" / "mine.json"))
    assert [b.goal for b in back] == [s.goal for s in scenarios]
    assert back[0].town == str((moved / "maps" / "MyTown.xodr").resolve())
    assert load_town(back[0].town).name == "MyTown"
    # a changed map is refused
    with open(moved / "maps" / "MyTown.xodr", "a") as fh:
        fh.write("\n")
    with pytest.raises(SuiteError, match="has changed"):
        load_suite(str(moved / "suites" / "mine.json"))


def test_a_packaged_map_is_stored_by_its_builtin_name(tmp_path):
    scenarios = make_suite(packaged_path("Town01.xodr"), n=1, seed=2)
    save_suite(scenarios, tmp_path / "t.json")
    data = json.loads((tmp_path / "t.json").read_text())
    assert data["towns"] == {} and data["scenarios"][0]["town"] == "town01"


def test_shipped_suites_load_and_their_vehicles_stand_clear():
    shipped = builtin_suites()
    assert {"town10hd", "town10hd-medium", "town10hd-hard", "town01-easy", "town01-medium"} <= set(
        shipped
    )
    for name in shipped:
        suite = load_suite(name)
        assert len(suite) == 50, name
        town = load_town(suite[0].town)
        for s in suite[::10]:
            _check_clear(town, s)
            generator = json.loads(shipped[name].read_text())["generator"]
            if "knobs" in generator:
                _check_knobs(town, [s], TaskKnobs.from_dict(generator["knobs"]))


def test_targets_can_park_in_a_car_park_facing_the_lane(t10):
    from agc_env.town.parking import parking_slots

    (s,) = make_suite(t10, n=1, seed=3, placement=["lot"], straight_distance=None)
    assert s.properties["placement"] == "lot"
    slots = parking_slots(t10)
    lots = np.nonzero(slots.kind == "lot")[0]
    k = lots[np.argmin(np.hypot(*(slots.edge[lots] - [s.target.x, s.target.y]).T))]
    facing = np.array([math.cos(s.target.yaw), math.sin(s.target.yaw)])
    assert facing @ -slots.inward[k] > 0.99  # nose towards the lane
    assert "car park" in s.instruction


def test_starts_keep_clear_of_parked_cars():
    town = load_town("town01")
    for s in make_suite(town, n=3, seed=8):
        for car in town.parked:
            assert math.hypot(car.x - s.ugv_start[0], car.y - s.ugv_start[1]) > 3.0
