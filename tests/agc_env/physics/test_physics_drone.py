"""The kinematic drone and the obstacle height grid: limits, collisions, the ground."""

import math

import numpy as np
import pytest

from agc_env.config import ConfigError
from agc_env.physics import DRONE_COLLISION_KINDS, Drone, DroneParams, ObstacleHeights
from agc_env.town.model import Building, RoadGraph, Town, Tree, Vehicle

DT = 0.05


def make_town(**kw) -> Town:
    kw.setdefault("bounds", (-100.0, -100.0, 100.0, 100.0))
    return Town("test", {}, [], RoadGraph(np.zeros((0, 2)), []), **kw)


def square(x0, y0, x1, y1) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)


def fly(drone, seconds, vx=0.0, vy=0.0, vz=0.0, yaw_rate=0.0, dt=DT):
    drone.command(vx, vy, vz, yaw_rate)
    for _ in range(round(seconds / dt)):
        drone.step(dt)


TOWER = Building(square(10, -10, 30, 10), 20.0)
TRUCK = Vehicle(-30, 0, 0.0, 5.2, 2.3, 3.2, (0, 0, 200), "blue", kind="truck", id="target")
CAR = Vehicle(-30, 30, 0.0, 4.2, 1.8, 1.5, (200, 0, 0), "red")


def town_with_obstacles() -> Town:
    return make_town(
        buildings=[TOWER, Building(square(40, 40, 40.1, 80), 15.0)],  # a tower, a thin wall
        trees=[Tree(0, 40, 3.0, 9.0), Tree(30, 11, 4.0, 25.0)],  # the second tops the tower
        parked=[CAR],
    )


@pytest.mark.parametrize("field", ["max_speed", "max_vz", "max_accel", "max_accel_z"])
def test_bad_params_raise(field):
    with pytest.raises(ConfigError, match=field):
        DroneParams(**{field: 0.0})
    with pytest.raises(ConfigError, match=field):
        DroneParams(**{field: float("inf")})


def test_obstacle_heights_grid():
    obs = ObstacleHeights(town_with_obstacles(), vehicles=[TRUCK])
    assert obs.res == 0.5
    assert obs.heights.dtype == np.float32 and obs.heights.shape == obs.kinds.shape
    assert obs.height_at(20, 0) == 20.0 and obs.kind_at(20, 0) == "building"
    assert obs.height_at(9.0, 0) == 0.0 and obs.kind_at(9.0, 0) == ""
    assert obs.height_at(0, 42.5) == 9.0 and obs.kind_at(0, 42.5) == "tree"  # crown disc
    assert obs.height_at(0, 43.6) == 0.0
    assert obs.height_at(28, 9) == 25.0 and obs.kind_at(28, 9) == "tree"  # max of overlap
    assert obs.height_at(-30, 0) == pytest.approx(3.2) and obs.kind_at(-30, 0) == "target"
    assert obs.height_at(-31.5, 30.5) == 1.5 and obs.kind_at(-31.5, 30.5) == "vehicle"
    assert obs.height_at(1e6, -1e6) == 0.0 and obs.kind_at(1e6, 0) == ""
    for y in np.linspace(41, 79, 20):  # a 0.1 m thin wall is still in the grid
        assert obs.height_at(40.05, y) == 15.0
    assert obs.height_at(39.2, 60) == 0.0 and obs.height_at(40.9, 60) == 0.0
    # without the extra vehicles the truck is not there
    assert ObstacleHeights(town_with_obstacles()).height_at(-30, 0) == 0.0


def test_obstacle_heights_are_shared_per_town_and_vehicles():
    town = town_with_obstacles()
    shared = ObstacleHeights.of(town, [TRUCK])
    assert ObstacleHeights.of(town, (TRUCK,)) is shared
    fresh = ObstacleHeights(town, vehicles=[TRUCK])
    assert np.array_equal(shared.heights, fresh.heights)
    assert np.array_equal(shared.kinds, fresh.kinds)
    assert ObstacleHeights.of(town).height_at(-30, 0) == 0.0  # other vehicles, another grid
    assert ObstacleHeights.of(town_with_obstacles(), [TRUCK]) is not shared  # another town


def test_horizontal_acceleration_and_speed_limits():
    d = Drone(0, 0, 50, 0)
    d.command(10.0, 0.0, 0.0, 0.0)  # beyond max_speed: clipped to 5
    vxs = []
    for _ in range(40):
        d.step(DT)
        vxs.append(d.velocity[0])
    expected = [min(5.0, 4.0 * DT * (k + 1)) for k in range(40)]
    assert vxs == pytest.approx(expected)
    # trapezoid-exact distance: 1.25 s accelerating (3.125 m), then 0.75 s at 5 m/s
    assert d.position[0] == pytest.approx(3.125 + 0.75 * 5.0)
    # the vector limits: a diagonal command is limited as a vector
    d = Drone(0, 0, 50, 0)
    d.command(5.0, 5.0, 0.0, 0.0)
    d.step(DT)
    vx, vy, _ = d.velocity
    assert math.hypot(vx, vy) == pytest.approx(4.0 * DT) and vx == pytest.approx(vy)
    fly(d, 5.0, 5.0, 5.0)
    vx, vy, _ = d.velocity
    assert math.hypot(vx, vy) == pytest.approx(5.0) and vx == pytest.approx(vy)
    # reversing direction decelerates at the limit
    d.command(-5.0, -5.0, 0.0, 0.0)
    d.step(DT)
    assert math.hypot(*d.velocity[:2]) == pytest.approx(5.0 - 4.0 * DT)


