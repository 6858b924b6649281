"""The single-car fast path of PhysicsWorld.step (fused substeps, chipmunk's step called
directly) is bit-identical to the generic per-car loop through pymunk's Space.step."""

import numpy as np

from agc_env.physics import PhysicsWorld
from agc_env.town.model import Building, RoadGraph, Town, Tree, Vehicle


def town() -> Town:
    wall = np.array([[30.0, -20.0], [31.0, -20.0], [31.0, 20.0], [30.0, 20.0]])
    return Town(
        "substeps",
        {},
        [],
        RoadGraph(np.zeros((0, 2)), []),
        bounds=(-100.0, -100.0, 100.0, 100.0),
        buildings=[Building(wall, 10.0)],
        trees=[Tree(12.0, 3.0, 2.0, 6.0, 0.3)],
        parked=[Vehicle(20.0, -6.0, 0.3, 4.2, 1.8, 1.5, (0, 0, 0), "black")],
    )


def generic_step(world: PhysicsWorld) -> None:
    """PhysicsWorld.step as the per-car loop with pymunk's own Space.step."""
    h, t0 = world._h, world.time
    for i in range(1, world.substeps + 1):
        for car in world.cars:
            car._apply(h)
        world._now = t0 + i * h
        world.space.step(h)
        for car in world.cars:
            car._read()
    for car in world.cars:
        car._end_step()
    world._steps += 1
    world.time = world._steps * world.dt


def test_fast_single_car_step_is_bit_identical_to_the_generic_loop():
    rng = np.random.default_rng(3)
    worlds = [PhysicsWorld(town()) for _ in range(2)]
    cars = [w.add_car(0.0, 0.0, 0.1) for w in worlds]
    controls = [
        (rng.uniform(-0.3, 1), rng.uniform(-0.5, 0.5), rng.uniform(0, 0.1)) for _ in range(60)
    ]
    for k in range(1200):  # drives around, into the tree, the parked car and the wall
        ctl = controls[k // 20]
        for car in cars:
            car.control(*ctl)
        worlds[0].step()
        generic_step(worlds[1])
        a, b = cars
        assert a.pose == b.pose and a.velocity == b.velocity and a.yaw_rate == b.yaw_rate
    assert a.odometer == b.odometer > 20.0
    assert a.collisions_by_kind == b.collisions_by_kind
    assert a.collisions >= 1
