"""Failure attribution on constructed episodes: each stage and its checks."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from agc_agents.bench.attribution import (
    annotate_localisation,
    attribute,
    attribution_table,
    check_path,
)
from agc_agents.bench.runner import EpisodeSpec, derive_seed, run_episode
from agc_agents.vlm import OfflineVLM
from agc_agents.vlm.prompts import parse_prompt
from agc_env.town.model import Building, RoadGraph, Town, Tree, Vehicle


def truck(x, y, id_):
    return Vehicle(x, y, 0.0, 5.4, 2.3, 3.2, (200, 35, 30), "red", kind="truck", id=id_)


@pytest.fixture
def scenario():
    return SimpleNamespace(
        target=truck(100.0, 0.0, "target"),
        distractors=[
            truck(60.0, 20.0, "d1"),
            Vehicle(100.0, 8.0, 0.0, 4.0, 1.8, 1.5, (0, 0, 200), "blue", kind="car", id="c1"),
        ],
    )


@pytest.fixture
def town():
    # an east-west road 10 m wide from x=-20 to 120, a building north of it, a tree on it
    road = np.array([[-20.0, -5.0], [120.0, -5.0], [120.0, 5.0], [-20.0, 5.0]])
    house = np.array([[20.0, 10.0], [40.0, 10.0], [40.0, 30.0], [20.0, 30.0]])
    return Town(
        name="test",
        lanes={"driving": [road]},
        centerlines=[],
        graph=RoadGraph(np.array([[-20.0, 0.0], [120.0, 0.0]]), [(0, 1, 140.0)]),
        buildings=[Building(house, 12.0)],
        trees=[Tree(80.0, 3.0, 3.0, 8.0, trunk_radius=0.4)],
        bounds=(-30.0, -40.0, 130.0, 40.0),
    )


def locs(points, scenario):
    return [
        {"time": 3.0 * i, "world_xy": list(p), **annotate_localisation(p, scenario)}
        for i, p in enumerate(points)
    ]


def failed(make_record, make_agent, method="agc-vln", **fields):
    return make_record(
        method,
        uav=make_agent(False, None, 30.0, 50.0, min_distance=25.0),
        ugv=make_agent(False, None, 40.0, 20.0, min_distance=35.0),
        **fields,
    )


def test_annotate_localisation(scenario):
    a = annotate_localisation((61.0, 21.0), scenario)
    assert a["nearest_distractor"] == "d1"  # cars are not trucks
    assert a["distractor_distance"] == pytest.approx(np.hypot(1, 1))
    assert a["target_distance"] == pytest.approx(np.hypot(39, 21))


def test_wrong_truck(make_record, make_agent, scenario):
    r = failed(
        make_record,
        make_agent,
        localisations=locs([(61.0, 19.0), (99.0, 1.0), (100.0, 0.5)], scenario),
    )
    assert attribute(r) == ("global_localisation", "wrong_truck")


def test_unstable_points(make_record, make_agent, scenario):
    pts = [(100.0, 1.0), (130.0, 30.0), (95.0, -10.0), (140.0, 20.0)]
    r = failed(make_record, make_agent, localisations=locs(pts, scenario))
    assert attribute(r) == ("global_localisation", "unstable")


def test_never_near_and_none(make_record, make_agent, scenario):
    pts = [(20.0, -20.0), (22.0, -21.0), (21.0, -19.0)]
    r = failed(make_record, make_agent, localisations=locs(pts, scenario))
    assert attribute(r) == ("global_localisation", "never_near_target")
    assert attribute(failed(make_record, make_agent)) == ("global_localisation", "no_localisation")


def test_check_path_against_town(town):
    ok = check_path([[-10.0, 0.0], [50.0, 0.0], [110.0, -1.0]], town)
    assert ok["valid"] and ok["buildings"] == 0 and ok["trees"] == 0
    assert ok["offroad_fraction"] < 0.05
    assert ok["length"] == pytest.approx(60 + np.hypot(60, 1))
    through_house = check_path([[10.0, 0.0], [30.0, 20.0], [50.0, 0.0]], town)
    assert through_house["buildings"] == 2 and not through_house["valid"]
    through_tree = check_path([[70.0, 3.0], [90.0, 3.0]], town)
    assert through_tree["trees"] == 1 and through_tree["buildings"] == 0
    off_map = check_path([[100.0, 0.0], [100.0, 60.0]], town)
    assert off_map["off_map"] and off_map["offroad_fraction"] > 0.5


def test_path_planning_stage(make_record, make_agent, scenario, town):
    good = locs([(100.5, 0.5), (100.0, 0.2), (99.8, 0.0)], scenario)
    bad_path = [[10.0, 0.0], [30.0, 20.0], [50.0, 0.0]]
    r = failed(
        make_record,
        make_agent,
        localisations=good,
        planned_paths=[
            {
                "time": 3.0,
                "accepted": False,
                "world_points": [[0, 0], [0, 35]],
                "check": check_path([[0, 0], [0, 35]], town),
            },
            {
                "time": 6.0,
                "accepted": True,
                "world_points": bad_path,
                "check": check_path(bad_path, town),
            },
        ],
    )
    assert attribute(r) == ("path_planning", "through_building")
    # a rejected path does not count: only the good accepted one remains
    r.planned_paths[1]["check"] = check_path([[-10.0, 0.0], [110.0, 0.0]], town)
    assert attribute(r)[0] == "local_execution"


def test_undrivable_path_under_oracle_goal_is_planning(make_record, make_agent, scenario, town):
    """With GOAL drawn at the episode's goal the UGV's path does not rest on the UAV's
    localisation: a path through a house is the planner's fault even if the UAV also
    mis-localised. With a perceived GOAL the localisation comes first, as GOAL rests on it."""
    lost = locs([(20.0, -20.0), (22.0, -21.0), (21.0, -19.0)], scenario)
    bad = [[10.0, 0.0], [30.0, 20.0], [50.0, 0.0]]
    paths = [{"accepted": True, "world_points": bad, "check": check_path(bad, town)}]
    oracle = failed(make_record, make_agent, localisations=lost, planned_paths=paths)
    assert attribute(oracle) == ("path_planning", "through_building")
    perceived = failed(
        make_record, make_agent, "agc-vln-perceived", localisations=lost, planned_paths=paths
    )
    assert attribute(perceived) == ("global_localisation", "never_near_target")
    # a drivable path leaves the oracle-GOAL failure with the localisation, as before
    fine = [[-10.0, 0.0], [110.0, 0.0]]
    oracle.planned_paths = [
        {"accepted": True, "world_points": fine, "check": check_path(fine, town)}
    ]
    assert attribute(oracle) == ("global_localisation", "never_near_target")


class StraightLineVLM(OfflineVLM):
    """The offline responder, but its plan_path answer is the straight CAR-GOAL line: a
    planner that ignores the road."""

    def respond(self, task, prompt, images, temperature=None, seed=None):
        if task != "plan_path":
            return super().respond(task, prompt, images, temperature, seed)
        info = parse_prompt(prompt)
        pts = np.linspace(info.car_px, info.goal_px, info.n_waypoints or 10)
        return json.dumps({"waypoints": pts.round(1).tolist()})


def test_a_real_undrivable_plan_is_attributed_to_planning():
    """Episode 2 of the published suite: the straight line from the car to the goal
    crosses a building. Driven on the real env and attributed from the record alone."""
    spec = EpisodeSpec(
        method="agc-vln",
        team="agc-vln",
        suite="town10hd",
        episode=1,
        run=0,
        seed=derive_seed(0, 1, 0),
        env_options={"time_budget": 30.0},
    )
    r = run_episode(spec, vlm=StraightLineVLM())
    accepted = [p for p in r.planned_paths if p["accepted"]]
    assert accepted and accepted[0]["check"]["buildings"] >= 1
    assert r.agents["ugv"].collisions_by_kind.get("building", 0) >= 1  # it drove into it
    assert not r.success
    assert (r.failure_stage, r.failure_detail) == ("path_planning", "through_building")


def test_local_execution_details(make_record, make_agent, scenario, town):
    good = locs([(100.5, 0.5), (100.0, 0.2), (99.8, 0.0)], scenario)
    path = [
        {
            "accepted": True,
            "world_points": [[-10, 0], [110, 0]],
            "check": check_path([[-10.0, 0.0], [110.0, 0.0]], town),
        }
    ]
    close = make_record(
        uav=make_agent(False, None, 30.0, 50.0, min_distance=25.0),
        ugv=make_agent(False, None, 8.0, 20.0, min_distance=7.0),
        localisations=good,
        planned_paths=path,
    )
    assert attribute(close) == ("local_execution", "close_out_of_time")
    crash = make_record(
        uav=make_agent(False, None, 30.0, 50.0, min_distance=25.0),
        ugv=make_agent(False, None, 40.0, 20.0, collisions_by_kind={"building": 2}),
        localisations=good,
        planned_paths=path,
    )
    assert attribute(crash) == ("local_execution", "collision")


def test_single_agent_and_success(make_record, make_agent):
    fpv = make_record(
        "ugv-fpv",
        uav=make_agent(False, None, 60.0, 0.0, active=False),
        ugv=make_agent(False, None, 40.0, 20.0),
    )
    assert attribute(fpv) == ("local_execution", "far")
    win = make_record(uav=make_agent(True, 50.0, 3.0, 50.0, 50.0, 50.0))
    assert attribute(win) == (None, "")


def test_table(make_record, make_agent, scenario, paper_like_records):
    wrong = failed(make_record, make_agent, episode=7, localisations=locs([(61.0, 19.0)], scenario))
    table = attribution_table([*paper_like_records, wrong])["agc-vln"]
    # paper_like_records[2] failed with no localisations; `wrong` anchored on d1
    assert table["failed"] == 2
    assert table["stages"] == {"global_localisation": 2, "path_planning": 0, "local_execution": 0}
    assert table["details"] == {
        "global_localisation/no_localisation": 1,
        "global_localisation/wrong_truck": 1,
    }
    assert table["fractions"]["global_localisation"] == 1.0
