"""Car following (the Intelligent Driver Model) and lane-change choice (MOBIL).

IDM (Treiber, Hennecke, Helbing 2000) gives a car's acceleration from its speed ``v``,
its desired speed ``v0``, the bumper-to-bumper gap to its leader and the closing speed
``dv = v - v_leader``::

    a = a_max * (1 - (v / v0)^4 - (s* / gap)^2),
    s* = s0 + max(0, v T + v dv / (2 sqrt(a_max b)))

MOBIL (Kesting, Treiber, Helbing 2007) changes lanes when the car's own gain plus a
``politeness`` share of the change in the new follower's acceleration exceeds a
threshold, and only if the new follower need not brake harder than ``safe_decel``.
Both are written on numpy arrays so that one call serves every car.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DriverParams:
    """IDM and MOBIL parameters (defaults: city driving, Treiber's urban values).

    Attributes:
        accel: maximum acceleration a_max, m/s^2.
        decel: comfortable deceleration b, m/s^2.
        time_gap: desired time headway T, s.
        min_gap: jam distance s0, m.
        max_decel: the hardest braking a car can do, m/s^2 (IDM's own demand is capped).
        politeness, threshold, safe_decel: MOBIL's p, a_th (m/s^2) and b_safe (m/s^2).
    """

    accel: float = 1.5
    decel: float = 2.0
    time_gap: float = 1.2
    min_gap: float = 2.0
    max_decel: float = 8.0
    politeness: float = 0.3
    threshold: float = 0.2
    safe_decel: float = 3.0


def idm_accel(v, v0, gap, dv, p: DriverParams, min_gap=None) -> np.ndarray:
    """IDM acceleration (arrays broadcast); ``gap = inf`` is a free road. ``min_gap``
    overrides ``p.min_gap`` per car (a car stopping exactly at a mark uses 0)."""
    v = np.asarray(v, dtype=float)
    s0 = p.min_gap if min_gap is None else min_gap
    s_star = s0 + np.maximum(0.0, v * p.time_gap + v * dv / (2.0 * math.sqrt(p.accel * p.decel)))
    with np.errstate(divide="ignore", invalid="ignore"):
        inter = np.where(np.isfinite(gap), (s_star / np.maximum(gap, 0.05)) ** 2, 0.0)
    free = (v / np.maximum(v0, 0.1)) ** 4
    return np.maximum(p.accel * (1.0 - free - inter), -p.max_decel)


def idm_scalar(v: float, v0: float, gap: float, dv: float, p: DriverParams) -> float:
    """:func:`idm_accel` for one car, in plain floats."""
    s_star = p.min_gap + max(0.0, v * p.time_gap + v * dv / (2.0 * math.sqrt(p.accel * p.decel)))
    inter = (s_star / max(gap, 0.05)) ** 2 if math.isfinite(gap) else 0.0
    return max(p.accel * (1.0 - (v / max(v0, 0.1)) ** 4 - inter), -p.max_decel)


def mobil_change(a_self, a_self_new, a_follower, a_follower_new, p: DriverParams):
    """Whether MOBIL changes lanes (floats): safe for the new follower and worth it."""
    gain = (a_self_new - a_self) + p.politeness * (a_follower_new - a_follower)
    return bool(a_follower_new >= -p.safe_decel and gain > p.threshold)
