"""The physics world: static shapes, collision events per kind, no tunnelling, stepping."""

import math

import numpy as np
import pymunk
import pytest

from agc_env.config import ConfigError
from agc_env.physics import PhysicsWorld
from agc_env.physics.world import CAR_TYPE, KIND_TYPES, convex_pieces
from agc_env.town.model import Building, RoadGraph, Town, Tree, Vehicle


def make_town(**kw) -> Town:
    kw.setdefault("bounds", (-1000.0, -1000.0, 1000.0, 1000.0))
    return Town("test", {}, [], RoadGraph(np.zeros((0, 2)), []), **kw)


def box(cx, cy, length, width, yaw=0.0) -> np.ndarray:
    return Vehicle(cx, cy, yaw, length, width, 1.0, (0, 0, 0), "black").corners()


def thin_wall(cx, cy, normal_angle, length=400.0, thickness=0.1) -> Building:
    """A wall ``thickness`` thick whose normal points along ``normal_angle``."""
    return Building(box(cx, cy, thickness, length, normal_angle), 10.0)


def drive(world, car, seconds, throttle=0.0, steer=0.0, brake=0.0):
    car.control(throttle, steer, brake)
    for _ in range(round(seconds / world.dt)):
        world.step()


def area(poly) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


L_SHAPE = np.array([[0, 0], [10, 0], [10, 4], [4, 4], [4, 10], [0, 10]], dtype=float)


def test_convex_pieces():
    square = np.array([[0, 0], [5, 0], [5, 5], [0, 5]], dtype=float)
    assert len(convex_pieces(square)) == 1
    assert len(convex_pieces(square[::-1])) == 1  # clockwise input is accepted
    pieces = convex_pieces(L_SHAPE)
    assert len(pieces) >= 2
    assert sum(abs(area(p)) for p in pieces) == pytest.approx(area(L_SHAPE), rel=0.01)
    assert convex_pieces(np.array([[0, 0], [1, 1], [2, 2]], dtype=float)) is None  # no area
    assert convex_pieces(np.array([[0, 0], [1, 1]], dtype=float)) is None


def test_static_shapes_by_kind():
    town = make_town(
        buildings=[
            Building(box(50, 0, 10, 10), 10.0),
            Building(L_SHAPE + [0, 50], 12.0),
            Building(np.array([[0, -50], [10, -40], [10, -50], [0, -40]], float), 5.0),  # bow tie
        ],
        trees=[Tree(-20, 0, 2.0, 6.0, trunk_radius=0.3)],
        parked=[Vehicle(-40, 0, 0.0, 4.2, 1.8, 1.5, (200, 0, 0), "red")],
        bounds=(-100.0, -100.0, 100.0, 100.0),
    )
    target = Vehicle(-60, 0, 0.0, 5.2, 2.3, 3.2, (0, 0, 200), "blue", kind="truck", id="target")
    world = PhysicsWorld(town, extra_vehicles=[target])
    by_type = {}
    for shape in world.space.shapes:
        by_type.setdefault(shape.collision_type, []).append(shape)
    buildings = by_type[KIND_TYPES["building"]]
    assert sum(isinstance(s, pymunk.Poly) for s in buildings) >= 3  # square + L pieces
    assert sum(isinstance(s, pymunk.Segment) for s in buildings) == 4  # the bow tie's edges
    (trunk,) = by_type[KIND_TYPES["tree"]]
    assert isinstance(trunk, pymunk.Circle) and trunk.radius == 0.3
    assert len(by_type[KIND_TYPES["vehicle"]]) == 1
    assert len(by_type[KIND_TYPES["target"]]) == 1
    assert len(by_type[KIND_TYPES["border"]]) == 4
    assert all(s.body is world.space.static_body for s in world.space.shapes)
    car = world.add_car(0, 0, 0)
    assert car._shape.collision_type == CAR_TYPE


def test_dt_and_substeps():
    town = make_town()
    world = PhysicsWorld(town)
    assert world.dt == 0.05 and world.substeps == 4
    assert PhysicsWorld(town, dt=0.1).substeps == 8
    assert PhysicsWorld(town, substeps=2).substeps == 2
    with pytest.raises(ConfigError, match="dt"):
        PhysicsWorld(town, dt=0.0)
    with pytest.raises(ConfigError, match="substeps"):
        PhysicsWorld(town, substeps=0)
    world.add_car(0, 0, 0)
    for _ in range(7):
        world.step()
    assert world.time == 7 * 0.05