def test_vertical_limits_and_custom_params():
    d = Drone(0, 0, 50, 0, DroneParams(max_vz=3.0, max_accel_z=2.0))
    d.command(0.0, 0.0, -10.0, 0.0)
    d.step(DT)
    assert d.velocity[2] == pytest.approx(-2.0 * DT)
    fly(d, 3.0, vz=-10.0)
    assert d.velocity[2] == pytest.approx(-3.0)
    assert d.velocity[:2] == (0.0, 0.0)


def test_yaw_rate_limit_and_wrap():
    d = Drone(0, 0, 50, 3.0)
    d.command(0.0, 0.0, 0.0, 10.0)
    d.step(DT)
    assert d.yaw_rate == pytest.approx(math.pi / 2)
    fly(d, 2.0, yaw_rate=10.0)
    assert -math.pi <= d.yaw < math.pi
    expected = (3.0 + math.pi / 2 * (DT + 2.0) + math.pi) % (2 * math.pi) - math.pi
    assert d.yaw == pytest.approx(expected)
    with pytest.raises(ValueError, match="vz"):
        d.command(0.0, 0.0, float("nan"), 0.0)


def test_descending_onto_a_roof_holds_it_on_top():
    obs = ObstacleHeights(town_with_obstacles())
    d = Drone(20, 0, 30, 0, obstacles=obs)
    fly(d, 8.0, vz=-5.0)
    assert d.position[2] == 20.0 and d.velocity[2] == 0.0
    assert d.collisions == 1 and d.collisions_by_kind["building"] == 1
    fly(d, 5.0, vz=-5.0)  # pushing down on it stays one contact
    assert d.position[2] == 20.0 and d.collisions == 1
    fly(d, 2.0)  # resting
    assert d.collisions == 1
    fly(d, 2.0, vz=3.0)  # lift off, come back down: a new contact
    assert d.position[2] > 23
    fly(d, 5.0, vz=-5.0)
    assert d.position[2] == 20.0 and d.collisions == 2


def test_flying_into_a_wall_stops_outside():
    obs = ObstacleHeights(town_with_obstacles())
    d = Drone(0, 0, 10, 0, obstacles=obs)
    fly(d, 6.0, vx=5.0)
    x, y, z = d.position
    assert 9.0 < x < 10.0 and y == 0.0 and z == 10.0
    assert obs.height_at(x, y) == 0.0  # never inside the footprint
    assert d.collisions == 1 and d.collisions_by_kind["building"] == 1
    fly(d, 3.0, vx=5.0)  # keeps pushing: the same contact
    assert d.position[0] < 10.0 and d.collisions == 1
    # above the roof it passes
    fly(d, 5.0, vz=5.0)
    assert d.position[2] > 20
    fly(d, 6.0, vx=5.0)
    assert d.position[0] > 30 and d.collisions == 1


def test_thin_wall_is_not_passed_through():
    obs = ObstacleHeights(town_with_obstacles())
    d = Drone(30, 60, 5, 0, obstacles=obs)
    fly(d, 10.0, vx=5.0)
    assert d.position[0] < 40.0 and d.collisions_by_kind["building"] == 1
    # even with big steps (fast drone, long dt) the sub-moves catch it
    d = Drone(30, 60, 5, 0, DroneParams(max_speed=30.0, max_accel=100.0), obstacles=obs)
    fly(d, 3.0, vx=30.0, dt=0.2)
    assert d.position[0] < 40.0 and d.collisions_by_kind["building"] == 1


def test_kinds_tree_vehicle_target():
    obs = ObstacleHeights(town_with_obstacles(), vehicles=[TRUCK])
    for (x, y), kind, top in (
        ((0, 40), "tree", 9.0),
        ((-30, 0), "target", 3.2),
        ((-30, 30), "vehicle", 1.5),
    ):
        d = Drone(x, y, 12, 0, obstacles=obs)
        fly(d, 5.0, vz=-5.0)
        assert d.position[2] == pytest.approx(top)
        assert d.collisions == 1 and d.collisions_by_kind[kind] == 1


def test_ground():
    d = Drone(0, 0, 3, 0)
    fly(d, 5.0, vz=-5.0)
    assert d.position[2] == 0.0 and d.velocity[2] == 0.0
    assert d.collisions == 1 and d.collisions_by_kind == {
        **dict.fromkeys(DRONE_COLLISION_KINDS, 0),
        "ground": 1,
    }
    fly(d, 2.0, vx=2.0, vz=-5.0)  # sliding along the ground: one contact
    assert d.position[2] == 0.0 and d.position[0] > 1 and d.collisions == 1
    fly(d, 2.0, vz=2.0)
    fly(d, 3.0, vz=-5.0)
    assert d.collisions == 2
    # a drone spawned below ground is put on it
    d = Drone(0, 0, -1, 0)
    d.step(DT)
    assert d.position[2] == 0.0 and d.collisions_by_kind["ground"] == 1


def test_odometer_is_3d_path_length():
    # accelerations in proportion to the command: a straight 3D line
    d = Drone(0, 0, 50, 0, DroneParams(max_accel=3.0, max_accel_z=4.0))
    fly(d, 4.0, vx=3.0, vz=4.0)
    x, y, z = d.position
    assert d.odometer == pytest.approx(math.sqrt(x**2 + y**2 + (z - 50) ** 2))
    fly(d, 4.0, vx=-3.0, vz=-4.0)
    assert d.odometer > math.sqrt(x**2 + (z - 50) ** 2) * 1.5
