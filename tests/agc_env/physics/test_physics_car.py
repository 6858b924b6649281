"""The car's vehicle model: top speed, reverse, brakes, steering sign, grip, determinism."""

import math

import numpy as np
import pytest

from agc_env.config import ConfigError
from agc_env.physics import COLLISION_KINDS, CarParams, PhysicsWorld
from agc_env.town.model import Building, RoadGraph, Town, Tree, Vehicle


def make_town(**kw) -> Town:
    kw.setdefault("bounds", (-1000.0, -1000.0, 1000.0, 1000.0))
    return Town("test", {}, [], RoadGraph(np.zeros((0, 2)), []), **kw)


def drive(world, car, seconds, throttle=0.0, steer=0.0, brake=0.0):
    car.control(throttle, steer, brake)
    for _ in range(round(seconds / world.dt)):
        world.step()


def body_frame(car):
    """(forward, leftward) speed of the centre and the rear axle's leftward speed."""
    _, _, yaw = car.pose
    vx, vy = car.velocity
    u = vx * math.cos(yaw) + vy * math.sin(yaw)
    lat = vy * math.cos(yaw) - vx * math.sin(yaw)
    rear = car.params.wheelbase - car.params.cg_to_front
    return u, lat, lat - car.yaw_rate * rear


@pytest.mark.parametrize(
    "bad",
    [
        {"mass": -1.0},
        {"length": 0.0},
        {"max_speed": float("nan")},
        {"cg_to_front": 2.5},
        {"wheelbase": 5.0},
        {"max_steer": 2.0},
        {"engine_force": 100.0},
        {"reverse_force": 100.0},
        {"rolling_resistance": -0.1},
        {"max_reverse_speed": 0.2},
    ],
)
def test_bad_params_raise_config_error(bad):
    with pytest.raises(ConfigError, match=next(iter(bad))):
        CarParams(**bad)


def test_default_params_are_a_mini():
    p = CarParams()
    assert (p.length, p.width, p.mass, p.max_speed) == (3.9, 1.8, 1200.0, 12.0)
    assert p.max_steer == pytest.approx(math.radians(70))  # CARLA's wheel angle
    # full throttle balances rolling resistance and drag exactly at max_speed
    assert p.engine_force == pytest.approx(p.rolling_force + p.drag_coefficient * 12.0**2)


def test_top_speed_is_about_12():
    world = PhysicsWorld(make_town())
    car = world.add_car(0.0, 0.0, 0.0)
    drive(world, car, 30.0, throttle=1.0)
    assert 12.0 * 0.9 <= car.speed <= 12.0 * 1.1
    x, y, yaw = car.pose
    assert x > 250 and abs(y) < 1e-9 and abs(yaw) < 1e-9
    speeds = []
    for _ in range(100):
        world.step()
        speeds.append(car.speed)
    assert max(speeds) - min(speeds) < 0.01  # settled, not oscillating


def test_top_speed_follows_param():
    world = PhysicsWorld(make_town())
    car = world.add_car(0.0, 0.0, 0.0, CarParams(max_speed=8.0))
    drive(world, car, 30.0, throttle=1.0)
    assert car.speed == pytest.approx(8.0, rel=0.05)


def test_partial_throttle_gives_lower_speed():
    world = PhysicsWorld(make_town())
    car = world.add_car(0.0, 0.0, 0.0)
    drive(world, car, 30.0, throttle=0.3)
    assert 3.0 < car.speed < 9.0


def test_reverse():
    world = PhysicsWorld(make_town())
    car = world.add_car(0.0, 0.0, 0.5)
    drive(world, car, 3.0, throttle=-1.0)
    assert car.speed < -2.0
    drive(world, car, 12.0, throttle=-1.0)
    assert -5.5 <= car.speed <= -4.5  # the lower reverse top speed
    x, y, yaw = car.pose
    assert x < -40 and y < -20  # backwards along the heading
    assert yaw == pytest.approx(0.5, abs=1e-9)
    assert car.odometer == pytest.approx(math.hypot(x, y), rel=1e-9)


def test_brake_stops_and_holds():
    world = PhysicsWorld(make_town())
    car = world.add_car(0.0, 0.0, 0.0)
    drive(world, car, 25.0, throttle=1.0)
    assert car.speed > 11.0
    x0 = car.pose[0]
    drive(world, car, 3.0, brake=1.0)
    assert car.speed == 0.0
    stop_x = car.pose[0]
    assert 3.0 < stop_x - x0 < 15.0  # ~ v^2 / (2 * 7.5 m/s^2) plus drag
    # a braked car stays put, even against some throttle, and does not creep backwards
    drive(world, car, 2.0, throttle=0.5, brake=1.0)
    assert car.speed == 0.0 and car.pose[0] == stop_x


def test_coasting_slows_down_to_rest():
    world = PhysicsWorld(make_town())
    car = world.add_car(0.0, 0.0, 0.0)
    drive(world, car, 10.0, throttle=1.0)
    v0 = car.speed
    drive(world, car, 1.0)
    assert 0 < car.speed < v0
    drive(world, car, 30.0)
    assert car.speed == 0.0


@pytest.mark.parametrize("steer", [0.5, -0.5])
def test_steer_right_turns_clockwise(steer):
    world = PhysicsWorld(make_town())
    car = world.add_car(0.0, 0.0, 0.0)
    drive(world, car, 2.0, throttle=0.5)
    drive(world, car, 1.0, throttle=0.3, steer=steer)
    _, y, yaw = car.pose
    if steer > 0:  # right: clockwise, yaw decreases, the car goes to -y (its right)
        assert yaw < -0.1 and y < 0 and car.yaw_rate < 0
    else:
        assert yaw > 0.1 and y > 0 and car.yaw_rate > 0


