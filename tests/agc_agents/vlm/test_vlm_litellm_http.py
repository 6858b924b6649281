"""litellm for real against the offline server on loopback, for every task."""

import threading

import numpy as np
import pytest
import vlm_synth

from agc_agents.shared_map import annotate
from agc_agents.vlm import LiteLLMClient, OfflineVLM, prompts
from agc_agents.vlm.server import serve


@pytest.fixture(scope="module")
def offline_url():
    srv = serve("127.0.0.1", 0)
    t = threading.Thread(target=srv.serve_forever, daemon=True)
    t.start()
    yield f"http://127.0.0.1:{srv.server_address[1]}/v1"
    srv.shutdown()
    srv.server_close()


@pytest.fixture(scope="module")
def scene():
    return vlm_synth.town(seed=3, px_per_m=7.75, target_color="blue", other_trucks=3)


def _client(url, **kw):
    return LiteLLMClient("openai/agc-offline", api_base=url, timeout=20, retries=0, **kw)


def test_locate_through_http(offline_url, scene):
    client = _client(offline_url)
    for task in ("locate", "locate_planar"):
        make = prompts.locate if task == "locate" else prompts.locate_planar
        p = make("Find the blue truck parked by the block.", (1280, 960))
        r = client.query(task, p, [scene.image])
        assert r.ok, (r.error, r.raw)
        u, v = r.parsed["point"]
        assert np.hypot(u - scene.target[0], v - scene.target[1]) < 3 * scene.px_per_m
        assert r.prompt_tokens > 100 and r.completion_tokens > 3
        assert r.latency_s > 0 and r.model == "openai/agc-offline"
        if task == "locate":
            assert r.parsed["height"] == -1  # found, still small: descend


def test_plan_path_through_http(offline_url, scene):
    car = (scene.road_centres_u[1], 700.0)
    img = annotate(scene.image, "car_goal_line", car, scene.target)
    p = prompts.plan_path((1280, 960), "car_goal_line", car, scene.target, n_waypoints=10)
    r = _client(offline_url).query("plan_path", p, [img])
    assert r.ok, (r.error, r.raw)
    wps = np.asarray(r.parsed["waypoints"])
    assert len(wps) == 10
    assert np.allclose(wps[0], car, atol=1.0) and np.allclose(wps[-1], scene.target, atol=1.0)
    inner = wps[1:-1].astype(int)
    assert scene.road[inner[:, 1], inner[:, 0]].mean() >= 0.9


def test_drive_fpv_through_http(offline_url):
    img = np.full((540, 960, 3), (150, 190, 230), np.uint8)  # sky
    img[270:] = (66, 68, 72)  # road everywhere below the horizon
    img[270:, 640:] = (160, 120, 100)  # a wall on the right
    client = _client(offline_url)
    ahead = client.query("drive_fpv", prompts.drive_fpv(None, (960, 540), 40.0, 5.0), [img])
    assert ahead.ok and ahead.parsed == {"action": "forward"}
    right = client.query("drive_fpv", prompts.drive_fpv(None, (960, 540), 40.0, -60.0), [img])
    assert right.ok and right.parsed["action"] != "forward_right"  # the right is walled
    left = client.query("drive_fpv", prompts.drive_fpv(None, (960, 540), 40.0, 60.0), [img])
    assert left.parsed == {"action": "forward_left"}


def test_http_agrees_with_in_process(offline_url, scene):
    p = prompts.locate("the blue truck", (1280, 960))
    local = OfflineVLM().query("locate", p, [scene.image])
    remote = _client(offline_url, jpeg_quality=95).query("locate", p, [scene.image])
    assert local.ok and remote.ok
    assert np.hypot(*np.subtract(local.parsed["point"], remote.parsed["point"])) < 4.0


def test_request_seed_reaches_the_server(offline_url):
    """litellm sends the seed; the server samples from it as the in-process responder."""
    twins = vlm_synth.town(
        seed=1, px_per_m=7.75, target_color="blue", same_color_distractors=1, other_trucks=2
    )
    p = prompts.locate("the blue truck", (1280, 960))
    client = _client(offline_url, jpeg_quality=95)

    def points():
        return [
            tuple(client.query("locate", p, [twins.image], seed=s).parsed["point"])
            for s in range(8)
        ]

    remote = points()
    assert len(set(remote)) == 2
    assert points() == remote


# Misbehaving servers: tests/agc_agents/vlm/test_vlm_faults.py (agc_agents.vlm.testing).


def test_credentials_are_refused_as_parameters():
    with pytest.raises(ValueError, match="environment variable"):
        LiteLLMClient("openai/gpt-4o", extra={"api_key": "sk-123"})
    c = LiteLLMClient("openai/gpt-4o", extra={"top_p": 0.9, "max_completion_tokens": 50})
    params = c.cache_params()
    assert params["top_p"] == 0.9 and "api_base" not in params


def test_json_mode_follows_provider_support():
    assert LiteLLMClient("openai/gpt-4o").cache_params()["json_mode"] is True
    assert LiteLLMClient("openai/gpt-4o", json_mode=False).cache_params()["json_mode"] is False


def test_every_task_on_simulator_renders_through_http(offline_url):
    import math

    import vlm_sim_eval as sim

    from agc_env.scenario import lane_heading_at
    from agc_env.sensors.forward import ForwardCamera

    world, rng = sim.world(), np.random.default_rng(21)
    client = _client(offline_url)
    target, others, instruction = sim.scene(world, rng, False)
    pose = (target.x + 8.0, target.y - 6.0, 60.0, 0.7)
    img = world.camera.render(world.raster, world.town, [target, *others], pose)
    size = (img.shape[1], img.shape[0])
    for task, make in (("locate", prompts.locate), ("locate_planar", prompts.locate_planar)):
        r = client.query(task, make(instruction, size), [img])
        assert r.ok, (r.error, r.raw)
        ground = world.camera.pixel_to_world(pose, np.asarray([r.parsed["point"]]))[0]
        assert math.hypot(ground[0] - target.x, ground[1] - target.y) < 5.0
    # plan_path: from a lane point in view to the target, markers drawn, pixels not given.
    car_xy = next(
        p
        for p in world.lanes
        if 20.0 < math.hypot(p[0] - target.x, p[1] - target.y) < 40.0 and world.town.is_drivable(*p)
    )
    car_px, goal_px = world.camera.world_to_pixel(pose, np.array([car_xy, [target.x, target.y]]))
    shown = annotate(img, "car_goal_line", tuple(car_px), tuple(goal_px))
    r = client.query("plan_path", prompts.plan_path(size, "car_goal_line"), [shown])
    assert r.ok, (r.error, r.raw)
    wps = np.asarray(r.parsed["waypoints"])
    assert len(wps) == 10
    assert np.hypot(*(wps[0] - car_px)) < 8 and np.hypot(*(wps[-1] - goal_px)) < 8
    # drive_fpv on the forward camera along the lane.
    heading, _ = lane_heading_at(world.town, *car_xy)
    fpv = ForwardCamera().render(world.raster, world.town, [], (*car_xy, heading))
    r = client.query(
        "drive_fpv", prompts.drive_fpv(instruction, (fpv.shape[1], fpv.shape[0]), 40.0, 0.0), [fpv]
    )
    assert r.ok and r.parsed["action"] == "forward", (r.error, r.raw)
