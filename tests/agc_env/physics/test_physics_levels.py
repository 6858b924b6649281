"""Road levels: the two levels of a bridge do not collide; railings keep cars on it."""

import math

import pytest

from agc_env.physics import PhysicsWorld
from agc_env.physics.levels import DECK, GROUND
from agc_env.town.model import Vehicle
from agc_env.town.opendrive import parse_opendrive
from agc_env.town.xodr_writer import bridge_map


@pytest.fixture(scope="module")
def bridge():
    # two roads crossing at the origin: "1" along x on the ground, "2" along y, 7 m up
    return parse_opendrive(bridge_map(height=7.0))


def drive(world, cars, seconds, controls):
    for car, ctl in zip(cars, controls, strict=True):
        car.control(*ctl)
    for _ in range(round(seconds / world.dt)):
        world.step()


def test_the_import_makes_a_deck_with_railings(bridge):
    assert bridge.decks and min(d.z for d in bridge.decks) >= 2.5
    assert bridge.report.levels == 2 and bridge.report.elevation[1] == pytest.approx(7.0)
    assert len(bridge.railings) == 2  # both edges of the raised road
    assert any(lm.description == "the bridge" for lm in bridge.landmarks)
    # the ground road runs on under the bridge
    assert bridge.on_surface([[0.0, -1.75]], "driving").all()


def _crossing(bridge):
    """A car below the bridge and one on it, timed to meet at the crossing, over a truck
    parked under the bridge right where the deck passes over the lower road."""
    truck = Vehicle(0.0, -1.75, 0.0, 5.4, 2.3, 3.2, (200, 35, 30), "red", "truck", "t1")
    world = PhysicsWorld(bridge, extra_vehicles=[truck])
    below = world.add_car(-30.0, 1.75, 0.0)  # eastbound on the ground road
    above = world.add_car(1.75, 30.0, -math.pi / 2)  # southbound on the deck
    drive(world, [below, above], 14.0, [(0.6, 0.0, 0.0), (0.6, 0.0, 0.0)])
    return world, below, above


def test_cars_on_the_bridge_and_below_it_pass_without_touching(bridge):
    world, below, above = _crossing(bridge)
    # both crossed the crossing point, through each other and over the truck
    assert below.pose[0] > 20.0 and above.pose[1] < -20.0
    assert below.collisions == 0 and above.collisions == 0
    assert world.levels.level[below] == GROUND and world.levels.level[above] == DECK


def test_without_levels_the_same_drive_collides(bridge, monkeypatch):
    import agc_env.physics.world as world_module

    monkeypatch.setattr(world_module.RoadLevels, "of", classmethod(lambda cls, town: None))
    _, below, above = _crossing(bridge)
    assert below.collisions + above.collisions >= 1


def test_same_level_still_collides(bridge):
    truck = Vehicle(0.0, -1.75, 0.0, 5.4, 2.3, 3.2, (200, 35, 30), "red", "truck", "t1")
    world = PhysicsWorld(bridge, extra_vehicles=[truck])
    car = world.add_car(-25.0, -1.75, 0.0)  # the truck's lane, on the ground
    drive(world, [car], 6.0, [(0.6, 0.0, 0.0)])
    assert car.collisions_by_kind["vehicle"] >= 1 and car.pose[0] < 0.0


def test_railings_keep_a_car_on_the_deck(bridge):
    world = PhysicsWorld(bridge)
    car = world.add_car(1.75, 30.0, -math.pi / 2 + 0.6)  # heading for the deck's edge
    drive(world, [car], 4.0, [(0.8, 0.0, 0.0)])
    assert car.collisions_by_kind["border"] >= 1
    assert abs(car.pose[0]) < 6.5 and world.levels.level[car] == DECK


def test_the_road_graph_keeps_the_levels_apart(bridge):
    # no lane of the ground road leads onto the bridge: they are not connected
    length, _ = bridge.shortest_drivable_path((-90.0, -1.75), (1.75, 90.0))
    assert math.isinf(length)
    length, _ = bridge.shortest_drivable_path((-90.0, -1.75), (90.0, -1.75))
    assert length == pytest.approx(180.0, abs=2.0)


def test_a_flat_town_has_one_level():
    from agc_env.town import load_town

    assert PhysicsWorld(load_town("town01")).levels is None
