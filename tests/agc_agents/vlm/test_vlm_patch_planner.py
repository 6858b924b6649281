"""The VLM-like planner: patch tokens, step-by-step decoding, patch-precision waypoints."""

import numpy as np
import pytest
import vlm_synth

from agc_agents.shared_map import annotate
from agc_agents.vlm import OfflineVLM, prompts
from agc_agents.vlm.offline import OfflineConfig
from agc_agents.vlm.patch_planner import PatchConfig, decode_route, patch_road, patch_route


def test_patch_road_is_the_road_share_per_patch():
    road = np.zeros((60, 80), np.uint8)
    road[:, :20] = 1  # the left quarter is road
    grid = patch_road(road, (160, 120), 40)  # the mask covers a 160 x 120 image
    assert grid.shape == (3, 4)
    # (the mask is upsampled bilinearly: a border softens by a fraction of a cell)
    assert np.allclose(grid[:, 0], 1.0, atol=0.01) and np.allclose(grid[:, 1:], 0.0, atol=0.01)
    edge = patch_road(np.ones((120, 150), np.uint8), (150, 120), 40)  # a partial last column
    assert edge.shape == (3, 4) and np.allclose(edge, 1.0)


def _grid(rows):
    return np.array([[1.0 if ch == "#" else 0.0 for ch in r] for r in rows])


def test_decoding_follows_a_turning_road():
    grid = _grid(
        [
            "#.......",
            "#.......",
            "#.......",
            "########",
        ]
    )
    path = decode_route(grid, (0, 0), (7, 3), PatchConfig(lookahead=3))
    assert all(grid[y, x] == 1.0 for x, y in path)  # on the road all the way
    assert max(abs(path[-1][0] - 7), abs(path[-1][1] - 3)) <= 1


def test_no_search_means_a_dead_end_is_taken():
    """A street straight toward GOAL that dead-ends looks best step by step; the way
    round (up, along the top, down) does not. The decoder takes the dead end (it cannot
    go back) and crosses what is not road to GOAL: the failure a search would not make."""
    grid = _grid(
        [
            "##########",
            "#........#",
            "#........#",
            "#........#",
            "#####....#",
        ]
    )
    start, goal = (0, 4), (9, 4)
    path = decode_route(grid, start, goal, PatchConfig(lookahead=2))
    assert path[1:5] == [(1, 4), (2, 4), (3, 4), (4, 4)]  # into the dead-end street
    assert any(grid[y, x] == 0.0 for x, y in path)  # then across the block
    assert max(abs(path[-1][0] - goal[0]), abs(path[-1][1] - goal[1])) <= 1


def test_route_has_exactly_n_waypoints_at_patch_centres():
    road = np.zeros((96, 128), np.uint8)
    road[40:56, :] = 1
    road[:, 56:72] = 1
    pts = patch_route(road, (1280, 960), (20.0, 470.0), (630.0, 20.0), 10, PatchConfig(28))
    assert pts.shape == (10, 2)
    assert np.allclose((pts % 28) - 14, 0.0)  # each at its patch's centre
    assert np.hypot(*(pts[0] - (20, 470))) < 28 and np.hypot(*(pts[-1] - (630, 20))) < 28


def test_sampling_is_seeded():
    road = np.ones((96, 128), np.uint8)
    cfg = PatchConfig(28)

    def route(seed):
        rng = np.random.default_rng(seed)
        return patch_route(road, (1280, 960), (100, 800), (1100, 150), 10, cfg, 1.0, rng)

    assert np.array_equal(route(3), route(3))
    assert any(not np.array_equal(route(3), route(s)) for s in range(4, 12))


def test_offline_vlm_answers_with_the_patch_planner():
    scene = vlm_synth.town(seed=2)
    size = (scene.image.shape[1], scene.image.shape[0])
    u = scene.road_centres_u[1]
    v0, v1 = scene.road_centres_v[0], scene.road_centres_v[-1]
    car, goal = (u, v0), (u, v1)
    shown = annotate(scene.image, "car_goal_line", car, goal)
    p = prompts.plan_path(size, "car_goal_line", car, goal)
    vlm = OfflineVLM(OfflineConfig(planner="patch"), temperature=0.0)
    r = vlm.query("plan_path", p, [shown])
    assert r.ok and len(r.parsed["waypoints"]) == 10
    switched = OfflineVLM(planner="patch", patch_px=16)  # --set vlm.planner / vlm.patch_px
    assert switched.config.planner == "patch" and switched.config.patch.patch_px == 16
    assert switched.cache_params()["planner"] == "patch"  # a different answer, another key
    with pytest.raises(ValueError):
        OfflineConfig(planner="astar")
    with pytest.raises(ValueError):
        PatchConfig(patch_px=2)
