"""People as lofts for the painter: a pedestrian is two legs, a torso with arms and a head.

Seen from above it is a dark dot (the hair) between shoulders in the shirt's colour; from
the hood camera an upright figure. The figure comes from the same :class:`Part` shapes
as the vehicles: the cameras draw a :class:`~agc_env.town.model.Vehicle` of kind
``"pedestrian"`` (``length`` = body depth, ``width`` = shoulder width, ``height``,
``color`` = shirt) through :func:`pedestrian_parts`. Skin, hair and trouser colours are
picked from the figure's own numbers, so one pedestrian always looks the same.
"""

from __future__ import annotations

import math

import numpy as np

from agc_env.sensors.models import Part
from agc_env.town.model import Vehicle

SKIN = ((241, 200, 170), (224, 172, 130), (190, 135, 95), (141, 95, 62), (95, 62, 40))
HAIR = ((30, 24, 20), (70, 50, 30), (120, 90, 50), (160, 160, 160), (20, 20, 22))
TROUSERS = ((40, 44, 60), (30, 30, 32), (70, 80, 110), (110, 95, 75), (60, 60, 64))


def _pick(options, v: Vehicle, salt: int):
    k = int(round(v.height * 1000)) * 7919 + int(sum(v.color)) * 31 + salt * 104729
    return options[k % len(options)]


def _ring(rx: float, ry: float, n: int) -> np.ndarray:
    a = np.arange(n) * (2 * math.pi / n)
    return np.column_stack([rx * np.cos(a), ry * np.sin(a)])


def _rect(x0: float, x1: float, y0: float, y1: float) -> np.ndarray:
    return np.array([[x1, y0], [x1, y1], [x0, y1], [x0, y0]], float)


def pedestrian_parts(v: Vehicle) -> list[Part]:
    """A pedestrian at ``v``'s pose, facing ``v.yaw``."""
    c, s = math.cos(v.yaw), math.sin(v.yaw)
    rot = np.array([[c, s], [-s, c]])

    def world(pts: np.ndarray) -> np.ndarray:
        return pts @ rot + (v.x, v.y)

    h, half_w, half_d = float(v.height), float(v.width) / 2, float(v.length) / 2
    shirt = tuple(int(k) for k in v.color)
    skin, hair, legs = _pick(SKIN, v, 1), _pick(HAIR, v, 2), _pick(TROUSERS, v, 3)
    hip, shoulder, chin = 0.47 * h, 0.81 * h, 0.85 * h
    torso = world(_ring(half_d * 0.9, half_w - 0.07, 8))
    parts = [
        Part(leg, leg, 0.0, hip, legs, legs, layer=0)
        for leg in (
            world(_rect(-0.08, 0.08, 0.02, 0.16)),
            world(_rect(-0.08, 0.08, -0.16, -0.02)),
        )
    ]
    parts.append(Part(torso, torso, hip - 0.02, shoulder, shirt, shirt, layer=1))
    for side in (1.0, -1.0):
        inner, outer = side * (half_w - 0.09), side * half_w
        arm = world(_rect(-0.06, 0.06, min(inner, outer), max(inner, outer)))
        parts.append(Part(arm, arm, hip - 0.05, shoulder - 0.02, shirt, shirt, layer=1))
    head = world(_ring(0.1, 0.09, 8))
    parts.append(Part(head, head, chin, h, skin, hair, layer=2))
    return parts