def test_collision_counted_once_per_contact_with_kind():
    world = PhysicsWorld(make_town(buildings=[Building(box(40, 0, 4, 30), 10.0)]))
    car = world.add_car(0, 0, 0)
    drive(world, car, 10.0, throttle=1.0)  # hits at ~10 m/s, then keeps pushing
    assert car.collisions == 1
    assert car.collisions_by_kind["building"] == 1
    x_wall = car.pose[0]
    assert x_wall == pytest.approx(38 - 1.95, abs=0.1)  # front at the wall's face
    drive(world, car, 2.0, throttle=-1.0)
    assert car.collisions == 1 and car.pose[0] < x_wall - 2
    drive(world, car, 4.0, throttle=1.0)
    assert car.collisions == 2 and car.collisions_by_kind["building"] == 2


def test_one_event_for_one_building_of_several_pieces():
    # drive into the inner corner of an L building, touching two of its convex pieces
    town = make_town(buildings=[Building(L_SHAPE * 2 + [20, -4], 10.0)])
    world = PhysicsWorld(town)
    pieces = [s for s in world.space.shapes if s.collision_type == KIND_TYPES["building"]]
    assert len(pieces) >= 2
    car = world.add_car(50, 20, math.atan2(-16, -22))
    car.control(0.6, 0, 0)
    most_touched = 0
    for _ in range(160):
        world.step()
        most_touched = max([most_touched, *car._touching.values()])
    assert most_touched == 2  # both pieces at once...
    assert car.collisions == 1 and car.collisions_by_kind["building"] == 1  # ...one event


@pytest.mark.parametrize(
    ("kind", "town_kw", "extra"),
    [
        ("tree", {"trees": [Tree(30, 0, 2.0, 6.0)]}, []),
        ("vehicle", {"parked": [Vehicle(30, 0, 1.0, 4.2, 1.8, 1.5, (9, 9, 9), "black")]}, []),
        ("target", {}, [Vehicle(30, 0, 0.0, 5.2, 2.3, 3.2, (0, 0, 200), "blue", id="target")]),
        ("vehicle", {}, [Vehicle(30, 0, 0.0, 5.2, 2.3, 3.2, (0, 0, 200), "blue", id="t2")]),
        ("border", {"bounds": (-10.0, -10.0, 30.0, 10.0)}, []),
    ],
)
def test_collision_kinds(kind, town_kw, extra):
    world = PhysicsWorld(make_town(**town_kw), extra_vehicles=extra)
    car = world.add_car(0, 0, 0)
    drive(world, car, 8.0, throttle=1.0)
    assert car.collisions == 1
    assert car.collisions_by_kind[kind] == 1
    assert car.pose[0] < 30  # stopped by it


def test_two_cars_collide_as_vehicles():
    world = PhysicsWorld(make_town())
    a = world.add_car(0, 0, 0)
    b = world.add_car(20, 0, math.pi)
    a.control(0.5, 0, 0)
    b.control(0.5, 0, 0)
    for _ in range(100):
        world.step()
    assert a.collisions_by_kind["vehicle"] == 1 and b.collisions_by_kind["vehicle"] == 1
    assert a.pose[0] < b.pose[0]


def max_penetration(world, car, point, normal, seconds):
    """Deepest any car corner got past the plane through ``point`` facing ``normal``
    (the car approaches from the negative side)."""
    worst = -math.inf
    for _ in range(round(seconds / world.dt)):
        world.step()
        d = (np.array(car.corners()) - point) @ normal
        worst = max(worst, float(d.max()))
    return worst


