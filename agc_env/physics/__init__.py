"""Physics: the pymunk ground world with the UGV car, and the kinematic UAV."""

from agc_env.physics.car import COLLISION_KINDS, Car, CarParams
from agc_env.physics.drone import (
    DRONE_COLLISION_KINDS,
    OBSTACLE_KINDS,
    Drone,
    DroneParams,
    ObstacleHeights,
)
from agc_env.physics.world import PhysicsWorld

__all__ = [
    "COLLISION_KINDS",
    "DRONE_COLLISION_KINDS",
    "OBSTACLE_KINDS",
    "Car",
    "CarParams",
    "Drone",
    "DroneParams",
    "ObstacleHeights",
    "PhysicsWorld",
]
