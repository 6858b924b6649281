"""The discrete action tables of the Gymnasium views: the UGV's driving primitives and
the UAV's moves, each as a name list and a function from index to continuous action."""

from __future__ import annotations

import math

import numpy as np

from agc_env.frames import COMPASS_WORDS

UGV_PRIMITIVES: tuple[str, ...] = (
    "forward",
    "forward_right",
    "forward_left",
    "reverse_right",
    "reverse_left",
    "reverse",
    "stop",
)
"""``Discrete(7)`` UGV actions: the path tracker's six primitives (DESIGN section 1) + stop.
Names match ``agc_agents.vlm.types.DRIVE_ACTIONS``."""

PRIMITIVE_STEER = 0.6
"""Steering of the turning primitives (positive = right), as in the released tracker."""


def ugv_primitive(index: int, throttle: float = 0.5) -> np.ndarray:
    """Pedals ``(throttle, steer, brake)`` of primitive ``index`` (see :data:`UGV_PRIMITIVES`).

    The turning primitives swing the nose the way they are named: ``forward_right``
    steers right, ``reverse_right`` backs up steering left (as the released tracker and
    ``agc_agents.ugv.drive_action``)."""
    name = UGV_PRIMITIVES[int(index)]
    if name == "stop":
        return np.array([0.0, 0.0, 1.0])
    side = name.rpartition("_")[2]
    steer = {"right": PRIMITIVE_STEER, "left": -PRIMITIVE_STEER}.get(side, 0.0)
    if name.startswith("reverse"):
        return np.array([-throttle, -steer, 0.0])
    return np.array([throttle, steer, 0.0])


UAV_MOVES: tuple[str, ...] = (*COMPASS_WORDS, "hover", "up", "down")
"""``Discrete(11)`` UAV actions: eight horizontal world-frame directions at full speed,
hover, and the height command (climb / descend at full vertical speed)."""


def uav_move(index: int) -> np.ndarray:
    """Normalised UAV action ``(vx, vy, vz, yaw_rate)`` in [-1, 1] of move ``index``."""
    name = UAV_MOVES[int(index)]
    if name == "hover":
        return np.zeros(4)
    if name in ("up", "down"):
        return np.array([0.0, 0.0, 1.0 if name == "up" else -1.0, 0.0])
    ang = int(index) * math.pi / 4
    return np.array([math.cos(ang), math.sin(ang), 0.0, 0.0])
