"""The offline responder on simulator renders: accuracy floors (measured: docs/vlm.md).

The responder gets only pixels and prompt text; ground truth comes from the simulator.
"""

import numpy as np
import pytest
import vlm_sim_eval as sim

from agc_agents.vlm import OfflineVLM


@pytest.fixture(scope="module")
def world():
    return sim.world()


def test_locate_without_same_colour_distractors(world):
    vlm, rng = OfflineVLM(), np.random.default_rng(11)
    trials = [
        sim.locate_trial(world, vlm, rng, alt, False) for alt in sim.ALTITUDES for _ in range(8)
    ]
    err = np.array([t["error_m"] for t in trials])
    # Measured with this seed: median 1.7 m, 72-75 % within 5 m (66 % with an earlier
    # renderer), 91 % "descend".
    assert np.median(err) < 2.3
    assert (err <= 5.0).mean() >= 0.65
    # Found targets are descended onto (3D-SPF must get close).
    assert np.mean([t["height"] == -1 for t in trials]) >= 0.85


def test_locate_with_a_same_colour_distractor_truck(world):
    vlm, rng = OfflineVLM(), np.random.default_rng(12)
    trials = [
        sim.locate_trial(world, vlm, rng, alt, True) for alt in (30.0, 90.0) for _ in range(8)
    ]
    err = np.array([t["error_m"] for t in trials])
    # Measured: 44-50 % within 5 m on the first release's town; 31 % (5 of 16) since the
    # land-use dressing parks cars at every kerb (more vehicles beside each target). The
    # landmark in the instruction is not used.
    assert (err <= 5.0).mean() >= 0.30


def test_plan_path_stays_on_lanes(world):
    vlm, rng = OfflineVLM(), np.random.default_rng(13)
    trials = [
        sim.plan_trial(world, vlm, rng, 60.0, give) for give in (True, False) for _ in range(5)
    ]
    assert all(t["ok"] and t["n"] == 10 for t in trials)
    assert max(max(t["first_err_px"], t["last_err_px"]) for t in trials) < 6.0
    on = np.mean([t["on_road"] for t in trials])
    straight = np.mean([t["on_road_straight"] for t in trials])
    # Measured: 0.92 of the path on driving lanes, vs 0.58 for the straight CAR-GOAL line.
    assert on >= 0.87 and on > straight + 0.25


def test_drive_fpv_on_forward_renders(world):
    import math

    from agc_agents.vlm import prompts
    from agc_env.scenario import lane_heading_at
    from agc_env.sensors.forward import ForwardCamera

    cam, vlm, rng = ForwardCamera(), OfflineVLM(), np.random.default_rng(14)
    actions = []
    for _ in range(8):
        x, y = world.lanes[int(rng.integers(len(world.lanes)))]
        heading, _ = lane_heading_at(world.town, x, y)
        if rng.random() < 0.5:
            heading += math.pi  # either direction along the lane
        img = cam.render(world.raster, world.town, [], (x, y, heading))
        size = (img.shape[1], img.shape[0])
        ahead = vlm.query("drive_fpv", prompts.drive_fpv(None, size, 50.0, 0.0), [img])
        behind = vlm.query("drive_fpv", prompts.drive_fpv(None, size, 50.0, 170.0), [img])
        assert ahead.ok and behind.ok
        actions.append(ahead.parsed["action"])
        assert behind.parsed["action"] == "reverse"
    # Along a lane with the goal ahead, the road is free: measured 8 of 8 "forward".
    assert actions.count("forward") >= 6