def test_low_speed_follows_the_bicycle_model():
    """Within grip the rear axle does not slide sideways (no crab-walk) and the car
    turns at the kinematic bicycle rate u * tan(delta) / L."""
    world = PhysicsWorld(make_town())
    p = CarParams()
    car = world.add_car(0.0, 0.0, 0.0, p)
    drive(world, car, 5.0, throttle=0.3)
    drive(world, car, 5.0, throttle=0.3, steer=0.5)
    u, _, rear_slip = body_frame(car)
    assert 2.0 < u < 8.0
    assert abs(rear_slip) < 0.02 * u
    kinematic = u * math.tan(-0.5 * p.max_steer) / p.wheelbase
    assert car.yaw_rate == pytest.approx(kinematic, rel=0.02)
    # the rear axle runs on a circle of radius L / tan(delta)
    rear = p.wheelbase - p.cg_to_front
    pts = []
    for _ in range(100):
        world.step()
        x, y, yaw = car.pose
        pts.append((x - rear * math.cos(yaw), y - rear * math.sin(yaw)))
    pts = np.array(pts)
    # least-squares circle fit
    a = np.column_stack([2 * pts, np.ones(len(pts))])
    sol = np.linalg.lstsq(a, (pts**2).sum(axis=1), rcond=None)[0]
    radius = math.sqrt(sol[2] + sol[0] ** 2 + sol[1] ** 2)
    assert radius == pytest.approx(p.wheelbase / math.tan(0.5 * p.max_steer), rel=0.03)


def test_slides_when_grip_is_exceeded():
    world = PhysicsWorld(make_town())
    p = CarParams()
    car = world.add_car(0.0, 0.0, 0.0, p)
    drive(world, car, 25.0, throttle=1.0)
    car.control(1.0, 1.0, 0.0)
    lateral_accel = []
    for _ in range(60):
        world.step()
        lateral_accel.append(abs(car.speed * car.yaw_rate))
    u, _, _ = body_frame(car)
    kinematic = abs(u * math.tan(p.max_steer) / p.wheelbase)
    assert abs(car.yaw_rate) < 0.6 * kinematic  # understeer: turns far less than asked
    assert max(lateral_accel) < 1.1 * max(p.front_grip, p.rear_grip) * 9.81


def test_control_is_clipped_and_nan_rejected():
    world = PhysicsWorld(make_town())
    car = world.add_car(0.0, 0.0, 0.0)
    car.control(5.0, -7.0, 3.0)
    assert (car.throttle, car.steer, car.brake) == (1.0, -1.0, 1.0)
    car.control(-5.0, 7.0, -3.0)
    assert (car.throttle, car.steer, car.brake) == (-1.0, 1.0, 0.0)
    with pytest.raises(ValueError, match="steer"):
        car.control(0.0, float("nan"), 0.0)


def test_state_properties():
    world = PhysicsWorld(make_town())
    car = world.add_car(3.0, 4.0, 3 * math.pi)
    x, y, yaw = car.pose
    assert (x, y) == (3.0, 4.0) and yaw == pytest.approx(-math.pi)
    assert car.velocity == (0.0, 0.0) and car.speed == 0.0 and car.yaw_rate == 0.0
    assert car.collisions == 0 and car.collisions_by_kind == dict.fromkeys(COLLISION_KINDS, 0)
    corners = np.array(car.corners())
    assert corners.mean(axis=0) == pytest.approx([3.0, 4.0])
    assert np.linalg.norm(corners[0] - corners[1]) == pytest.approx(1.8)
    assert np.linalg.norm(corners[1] - corners[2]) == pytest.approx(3.9)


def test_odometer_counts_path_length_on_a_circle():
    world = PhysicsWorld(make_town())
    car = world.add_car(0.0, 0.0, 0.0)
    drive(world, car, 3.0, throttle=0.3)
    d0 = car.odometer
    speeds = []
    car.control(0.3, 0.25, 0.0)
    for _ in range(200):
        world.step()
        speeds.append(abs(car.speed))
    # path length ~ integral of speed (the centre also has a small sideways component)
    assert car.odometer - d0 == pytest.approx(sum(speeds) * world.dt, rel=0.03)


def run_episode(seed: int):
    town = make_town(
        buildings=[
            Building(np.array([[20.0, -30.0], [30.0, -30.0], [30.0, 30.0], [20.0, 30.0]]), 10.0)
        ],
        trees=[Tree(10.0, 5.0, 2.0, 6.0), Tree(-10.0, -8.0, 2.0, 6.0)],
        parked=[Vehicle(0.0, 15.0, 0.3, 4.2, 1.8, 1.5, (200, 0, 0), "red")],
        bounds=(-40.0, -40.0, 40.0, 40.0),
    )
    world = PhysicsWorld(town)
    car = world.add_car(0.0, 0.0, 0.0)
    rng = np.random.default_rng(seed)
    poses = []
    for i in range(1200):
        if i % 20 == 0:
            car.control(rng.uniform(-0.6, 1), rng.uniform(-1, 1), rng.uniform(0, 0.2))
        world.step()
        poses.append((*car.pose, *car.velocity, car.yaw_rate))
    return poses, car.collisions_by_kind, car.odometer


def test_deterministic_bit_identical():
    a, b, c = run_episode(3), run_episode(3), run_episode(4)
    assert a == b
    assert a[0] != c[0]
    poses = np.array(a[0])
    assert np.all(np.isfinite(poses))
    assert np.all(np.abs(poses[:, :2]) < 40)  # kept inside the border
    assert sum(a[1].values()) > 0  # the random drive hit things, and stayed stable
