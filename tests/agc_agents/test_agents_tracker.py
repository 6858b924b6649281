import math

import numpy as np
import pytest

from agc_agents.ugv import BRAKE, Maneuvers, PathTracker, TrackerConfig, primitive
from agc_env.physics import ObstacleHeights, PhysicsWorld
from agc_env.scenario import load_suite
from agc_env.town import load_town


@pytest.fixture(scope="module")
def town():
    return load_town("town10hd")


def car_pose(car):
    x, y, yaw = car.pose
    vx, vy = car.velocity
    return (x, y, 0.0, yaw, vx, vy, 0.0, car.yaw_rate)


def run(world, car, tracker, limit):
    while tracker.active and world.time < limit:
        car.control(*tracker.update(world.time, car_pose(car)))
        world.step()


def resample(polyline, step):
    p = np.asarray(polyline, float)
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))]
    ss = np.linspace(0.0, s[-1], int(np.ceil(s[-1] / step)) + 1)
    return np.column_stack([np.interp(ss, s, p[:, 0]), np.interp(ss, s, p[:, 1])])


@pytest.mark.parametrize(
    "error, name, steer, reverse",
    [
        (0.0, "forward", 0.0, False),
        (29.0, "forward", 0.0, False),
        (45.0, "forward-right", 0.6, False),
        (-45.0, "forward-left", -0.6, False),
        (130.0, "reverse-right", -0.6, True),
        (-130.0, "reverse-left", 0.6, True),
        (170.0, "reverse", 0.0, True),
        (-179.0, "reverse", 0.0, True),
    ],
)
def test_primitives(error, name, steer, reverse):
    assert primitive(error) == (name, steer, reverse)


def test_maneuvers_play_in_sim_time():
    m = Maneuvers()
    m.push(((1.0, 0.0, 0.0), 1.0), (BRAKE, 0.5))
    assert m.control(0.0) == (1.0, 0.0, 0.0) and m.control(0.95) == (1.0, 0.0, 0.0)
    assert m.control(1.0) == BRAKE and m.control(1.45) == BRAKE
    assert m.control(1.5) is None


def test_tracker_drives_a_road_path_without_collision(town):
    scenario = load_suite("town10hd")[3]
    _, road = town.shortest_drivable_path(scenario.ugv_start[:2], scenario.goal[:2])
    waypoints = resample(road, 6.0)[1:]
    world = PhysicsWorld(town)
    car = world.add_car(*scenario.ugv_start)
    tracker = PathTracker()
    tracker.start(waypoints, 0.0)
    run(world, car, tracker, 120.0)
    assert not tracker.active
    assert [e["event"] for e in tracker.events] == ["reached"] * len(waypoints)
    assert car.collisions == 0
    assert np.hypot(*(np.array(car.pose[:2]) - waypoints[-1])) < 2.5


def free_spot_facing_a_wall(town):
    """A car pose 2.5 m from a building wall, facing it, with 12 m free behind it."""
    heights = ObstacleHeights(town)
    for b in town.buildings:
        poly = b.footprint
        for a, c in zip(poly, np.roll(poly, -1, axis=0), strict=True):
            edge = c - a
            if np.linalg.norm(edge) < 8.0:
                continue
            normal = np.array([edge[1], -edge[0]]) / np.linalg.norm(edge)  # outward for CCW
            mid = (a + c) / 2
            pos = mid + normal * (2.5 + 1.95)
            behind = [
                pos + normal * d + side * np.array([-normal[1], normal[0]])
                for d in np.arange(0.0, 14.0, 0.5)
                for side in (-1.5, 0.0, 1.5)
            ]
            lo, hi = town.bounds[:2], town.bounds[2:]
            if all(heights.height_at(*p) == 0.0 for p in behind) and all(
                lo[0] + 5 < p[0] < hi[0] - 5 and lo[1] + 5 < p[1] < hi[1] - 5 for p in behind
            ):
                return pos, math.atan2(-normal[1], -normal[0]), b, normal
    raise AssertionError("no free spot in front of a wall")


def test_stuck_recovery_frees_the_car_from_a_wall(town):
    pos, yaw, building, normal = free_spot_facing_a_wall(town)
    world = PhysicsWorld(town)
    car = world.add_car(pos[0], pos[1], yaw)
    inside = building.centroid  # unreachable: drives into the wall and stalls
    free = pos + normal * 10.0
    tracker = PathTracker(TrackerConfig())
    tracker.start([inside, free], 0.0)
    run(world, car, tracker, 60.0)
    events = [e["event"] for e in tracker.events]
    assert "stuck" in events
    assert events[-2:] == ["timeout", "reached"]
    assert car.collisions_by_kind["building"] >= 1
    assert np.hypot(*(np.array(car.pose[:2]) - free)) < 2.5
