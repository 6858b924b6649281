"""Traffic in the simulation: off is the static world, collisions by kind, both cameras,
the drone, determinism, configuration."""

import math

import numpy as np
import pytest

import agc_env
from agc_env.config import ConfigError, EnvConfig, TrafficConfig
from agc_env.physics import Drone, ObstacleHeights, PhysicsWorld
from agc_env.simulation import Simulation
from agc_env.traffic import Box, Traffic, TrafficObstacles, traffic_counts

OFF = {"traffic.cars": 0, "traffic.pedestrians": 0}
FAR = Box(0.0, 1e6, 0.0, 3.9, 1.8)  # a UGV start nowhere near the town


def test_counts_follow_the_density_and_the_town(town):
    assert traffic_counts(TrafficConfig(), town) == (31, 30)  # moderate Town10HD
    assert traffic_counts(TrafficConfig(density="off"), town) == (0, 0)
    heavy = traffic_counts(TrafficConfig(density="heavy"), town)
    assert heavy[0] > 31 and heavy[1] > 30
    assert traffic_counts(TrafficConfig(cars=7, density="heavy"), town) == (7, heavy[1])


def test_traffic_is_configured_with_dotted_keys_and_checked():
    cfg = EnvConfig.from_dict({"traffic.cars": "30", "traffic.density": "heavy"})
    assert cfg.traffic.cars == 30 and cfg.traffic.density == "heavy"
    assert EnvConfig().replace(**{"traffic.pedestrians": None}).traffic.pedestrians is None
    for bad in ({"traffic.density": "rush"}, {"traffic.cars": -1},
                {"traffic.parked_turnover": 2.0}, {"traffic.bogus": 1}):  # fmt: skip
        with pytest.raises(ConfigError, match="traffic"):
            EnvConfig.from_dict(bad)


def test_traffic_off_is_the_static_world(scenario):
    """No traffic object, no moving obstacles, the cameras draw the town and the scenario
    as before (in the fixed look: today's world), and the car drives exactly as in a bare
    physics world."""
    config = EnvConfig(appearance="fixed").replace(**OFF)
    sim = Simulation(scenario, config)
    sim.reset(1)
    assert sim.traffic is None and sim.scene_town is sim.town and not sim.world._movers
    assert all(s.filter.group == 0 for s in sim.world._obstacle)
    world = PhysicsWorld(sim.town, dt=config.dt, extra_vehicles=scenario.vehicles)
    car = world.add_car(*scenario.ugv_start, sim.car_params)
    controls = [(0.8, 0.3, 0.0)] * 60 + [(-0.5, -0.6, 0.0)] * 40 + [(0.0, 0.0, 1.0)] * 20
    for throttle, steer, brake in controls:
        sim.step((1.0, 0.5, 0.0, 0.1), (throttle, steer, brake))
        car.control(throttle, steer, brake)
        world.step()
        assert sim.car.pose == car.pose
    vehicles = [*sim.town.parked, *scenario.vehicles, sim.ugv_vehicle()]
    x, y, z = sim.drone.position
    direct = sim.down_cam.render(sim.raster, sim.town, vehicles, (x, y, z, sim.drone.yaw))
    assert np.array_equal(sim.render_camera("uav"), direct)
    direct = sim.fwd_cam.render(sim.raster, sim.town, vehicles[:-1], sim.car.pose)
    assert np.array_equal(sim.render_camera("ugv"), direct)


def _world_and_traffic(town, cars=0, pedestrians=0, speed=0.5, seed=0):
    world = PhysicsWorld(town, dt=0.05)
    config = TrafficConfig(cars=cars, pedestrians=pedestrians, parked_turnover=0.0,
                           speed=speed)  # fmt: skip
    traffic = Traffic(town, config, seed, 0.05, world, (), FAR, 120.0)
    return world, traffic


def _drive_into(world, traffic, car, seconds=8.0):
    steps = int(seconds / world.dt)
    for k in range(steps):
        car.control(1.0, 0.0, 0.0)
        traffic.step(k, car)
        world.step()


