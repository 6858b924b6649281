"""Moving traffic and pedestrians, drawn from the episode's seed.

- :mod:`~agc_env.traffic.paths`: polylines with arc length (vectorised poses);
- :mod:`~agc_env.traffic.lanes`: the lane network cars drive (links, neighbours,
  junction conflicts, curve speeds);
- :mod:`~agc_env.traffic.idm`: car following (IDM) and lane-change choice (MOBIL);
- :mod:`~agc_env.traffic.cars`: the cars, with junctions, lane changes and parking;
- :mod:`~agc_env.traffic.walkways`: the sidewalk and crosswalk network;
- :mod:`~agc_env.traffic.pedestrians`: the pedestrians;
- :mod:`~agc_env.traffic.traffic`: both, stepped with the physics, as pymunk bodies and
  as drawables for the cameras.

The model knows nothing of rendering or of the env's API (as highway-env keeps its
road and vehicle model apart from its graphics).
"""

from agc_env.traffic.cars import Box, Fleet
from agc_env.traffic.lanes import LaneNetwork
from agc_env.traffic.pedestrians import Crowd
from agc_env.traffic.traffic import (
    Traffic,
    TrafficObstacles,
    episode_traffic,
    traffic_counts,
    without_parked,
)
from agc_env.traffic.walkways import WalkNetwork

__all__ = [
    "Box",
    "Crowd",
    "Fleet",
    "LaneNetwork",
    "Traffic",
    "TrafficObstacles",
    "WalkNetwork",
    "episode_traffic",
    "traffic_counts",
    "without_parked",
]