@pytest.mark.parametrize("angle_deg", [0, 10, 25, 40, 55, 70, 80])
def test_no_tunnelling_through_thin_wall_at_top_speed(angle_deg):
    a = math.radians(angle_deg)
    normal = np.array([math.cos(a), math.sin(a)])
    wall_x = 170.0
    world = PhysicsWorld(make_town(buildings=[thin_wall(wall_x, 0, a, thickness=0.1)]))
    car = world.add_car(0, 0, 0)
    car.control(1.0, 0, 0)
    while car.pose[0] < wall_x - 20:
        world.step()
    assert car.speed > 11.5  # at top speed when it gets there
    near_face = np.array([wall_x, 0.0]) - 0.05 * normal
    depth = max_penetration(world, car, near_face, normal, 10.0)
    assert car.collisions_by_kind["building"] >= 1
    assert depth < 0.1  # never reached the far face
    centre = np.array(car.pose[:2])
    assert (centre - near_face) @ normal < -0.8  # ends on the near side


def test_no_tunnelling_through_segment_wall():
    # a zero-area footprint becomes thin edge segments (0.1 m thick)
    line = Building(np.array([[170.0, -100.0], [170.0, 100.0], [170.0, -100.0]]), 10.0)
    world = PhysicsWorld(make_town(buildings=[line]))
    assert all(isinstance(s, pymunk.Segment) for s in world.space.shapes if s.collision_type == 2)
    car = world.add_car(0, 0, 0)
    car.control(1.0, 0, 0)
    while car.pose[0] < 150:
        world.step()
    assert car.speed > 11.5
    depth = max_penetration(world, car, np.array([169.95, 0.0]), np.array([1.0, 0.0]), 5.0)
    assert depth < 0.1
    assert car.pose[0] < 169 and car.collisions_by_kind["building"] == 1


@pytest.mark.parametrize("offset", [0.0, 0.6, 1.0])
def test_no_tunnelling_through_tree_at_top_speed(offset):
    world = PhysicsWorld(make_town(trees=[Tree(170.0, offset, 3.0, 8.0, trunk_radius=0.2)]))
    car = world.add_car(0, 0, 0)
    car.control(1.0, 0, 0)
    while car.pose[0] < 150:
        world.step()
    assert car.speed > 11.5
    for _ in range(60):
        world.step()
        # the trunk centre never gets inside the car's box
        x, y, yaw = car.pose
        dx, dy = 170.0 - x, offset - y
        along = dx * math.cos(yaw) + dy * math.sin(yaw)
        across = -dx * math.sin(yaw) + dy * math.cos(yaw)
        assert abs(along) > 1.95 or abs(across) > 0.9
    assert car.collisions_by_kind["tree"] == 1


def test_world_without_cars_steps():
    world = PhysicsWorld(make_town(trees=[Tree(0, 0, 1, 1)]))
    world.step()
    assert world.time == 0.05


def test_town10hd_drive():
    town_mod = pytest.importorskip("agc_env.town")
    if not hasattr(town_mod, "load_town"):
        pytest.skip("agc_env.town.load_town not available yet")
    town = town_mod.load_town("town10hd")
    world = PhysicsWorld(town)
    assert len(world.space.shapes) >= len(town.buildings) + len(town.trees) + 4
    # follow the road graph's shortest path between two far-apart nodes with pure pursuit
    nodes = town.graph.nodes
    start = nodes[0]
    goal = nodes[int(np.argmax(np.linalg.norm(nodes - start, axis=1)))]
    length, path = town.shortest_drivable_path(start, goal)
    assert length > 50
    heading = math.atan2(*(path[min(3, len(path) - 1)] - path[0])[::-1])
    car = world.add_car(float(path[0][0]), float(path[0][1]), heading)
    k = 0
    closest = math.inf
    for _ in range(round(60.0 / world.dt)):
        x, y, yaw = car.pose
        while k < len(path) - 1 and math.hypot(*(path[k] - (x, y))) < 6.0:
            k += 1
        tx, ty = path[k]
        err = math.atan2(ty - y, tx - x) - yaw
        err = (err + math.pi) % (2 * math.pi) - math.pi
        car.control(0.5, max(-1.0, min(1.0, -2.0 * err)), 0.0)
        world.step()
        closest = min(closest, math.hypot(goal[0] - car.pose[0], goal[1] - car.pose[1]))
    x, y, _ = car.pose
    x0, y0, x1, y1 = town.bounds
    assert x0 <= x <= x1 and y0 <= y <= y1
    assert closest < 5.0  # got there along the roads
    assert car.odometer > length * 0.9
    assert car.collisions_by_kind["building"] == 0  # the roads are clear of buildings
    assert math.isfinite(car.speed)