def test_the_ugv_hitting_a_moving_car_counts_as_traffic(town):
    world, traffic = _world_and_traffic(town, cars=1)
    f = traffic.fleet
    x, y, yaw = float(f.x[0]), float(f.y[0]), float(f.yaw[0])
    behind = 3.0 + f.half[0] + 1.95
    car = world.add_car(x - behind * math.cos(yaw), y - behind * math.sin(yaw), yaw)
    _drive_into(world, traffic, car)
    assert car.collisions_by_kind["traffic"] >= 1
    assert car.collisions_by_kind["vehicle"] == 0


def test_the_ugv_hitting_a_pedestrian_counts_as_pedestrian(town):
    world, traffic = _world_and_traffic(town, pedestrians=1)
    c = traffic.crowd
    x, y, yaw = float(c.x[0]), float(c.y[0]), float(c.yaw[0])
    car = world.add_car(x - 3.5 * math.cos(yaw), y - 3.5 * math.sin(yaw), yaw)
    _drive_into(world, traffic, car, seconds=4.0)
    assert car.collisions_by_kind["pedestrian"] >= 1


def test_the_drone_lands_on_a_car(town):
    world, traffic = _world_and_traffic(town, cars=1)
    car = world.add_car(FAR.x, FAR.y, FAR.yaw)
    heights = ObstacleHeights(town)
    x, y = float(traffic.fleet.x[0]), float(traffic.fleet.y[0])
    drone = Drone(x, y, 3.0, 0.0, obstacles=TrafficObstacles(heights, traffic, lambda: 0.0))
    traffic.step(0, car, drone.position[2])
    for _ in range(20):
        drone.command(0.0, 0.0, -2.0, 0.0)
        drone.step(0.05)
    assert drone.collisions_by_kind["traffic"] == 1
    assert drone.position[2] > 1.0  # resting on its roof


def test_moving_cars_and_pedestrians_appear_in_both_cameras(scenario):
    config = EnvConfig().replace(**{"traffic.cars": 4, "traffic.pedestrians": 12})
    sim = Simulation(scenario, config)
    sim.reset(2)
    drawn = sim.traffic_vehicles()
    trees = np.array([(t.x, t.y) for t in sim.town.trees])

    def in_the_open(v):  # farthest from any tree crown (which hides it from above)
        return np.hypot(*(trees - (v.x, v.y)).T).min()

    car = max((v for v in drawn if v.kind in ("car", "van")), key=in_the_open)
    person = max((v for v in drawn if v.kind == "pedestrian"), key=in_the_open)
    for v in (car, person):
        above = (v.x, v.y, 25.0, 0.0)
        with_v = sim.down_cam.render(sim.raster, sim.scene_town, [v], above)
        without = sim.down_cam.render(sim.raster, sim.scene_town, [], above)
        changed = np.any(with_v != without, axis=2)
        u, w = sim.down_cam.world_to_pixel(above, [[v.x, v.y]])[0]
        rows, cols = np.nonzero(changed)
        assert changed.sum() > 20 and np.hypot(rows.mean() - w, cols.mean() - u) < 30
        behind = (v.x - 12.0 * math.cos(v.yaw), v.y - 12.0 * math.sin(v.yaw), v.yaw)
        with_v = sim.fwd_cam.render(sim.raster, sim.scene_town, [v], behind)
        without = sim.fwd_cam.render(sim.raster, sim.scene_town, [], behind)
        rows, cols = np.nonzero(np.any(with_v != without, axis=2))
        assert len(rows) > 50
        if v is person:  # an upright figure: taller than wide in the hood view
            assert np.ptp(rows) > 1.5 * np.ptp(cols)


def test_same_seed_same_traffic_in_the_env():
    def run(seed):
        env = agc_env.parallel_env(config_overrides={"uav_camera.rate_hz": 0.5,
                                                     "ugv_camera.rate_hz": 0.5})  # fmt: skip
        obs, _ = env.reset(seed=seed)
        act = {"uav": np.array([0.4, 0.1, 0.0, 0.0], np.float32),
               "ugv": np.array([0.6, 0.05, 0.0], np.float32)}  # fmt: skip
        for _ in range(100):
            obs, *_ = env.step(act)
        return np.column_stack(env.sim.traffic.poses(env.sim.time)), obs["uav"]["image"]

    (a, img_a), (b, img_b), (c, _) = run(11), run(11), run(12)
    assert np.array_equal(a, b) and np.array_equal(img_a, img_b)
    assert a.shape != c.shape or not np.allclose(a, c)
